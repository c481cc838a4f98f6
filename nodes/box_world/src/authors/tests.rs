//! Hand-computed cases for the authors' rules: the motion rule, the
//! checkpoints, collisions and the goal, the sector state and the reward.

use super::*;

fn world(team: usize) -> AuthorsWorld {
    let mut w = AuthorsWorld::new(AuthorsParams::default(), team).unwrap();
    w.reset();
    w
}

/// The authors' parameters with their own wall points.
fn chained() -> AuthorsParams {
    AuthorsParams {
        wall_points: WallPointRule::Chained,
        ..AuthorsParams::default()
    }
}

/// The default distance coefficient (2.5, the authors' `env/constant.py`).
const C: f64 = 2.5;

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * b.abs().max(1.0)
}

#[test]
fn a_rear_corner_push_moves_the_box_forward_then_turns_it() {
    let mut w = world(1);
    // Region 2 (left-bottom): +1 along the heading, +1 rotation.
    let s = w.step(&[2]).unwrap();
    assert_eq!(s.translation_units, [1, 0]);
    assert_eq!(s.rotation_units, 1);
    // The move uses the old heading (0 deg): straight along +x.
    assert_eq!(
        (s.pose.x_px, s.pose.y_px, s.pose.heading_units),
        (125.0, 240.0, 1)
    );
    // The next push goes along the new heading, 5 deg.
    let s = w.step(&[2]).unwrap();
    let (sin5, cos5) = 5f64.to_radians().sin_cos();
    assert!(close(s.pose.x_px, 125.0 + 5.0 * cos5));
    assert!(close(s.pose.y_px, 240.0 + 5.0 * sin5));
    assert_eq!(s.pose.heading_units, 2);
}

#[test]
fn pushes_are_counted_per_region_and_summed() {
    let mut w = world(6);
    // n0 = 2, n2 = 1, n4 = 2, n5 = 1: along 1 - 2 = -1, sideways 2 - 1 = 1,
    // rotation 2 + 1 = 3.
    let s = w.step(&[0, 0, 2, 4, 4, 5]).unwrap();
    assert_eq!(s.translation_units, [-1, 1]);
    assert_eq!(s.rotation_units, 3);
    // Sideways is the heading turned by +90 deg: +y at heading 0.
    assert_eq!((s.pose.x_px, s.pose.y_px), (115.0, 245.0));
    assert_eq!(s.pose.heading_units, 3);
    // The two rear corners together push straight ahead; no push does nothing.
    let s = w.step(&[2, 3, NO_PUSH, NO_PUSH, 1, 0]).unwrap();
    assert_eq!(s.translation_units, [0, 0]);
    assert_eq!(s.rotation_units, 0);
}

#[test]
fn a_negative_turn_wraps_the_heading() {
    let mut w = world(1);
    let s = w.step(&[3]).unwrap();
    assert_eq!(s.pose.heading_units, 71);
    assert_eq!(w.heading_deg(), 355.0);
}

#[test]
fn the_24_checkpoints_sit_on_the_edges_cut_to_whole_pixels() {
    let w = world(1);
    let c = w.checkpoints();
    assert_eq!(c.len(), 24);
    // Rear face x = 90, front face x = 150; 150 / 8 = 18.75 cut to 18, 37, 56.
    let ys = [
        315.0, 296.0, 277.0, 258.0, 240.0, 222.0, 203.0, 184.0, 165.0,
    ];
    for (k, y) in ys.iter().enumerate() {
        assert_eq!(c[k], [90.0, *y]);
        assert_eq!(c[9 + k], [150.0, *y]);
    }
    // Short faces y = 315 and 165 at x = 105, 120, 135.
    for (k, x) in [105.0, 120.0, 135.0].iter().enumerate() {
        assert_eq!(c[18 + k], [*x, 315.0]);
        assert_eq!(c[21 + k], [*x, 165.0]);
    }
}

