//! The box world: episodes, the team's push, collision-checked moves, the
//! shared observation and reward.
//!
//! One step:
//! 1. Every agent walks from its current region towards the region it
//!    chose, at most `push.ring_moves_per_step` ring steps (see
//!    [`Region::step_towards`]), then pushes from where it stands.
//! 2. The box's move is the SUM of the pushing regions' vectors
//!    `<x, y, phi>`: a translation of `translation_m * (sum_x, sum_y)` in the
//!    box frame at the heading before the step, and a rotation of `sum_phi`
//!    units of `unit_rotation_deg`.
//! 3. The move is checked for collisions along the way (see [`ReconstructionWorld`]'s
//!    "Collisions" section). A colliding move is rejected: the box stays
//!    where it was (the agents keep their new regions) and R_col = -1.
//! 4. The episode ends when the box centre reaches `goal.finish_x_m`
//!    (success) or after `episode.max_steps` steps.

use nalgebra::{Isometry2, Point2, Translation2, UnitComplex, Vector2};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::{StepError, WorldError};
use crate::geometry::{
    aabb_hits_disc, box_corners_world, extents_hit_walls, world_half_extents, HeadingTable,
    OrientedRect,
};
use crate::params::WorldParams;
use crate::region::{unpack_push_sum, MoveTable, Region};
use crate::reward::Reward;
use crate::sensing::{
    heading_feature, sensing_cells_world, Observation, SensingCells, OBSERVATION_LEN,
    SENSING_SEGMENTS,
};

/// Largest team a world accepts. Keeps the pushed sums and the substep
/// count of one move bounded; far beyond any team the study uses.
pub const MAX_TEAM_SIZE: usize = 10_000;

/// Largest distance any point of the box may travel between two
/// consecutive poses checked for collisions within one move, as a fraction
/// of the box's shorter side (see [`ReconstructionWorld`], "Collisions").
pub const MAX_SUBSTEP_TRAVEL_FRACTION: f64 = 0.25;

/// Finest unit rotation accepted, degrees; bounds the heading table's size.
const MIN_UNIT_ROTATION_DEG: f64 = 0.001;

// Packed push sums need 2 * team < 2^PACK_BITS; see `Region::packed_push`.
const _: () = assert!(2 * MAX_TEAM_SIZE < 1 << crate::region::PACK_BITS);

/// The rotation by a small angle `a` (|a| <= 0.5 rad), from Taylor series:
/// truncation error below 3e-17 there, and plain arithmetic, so it is the
/// same on every platform (libm's sin/cos need not be).
#[inline]
fn small_rotation(a: f64) -> UnitComplex<f64> {
    debug_assert!(a.abs() <= 0.5 + 1e-12, "substep turn {a} rad");
    let a2 = a * a;
    // Horner form of the series: sin a = a (1 - a^2/(2*3) (1 - a^2/(4*5) (...)))
    // up to a^13, cos a = 1 - a^2/(1*2) (1 - a^2/(3*4) (...)) up to a^14.
    let term = |k: f64, inner: f64| 1.0 - a2 * (1.0 / k) * inner;
    let sin = a * term(
        6.0,
        term(20.0, term(42.0, term(72.0, term(110.0, term(156.0, 1.0))))),
    );
    let cos = term(
        2.0,
        term(
            12.0,
            term(30.0, term(56.0, term(90.0, term(132.0, term(182.0, 1.0))))),
        ),
    );
    UnitComplex::from_cos_sin_unchecked(cos, sin)
}

/// `ceil(v)` for a finite non-negative `v`, without the libm call `f64::ceil`
/// compiles to on baseline x86-64.
#[inline]
fn ceil_to_u32(v: f64) -> u32 {
    let k = v as u32;
    if f64::from(k) < v {
        k + 1
    } else {
        k
    }
}

/// The box's pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoxPose {
    /// Centre x, metres.
    pub x_m: f64,
    /// Centre y, metres.
    pub y_m: f64,
    /// Heading as a whole number of unit rotations, in `0..units_per_turn`.
    /// This is the world's exact state; `heading_deg` is derived from it.
    pub heading_units: u32,
    /// Heading in degrees, in [0, 360): `heading_units * unit_rotation_deg`.
    pub heading_deg: f64,
}

