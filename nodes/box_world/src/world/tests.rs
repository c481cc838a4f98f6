use super::*;
use crate::test_support::default_strong_params;
use Region::*;

fn world(team: usize) -> ReconstructionWorld {
    ReconstructionWorld::new(default_strong_params(), team, 7).expect("default params are valid")
}

/// A world whose box starts at the given pose.
fn world_at(team: usize, x: f64, y: f64, heading_deg: f64) -> ReconstructionWorld {
    let mut p = default_strong_params();
    p.box_.start_x_m = x;
    p.box_.start_y_m = y;
    p.box_.start_heading_deg = heading_deg;
    ReconstructionWorld::new(p, team, 7).expect("valid start pose")
}

fn err(p: WorldParams, team: usize) -> WorldError {
    ReconstructionWorld::new(p, team, 0).expect_err("params should be refused")
}

#[test]
fn new_refuses_unusable_params() {
    let mut p = default_strong_params();
    p.push.unit_rotation_deg = 7.0;
    assert_eq!(err(p, 3), WorldError::UnitRotationNotDivisor(7.0));

    let mut p = default_strong_params();
    p.box_.start_heading_deg = 2.5;
    assert!(matches!(
        err(p, 3),
        WorldError::StartHeadingNotMultiple { .. }
    ));

    assert_eq!(err(default_strong_params(), 0), WorldError::EmptyTeam);
    assert_eq!(
        err(default_strong_params(), MAX_TEAM_SIZE + 1),
        WorldError::TeamTooLarge(MAX_TEAM_SIZE + 1)
    );

    let mut p = default_strong_params();
    p.push.ring_moves_per_step = 0;
    assert_eq!(err(p, 3), WorldError::NoRingMoves);

    let mut p = default_strong_params();
    p.episode.max_steps = 0;
    assert_eq!(err(p, 3), WorldError::NoSteps);

    for bad in [f64::NAN, f64::INFINITY, 0.0, -1.0] {
        let mut p = default_strong_params();
        p.box_.width_m = bad;
        assert!(matches!(
            err(p, 3),
            WorldError::InvalidNumber {
                name: "box.width_m",
                ..
            }
        ));
    }
    for bad in [0.0, -5.0, 720.0, f64::NAN] {
        let mut p = default_strong_params();
        p.push.unit_rotation_deg = bad;
        assert!(matches!(
            err(p, 3),
            WorldError::InvalidNumber {
                name: "push.unit_rotation_deg",
                ..
            }
        ));
    }

    let mut p = default_strong_params();
    p.box_.start_x_m = 10.0; // +x face at 10.5, inside the disc
    assert!(matches!(err(p, 3), WorldError::StartPoseCollides { .. }));
    let mut p = default_strong_params();
    p.box_.start_y_m = 2.0; // bottom face on the wall: touching is a hit
    assert!(matches!(err(p, 3), WorldError::StartPoseCollides { .. }));

    let mut p = default_strong_params();
    p.goal.finish_x_m = 4.0;
    assert!(matches!(err(p, 3), WorldError::StartsAtFinish { .. }));
}

#[test]
fn new_accepts_other_units_and_headings() {
    for (unit, turn) in [
        (5.0, 72),
        (2.5, 144),
        (7.2, 50),
        (30.0, 12),
        (0.5, 720),
        (360.0, 1),
    ] {
        let mut p = default_strong_params();
        p.push.unit_rotation_deg = unit;
        let w = ReconstructionWorld::new(p, 4, 0).expect("unit divides 360");
        assert_eq!(w.units_per_turn(), turn, "unit {unit}");
    }
    let mut p = default_strong_params();
    p.box_.start_heading_deg = -180.0;
    let mut w = ReconstructionWorld::new(p, 2, 0).expect("-180 is a multiple of 5");
    w.reset();
    assert_eq!(w.pose().heading_units, 36);
    assert_eq!(w.pose().heading_deg, 180.0);
}

