//! The six push regions around the box, their movement vectors and the ring
//! an agent walks along to change region.
//!
//! Layout in the box frame (x across the short side, y along the long side):
//!
//! ```text
//!              R5  (+y short face, pushes -y)
//!          +---------+
//!      R4  |         |  R1      R1/R2 on the +x long face (upper/lower)
//!          |   box   |          R3/R4 on the -x long face (lower/upper)
//!      R3  |         |  R2
//!          +---------+
//!              R6  (-y short face, pushes +y)
//! ```
//!
//! Walking counter-clockwise around the box visits R1, R5, R4, R3, R6, R2 and
//! back to R1: that is the ring of neighbouring regions (paper, Table 1: "a
//! move from a region to one of its neighbouring regions is one step").

/// One of the six regions of the box neighbourhood an agent can push from.
///
/// The paper numbers them 1..6; [`Region::index`] and [`Region::from_index`]
/// use that 1-based numbering. [`Region::ALL`] lists them in that order, so
/// `Region::ALL[a]` maps a 0-based action index `a` to its region.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[repr(u8)]
pub enum Region {
    /// +x long face, upper half: pushes towards -x and turns counter-clockwise, <-1, 0, +1>.
    R1 = 1,
    /// +x long face, lower half: pushes towards -x and turns clockwise, <-1, 0, -1>.
    R2 = 2,
    /// -x long face, lower half: pushes towards +x and turns counter-clockwise, <+1, 0, +1>.
    R3 = 3,
    /// -x long face, upper half: pushes towards +x and turns clockwise, <+1, 0, -1>.
    R4 = 4,
    /// +y short face, centred: pushes towards -y without turning, <0, -1, 0>.
    R5 = 5,
    /// -y short face, centred: pushes towards +y without turning, <0, +1, 0>.
    R6 = 6,
}

/// The ring of neighbouring regions, counter-clockwise around the box.
const RING: [Region; 6] = [
    Region::R1,
    Region::R5,
    Region::R4,
    Region::R3,
    Region::R6,
    Region::R2,
];

/// Number of regions on the ring.
const RING_LEN: u8 = 6;

impl Region {
    /// All six regions in the paper's order R1..R6 (index `i` holds region `i + 1`).
    pub const ALL: [Region; 6] = [
        Region::R1,
        Region::R2,
        Region::R3,
        Region::R4,
        Region::R5,
        Region::R6,
    ];

    /// The paper's 1-based region number (R1 is 1, ..., R6 is 6).
    pub fn index(self) -> u8 {
        self as u8
    }

    /// The region with the paper's 1-based number, or `None` outside 1..=6.
    pub fn from_index(index: u8) -> Option<Region> {
        match index {
            1..=6 => Some(Region::ALL[usize::from(index - 1)]),
            _ => None,
        }
    }

    /// The box-frame movement vector `<x, y, phi>` one agent pushing from this
    /// region contributes (paper, Sec. 4.1), in units of
    /// `push.translation_m` for x, y and `push.unit_rotation_deg` for phi.
    pub fn push_vector(self) -> [i32; 3] {
        match self {
            Region::R1 => [-1, 0, 1],
            Region::R2 => [-1, 0, -1],
            Region::R3 => [1, 0, 1],
            Region::R4 => [1, 0, -1],
            Region::R5 => [0, -1, 0],
            Region::R6 => [0, 1, 0],
        }
    }

    /// Position on the ring R1-R5-R4-R3-R6-R2, 0-based, increasing counter-clockwise.
    pub fn ring_position(self) -> u8 {
        match self {
            Region::R1 => 0,
            Region::R5 => 1,
            Region::R4 => 2,
            Region::R3 => 3,
            Region::R6 => 4,
            Region::R2 => 5,
        }
    }

    /// The region at a ring position; positions wrap around modulo 6.
    pub fn at_ring_position(position: u8) -> Region {
        RING[usize::from(position % RING_LEN)]
    }

    /// The two ring neighbours: `(clockwise, counter-clockwise)`.
    pub fn ring_neighbours(self) -> (Region, Region) {
        let p = self.ring_position();
        (
            Region::at_ring_position(p + RING_LEN - 1),
            Region::at_ring_position(p + 1),
        )
    }

    /// Number of ring steps on the shorter way from `self` to `target` (0..=3).
    pub fn ring_distance(self, target: Region) -> u8 {
        let ccw = self.ccw_steps_to(target);
        ccw.min(RING_LEN - ccw)
    }

    /// Where an agent in `self` that wants to be in `target` ends up after
    /// moving at most `max_moves` ring steps.
    ///
    /// It walks the shorter way round. At distance 3 both ways are equally
    /// short; it then walks counter-clockwise (R1 -> R5 -> R4 -> ...), a fixed
    /// choice so that moves are deterministic and do not depend on any RNG.
    pub fn step_towards(self, target: Region, max_moves: u32) -> Region {
        let ccw = self.ccw_steps_to(target);
        let cw = (RING_LEN - ccw) % RING_LEN;
        let p = self.ring_position();
        // Ties (ccw == cw == 3) go counter-clockwise, see above.
        if ccw <= cw {
            let moves = u32::from(ccw).min(max_moves) as u8;
            Region::at_ring_position(p + moves)
        } else {
            let moves = u32::from(cw).min(max_moves) as u8;
            Region::at_ring_position(p + RING_LEN - moves)
        }
    }