/// What one [`ReconstructionWorld::step`] did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepOutcome {
    /// The state after the step, `[s1, ..., s9]`.
    pub observation: Observation,
    /// The team reward for the step, total and raw terms.
    pub reward: Reward,
    /// The episode is over (success, a collision that ends it, or the step
    /// limit); further steps are refused.
    pub done: bool,
    /// The episode ended in a state of the task itself (goal, or in the
    /// authors' world a collision), not at the step limit: a learner must not
    /// bootstrap past this transition.
    pub terminal: bool,
    /// The box reached the finish line this step.
    pub success: bool,
    /// The move collided with the obstacle or a wall: rejected in the
    /// reconstruction, the end of the episode in the authors' world.
    pub collided: bool,
    /// The team rotation the agents' pushes produced this step, in units
    /// (the sum of the pushing regions' phi), whether or not it was applied.
    /// This is what the action maps and the team-action statistics count.
    pub rotation_units: i32,
    /// Whether the move, `rotation_units` included, was applied to the box;
    /// always `!collided`.
    pub rotation_applied: bool,
    /// The team translation the pushes produced, `[sum_x, sum_y]` in units
    /// of `translation_m` in the box frame, whether or not it was applied.
    pub translation_units: [i32; 2],
    /// The box pose after the step (unchanged when the move was rejected).
    pub pose: BoxPose,
    /// Steps taken in this episode, this one included (1 after the first step).
    pub step_index: u32,
}

/// What [`ReconstructionWorld::advance`] reports beyond the world's stored state.
struct Advance {
    reward: Reward,
    push: [i32; 3],
    success: bool,
    collided: bool,
}

/// A box-pushing world for one team: the field, the box, the agents' regions
/// and a seeded random stream for the initial regions of each episode.
///
/// # Collisions
/// A move goes from the pose before to the pose after along a straight line
/// in (centre, heading): the centre along the segment, the heading turning
/// uniformly by the team's rotation (the short way is not taken: a turn of
/// +40 units sweeps +40 units). The move is cut into `N` equal substeps and
/// every substep's end pose is tested exactly against the disc and the walls
/// (touching is a hit). `N` is the fewest such that no point of the box
/// travels more than `delta` between checked poses:
/// `N = ceil((travel + rho * |turn|) / delta)`, with travel the centre's
/// displacement, turn the rotation in radians, rho the box's half diagonal
/// and `delta` = [`MAX_SUBSTEP_TRAVEL_FRACTION`] of its shorter side
/// (0.25 m, one unit push, for the default 1 x 4 box). Consequences: the box
/// never passes through the disc or a wall, and a contact the samples miss
/// penetrates less than `delta / 2` at its deepest. When the whole sweep
/// (the centre segment widened by rho) stays clear of the disc and the
/// walls, the substeps are skipped, which is the common case.
///
/// # Determinism
/// Headings are integers, every cosine and sine comes from a table built
/// once, and the only randomness is a [`ChaCha8Rng`] seeded with `seed`, so
/// the same parameters, team size, seed and actions give bit-identical
/// episodes. Every `reset` draws the next episode's regions from the same
/// stream; `reset_with_regions` draws nothing.
#[derive(Debug, Clone)]
pub struct ReconstructionWorld {
    params: WorldParams,
    team_size: usize,
    seed: u64,
    rng: ChaCha8Rng,

    units_per_turn: u32,
    /// Rotation for every heading in units.
    rotations: HeadingTable,
    /// One unit rotation in radians.
    unit_rad: f64,
    moves: MoveTable,
    cells: SensingCells,
    half: Vector2<f64>,
    disc: Point2<f64>,
    disc_r2: f64,
    /// Half diagonal of the box: no box point is farther from the centre.
    rho: f64,
    /// 1 / delta, delta the largest travel of a box point between checked poses.
    inv_substep_travel: f64,
    /// s9 for every heading in units, so no division per step.
    heading_features: Vec<f64>,
    start_units: u32,
    goal: Point2<f64>,