#[test]
fn stepping_is_refused_before_reset_after_done_and_with_a_wrong_team() {
    let mut w = world(2);
    assert_eq!(w.step(&[R5, R6]), Err(StepError::NotStarted));
    assert!(w.is_done());
    assert_eq!(w.episode_index(), None);
    w.reset();
    assert_eq!(w.episode_index(), Some(0));
    assert_eq!(
        w.step(&[R5]),
        Err(StepError::WrongTeamSize {
            expected: 2,
            got: 1
        })
    );
    assert_eq!(w.step_index(), 0, "a refused step changes nothing");
    assert_eq!(
        w.reset_with_regions(&[R1, R2, R3]),
        Err(StepError::WrongTeamSize {
            expected: 2,
            got: 3
        })
    );
    // R5 + R6 cancel: the box never moves, the episode runs to the limit.
    w.reset_with_regions(&[R5, R6]).expect("right length");
    assert_eq!(w.episode_index(), Some(1));
    for i in 1..=150 {
        let out = w.step(&[R5, R6]).expect("episode running");
        assert_eq!(out.step_index, i);
        assert_eq!(out.done, i == 150);
        assert!(!out.success && !out.collided);
        assert_eq!(out.reward.total, 0.0);
    }
    assert_eq!(w.step(&[R5, R6]), Err(StepError::EpisodeDone));
}

#[test]
fn first_observation_at_the_start_pose() {
    let mut w = world(3);
    let obs = w.reset();
    assert_eq!(obs, [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0]);
    assert_eq!(w.observation(), obs);
    let p = w.pose();
    assert_eq!(
        (p.x_m, p.y_m, p.heading_units, p.heading_deg),
        (4.0, 5.0, 0, 0.0)
    );
}

#[test]
fn one_push_from_each_region_at_heading_zero() {
    // At heading 0 box axes are world axes; at (8, 5) every one-agent move is clear.
    let expected = [
        (R1, -0.25, 0.0, 1),
        (R2, -0.25, 0.0, 71),
        (R3, 0.25, 0.0, 1),
        (R4, 0.25, 0.0, 71),
        (R5, 0.0, -0.25, 0),
        (R6, 0.0, 0.25, 0),
    ];
    for (r, dx, dy, units) in expected {
        let mut w = world_at(1, 8.0, 5.0, 0.0);
        w.reset_with_regions(&[r]).expect("one agent");
        let out = w.step(&[r]).expect("running");
        assert!(!out.collided && out.rotation_applied);
        assert_eq!((out.pose.x_m, out.pose.y_m), (8.0 + dx, 5.0 + dy), "{r:?}");
        assert_eq!(out.pose.heading_units, units, "{r:?}");
        assert_eq!(out.rotation_units, r.push_vector()[2]);
        assert_eq!(
            out.translation_units,
            [r.push_vector()[0], r.push_vector()[1]]
        );
    }
}

#[test]
fn translation_uses_the_box_frame() {
    // Heading 90: box -y (R5's push) points to world +x.
    let mut w = world_at(2, 4.0, 5.0, 90.0);
    w.reset_with_regions(&[R5, R5]).expect("two agents");
    let out = w.step(&[R5, R5]).expect("running");
    assert_eq!((out.pose.x_m, out.pose.y_m), (4.5, 5.0));
    assert_eq!(out.pose.heading_deg, 90.0);
    // s9 at 90 deg.
    assert_eq!(out.observation[8], -0.5);
}

#[test]
fn team_motion_is_the_sum_of_the_regions() {
    let mut w = world(5);
    let team = [R1, R1, R3, R5, R2];
    w.reset_with_regions(&team).expect("five agents");
    let out = w.step(&team).expect("running");
    // x: -1 -1 +1 0 -1 = -2, y: -1, phi: +1 +1 +1 0 -1 = +2.
    assert_eq!(out.translation_units, [-2, -1]);
    assert_eq!(out.rotation_units, 2);
    assert_eq!((out.pose.x_m, out.pose.y_m), (3.5, 4.75));
    assert_eq!(out.pose.heading_deg, 10.0);
}

#[test]
fn heading_wraps_below_zero() {
    let mut w = world(1);
    w.reset_with_regions(&[R4]).expect("one agent");
    let out = w.step(&[R4]).expect("running");
    assert_eq!(out.pose.heading_units, 71);
    assert_eq!(out.pose.heading_deg, 355.0);
    assert_eq!(out.observation[8], 355.0 / 180.0 - 1.0);
}