    /// Counter-clockwise ring steps from `self` to `target` (0..=5).
    fn ccw_steps_to(self, target: Region) -> u8 {
        (target.ring_position() + RING_LEN - self.ring_position()) % RING_LEN
    }

    /// 0-based slot for lookup tables indexed by region.
    pub(crate) fn slot(self) -> usize {
        usize::from(self as u8 - 1)
    }

    /// The push vector with every component offset by +1 and packed into
    /// [`PACK_BITS`]-bit fields (x lowest, then y, then phi), so summing a
    /// team's pushes costs one integer add per agent; see [`unpack_push_sum`].
    pub(crate) fn packed_push(self) -> u64 {
        let [x, y, phi] = self.push_vector();
        let field = |v: i32| (v + 1) as u64;
        field(x) | field(y) << PACK_BITS | field(phi) << (2 * PACK_BITS)
    }
}

/// Regions per 64-bit draw in [`random_regions`]: 6^12 is far below 2^64,
/// so the base-6 digits of a uniform u64 are uniform to within 1.2e-10.
const REGIONS_PER_DRAW: usize = 12;

/// Fill `out` with independent, uniformly drawn regions, cheaply: one
/// `next_u64` per 12 regions (its base-6 digits) instead of one ranged draw
/// per region. Each 12-region pattern has probability within a relative
/// 1.2e-10 of uniform (6^12 / 2^64). For random-action baselines and
/// benchmarks; the world's own `reset` uses exact ranged draws.
pub fn random_regions<R: rand::RngCore + ?Sized>(rng: &mut R, out: &mut [Region]) {
    for chunk in out.chunks_mut(REGIONS_PER_DRAW) {
        let mut bits = rng.next_u64();
        for r in chunk {
            *r = Region::ALL[(bits % 6) as usize];
            bits /= 6;
        }
    }
}

/// Width of one field of a packed push sum. Each agent adds 0..=2 to each
/// field, so sums stay exact for teams below 2^15 agents.
pub(crate) const PACK_BITS: u32 = 16;

/// The `<x, y, phi>` sum of `team` packed pushes.
#[inline]
pub(crate) fn unpack_push_sum(sum: u64, team: usize) -> [i32; 3] {
    let mask = (1u64 << PACK_BITS) - 1;
    let n = team as i32;
    [
        (sum & mask) as i32 - n,
        ((sum >> PACK_BITS) & mask) as i32 - n,
        ((sum >> (2 * PACK_BITS)) & mask) as i32 - n,
    ]
}

/// Precomputed [`Region::step_towards`] for one `ring_moves_per_step`, and
/// packed push vectors, so the hot loop does table lookups per agent
/// instead of ring arithmetic.
#[derive(Debug, Clone)]
pub(crate) struct MoveTable {
    next: [[Region; 6]; 6],
    packed: [u64; 6],
}

impl MoveTable {
    pub(crate) fn new(max_moves: u32) -> MoveTable {
        let mut next = [[Region::R1; 6]; 6];
        for from in Region::ALL {
            for to in Region::ALL {
                next[from.slot()][to.slot()] = from.step_towards(to, max_moves);
            }
        }
        MoveTable {
            next,
            packed: Region::ALL.map(Region::packed_push),
        }
    }

    #[inline]
    pub(crate) fn next(&self, from: Region, to: Region) -> Region {
        self.next[from.slot()][to.slot()]
    }