    /// Test knobs: check every move by substeps even when the sweep bound
    /// says it is clear, and cut each move into this many times more substeps.
    #[cfg(test)]
    force_substeps: bool,
    #[cfg(test)]
    substep_multiplier: u32,

    regions: Vec<Region>,
    centre: Point2<f64>,
    heading_units: u32,
    step_index: u32,
    episode_index: Option<u64>,
    done: bool,
    goal_distance: f64,
    observation: Observation,
}

/// Refuse non-finite numbers and, via `check`, out-of-range ones.
fn number(
    name: &'static str,
    value: f64,
    requirement: &'static str,
    check: impl Fn(f64) -> bool,
) -> Result<(), WorldError> {
    if value.is_finite() && check(value) {
        Ok(())
    } else {
        Err(WorldError::InvalidNumber {
            name,
            value,
            requirement,
        })
    }
}

pub(crate) fn finite(name: &'static str, value: f64) -> Result<(), WorldError> {
    number(name, value, "finite", |_| true)
}

pub(crate) fn positive(name: &'static str, value: f64) -> Result<(), WorldError> {
    number(name, value, "finite and > 0", |v| v > 0.0)
}

pub(crate) fn non_negative(name: &'static str, value: f64) -> Result<(), WorldError> {
    number(name, value, "finite and >= 0", |v| v >= 0.0)
}

/// `value / unit` as a whole number, if it is one up to rounding.
pub(crate) fn whole_multiple(value: f64, unit: f64) -> Option<i64> {
    let q = value / unit;
    let k = q.round();
    // Relative tolerance: 360 / 2.5 etc. are exact, but configs may write
    // units like 7.2 or 0.3 that are not exact in binary.
    ((q - k).abs() <= 1e-9 * k.abs().max(1.0)).then_some(k as i64)
}

fn check_params(p: &WorldParams) -> Result<(), WorldError> {
    positive("field.width_m", p.field.width_m)?;
    positive("field.height_m", p.field.height_m)?;
    finite("obstacle.centre_x_m", p.obstacle.centre_x_m)?;
    finite("obstacle.centre_y_m", p.obstacle.centre_y_m)?;
    non_negative("obstacle.radius_m", p.obstacle.radius_m)?;
    positive("box.width_m", p.box_.width_m)?;
    positive("box.length_m", p.box_.length_m)?;
    finite("box.start_x_m", p.box_.start_x_m)?;
    finite("box.start_y_m", p.box_.start_y_m)?;
    finite("box.start_heading_deg", p.box_.start_heading_deg)?;
    finite("goal.x_m", p.goal.x_m)?;
    finite("goal.y_m", p.goal.y_m)?;
    finite("goal.finish_x_m", p.goal.finish_x_m)?;
    number(
        "push.unit_rotation_deg",
        p.push.unit_rotation_deg,
        "finite, >= 0.001 and <= 360",
        |v| (MIN_UNIT_ROTATION_DEG..=360.0).contains(&v),
    )?;
    non_negative("push.translation_m", p.push.translation_m)?;
    non_negative("sensing.range_m", p.sensing.range_m)?;
    finite("reward.w_distance", p.reward.w_distance)?;
    finite("reward.w_rotation", p.reward.w_rotation)?;
    finite("reward.w_collision", p.reward.w_collision)?;
    finite("reward.w_goal", p.reward.w_goal)?;
    if p.push.ring_moves_per_step == 0 {
        return Err(WorldError::NoRingMoves);
    }
    if p.episode.max_steps == 0 {
        return Err(WorldError::NoSteps);
    }
    Ok(())
}