#[test]
fn agents_walk_the_ring_before_pushing() {
    let mut p = default_strong_params();
    p.push.ring_moves_per_step = 1;
    let mut w = ReconstructionWorld::new(p, 1, 0).expect("valid");
    w.reset_with_regions(&[R1]).expect("one agent");
    // R1 -> R3 is 3 ring steps; one step per time step, counter-clockwise on the tie.
    let out = w.step(&[R3]).expect("running");
    assert_eq!(w.regions(), &[R5]);
    assert_eq!(
        out.translation_units,
        [0, -1],
        "pushes from R5, where it now is"
    );
    w.step(&[R3]).expect("running");
    assert_eq!(w.regions(), &[R4]);
    w.step(&[R3]).expect("running");
    assert_eq!(w.regions(), &[R3]);
    let out = w.step(&[R3]).expect("running");
    assert_eq!(w.regions(), &[R3]);
    assert_eq!(out.rotation_units, 1);
}

#[test]
fn reward_terms_of_a_free_move() {
    let mut w = world(1);
    w.reset_with_regions(&[R3]).expect("one agent");
    let out = w.step(&[R3]).expect("running");
    // Box from (4, 5) to (4.25, 5), heading 0 -> 5 deg. Goal (21, 5).
    assert_eq!(out.reward.distance, 17.0 - 16.75);
    let (s5, _) = 5f64.to_radians().sin_cos();
    assert_eq!(out.reward.rotation, s5);
    assert_eq!(out.reward.collision, 0.0);
    assert_eq!(out.reward.goal, 0.0);
    assert_eq!(out.reward.total, 0.25 + s5);
    // Turning back: rotation term is negative.
    let out = w.step(&[R4]).expect("running");
    assert_eq!(out.reward.rotation, -s5);
}

/// Regions for a straight +x push of a team of `n` (even): half R3, half R4.
fn straight_push(n: usize) -> Vec<Region> {
    (0..n).map(|i| if i % 2 == 0 { R3 } else { R4 }).collect()
}

#[test]
fn a_rejected_move_leaves_the_box_and_costs_one() {
    let mut w = world(10);
    let team = straight_push(10);
    w.reset_with_regions(&team).expect("ten agents");
    // 2.5 m per step: 4 -> 6.5 -> 9.0 (face at 9.5); 11.5 would overlap the disc.
    assert_eq!(w.step(&team).expect("running").pose.x_m, 6.5);
    let before = w.step(&team).expect("running");
    assert_eq!(before.pose.x_m, 9.0);
    assert_eq!(before.observation[0], 1.0, "s1 sees the disc");
    let out = w.step(&team).expect("running");
    assert!(out.collided && !out.rotation_applied);
    assert_eq!(out.pose, before.pose);
    assert_eq!(out.observation, before.observation);
    assert_eq!(out.reward.collision, -1.0);
    assert_eq!(
        (out.reward.distance, out.reward.rotation, out.reward.goal),
        (0.0, 0.0, 0.0)
    );
    assert_eq!(out.reward.total, -1.0);
    assert_eq!(
        out.translation_units,
        [10, 0],
        "reports what the team pushed"
    );
}

#[test]
fn rejected_moves_keep_the_agents_new_regions() {
    let mut w = world_at(1, 4.0, 2.0 + 0.25, 0.0);
    w.reset_with_regions(&[R1]).expect("one agent");
    // R5 pushes -y: bottom face from 0.25 to 0: touching the wall, rejected.
    let out = w.step(&[R5]).expect("running");
    assert!(out.collided);
    assert_eq!(w.regions(), &[R5]);
}

#[test]
fn the_box_at_its_initial_heading_cannot_pass_a_gap() {
    // Geometry: the gaps beside the disc are 3 m wide, the box's long side 4 m.
    let p = default_strong_params();
    let gap = p.obstacle.centre_y_m - p.obstacle.radius_m;
    assert_eq!(gap, 3.0);
    assert_eq!(
        p.field.height_m - (p.obstacle.centre_y_m + p.obstacle.radius_m),
        3.0
    );
    assert!(p.box_.length_m > gap);
    // Every lateral position at the disc's x collides at heading 0.
    let w = world(1);
    for i in 0..=1000 {
        let y = f64::from(i) * 0.01;
        assert!(w.collides_at(12.0, y, 0.0), "y = {y}");
        assert!(w.collides_at(12.0, y, 180.0), "y = {y}");
    }
    // Pushing straight +x never gets it past x = 12, for any team size.
    for n in [2, 4, 6, 10, 20] {
        let mut w = world(n);
        let team = straight_push(n);
        w.reset_with_regions(&team).expect("team");
        loop {
            let out = w.step(&team).expect("running");
            assert!(out.pose.x_m < 12.0 - 2.5, "n = {n}: x = {}", out.pose.x_m);
            assert_eq!(out.pose.heading_units, 0);
            assert!(!out.success);
            if out.done {
                break;
            }
        }
    }
}