#[test]
fn walls_are_points_every_10_px_along_their_longer_axis() {
    let p = wall_points([20.0, 24.0, 20.0, 456.0], 10.0);
    assert_eq!(p.len(), 44); // y = 24, 34, ..., 454
    assert_eq!((p[0], p[43]), ([20.0, 24.0], [20.0, 454.0]));
    // The funnel's slant: x every 10, y on the line (slope 96 / 150).
    let p = wall_points([300.0, 24.0, 450.0, 120.0], 10.0);
    assert_eq!(p.len(), 16);
    assert_eq!(p[15], [450.0, 120.0]);
    assert!(close(p[1][1], 24.0 + 6.4));
    let per_wall = AuthorsParams {
        wall_points: WallPointRule::PerWall,
        ..AuthorsParams::default()
    };
    let total: usize = per_wall
        .walls_px
        .values()
        .map(|&w| wall_points(w, 10.0).len())
        .sum();
    let mut w = AuthorsWorld::new(per_wall, 1).unwrap();
    w.reset();
    assert_eq!(w.wall_points().len(), total);
}

#[test]
fn a_wall_rasterises_to_one_whole_pixel_per_pixel_of_its_longer_axis() {
    // Horizontal, ends included, ascending x.
    let p = lattice_points([25.0, 24.0, 20.0, 24.0]);
    assert_eq!(p.first(), Some(&[20.0, 24.0]));
    assert_eq!(p.len(), 6);
    // Vertical: ascending y.
    let p = lattice_points([20.0, 30.0, 20.0, 24.0]);
    assert_eq!((p.len(), p[0], p[6]), (7, [20.0, 24.0], [20.0, 30.0]));
    // The funnel's slant, y = 24 + 0.64 (x - 300) cut down: x = 301 gives
    // 24.64 -> 24, x = 325 exactly 40, x = 326 40.64 -> 40.
    let p = lattice_points([300.0, 24.0, 450.0, 120.0]);
    assert_eq!(p.len(), 151);
    assert_eq!(
        (p[1], p[25], p[26], p[150]),
        ([301.0, 24.0], [325.0, 40.0], [326.0, 40.0], [450.0, 120.0])
    );
    // Falling slant: 456 - 0.64 (x - 300); x = 301 gives 455.36 -> 455.
    let p = lattice_points([300.0, 456.0, 450.0, 360.0]);
    assert_eq!((p[1], p[150]), ([301.0, 455.0], [450.0, 360.0]));
}

#[test]
fn chained_wall_points_carry_their_phase_from_wall_to_wall() {
    // 5 points on the first wall, then (4, 0) again (skipped), (4, 1),
    // (4, 2), (4, 3): chain of 8, every 3rd from the first.
    let p = chained_wall_points(&[[0.0, 0.0, 4.0, 0.0], [4.0, 0.0, 4.0, 3.0]], 3.0);
    assert_eq!(p, vec![[0.0, 0.0], [3.0, 0.0], [4.0, 2.0]]);
    // The authors' walls: room_top x = 20..300 is 281 points, kept at
    // x = 20, 30, ..., 300; room_bottom's first kept point is its 10th
    // (chain index 290: x = 29); room_left loses its two corners to the
    // walls before it, starts at chain index 562 and keeps y = 33, 43, ...
    let w = AuthorsWorld::new(chained(), 1).unwrap();
    let points = w.wall_points();
    assert_eq!(points.len(), 160);
    for p in [[300.0, 24.0], [29.0, 456.0], [20.0, 33.0], [20.0, 453.0]] {
        assert!(points.contains(&p), "{p:?} missing");
    }
    for p in [[20.0, 34.0], [20.0, 456.0], [30.0, 456.0]] {
        assert!(!points.contains(&p), "{p:?} is not the authors'");
    }
}

#[test]
fn a_chain_that_misses_repeats_or_invents_a_wall_is_refused() {
    let chained = |edit: &dyn Fn(&mut AuthorsParams)| {
        let mut p = chained();
        edit(&mut p);
        AuthorsWorld::new(p, 1).map(drop)
    };
    assert_eq!(chained(&|_| ()), Ok(()));
    let refused = |e: Result<(), WorldError>, words: &str| match e {
        Err(WorldError::WallChain(why)) => assert!(why.contains(words), "{why}"),
        other => panic!("expected a WallChain error, got {other:?}"),
    };
    refused(
        chained(&|p| drop(p.wall_chain.pop())),
        "`corridor_bottom` of authors.walls_px is missing",
    );
    refused(
        chained(&|p| p.wall_chain.push("room_top".into())),
        "`room_top` is listed twice",
    );
    refused(
        chained(&|p| p.wall_chain[0] = "roof".into()),
        "`roof` is not a wall",
    );
    refused(chained(&|p| p.wall_point_spacing_px = 2.5), "whole number");
    // The per-wall rule never reads the chain.
    let p = AuthorsParams {
        wall_points: WallPointRule::PerWall,
        wall_chain: Vec::new(),
        ..AuthorsParams::default()
    };
    assert!(AuthorsWorld::new(p, 1).is_ok());
}