impl ReconstructionWorld {
    /// A world for a team of `team_size` agents whose initial regions are
    /// drawn from a [`ChaCha8Rng`] seeded with `seed`.
    ///
    /// No episode is running yet: call [`ReconstructionWorld::reset`] (or
    /// [`ReconstructionWorld::reset_with_regions`]) before stepping.
    ///
    /// Errors when the parameters are unusable: non-finite or out-of-range
    /// numbers, a unit rotation that does not divide 360, a start heading
    /// that is not a whole number of units, no ring moves, no steps, a team
    /// of 0 or more than [`MAX_TEAM_SIZE`], a start pose that touches the
    /// obstacle or a wall, or a start already on the finish line.
    pub fn new(
        params: WorldParams,
        team_size: usize,
        seed: u64,
    ) -> Result<ReconstructionWorld, WorldError> {
        check_params(&params)?;
        if team_size == 0 {
            return Err(WorldError::EmptyTeam);
        }
        if team_size > MAX_TEAM_SIZE {
            return Err(WorldError::TeamTooLarge(team_size));
        }
        let unit = params.push.unit_rotation_deg;
        let units_per_turn = whole_multiple(360.0, unit)
            .and_then(|n| u32::try_from(n).ok())
            .filter(|&n| n >= 1)
            .ok_or(WorldError::UnitRotationNotDivisor(unit))?;
        let start_units = whole_multiple(params.box_.start_heading_deg, unit)
            .ok_or(WorldError::StartHeadingNotMultiple {
                heading_deg: params.box_.start_heading_deg,
                unit_deg: unit,
            })?
            .rem_euclid(i64::from(units_per_turn)) as u32;

        let half = Vector2::new(params.box_.width_m / 2.0, params.box_.length_m / 2.0);
        let r = params.obstacle.radius_m;
        let mut world = ReconstructionWorld {
            team_size,
            seed,
            rng: ChaCha8Rng::seed_from_u64(seed),
            units_per_turn,
            rotations: HeadingTable::new(units_per_turn),
            unit_rad: unit.to_radians(),
            moves: MoveTable::new(params.push.ring_moves_per_step),
            cells: SensingCells::new(half.x, half.y, params.sensing.range_m),
            half,
            disc: Point2::new(params.obstacle.centre_x_m, params.obstacle.centre_y_m),
            disc_r2: r * r,
            rho: half.norm(),
            inv_substep_travel: 1.0 / (MAX_SUBSTEP_TRAVEL_FRACTION * 2.0 * half.x.min(half.y)),
            heading_features: (0..units_per_turn)
                .map(|u| heading_feature(f64::from(u) * unit))
                .collect(),
            start_units,
            goal: Point2::new(params.goal.x_m, params.goal.y_m),
            #[cfg(test)]
            force_substeps: false,
            #[cfg(test)]
            substep_multiplier: 1,
            regions: vec![Region::R1; team_size],
            centre: Point2::new(params.box_.start_x_m, params.box_.start_y_m),
            heading_units: start_units,
            step_index: 0,
            episode_index: None,
            done: true,
            goal_distance: 0.0,
            observation: [0.0; OBSERVATION_LEN],
            params,
        };
        if world.pose_collides(world.centre, world.heading_units) {
            return Err(WorldError::StartPoseCollides {
                x_m: world.params.box_.start_x_m,
                y_m: world.params.box_.start_y_m,
                heading_deg: world.params.box_.start_heading_deg,
            });
        }
        if world.params.box_.start_x_m >= world.params.goal.finish_x_m {
            return Err(WorldError::StartsAtFinish {
                start_x_m: world.params.box_.start_x_m,
                finish_x_m: world.params.goal.finish_x_m,
            });
        }
        world.start_episode();
        // Not started until the caller resets: `start_episode` only filled the
        // observation so accessors return something sensible.
        world.done = true;
        Ok(world)
    }

    /// Start the next episode: box at the start pose, each agent in a region
    /// drawn uniformly from the world's random stream. Returns the first
    /// observation.
    pub fn reset(&mut self) -> Observation {
        for r in &mut self.regions {
            *r = Region::ALL[self.rng.random_range(0..Region::ALL.len())];
        }
        self.start_episode();
        self.episode_index = Some(self.episode_index.map_or(0, |e| e + 1));
        self.observation
    }

    /// Start the next episode with the given initial regions (one per agent),
    /// for evaluation from chosen starts. Draws nothing from the random stream.
    pub fn reset_with_regions(&mut self, regions: &[Region]) -> Result<Observation, StepError> {
        if regions.len() != self.team_size {
            return Err(StepError::WrongTeamSize {
                expected: self.team_size,
                got: regions.len(),
            });
        }
        self.regions.copy_from_slice(regions);
        self.start_episode();
        self.episode_index = Some(self.episode_index.map_or(0, |e| e + 1));
        Ok(self.observation)
    }