#[test]
fn the_box_turned_along_the_corridor_passes_the_lower_gap() {
    // Heading 90: long side along x, box spans y in [1, 2] at y = 1.5;
    // the gap is y in (0, 3). R5 pushes world +x at this heading.
    let mut w = world_at(4, 4.0, 1.5, 90.0);
    let team = [R5; 4];
    w.reset_with_regions(&team).expect("four agents");
    let mut last = None;
    for _ in 0..150 {
        let out = w.step(&team).expect("running");
        assert!(!out.collided, "at x = {}", out.pose.x_m);
        if out.done {
            last = Some(out);
            break;
        }
    }
    let out = last.expect("episode ends");
    assert!(out.success);
    assert_eq!(out.pose.x_m, 21.0, "4 + 17 steps of 1 m");
    assert_eq!(out.reward.goal, 1.0);
    let progress = (1.0f64 + 3.5 * 3.5).sqrt() - 3.5; // from (20, 1.5) to (21, 1.5), goal (21, 5)
    assert_eq!(out.reward.distance, progress);
    assert_eq!(out.reward.total, progress + 10.0, "progress + w_goal");
    assert_eq!(w.step(&team), Err(StepError::EpisodeDone));
}

#[test]
fn no_tunnelling_through_the_disc_by_translation() {
    // Heading 90, box thin along y: at (12, 8) it spans y in [7.5, 8.5], at
    // (12, 2) y in [1.5, 2.5]; both clear. A 6 m jump between them would
    // cross the disc.
    let mut p = default_strong_params();
    p.push.translation_m = 1.0;
    p.box_.start_x_m = 12.0;
    p.box_.start_y_m = 8.0;
    p.box_.start_heading_deg = 90.0;
    let mut w = ReconstructionWorld::new(p, 6, 0).expect("valid");
    assert!(!w.collides_at(12.0, 2.0, 90.0));
    // Box -x is world -y at heading 90: R1 + R2 pairs push straight -x.
    let team = [R1, R2, R1, R2, R1, R2];
    w.reset_with_regions(&team).expect("six agents");
    let out = w.step(&team).expect("running");
    assert_eq!(out.translation_units, [-6, 0]);
    assert!(out.collided);
    assert_eq!((out.pose.x_m, out.pose.y_m), (12.0, 8.0));
}

#[test]
fn no_tunnelling_by_rotation() {
    // Heading 90 at (12, 7.6): spans y in [7.1, 8.1], clear. Half a turn
    // later the footprint is the same, but on the way (at 180 deg the long
    // side stands across the corridor) it hits the disc and the wall.
    let mut p = default_strong_params();
    p.box_.start_x_m = 12.0;
    p.box_.start_y_m = 7.6;
    p.box_.start_heading_deg = 90.0;
    let mut w = ReconstructionWorld::new(p.clone(), 36, 0).expect("valid");
    assert!(!w.collides_at(12.0, 7.6, 270.0));
    // R1 + R3 pairs: translations cancel, rotation +36 units = 180 deg.
    let team: Vec<Region> = (0..36).map(|i| if i % 2 == 0 { R1 } else { R3 }).collect();
    w.reset_with_regions(&team).expect("team");
    let out = w.step(&team).expect("running");
    assert_eq!((out.translation_units, out.rotation_units), ([0, 0], 36));
    assert!(out.collided);

    // Same with one coarse unit of 180 deg: the heading grid still cuts it
    // into 5 deg substeps. At (9, 5) heading 0 the box spans x in [8.5, 9.5];
    // at 180 deg likewise, but at 90 deg it would span x in [7, 11].
    p.push.unit_rotation_deg = 180.0;
    p.push.translation_m = 0.0;
    p.box_.start_x_m = 9.0;
    p.box_.start_y_m = 5.0;
    p.box_.start_heading_deg = 0.0;
    let mut w = ReconstructionWorld::new(p, 1, 0).expect("valid");
    assert!(!w.collides_at(9.0, 5.0, 180.0));
    w.reset_with_regions(&[R1]).expect("one agent");
    let out = w.step(&[R1]).expect("running");
    assert!(out.collided);
    assert_eq!(out.pose.heading_deg, 0.0);
}