#[test]
fn the_box_hits_the_obstacle_on_its_straight_path_and_the_episode_ends() {
    // Two agents on both rear corners: +10 px a step, no turn. The front
    // face's middle checkpoint reaches x = 260 after 11 steps, 10 px from the
    // obstacle's centre at 270: a collision, which ends the episode.
    let mut w = world(2);
    for step in 1..=10 {
        let s = w.step(&[2, 3]).unwrap();
        assert!(!s.done && !s.collided, "step {step}");
        // Rotation term cos 0 - 0.98, distance term 10 px closer.
        assert!(close(s.reward.total, 0.1 * 0.02 + 0.2 * C * 10.0));
    }
    let s = w.step(&[2, 3]).unwrap();
    assert!(s.collided && s.done && s.terminal && !s.success);
    assert_eq!(s.pose.x_px, 230.0);
    assert_eq!(s.reward.collision, -900.0);
    assert!(close(
        s.reward.total,
        0.1 * -900.0 + 0.1 * 0.02 + 0.2 * C * 10.0
    ));
    assert_eq!(w.step(&[2, 3]), Err(StepError::EpisodeDone));
}

#[test]
fn the_box_hits_a_wall_point_closer_than_5_px() {
    // Region 5 pushes sideways, -y at heading 0: the face at y = 165 climbs
    // towards the top wall at y = 24 by 5 px a step. After 27 steps it is
    // at y = 30 (6 px, clear); after 28 at y = 25, 1 px below the wall
    // points at x = 90, 120, 150.
    let mut w = world(1);
    for _ in 0..27 {
        assert!(!w.step(&[5]).unwrap().collided);
    }
    let s = w.step(&[5]).unwrap();
    assert!(s.collided && s.done);
    assert_eq!(s.pose.y_px, 100.0);
    let before = (330f64.powi(2) + 135f64.powi(2)).sqrt();
    let after = (330f64.powi(2) + 140f64.powi(2)).sqrt();
    assert!(close(s.reward.distance, C * (before - after)));
    assert!(close(
        s.reward.total,
        -90.0 + 0.1 * 0.02 + 0.2 * C * (before - after)
    ));
}

#[test]
fn a_checkpoint_beyond_465_px_is_the_goal() {
    let mut p = AuthorsParams::default();
    // No obstacle on the way, so the box can be pushed straight to the goal.
    p.obstacle.centre_y_px = 10_000.0;
    let mut w = AuthorsWorld::new(p, 2).unwrap();
    w.reset();
    // The front face is at centre + 30: past 465 when the centre is past 435,
    // i.e. after 32 steps of 10 px (centre 440).
    for _ in 0..31 {
        assert!(!w.step(&[2, 3]).unwrap().done);
    }
    let s = w.step(&[2, 3]).unwrap();
    assert!(s.success && s.done && s.terminal && !s.collided);
    assert_eq!(s.pose.x_px, 440.0);
    assert_eq!(s.reward.goal, 900.0);
    assert!(close(
        s.reward.total,
        0.6 * 900.0 + 0.1 * 0.02 + 0.2 * C * 10.0
    ));
}

#[test]
fn the_step_cap_ends_an_episode_without_a_terminal_state() {
    let p = AuthorsParams {
        max_steps: 3,
        ..AuthorsParams::default()
    };
    let mut w = AuthorsWorld::new(p, 2).unwrap();
    w.reset();
    w.step(&[2, 0]).unwrap();
    w.step(&[2, 0]).unwrap();
    let s = w.step(&[2, 0]).unwrap();
    assert!(s.done && !s.terminal);
    // reset starts again from the fixed start.
    w.reset();
    assert_eq!(
        (w.pose().x_px, w.pose().y_px, w.pose().heading_units),
        (120.0, 240.0, 0)
    );
}

#[test]
fn the_rotation_term_penalises_turns_beyond_about_11_5_deg() {
    let mut w = world(3);
    let turn = |w: &mut AuthorsWorld, a: &[u8]| {
        w.reset();
        w.step(a).unwrap().reward.rotation
    };
    assert!(close(turn(&mut w, &[4, 5, 4]), 1.0 - 0.98));
    let r10 = turn(&mut w, &[0, 2, 4]);
    assert!(close(r10, 10f64.to_radians().cos() - 0.98) && r10 > 0.0);
    let r15 = turn(&mut w, &[0, 2, 0]);
    assert!(close(r15, 15f64.to_radians().cos() - 0.98) && r15 < 0.0);
    assert!(close(turn(&mut w, &[1, 3, 1]), r15));
}