    fn start_episode(&mut self) {
        self.centre = Point2::new(self.params.box_.start_x_m, self.params.box_.start_y_m);
        self.heading_units = self.start_units;
        self.step_index = 0;
        self.done = false;
        self.goal_distance = (self.centre - self.goal).norm();
        self.refresh_observation();
    }

    /// One time step: each agent moves towards its chosen region (`chosen[i]`
    /// for agent `i`) and pushes; the summed move is applied unless it
    /// collides. Does not allocate.
    ///
    /// Errors, leaving the world unchanged, before the first reset, after the
    /// episode is over, or when `chosen` does not hold one region per agent.
    // Inlined into the caller so the large outcome is built in the caller's
    // own slot; returning it from a non-inlined function costs a memcpy call
    // per step, a sizeable share of the step itself.
    #[inline]
    pub fn step(&mut self, chosen: &[Region]) -> Result<StepOutcome, StepError> {
        let a = self.advance(chosen)?;
        Ok(self.outcome(a))
    }

    /// One time step in which some agents may be absent (`None`): an absent
    /// agent neither moves nor pushes, as when its choice did not arrive in
    /// time over the network. With every agent present this is exactly
    /// [`ReconstructionWorld::step`].
    ///
    /// Errors like [`ReconstructionWorld::step`].
    pub fn step_with_absent(
        &mut self,
        chosen: &[Option<Region>],
    ) -> Result<StepOutcome, StepError> {
        self.check_can_step(chosen.len())?;
        let mut packed = 0u64;
        let mut pushing = 0usize;
        for (current, want) in self.regions.iter_mut().zip(chosen) {
            if let Some(want) = *want {
                *current = self.moves.next(*current, want);
                packed += self.moves.packed_push(*current);
                pushing += 1;
            }
        }
        let a = self.apply_push(unpack_push_sum(packed, pushing));
        Ok(self.outcome(a))
    }

    #[inline]
    fn outcome(&self, a: Advance) -> StepOutcome {
        StepOutcome {
            observation: self.observation,
            reward: a.reward,
            done: self.done,
            terminal: a.success,
            success: a.success,
            collided: a.collided,
            rotation_units: a.push[2],
            rotation_applied: !a.collided,
            translation_units: [a.push[0], a.push[1]],
            pose: self.pose(),
            step_index: self.step_index,
        }
    }

    /// Refuses a step before the first reset, after the episode is over, or
    /// with a choice slice that does not hold one entry per agent.
    #[inline]
    fn check_can_step(&self, choices: usize) -> Result<(), StepError> {
        if self.episode_index.is_none() {
            return Err(StepError::NotStarted);
        }
        if self.done {
            return Err(StepError::EpisodeDone);
        }
        if choices != self.team_size {
            return Err(StepError::WrongTeamSize {
                expected: self.team_size,
                got: choices,
            });
        }
        Ok(())
    }

    /// The work of [`ReconstructionWorld::step`], returning only what is not already
    /// stored in the world.
    #[inline]
    fn advance(&mut self, chosen: &[Region]) -> Result<Advance, StepError> {
        self.check_can_step(chosen.len())?;
        let mut packed = 0u64;
        for (current, &want) in self.regions.iter_mut().zip(chosen) {
            *current = self.moves.next(*current, want);
            packed += self.moves.packed_push(*current);
        }
        Ok(self.apply_push(unpack_push_sum(packed, self.team_size)))
    }