#[test]
fn coarse_units_still_move_when_clear() {
    let mut p = default_strong_params();
    p.push.unit_rotation_deg = 90.0;
    let mut w = ReconstructionWorld::new(p, 2, 0).expect("valid");
    w.reset_with_regions(&[R1, R3]).expect("two agents");
    let out = w.step(&[R1, R3]).expect("running");
    assert!(!out.collided);
    assert_eq!(out.pose.heading_deg, 180.0);
    assert_eq!((out.pose.x_m, out.pose.y_m), (4.0, 5.0));
}

/// Runs `episodes` episodes with seeded random actions and returns every
/// number the world produced, as bits.
fn trace(seed: u64, action_seed: u64, episodes: usize) -> Vec<u64> {
    let mut w = ReconstructionWorld::new(default_strong_params(), 10, seed).expect("valid");
    let mut rng = ChaCha8Rng::seed_from_u64(action_seed);
    let mut chosen = [R1; 10];
    let mut bits = Vec::new();
    for _ in 0..episodes {
        bits.extend(w.reset().iter().map(|v| v.to_bits()));
        bits.extend(w.regions().iter().map(|r| u64::from(r.index())));
        loop {
            for c in &mut chosen {
                *c = Region::ALL[rng.random_range(0..6)];
            }
            let out = w.step(&chosen).expect("running");
            bits.extend(out.observation.iter().map(|v| v.to_bits()));
            let r = out.reward;
            bits.extend([r.total, r.distance, r.rotation, r.collision, r.goal].map(f64::to_bits));
            bits.extend([out.pose.x_m, out.pose.y_m, out.pose.heading_deg].map(f64::to_bits));
            bits.push(u64::from(out.pose.heading_units));
            bits.push(out.rotation_units as u64);
            bits.push(u64::from(out.collided));
            bits.extend(w.regions().iter().map(|r| u64::from(r.index())));
            if out.done {
                break;
            }
        }
    }
    bits
}

#[test]
fn same_seed_gives_bit_identical_episodes() {
    let a = trace(42, 1, 5);
    let b = trace(42, 1, 5);
    assert!(a.len() > 5 * 100, "episodes ran");
    assert_eq!(a, b);
}

#[test]
fn random_pushing_moves_collides_and_stays_in_the_field() {
    let mut w = ReconstructionWorld::new(default_strong_params(), 10, 3).expect("valid");
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut chosen = [R1; 10];
    let (mut collisions, mut moves) = (0, 0);
    for _ in 0..20 {
        w.reset();
        loop {
            for c in &mut chosen {
                *c = Region::ALL[rng.random_range(0..6)];
            }
            let out = w.step(&chosen).expect("running");
            if out.collided {
                collisions += 1;
            } else {
                moves += 1;
            }
            let p = out.pose;
            assert!(!w.collides_at(p.x_m, p.y_m, p.heading_deg), "{p:?}");
            if out.done {
                break;
            }
        }
    }
    assert!(collisions > 0 && moves > 0, "{collisions} {moves}");
}

#[test]
fn different_seeds_give_different_initial_regions() {
    let mut a = ReconstructionWorld::new(default_strong_params(), 10, 1).expect("valid");
    let mut b = ReconstructionWorld::new(default_strong_params(), 10, 2).expect("valid");
    a.reset();
    b.reset();
    assert_ne!(a.regions(), b.regions());
    assert_eq!(a.seed(), 1);
}

#[test]
fn successive_resets_continue_one_stream() {
    let mut a = ReconstructionWorld::new(default_strong_params(), 10, 9).expect("valid");
    let mut b = ReconstructionWorld::new(default_strong_params(), 10, 9).expect("valid");
    let first: Vec<Vec<Region>> = (0..3)
        .map(|_| {
            a.reset();
            a.regions().to_vec()
        })
        .collect();
    assert_ne!(first[0], first[1], "episodes start differently");
    // reset_with_regions draws nothing: b's stream is unaffected by it.
    b.reset();
    assert_eq!(b.regions(), first[0].as_slice());
    b.reset_with_regions(&[R6; 10]).expect("ten agents");
    b.reset();
    assert_eq!(b.regions(), first[1].as_slice());
    assert_eq!(b.episode_index(), Some(2));
}

#[test]
fn drawing_helpers_follow_the_pose() {
    let w = world_at(1, 4.0, 5.0, 90.0);
    let c = w.box_corners();
    assert_eq!(c[0], Point2::new(2.0, 5.5));
    let cells = w.sensing_cells();
    // s1 faces world +y at 90 deg: box x in [0.5, 1.5] -> world y in [5.5, 6.5].
    assert!(cells[0].iter().all(|p| (5.5..=6.5).contains(&p.y)));
}