    #[inline]
    pub(crate) fn packed_push(&self, region: Region) -> u64 {
        self.packed[region.slot()]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn index_round_trips_and_rejects_out_of_range() {
        for r in Region::ALL {
            assert_eq!(Region::from_index(r.index()), Some(r));
        }
        assert_eq!(Region::from_index(0), None);
        assert_eq!(Region::from_index(7), None);
        assert_eq!(Region::ALL[0], Region::R1);
        assert_eq!(Region::ALL[5], Region::R6);
    }

    #[test]
    fn push_vectors_match_the_paper() {
        assert_eq!(Region::R1.push_vector(), [-1, 0, 1]);
        assert_eq!(Region::R2.push_vector(), [-1, 0, -1]);
        assert_eq!(Region::R3.push_vector(), [1, 0, 1]);
        assert_eq!(Region::R4.push_vector(), [1, 0, -1]);
        assert_eq!(Region::R5.push_vector(), [0, -1, 0]);
        assert_eq!(Region::R6.push_vector(), [0, 1, 0]);
        // Uniform regions: rotation +1, -1, 0 each with probability 1/3.
        let rot: Vec<i32> = Region::ALL.iter().map(|r| r.push_vector()[2]).collect();
        for v in [-1, 0, 1] {
            assert_eq!(rot.iter().filter(|&&x| x == v).count(), 2);
        }
    }

    #[test]
    fn ring_neighbours_follow_r1_r5_r4_r3_r6_r2() {
        use Region::*;
        assert_eq!(R1.ring_neighbours(), (R2, R5));
        assert_eq!(R5.ring_neighbours(), (R1, R4));
        assert_eq!(R4.ring_neighbours(), (R5, R3));
        assert_eq!(R3.ring_neighbours(), (R4, R6));
        assert_eq!(R6.ring_neighbours(), (R3, R2));
        assert_eq!(R2.ring_neighbours(), (R6, R1));
        for r in Region::ALL {
            let (cw, ccw) = r.ring_neighbours();
            assert_eq!(r.ring_distance(cw), 1);
            assert_eq!(r.ring_distance(ccw), 1);
        }
    }

    #[test]
    fn ring_distances() {
        use Region::*;
        assert_eq!(R1.ring_distance(R1), 0);
        assert_eq!(R1.ring_distance(R5), 1);
        assert_eq!(R1.ring_distance(R2), 1);
        assert_eq!(R1.ring_distance(R4), 2);
        assert_eq!(R1.ring_distance(R6), 2);
        assert_eq!(R1.ring_distance(R3), 3);
        assert_eq!(R5.ring_distance(R6), 3);
        assert_eq!(R4.ring_distance(R2), 3);
        for a in Region::ALL {
            for b in Region::ALL {
                assert_eq!(a.ring_distance(b), b.ring_distance(a));
            }
        }
    }

    #[test]
    fn single_ring_moves_take_the_shorter_way() {
        use Region::*;
        assert_eq!(R1.step_towards(R4, 1), R5);
        assert_eq!(R1.step_towards(R6, 1), R2);
        assert_eq!(R1.step_towards(R1, 1), R1);
        assert_eq!(R1.step_towards(R5, 1), R5);
        // Tie at distance 3 goes counter-clockwise.
        assert_eq!(R1.step_towards(R3, 1), R5);
        assert_eq!(R3.step_towards(R1, 1), R6);
        assert_eq!(R5.step_towards(R6, 1), R4);
    }

    #[test]
    fn multi_step_ring_moves() {
        use Region::*;
        // Two moves per step: R1 -> R3 (distance 3, counter-clockwise) stops at R4.
        assert_eq!(R1.step_towards(R3, 2), R4);
        assert_eq!(R1.step_towards(R6, 2), R6);
        assert_eq!(R2.step_towards(R4, 2), R5);
        // Zero moves: stays.
        assert_eq!(R2.step_towards(R4, 0), R2);
        // Three or more moves reach any region at once.
        for a in Region::ALL {
            for b in Region::ALL {
                assert_eq!(a.step_towards(b, 3), b);
                assert_eq!(a.step_towards(b, 100), b);
            }
        }
        // Walking one move at a time reaches the target in exactly ring_distance steps.
        for a in Region::ALL {
            for b in Region::ALL {
                let mut r = a;
                let mut steps = 0;
                while r != b {
                    r = r.step_towards(b, 1);
                    steps += 1;
                    assert!(steps <= 3);
                }
                assert_eq!(steps, a.ring_distance(b));
            }
        }
    }

    #[test]
    fn random_regions_are_roughly_uniform_and_seeded() {
        use rand::SeedableRng;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut team = [Region::R1; 25];
        let mut counts = [0u32; 6];
        for _ in 0..4_000 {
            random_regions(&mut rng, &mut team);
            for r in team {
                counts[r.slot()] += 1;
            }
        }
        // 100,000 draws: each count is 16,667 +/- 118 (1 sd).
        for c in counts {
            assert!((16_000..17_300).contains(&c), "{counts:?}");
        }
        let mut a = [Region::R1; 10];
        let mut b = [Region::R1; 10];
        random_regions(&mut rand_chacha::ChaCha8Rng::seed_from_u64(9), &mut a);
        random_regions(&mut rand_chacha::ChaCha8Rng::seed_from_u64(9), &mut b);
        assert_eq!(a, b);
    }

    #[test]
    fn packed_push_sums_unpack_to_the_vector_sums() {
        let team = [
            Region::R1,
            Region::R1,
            Region::R3,
            Region::R5,
            Region::R2,
            Region::R6,
        ];
        let sum: u64 = team.iter().map(|r| r.packed_push()).sum();
        assert_eq!(unpack_push_sum(sum, team.len()), [-2, 0, 2]);
        let big = [Region::R2; 10_000];
        let sum: u64 = big.iter().map(|r| r.packed_push()).sum();
        assert_eq!(unpack_push_sum(sum, big.len()), [-10_000, 0, -10_000]);
        let big = [Region::R3; 10_000];
        let sum: u64 = big.iter().map(|r| r.packed_push()).sum();
        assert_eq!(unpack_push_sum(sum, big.len()), [10_000, 0, 10_000]);
    }

    #[test]
    fn move_table_agrees_with_step_towards() {
        for k in 0..5 {
            let t = MoveTable::new(k);
            for a in Region::ALL {
                for b in Region::ALL {
                    assert_eq!(t.next(a, b), a.step_towards(b, k));
                }
            }
        }
    }
}