    /// Applies the team's summed push `<sx, sy, sphi>` (in units), unless it
    /// collides, and ends the step: rewards, success, step limit.
    #[inline]
    fn apply_push(&mut self, push: [i32; 3]) -> Advance {
        let [sx, sy, sphi] = push;
        let still = sx == 0 && sy == 0 && sphi == 0;

        let heading_before = self.heading_units;
        // An empty push moves nothing; the current pose is collision-free by construction.
        let moved = still || self.try_move(sx, sy, sphi);
        let collided = !moved;

        self.step_index += 1;
        let mut distance = 0.0;
        let mut rotation = 0.0;
        if moved && !still {
            let after = (self.centre - self.goal).norm();
            distance = self.goal_distance - after;
            self.goal_distance = after;
            rotation = self.abs_sin(self.heading_units) - self.abs_sin(heading_before);
            // Rejected and empty moves leave the pose, hence the observation, as it was.
            self.refresh_observation();
        }
        let success = moved && self.centre.x >= self.params.goal.finish_x_m;
        let goal = if success { 1.0 } else { 0.0 };
        self.done = success || self.step_index >= self.params.episode.max_steps;
        let collision = if collided { -1.0 } else { 0.0 };
        Advance {
            reward: Reward::weighted(&self.params.reward, distance, rotation, collision, goal),
            push,
            success,
            collided,
        }
    }

    /// Apply the pushed move `<sx, sy, sphi>` if no checked pose along it
    /// collides; returns whether it was applied.
    fn try_move(&mut self, sx: i32, sy: i32, sphi: i32) -> bool {
        let rot0 = self.rotations.get(self.heading_units);
        let t = self.params.push.translation_m;
        let c0 = self.centre;
        let shift = rot0 * Vector2::new(t * f64::from(sx), t * f64::from(sy));
        let c1 = c0 + shift;
        let units1 = self.wrap_units(self.heading_units as i32 + sphi);
        let rot1 = self.rotations.get(units1);

        let travel = shift.norm();
        let rho = self.rho;
        let field = &self.params.field;
        // Sweep bound: every box point of every intermediate pose is within
        // rho of the centre segment, which is within travel/2 of its midpoint.
        let mid = c0 + shift * 0.5;
        let reach = self.params.obstacle.radius_m + rho + travel * 0.5;
        let disc_possible = (self.disc - mid).norm_squared() <= reach * reach;
        let walls_possible = c0.x.min(c1.x) - rho <= 0.0
            || c0.x.max(c1.x) + rho >= field.width_m
            || c0.y.min(c1.y) - rho <= 0.0
            || c0.y.max(c1.y) + rho >= field.height_m;
        #[cfg(test)]
        let (disc_possible, walls_possible) = if self.force_substeps {
            (true, true)
        } else {
            (disc_possible, walls_possible)
        };

        if disc_possible || walls_possible {
            let turn = f64::from(sphi) * self.unit_rad;
            let n = ceil_to_u32((travel + rho * turn.abs()) * self.inv_substep_travel).max(1);
            #[cfg(test)]
            let n = n * self.substep_multiplier;
            let inv_n = 1.0 / f64::from(n);
            // Intermediate headings are not on the table's grid; rotate by a
            // fixed increment instead of calling sin/cos per substep. The
            // increment is at most delta / rho <= 0.5 rad (delta is at most a
            // quarter of the short side, rho at least half the long side).
            let step = small_rotation(turn * inv_n);
            let mut rot = rot0;
            for j in 1..n {
                rot *= step;
                let c = c0 + shift * (f64::from(j) * inv_n);
                if (disc_possible && self.hits_disc(c, &rot))
                    || (walls_possible && self.hits_walls(c, &rot))
                {
                    return false;
                }
            }
            // The last pose is the exact end pose, from the table.
            if (disc_possible && self.hits_disc(c1, &rot1))
                || (walls_possible && self.hits_walls(c1, &rot1))
            {
                return false;
            }
        }
        self.centre = c1;
        self.heading_units = units1;
        true
    }

    /// `units` reduced to `0..units_per_turn`.
    #[inline]
    fn wrap_units(&self, units: i32) -> u32 {
        let n = self.units_per_turn as i32;
        // Integer division is slow and a step rarely turns past a full wrap.
        let h = if units >= n {
            units - n
        } else if units < 0 {
            units + n
        } else {
            units
        };
        if (0..n).contains(&h) {
            h as u32
        } else {
            h.rem_euclid(n) as u32
        }
    }

    #[inline]
    fn hits_disc(&self, c: Point2<f64>, rot: &UnitComplex<f64>) -> bool {
        let p = rot.inverse_transform_vector(&(self.disc - c));
        aabb_hits_disc(-self.half, self.half, p, self.disc_r2)
    }