#[test]
fn the_start_state_sees_the_left_wall_behind_and_the_target_ahead() {
    // At (120, 240) heading 0, the only points within 150 px are the left
    // wall's at x = 20 (100 px behind) with |y - 240| < 111.8: y = 134..344.
    // Their angles in the box frame: y = 134 gives atan2(-106, -100), in
    // (225, 270): sector 5; y = 144..234 in (180, 225): sector 4; y =
    // 244..334 in (135, 180): sector 3; y = 344 gives atan2(104, -100) =
    // 133.9: sector 2. The obstacle is exactly 150 px away: not within.
    // The target straight ahead: angle 0, s9 = (0 - 180) / 180 = -1.
    let w = world(1);
    assert_eq!(w.state(), [0.0, 0.0, 1.0, 1.0, 1.0, 1.0, 0.0, 0.0, -1.0]);
}

#[test]
fn the_obstacle_enters_the_state_ahead_once_within_150_px() {
    let mut w = world(2);
    let s = w.step(&[2, 3]).unwrap();
    // Centre (130, 240): the obstacle 140 px ahead, angle 0: sector 0. The
    // left wall, 110 px behind, now within |y - 240| < 102.5: y = 144..334,
    // sectors 3 and 4 only.
    assert_eq!(s.state, [1.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, -1.0]);
}

#[test]
fn the_target_bearing_follows_the_box_frame() {
    let mut p = AuthorsParams::default();
    // Heading 90 deg (+y, down the screen): the target, 330 px along +x,
    // is at local (0, -330), angle 270: s9 = 90 / 180 = 0.5.
    p.box_.start_heading_deg = 90.0;
    let mut w = AuthorsWorld::new(p.clone(), 1).unwrap();
    assert_eq!(w.reset()[8], 0.5);
    // Heading 270: local (0, 330), angle 90: s9 = -0.5.
    p.box_.start_heading_deg = 270.0;
    let mut w = AuthorsWorld::new(p, 1).unwrap();
    assert_eq!(w.reset()[8], -0.5);
}

#[test]
fn sectors_are_closed_at_their_lower_boundary() {
    assert_eq!(sector(1.0, 0.0), 0);
    assert_eq!(sector(1.0, 1.0), 1); // 45
    assert_eq!(sector(0.0, 1.0), 2); // 90
    assert_eq!(sector(-1.0, 1.0), 3); // 135
    assert_eq!(sector(-1.0, 0.0), 4); // 180
    assert_eq!(sector(-1.0, -1.0), 5); // 225
    assert_eq!(sector(0.0, -1.0), 6); // 270
    assert_eq!(sector(1.0, -1.0), 7); // 315
    assert_eq!(sector(1.0, -0.5), 7);
    assert_eq!(sector(0.5, -1.0), 6);
    assert_eq!(sector(-0.5, -1.0), 5);
    assert_eq!(sector(-1.0, -0.5), 4);
    assert_eq!(sector(-1.0, 0.5), 3);
    assert_eq!(sector(-0.5, 1.0), 2);
    assert_eq!(sector(0.5, 1.0), 1);
    assert_eq!(sector(1.0, 0.5), 0);
    // Against atan2 on a grid of points off the boundaries.
    for i in -20..=20 {
        for j in -20..=20 {
            let (x, y) = (f64::from(i) + 0.25, f64::from(j) + 0.125);
            let mut a = y.atan2(x).to_degrees();
            if a < 0.0 {
                a += 360.0;
            }
            assert_eq!(sector(x, y), (a / 45.0) as usize, "({x}, {y})");
        }
    }
}