#[test]
fn skipping_substeps_on_a_clear_sweep_changes_nothing() {
    // The sweep bound must be conservative: a world that always checks the
    // substeps must make exactly the same decisions.
    let mut fast = ReconstructionWorld::new(default_strong_params(), 10, 11).expect("valid");
    let mut checked = fast.clone();
    checked.force_substeps = true;
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let mut chosen = [R1; 10];
    for _ in 0..30 {
        assert_eq!(fast.reset(), checked.reset());
        loop {
            crate::random_regions(&mut rng, &mut chosen);
            let a = fast.step(&chosen).expect("running");
            let b = checked.step(&chosen).expect("running");
            assert_eq!(a, b);
            if a.done {
                break;
            }
        }
    }
}

#[test]
fn the_substep_rule_rarely_misses_what_a_fine_sweep_catches() {
    // From the same state, compare the substep rule with a sweep 16 times
    // finer. They may only disagree on shallow grazes (see ReconstructionWorld docs).
    let mut w = ReconstructionWorld::new(default_strong_params(), 10, 21).expect("valid");
    let mut rng = ChaCha8Rng::seed_from_u64(22);
    let mut chosen = [R1; 10];
    let (mut steps, mut missed, mut collided) = (0u32, 0u32, 0u32);
    for _ in 0..100 {
        w.reset();
        loop {
            crate::random_regions(&mut rng, &mut chosen);
            let mut fine = w.clone();
            fine.substep_multiplier = 16;
            let a = w.step(&chosen).expect("running");
            let b = fine.step(&chosen).expect("running");
            steps += 1;
            collided += u32::from(b.collided);
            if a.collided != b.collided {
                // The finer sweep can only find more contacts, never fewer.
                assert!(b.collided && !a.collided);
                missed += 1;
            }
            if a.done {
                break;
            }
        }
    }
    eprintln!(
        "{steps} steps, {collided} collisions by the fine sweep, {missed} missed by the rule"
    );
    assert!(
        f64::from(missed) <= 0.01 * f64::from(collided),
        "{missed} of {collided}"
    );
}

#[test]
fn small_rotations_match_sin_cos() {
    for i in -500..=500 {
        let a = f64::from(i) * 0.001;
        let r = small_rotation(a);
        let (s, c) = a.sin_cos();
        assert!(
            (r.im - s).abs() <= 2e-16 && (r.re - c).abs() <= 2e-16,
            "{a}"
        );
    }
}

#[test]
fn absent_agents_neither_move_nor_push() {
    let team = [Region::R1, Region::R1, Region::R3, Region::R5];
    let mut full = world(4);
    let mut partial = world(4);
    full.reset_with_regions(&team).expect("reset");
    partial.reset_with_regions(&team).expect("reset");

    // All present: exactly `step`, bit for bit.
    let chosen = [Region::R3, Region::R4, Region::R3, Region::R6];
    let a = full.step(&chosen).expect("step");
    let b = partial
        .step_with_absent(&chosen.map(Some))
        .expect("step with everyone present");
    assert_eq!(format!("{a:?}"), format!("{b:?}"));

    // Agents 1 and 3 absent: only agents 0 and 2 push (both R3: <+1, 0, +1>
    // each), and the absent ones stay where they were.
    let before = partial.regions().to_vec();
    let outcome = partial
        .step_with_absent(&[Some(Region::R3), None, Some(Region::R3), None])
        .expect("step with two absent");
    assert_eq!(outcome.translation_units, [2, 0]);
    assert_eq!(outcome.rotation_units, 2);
    assert_eq!(partial.regions()[1], before[1]);
    assert_eq!(partial.regions()[3], before[3]);

    // Nobody present: nothing moves, and the step still counts.
    let pose = partial.pose();
    let outcome = partial
        .step_with_absent(&[None; 4])
        .expect("step with all absent");
    assert_eq!(outcome.translation_units, [0, 0]);
    assert_eq!(outcome.rotation_units, 0);
    assert!(!outcome.collided);
    assert_eq!(partial.pose(), pose);
    assert_eq!(outcome.step_index, 3);

    assert!(matches!(
        partial.step_with_absent(&[None; 3]),
        Err(StepError::WrongTeamSize {
            expected: 4,
            got: 3
        })
    ));
}