    #[inline]
    fn hits_walls(&self, c: Point2<f64>, rot: &UnitComplex<f64>) -> bool {
        let (ex, ey) = world_half_extents(rot, self.half.x, self.half.y);
        extents_hit_walls(c.x, c.y, ex, ey, &self.params.field)
    }

    fn pose_collides(&self, c: Point2<f64>, units: u32) -> bool {
        let rot = self.rotations.get(units);
        self.hits_disc(c, &rot) || self.hits_walls(c, &rot)
    }

    fn abs_sin(&self, units: u32) -> f64 {
        self.rotations.get(units).im.abs()
    }

    fn world_from_box(&self) -> Isometry2<f64> {
        Isometry2::from_parts(
            Translation2::from(self.centre.coords),
            self.rotations.get(self.heading_units),
        )
    }

    /// Recompute the stored observation for the current pose, in place.
    fn refresh_observation(&mut self) {
        let world_from_box = self.world_from_box();
        let disc_in_box = world_from_box.inverse_transform_point(&self.disc).coords;
        self.cells.sense(
            &world_from_box,
            disc_in_box,
            self.disc_r2,
            &self.params.field,
            &mut self.observation[..SENSING_SEGMENTS],
        );
        self.observation[SENSING_SEGMENTS] = self.heading_features[self.heading_units as usize];
    }

    #[inline]
    fn heading_deg(&self) -> f64 {
        f64::from(self.heading_units) * self.params.push.unit_rotation_deg
    }

    /// The box's current pose.
    #[inline]
    pub fn pose(&self) -> BoxPose {
        BoxPose {
            x_m: self.centre.x,
            y_m: self.centre.y,
            heading_units: self.heading_units,
            heading_deg: self.heading_deg(),
        }
    }

    /// The current observation `[s1, ..., s9]` (the last one `reset` or `step` returned).
    pub fn observation(&self) -> Observation {
        self.observation
    }

    /// Each agent's current region (index `i` is agent `i`).
    pub fn regions(&self) -> &[Region] {
        &self.regions
    }

    /// Steps taken in the current episode (0 right after a reset).
    pub fn step_index(&self) -> u32 {
        self.step_index
    }

    /// 0-based index of the current episode, counting every `reset` and
    /// `reset_with_regions`; `None` before the first.
    pub fn episode_index(&self) -> Option<u64> {
        self.episode_index
    }

    /// Whether no episode is running (before the first reset, or after the
    /// current one ended): `step` would refuse.
    pub fn is_done(&self) -> bool {
        self.done
    }

    /// Number of agents.
    pub fn team_size(&self) -> usize {
        self.team_size
    }

    /// The seed the world's random stream started from.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// The parameters the world was built with.
    pub fn params(&self) -> &WorldParams {
        &self.params
    }

    /// Unit rotations in a full turn (72 for 5 deg).
    pub fn units_per_turn(&self) -> u32 {
        self.units_per_turn
    }

    /// Whether the box at `(x_m, y_m)` and `heading_deg` would touch the
    /// obstacle or a wall (exact test; touching is a hit). Any heading is
    /// accepted, not only whole units.
    pub fn collides_at(&self, x_m: f64, y_m: f64, heading_deg: f64) -> bool {
        let rect = OrientedRect::new(x_m, y_m, heading_deg, self.half.x, self.half.y);
        rect.hits_disc(&self.disc, self.params.obstacle.radius_m)
            || rect.hits_walls(&self.params.field)
    }

    /// The box's corners in world coordinates at its current pose (see
    /// [`box_corners_world`]).
    pub fn box_corners(&self) -> [Point2<f64>; 4] {
        let p = self.pose();
        box_corners_world(&self.params.box_, p.x_m, p.y_m, p.heading_deg)
    }

    /// The sensing cells' corners in world coordinates at the box's current
    /// pose (see [`sensing_cells_world`]).
    pub fn sensing_cells(&self) -> [[Point2<f64>; 4]; SENSING_SEGMENTS] {
        let p = self.pose();
        sensing_cells_world(
            &self.params.box_,
            self.params.sensing.range_m,
            p.x_m,
            p.y_m,
            p.heading_deg,
        )
    }
}

#[cfg(test)]
mod tests;