#[test]
fn bad_parameters_are_refused_with_their_key() {
    let mut p = AuthorsParams::default();
    p.push.unit_rotation_deg = 7.0;
    assert_eq!(
        AuthorsWorld::new(p, 1).unwrap_err(),
        WorldError::UnitRotationNotDivisor(7.0)
    );
    let mut p = AuthorsParams::default();
    p.box_.width_px = f64::NAN;
    let e = AuthorsWorld::new(p, 1).unwrap_err().to_string();
    assert!(e.contains("authors.box.width_px"), "{e}");
    assert_eq!(
        AuthorsWorld::new(AuthorsParams::default(), 0).unwrap_err(),
        WorldError::EmptyTeam
    );
    let mut w = AuthorsWorld::new(AuthorsParams::default(), 2).unwrap();
    assert_eq!(w.step(&[0, 0]), Err(StepError::NotStarted));
    w.reset();
    assert_eq!(
        w.step(&[0]),
        Err(StepError::WrongTeamSize {
            expected: 2,
            got: 1
        })
    );
}

#[test]
fn the_weak_unit_rotation_halves_the_turn() {
    let mut p = AuthorsParams::default();
    p.push.unit_rotation_deg = 2.5;
    let mut w = AuthorsWorld::new(p, 1).unwrap();
    w.reset();
    let s = w.step(&[0]).unwrap();
    assert_eq!(s.pose.heading_units, 1);
    assert_eq!(w.heading_deg(), 2.5);
    assert!(close(s.reward.rotation, 2.5f64.to_radians().cos() - 0.98));
}

/// The shared doc's throw-away Python probe of these rules (an independent
/// restatement, `docs/original-environment.md`), 300 random-region
/// episodes per size, gave mean lengths 180, 97, 44, 25 and 13 steps for
/// teams of 1, 2, 5, 10 and 20, and never the goal. Our world, with its own
/// seeded random teams, must land within 20 % of each.
#[test]
fn random_teams_end_like_the_independent_probe_and_never_reach_the_goal() {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    for (team, probe_mean) in [
        (1usize, 180.0),
        (2, 97.0),
        (5, 44.0),
        (10, 25.0),
        (20, 13.0),
    ] {
        let mut w = AuthorsWorld::new(AuthorsParams::default(), team).unwrap();
        let mut actions = vec![0u8; team];
        let (mut steps, mut goals) = (0u32, 0);
        for _ in 0..300 {
            w.reset();
            loop {
                for a in actions.iter_mut() {
                    *a = rng.random_range(0..6);
                }
                let s = w.step(&actions).unwrap();
                if s.done {
                    steps += s.step_index;
                    goals += u32::from(s.success);
                    break;
                }
            }
        }
        let mean = f64::from(steps) / 300.0;
        assert!(
            (mean / probe_mean - 1.0).abs() < 0.2,
            "team {team}: mean {mean:.1} steps, probe {probe_mean}"
        );
        assert_eq!(goals, 0, "team {team}");
    }
}

#[test]
fn a_segment_meets_a_rectangle_when_any_point_of_it_is_inside_or_on_it() {
    let half = [30.0, 75.0];
    // Through the middle, ends outside.
    assert!(segment_meets_rectangle([-50.0, 0.0], [50.0, 0.0], half));
    // Wholly inside.
    assert!(segment_meets_rectangle([-1.0, -1.0], [1.0, 1.0], half));
    // Touching a corner only.
    assert!(segment_meets_rectangle([30.0, 75.0], [40.0, 90.0], half));
    // Parallel to a face, 1 px outside it.
    assert!(!segment_meets_rectangle(
        [31.0, -100.0],
        [31.0, 100.0],
        half
    ));
    // Passing a corner diagonally, outside: x + y = 106 > 30 + 75.
    assert!(!segment_meets_rectangle([106.0, 0.0], [0.0, 106.0], half));
    // Ending short of the rectangle.
    assert!(!segment_meets_rectangle([-100.0, 0.0], [-31.0, 0.0], half));
}

fn start_at(x_px: f64, y_px: f64, rule: CollisionRule) -> Result<AuthorsWorld, WorldError> {
    let mut p = AuthorsParams::default();
    p.box_.start_x_px = x_px;
    p.box_.start_y_px = y_px;
    p.collision.rule = rule;
    AuthorsWorld::new(p, 1)
}

#[test]
fn the_exact_rule_sees_what_falls_between_the_checkpoints() {
    // (start x, start y, why): poses that the authors' checkpoints miss and
    // the exact test does not, each with a pose just clear of it.
    let cases = [
        // Front face at x = 256, 14 px short of the obstacle's centre (270,
        // 240), inside its 15 px radius. The front checkpoints nearest it sit
        // at y = 249 and 231, 9 px off its y: sqrt(14^2 + 9^2) = 16.6 > 15.
        (
            226.0,
            249.0,
            224.0,
            "the disc between two front checkpoints",
        ),
        // The left wall (x = 20) runs 10 px inside the rear face (x = 10):
        // every rear checkpoint is 10 px from the wall's points, more than 5.
        (40.0, 245.0, 51.0, "a wall through the box"),
    ];
    for (x, y, clear_x, why) in cases {
        assert!(start_at(x, y, CollisionRule::Checkpoints).is_ok(), "{why}");
        assert!(
            matches!(
                start_at(x, y, CollisionRule::Exact),
                Err(WorldError::StartPoseCollides { .. })
            ),
            "{why}"
        );
        assert!(
            start_at(clear_x, y, CollisionRule::Exact).is_ok(),
            "{why}: clear"
        );
    }
}

#[test]
fn under_the_exact_rule_the_box_still_ends_its_episode_on_the_obstacle() {
    let mut p = AuthorsParams::default();
    p.collision.rule = CollisionRule::Exact;
    let mut w = AuthorsWorld::new(p, 2).unwrap();
    w.reset();
    // Regions 2 and 3: 10 px straight ahead a step. The front face (x + 30)
    // first overlaps the disc (270 - 15 = 255) at x = 230, step 11.
    for step in 1..=11 {
        let s = w.step(&[2, 3]).unwrap();
        assert_eq!(s.collided, step == 11, "step {step}");
        assert_eq!(s.terminal, step == 11);
    }
    assert!(w.is_done());
}

/// `tests/data/authors_trace.csv` is the authors' own environment code
/// (`old_code/`: `Box.py`, `Box_checker.py`, `pygame_env.py`,
/// `setup_background.py`) run under pygame 2.6.1 on random and scripted
/// teams of 1, 2, 3, 5 and 10, every step written down (see
/// `tests/data/README.md`). Replaying its actions here must give the same
/// poses, states, rewards and endings.
#[test]
fn the_authors_own_code_and_this_world_agree_step_for_step() {
    let trace = include_str!("../../tests/data/authors_trace.csv");
    let mut world: Option<AuthorsWorld> = None;
    let (mut steps, mut goals, mut collisions) = (0, 0, 0);
    for (line_no, line) in trace.lines().enumerate().skip(1) {
        let at = format!("authors_trace.csv line {}", line_no + 1);
        let f: Vec<&str> = line.split(',').collect();
        assert_eq!(f.len(), 20, "{at}");
        let num = |i: usize| f[i].parse::<f64>().unwrap();
        let state: Vec<f64> = (7..16).map(num).collect();
        let same_state = |ours: &[f64; STATE_LEN]| {
            assert_eq!(ours[..8], state[..8], "{at}: sectors");
            assert!(
                close(ours[8], state[8]),
                "{at}: bearing {} vs {}",
                ours[8],
                state[8]
            );
        };
        if f[2] == "0" {
            // The trace ran `old_code/constant.py`, whose coefficient is 1.
            let mut p = AuthorsParams {
                max_steps: 10_000,
                ..chained()
            };
            p.reward.distance_coefficient = 1.0;
            let w = world.insert(AuthorsWorld::new(p, f[0].parse().unwrap()).unwrap());
            same_state(&w.reset());
            continue;
        }
        let actions: Vec<u8> = f[3].split(' ').map(|a| a.parse().unwrap()).collect();
        let s = world.as_mut().unwrap().step(&actions).unwrap();
        assert!(
            close(s.pose.x_px, num(4)) && close(s.pose.y_px, num(5)),
            "{at}: pose"
        );
        let heading = world.as_ref().unwrap().heading_deg();
        let turn = (heading - num(6)).rem_euclid(360.0);
        assert!(
            turn < 1e-9 || 360.0 - turn < 1e-9,
            "{at}: heading {heading} vs {}",
            num(6)
        );
        same_state(&s.state);
        assert!(
            close(s.reward.total, num(16)),
            "{at}: reward {} vs {}",
            s.reward.total,
            num(16)
        );
        assert_eq!(
            (s.done, s.success, s.collided),
            (f[17] == "1", f[18] == "1", f[19] == "1"),
            "{at}"
        );
        steps += 1;
        goals += usize::from(s.success);
        collisions += usize::from(s.collided);
    }
    // The trace covers both endings, not only wandering.
    assert!(
        steps > 1000 && goals >= 10 && collisions >= 10,
        "{steps} {goals} {collisions}"
    );
}
