//! The authors' own box-pushing environment, restated from its rules.
//!
//! Ji & Jin keep their environment public (`jihao2021/box-pushing`, folder
//! `old_code/`, the version of the JCISE 2024 paper). The shared document
//! `docs/original-environment.md` lists its facts, with the file each came
//! from; this module is our own Rust for those facts, not a port of their
//! Python. It is a separate world from the reconstruction in [`crate::world`]:
//! other units (pixels, y pointing down), other collisions, another state
//! and reward. Where its rules differ from that world:
//!
//! - **Geometry** (pixels, y down, so a positive rotation turns +x towards
//!   +y): a 600 x 480 field; a room closed on the left, a funnel of two
//!   slanted walls and a corridor 240 px wide; the 60 x 150 box (60 along its
//!   heading) starts at (120, 240) heading +x; a disc obstacle of radius 15 at
//!   (270, 240), right on the box's straight path; the target at (450, 240).
//!   Each wall is a row of points, and only those points collide: with
//!   `wall_points: chained` (the shipped configs) the authors' own list,
//!   the walls rasterised to whole pixels, chained in `wall_chain` order and
//!   every 10th pixel kept; with `per_wall` a point every 10 px along each
//!   wall on its own. `tests/data/authors_trace.csv`, recorded from the
//!   authors' own code, is replayed step for step in the unit tests.
//! - **Motion**: every agent pushes from the region it chose this step (no
//!   walk around the box: the authors' code places it there). The team's
//!   pushes are counted per region and summed in the box frame: along the
//!   heading `translation_px x (n2 + n3 - n0 - n1)`, sideways
//!   `translation_px x (n4 - n5)`, rotation `unit_rotation_deg x (n0 + n2 -
//!   n1 - n3)`. The box moves along its old heading first, then turns.
//! - **Collision**: 24 checkpoints on the box's edges (9 on each long face,
//!   3 on each short face, offsets cut to whole pixels toward zero). A
//!   checkpoint closer than 15 px to the obstacle's centre, or than 5 px to a
//!   wall point, is a collision. The move is not undone: the collision ends
//!   the episode. `collision.rule: exact` replaces the points by an exact
//!   test (the box's rectangle against the obstacle's disc and the wall
//!   segments); it is ours, not the authors'.
//! - **Goal**: any checkpoint beyond x = target x + 15 (465 px) ends the
//!   episode with success.
//! - **State**, the same for every agent: s1..s8 are the eight 45 deg
//!   sectors around the box in its frame, each 1 when the obstacle's centre
//!   or a wall point closer than 150 px to the box centre lies in it; s9 is
//!   the target's bearing in the box frame, `(angle - 180) / 180` with the
//!   angle in [0, 360).
//! - **Reward**, shared: `0.6 goal + 0.1 collision + 0.1 rotation + 0.2
//!   distance`, with goal = +900 on reaching it, collision = -900 on one,
//!   rotation = `cos(step rotation) - 0.98` every step (negative for turns
//!   beyond about 11.5 deg) and distance = the step's decrease of the centre's
//!   distance to the target, x `distance_coefficient` (2.5 in the authors'
//!   `env/constant.py`, 1 in `old_code/constant.py`).
//!
//! Two choices of ours, both documented in `docs/task-model.md`: headings
//! are whole numbers of unit rotations with tabled cosines (the authors
//! rotate a float vector, which drifts by ~1e-16 a step), and the bearing
//! uses the `libm` crate's `atan2`, compiled into the binary, so the same
//! bits come out on every x86-64 CPU (glibc's maths routines are chosen by
//! CPU feature at load time).

use crate::error::{StepError, WorldError};
use crate::geometry::{aabb_hits_disc, segment_meets_rectangle, HeadingTable};
use crate::world::{finite, non_negative, positive, whole_multiple};
use nalgebra::Vector2;

/// The state's length: eight sectors and the target's bearing.
pub const STATE_LEN: usize = 9;

/// Number of push regions an agent chooses from.
pub const ACTIONS: usize = 6;

/// The action of an agent that does not push this step (absent, or not yet
/// decided); the authors' code has it as action 6.
pub const NO_PUSH: u8 = 6;

/// What one push from region `i` does, in units, in the box frame:
/// `[along the heading, sideways, rotation]`. Region names as in the
/// authors' code: 0 right-top, 1 right-bottom, 2 left-bottom, 3 left-top,
/// 4 top, 5 bottom. "Right" is the face ahead of the box, so a push there
/// moves it back; the corner pushes also turn it.
pub const PUSH_UNITS: [[i32; 3]; ACTIONS] = [
    [-1, 0, 1],
    [-1, 0, -1],
    [1, 0, 1],
    [1, 0, -1],
    [0, 1, 0],
    [0, -1, 0],
];

pub use boxpush_params::authors::*;

/// The reward of one step, its total and its raw (unweighted) terms.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AuthorsStepReward {
    /// `w_goal goal + w_collision collision + w_rotation rotation + w_distance distance`.
    pub total: f64,
    /// [`AuthorsReward::goal`] when the goal was reached this step, else 0.
    pub goal: f64,
    /// [`AuthorsReward::collision`] when the box collided this step, else 0.
    pub collision: f64,
    /// `cos(step rotation) - rotation_offset`.
    pub rotation: f64,
    /// The decrease of the centre's distance to the target, x the coefficient.
    pub distance: f64,
}

/// The box's pose, pixels and degrees (y down).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AuthorsPose {
    /// Centre x, pixels.
    pub x_px: f64,
    /// Centre y, pixels.
    pub y_px: f64,
    /// Heading as a whole number of unit rotations, in `0..units_per_turn`.
    pub heading_units: u32,
}

/// What one [`AuthorsWorld::step`] did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AuthorsStep {
    /// The state after the step.
    pub state: [f64; STATE_LEN],
    /// The team reward.
    pub reward: AuthorsStepReward,
    /// The episode is over: goal, collision or the step cap.
    pub done: bool,
    /// The episode ended in a terminal state (goal or collision), which the
    /// learner must not bootstrap from. The step cap is not terminal.
    pub terminal: bool,
    /// A checkpoint passed the finish line.
    pub success: bool,
    /// A checkpoint touched the obstacle or a wall.
    pub collided: bool,
    /// The team's rotation this step, in units (`n0 + n2 - n1 - n3`).
    pub rotation_units: i32,
    /// The team's translation this step, in units, box frame:
    /// `[along the heading, sideways]`.
    pub translation_units: [i32; 2],
    /// The pose after the step.
    pub pose: AuthorsPose,
    /// Steps taken in this episode, this one included.
    pub step_index: u32,
}

/// The authors' world for one team. It has no randomness: every episode
/// starts from the fixed start, and the same actions give bit-identical
/// episodes.
#[derive(Debug, Clone)]
pub struct AuthorsWorld {
    params: AuthorsParams,
    team_size: usize,
    rotations: HeadingTable,
    units_per_turn: u32,
    start_units: u32,
    /// Checkpoint offsets in the box frame.
    checkpoints: Vec<[f64; 2]>,
    wall_points: Vec<[f64; 2]>,
    /// The walls as segments `[x1, y1, x2, y2]`, for the exact rule.
    wall_segments: Vec<[f64; 4]>,
    obstacle: [f64; 2],
    target: [f64; 2],
    sensing_range2: f64,
    obstacle_distance2: f64,
    wall_distance2: f64,
    /// The largest distance of a checkpoint from the box centre.
    checkpoint_reach: f64,
    /// Scratch: the checkpoints at the current pose.
    field_checkpoints: Vec<[f64; 2]>,

    centre: [f64; 2],
    heading_units: u32,
    step_index: u32,
    started: bool,
    done: bool,
    target_distance: f64,
}

/// Offsets of the checkpoints in the box frame (x along the heading): the
/// long faces first (rear, then front, each from +y to -y, ends included),
/// then the short faces (+y, then -y, from -x to +x, ends excluded), each
/// offset cut toward zero to a whole pixel as the authors' code does.
pub fn checkpoint_offsets(depth: f64, width: f64, per_long: u32, per_short: u32) -> Vec<[f64; 2]> {
    let mut out = Vec::with_capacity(2 * (per_long + per_short) as usize);
    let long_step = if per_long > 1 {
        width / f64::from(per_long - 1)
    } else {
        0.0
    };
    for x in [-depth / 2.0, depth / 2.0] {
        for k in 0..per_long {
            let y = width / 2.0 - f64::from(k) * long_step;
            out.push([x.trunc(), y.trunc()]);
        }
    }
    let short_step = depth / f64::from(per_short + 1);
    for y in [width / 2.0, -width / 2.0] {
        for k in 1..=per_short {
            let x = -depth / 2.0 + f64::from(k) * short_step;
            out.push([x.trunc(), y.trunc()]);
        }
    }
    out
}

/// The collision points of one wall: every `spacing` along its longer axis,
/// from its first end, the last one at or before its other end.
pub fn wall_points(wall: [f64; 4], spacing: f64) -> Vec<[f64; 2]> {
    let [x0, y0, x1, y1] = wall;
    let (dx, dy) = (x1 - x0, y1 - y0);
    let major = dx.abs().max(dy.abs());
    let count = (major / spacing).floor() as u32;
    (0..=count)
        .map(|k| {
            let t = if major > 0.0 {
                f64::from(k) * spacing / major
            } else {
                0.0
            };
            [x0 + t * dx, y0 + t * dy]
        })
        .collect()
}

/// One wall rasterised as the authors' background does: a whole-pixel point
/// at every whole pixel of its longer axis between its ends (ties go to x),
/// the other coordinate on the line cut down to a whole pixel, in ascending
/// order of the longer axis.
pub fn lattice_points(wall: [f64; 4]) -> Vec<[f64; 2]> {
    let [x0, y0, x1, y1] = wall;
    let x_major = (x1 - x0).abs() >= (y1 - y0).abs();
    // (major, minor) coordinates of both ends.
    let (a0, b0, a1, b1) = if x_major {
        (x0, y0, x1, y1)
    } else {
        (y0, x0, y1, x1)
    };
    let (lo, hi) = (a0.min(a1).ceil(), a0.max(a1).floor());
    let slope = if a1 != a0 { (b1 - b0) / (a1 - a0) } else { 0.0 };
    let mut out = Vec::new();
    let mut a = lo;
    while a <= hi {
        let b = (b0 + (a - a0) * slope).floor();
        out.push(if x_major { [a, b] } else { [b, a] });
        a += 1.0;
    }
    out
}

/// The authors' wall points (`wall_points: chained`): the walls' lattice
/// points ([`lattice_points`]) chained in order, each point once (it stays
/// with the first wall it lies on), then every `spacing`-th point of the
/// chain from its first, so the phase carries from wall to wall.
pub fn chained_wall_points(walls: &[[f64; 4]], spacing: f64) -> Vec<[f64; 2]> {
    let mut seen = std::collections::HashSet::new();
    let chain = walls
        .iter()
        .flat_map(|&w| lattice_points(w))
        .filter(|p| seen.insert((p[0].to_bits(), p[1].to_bits())));
    chain.step_by(spacing as usize).collect()
}

/// The walls in `wall_chain` order, when it names each wall of `walls_px`
/// once and the spacing is a whole number of pixels.
fn chain(p: &AuthorsParams) -> Result<Vec<[f64; 4]>, WorldError> {
    let spacing = p.wall_point_spacing_px;
    if spacing.fract() != 0.0 || !(1.0..=1e6).contains(&spacing) {
        return Err(WorldError::WallChain(format!(
            "wall_points: chained keeps every n-th pixel, so wall_point_spacing_px must be a whole number from 1, got {spacing}"
        )));
    }
    let mut walls = Vec::with_capacity(p.wall_chain.len());
    for (i, name) in p.wall_chain.iter().enumerate() {
        let wall = p.walls_px.get(name).ok_or_else(|| {
            WorldError::WallChain(format!("`{name}` is not a wall of authors.walls_px"))
        })?;
        if p.wall_chain[..i].contains(name) {
            return Err(WorldError::WallChain(format!("`{name}` is listed twice")));
        }
        let extent = (wall[2] - wall[0]).abs().max((wall[3] - wall[1]).abs());
        if extent > 1e6 {
            return Err(WorldError::WallChain(format!(
                "`{name}` is {extent} px long; wall_points: chained takes one point per pixel, at most 1e6"
            )));
        }
        walls.push(*wall);
    }
    if let Some(missing) = p.walls_px.keys().find(|w| !p.wall_chain.contains(w)) {
        return Err(WorldError::WallChain(format!(
            "the wall `{missing}` of authors.walls_px is missing; wall_points: chained needs every wall in order"
        )));
    }
    Ok(walls)
}

/// The sector, 0..8, of a point at `(lx, ly)` in the box frame: the angle
/// `atan2(ly, lx)` taken in [0, 360) and cut into 45 deg sectors, each
/// closed at its lower end. Computed from signs and magnitudes, so it is
/// exact on the boundaries.
pub fn sector(lx: f64, ly: f64) -> usize {
    if ly > 0.0 || (ly == 0.0 && lx >= 0.0) {
        // [0, 180]; 180 itself (ly == 0, lx < 0) falls in sector 4.
        if lx > 0.0 {
            if ly < lx {
                0
            } else {
                1
            }
        } else if ly > -lx {
            2
        } else {
            3
        }
    } else if ly == 0.0 {
        4
    } else if lx < 0.0 {
        // (180, 270)
        if -ly < -lx {
            4
        } else {
            5
        }
    } else if -ly > lx {
        // [270, 315)
        6
    } else {
        7
    }
}

/// Refuses unusable parameters, in the order [`AuthorsWorld::new`] documents: the team,
/// the step limit, then every size, distance and coordinate by name.
fn check_params(p: &AuthorsParams, team_size: usize) -> Result<(), WorldError> {
    if team_size == 0 {
        return Err(WorldError::EmptyTeam);
    }
    if team_size > crate::world::MAX_TEAM_SIZE {
        return Err(WorldError::TeamTooLarge(team_size));
    }
    if p.max_steps == 0 {
        return Err(WorldError::NoSteps);
    }
    for (name, v) in [
        ("authors.box.depth_px", p.box_.depth_px),
        ("authors.box.width_px", p.box_.width_px),
        ("authors.wall_point_spacing_px", p.wall_point_spacing_px),
        ("authors.sensing_range_px", p.sensing_range_px),
        ("authors.push.unit_rotation_deg", p.push.unit_rotation_deg),
        ("authors.metres_per_px", p.metres_per_px),
        ("authors.field_px", p.field_px[0]),
        ("authors.field_px", p.field_px[1]),
    ] {
        positive(name, v)?;
    }
    for (name, v) in [
        ("authors.target.finish_margin_px", p.target.finish_margin_px),
        ("authors.obstacle.radius_px", p.obstacle.radius_px),
        ("authors.push.translation_px", p.push.translation_px),
        (
            "authors.collision.obstacle_distance_px",
            p.collision.obstacle_distance_px,
        ),
        (
            "authors.collision.wall_distance_px",
            p.collision.wall_distance_px,
        ),
    ] {
        non_negative(name, v)?;
    }
    let walls = p
        .walls_px
        .values()
        .flatten()
        .map(|&v| ("authors.walls_px", v));
    for (name, v) in [
        ("authors.box.start_x_px", p.box_.start_x_px),
        ("authors.box.start_y_px", p.box_.start_y_px),
        ("authors.box.start_heading_deg", p.box_.start_heading_deg),
        ("authors.obstacle.centre_x_px", p.obstacle.centre_x_px),
        ("authors.obstacle.centre_y_px", p.obstacle.centre_y_px),
        ("authors.target.x_px", p.target.x_px),
        ("authors.target.y_px", p.target.y_px),
        ("authors.reward.w_goal", p.reward.w_goal),
        ("authors.reward.w_collision", p.reward.w_collision),
        ("authors.reward.w_rotation", p.reward.w_rotation),
        ("authors.reward.w_distance", p.reward.w_distance),
        ("authors.reward.goal", p.reward.goal),
        ("authors.reward.collision", p.reward.collision),
        ("authors.reward.rotation_offset", p.reward.rotation_offset),
        (
            "authors.reward.distance_coefficient",
            p.reward.distance_coefficient,
        ),
    ]
    .into_iter()
    .chain(walls)
    {
        finite(name, v)?;
    }
    Ok(())
}

/// The heading grid: unit rotations per full turn, and the start heading in units on it.
/// Errors when the unit does not divide 360 or the start heading is off the grid.
fn heading_grid(p: &AuthorsParams) -> Result<(u32, u32), WorldError> {
    let unit = p.push.unit_rotation_deg;
    let units_per_turn = whole_multiple(360.0, unit)
        .filter(|n| (1..=360_000).contains(n))
        .ok_or(WorldError::UnitRotationNotDivisor(unit))? as u32;
    let start = p.box_.start_heading_deg;
    let start_units = whole_multiple(start, unit).ok_or(WorldError::StartHeadingNotMultiple {
        heading_deg: start,
        unit_deg: unit,
    })?;
    let start_units = start_units.rem_euclid(i64::from(units_per_turn)) as u32;
    Ok((units_per_turn, start_units))
}

impl AuthorsWorld {
    /// A world for a team of `team_size` agents. Errors on unusable
    /// parameters: non-finite or non-positive sizes and distances, a unit
    /// rotation that does not divide 360, a start heading off its grid, no
    /// steps, or a team of 0 or more than [`crate::world::MAX_TEAM_SIZE`].
    pub fn new(params: AuthorsParams, team_size: usize) -> Result<AuthorsWorld, WorldError> {
        check_params(&params, team_size)?;
        let (units_per_turn, start_units) = heading_grid(&params)?;
        let p = &params;
        let checkpoints = checkpoint_offsets(
            p.box_.depth_px,
            p.box_.width_px,
            p.collision.points_per_long_face,
            p.collision.points_per_short_face,
        );
        let wall_points = match p.wall_points {
            WallPointRule::PerWall => p
                .walls_px
                .values()
                .flat_map(|&w| wall_points(w, p.wall_point_spacing_px))
                .collect(),
            WallPointRule::Chained => chained_wall_points(&chain(p)?, p.wall_point_spacing_px),
        };
        let square = |v: f64| v * v;
        let checkpoint_reach = checkpoints
            .iter()
            .map(|o| (o[0] * o[0] + o[1] * o[1]).sqrt())
            .fold(0.0, f64::max);
        let mut world = AuthorsWorld {
            checkpoint_reach,
            field_checkpoints: Vec::with_capacity(checkpoints.len()),
            team_size,
            rotations: HeadingTable::new(units_per_turn),
            units_per_turn,
            start_units,
            checkpoints,
            wall_points,
            wall_segments: p.walls_px.values().copied().collect(),
            obstacle: [p.obstacle.centre_x_px, p.obstacle.centre_y_px],
            target: [p.target.x_px, p.target.y_px],
            sensing_range2: square(p.sensing_range_px),
            obstacle_distance2: square(p.collision.obstacle_distance_px),
            wall_distance2: square(p.collision.wall_distance_px),
            centre: [p.box_.start_x_px, p.box_.start_y_px],
            heading_units: start_units,
            step_index: 0,
            started: false,
            done: false,
            target_distance: 0.0,
            params,
        };
        world.check_start()?;
        Ok(world)
    }

    /// A start already in collision or at the goal would end every episode before anyone
    /// pushed: both are refused.
    fn check_start(&mut self) -> Result<(), WorldError> {
        let (at_goal, collides) = self.goal_and_collision();
        let m = self.params.metres_per_px;
        if collides {
            return Err(WorldError::StartPoseCollides {
                x_m: self.centre[0] * m,
                y_m: self.centre[1] * m,
                heading_deg: self.heading_deg(),
            });
        }
        if at_goal {
            return Err(WorldError::StartsAtFinish {
                start_x_m: self.centre[0] * m,
                finish_x_m: (self.target[0] + self.params.target.finish_margin_px) * m,
            });
        }
        Ok(())
    }

    /// Starts an episode from the fixed start and returns its state.
    pub fn reset(&mut self) -> [f64; STATE_LEN] {
        self.centre = [self.params.box_.start_x_px, self.params.box_.start_y_px];
        self.heading_units = self.start_units;
        self.step_index = 0;
        self.started = true;
        self.done = false;
        self.target_distance = self.distance_to_target();
        self.state()
    }

    /// One step: every agent's region (`0..6`, or [`NO_PUSH`]) pushes, the
    /// box moves and turns, then the goal and collisions are checked at the
    /// new pose. An action above [`NO_PUSH`] counts as no push.
    pub fn step(&mut self, actions: &[u8]) -> Result<AuthorsStep, StepError> {
        if !self.started {
            return Err(StepError::NotStarted);
        }
        if self.done {
            return Err(StepError::EpisodeDone);
        }
        if actions.len() != self.team_size {
            return Err(StepError::WrongTeamSize {
                expected: self.team_size,
                got: actions.len(),
            });
        }
        let mut sum = [0i32; 3];
        for &a in actions {
            if let Some(push) = PUSH_UNITS.get(usize::from(a)) {
                for (s, p) in sum.iter_mut().zip(push) {
                    *s += p;
                }
            }
        }
        let [along, side, turn] = sum;
        let heading = self.rotations.get(self.heading_units);
        let (c, s) = (heading.re, heading.im);
        let t = self.params.push.translation_px;
        let (a, b) = (t * f64::from(along), t * f64::from(side));
        // The heading's left-hand normal is (-s, c): the authors' heading
        // rotated by +90 deg.
        self.centre = [
            self.centre[0] + (a * c + b * -s),
            self.centre[1] + (a * s + b * c),
        ];
        self.heading_units = (i64::from(self.heading_units) + i64::from(turn))
            .rem_euclid(i64::from(self.units_per_turn)) as u32;
        self.step_index += 1;

        let (success, collided) = self.goal_and_collision();
        let r = &self.params.reward;
        let goal = if success { r.goal } else { 0.0 };
        let collision = if collided { r.collision } else { 0.0 };
        let turn_units = turn.rem_euclid(self.units_per_turn as i32) as u32;
        let rotation = self.rotations.get(turn_units).re - r.rotation_offset;
        let distance_now = self.distance_to_target();
        let distance = (self.target_distance - distance_now) * r.distance_coefficient;
        self.target_distance = distance_now;
        let total = r.w_goal * goal
            + r.w_collision * collision
            + r.w_rotation * rotation
            + r.w_distance * distance;

        let terminal = success || collided;
        self.done = terminal || self.step_index >= self.params.max_steps;
        Ok(AuthorsStep {
            state: self.state(),
            reward: AuthorsStepReward {
                total,
                goal,
                collision,
                rotation,
                distance,
            },
            done: self.done,
            terminal,
            success,
            collided,
            rotation_units: turn,
            translation_units: [along, side],
            pose: self.pose(),
            step_index: self.step_index,
        })
    }

    /// The box's pose now.
    pub fn pose(&self) -> AuthorsPose {
        AuthorsPose {
            x_px: self.centre[0],
            y_px: self.centre[1],
            heading_units: self.heading_units,
        }
    }

    /// The heading in degrees, in [0, 360).
    pub fn heading_deg(&self) -> f64 {
        f64::from(self.heading_units) * self.params.push.unit_rotation_deg
    }

    /// The checkpoints in the field, in [`checkpoint_offsets`]' order.
    pub fn checkpoints(&self) -> Vec<[f64; 2]> {
        self.checkpoints.iter().map(|&o| self.to_field(o)).collect()
    }

    /// Every wall's collision points.
    pub fn wall_points(&self) -> &[[f64; 2]] {
        &self.wall_points
    }

    /// The parameters.
    pub fn params(&self) -> &AuthorsParams {
        &self.params
    }

    /// The team size.
    pub fn team_size(&self) -> usize {
        self.team_size
    }

    /// Unit rotations in a full turn.
    pub fn units_per_turn(&self) -> u32 {
        self.units_per_turn
    }

    /// Steps taken in the current episode.
    pub fn step_index(&self) -> u32 {
        self.step_index
    }

    /// Whether no episode is running: before the first reset, or after the
    /// current one ended.
    pub fn is_running(&self) -> bool {
        self.started && !self.done
    }

    /// Whether the current episode is over.
    pub fn is_done(&self) -> bool {
        self.done
    }

    /// The state now: the eight sectors and the target's bearing.
    pub fn state(&self) -> [f64; STATE_LEN] {
        let mut state = [0.0; STATE_LEN];
        let mut mark = |p: [f64; 2]| {
            let d = [p[0] - self.centre[0], p[1] - self.centre[1]];
            if d[0] * d[0] + d[1] * d[1] < self.sensing_range2 {
                let [lx, ly] = self.to_box(d);
                state[sector(lx, ly)] = 1.0;
            }
        };
        mark(self.obstacle);
        for &p in &self.wall_points {
            mark(p);
        }
        let [lx, ly] = self.to_box([
            self.target[0] - self.centre[0],
            self.target[1] - self.centre[1],
        ]);
        let mut angle = libm::atan2(ly, lx).to_degrees();
        if angle < 0.0 {
            angle += 360.0;
        }
        if angle >= 360.0 {
            angle = 0.0;
        }
        state[8] = (angle - 180.0) / 180.0;
        state
    }

    fn to_box(&self, d: [f64; 2]) -> [f64; 2] {
        let r = self.rotations.get(self.heading_units);
        let (c, s) = (r.re, r.im);
        [d[0] * c + d[1] * s, -d[0] * s + d[1] * c]
    }

    fn to_field(&self, o: [f64; 2]) -> [f64; 2] {
        let r = self.rotations.get(self.heading_units);
        let (c, s) = (r.re, r.im);
        [
            self.centre[0] + (o[0] * c - o[1] * s),
            self.centre[1] + (o[0] * s + o[1] * c),
        ]
    }

    fn distance_to_target(&self) -> f64 {
        let (dx, dy) = (
            self.centre[0] - self.target[0],
            self.centre[1] - self.target[1],
        );
        (dx * dx + dy * dy).sqrt()
    }

    /// Goal first, then collision, at the current pose; both can hold.
    fn goal_and_collision(&mut self) -> (bool, bool) {
        if self.params.collision.rule == CollisionRule::Exact {
            return self.goal_and_exact_collision();
        }
        let finish = self.target[0] + self.params.target.finish_margin_px;
        let near = |p: [f64; 2], q: [f64; 2], r2: f64| {
            let (dx, dy) = (p[0] - q[0], p[1] - q[1]);
            dx * dx + dy * dy < r2
        };
        // No checkpoint is farther from the centre than `reach`, so a wall
        // point beyond reach + wall distance cannot collide: testing those
        // first skips nearly all of the 24 x ~170 pairs.
        let reach = self.checkpoint_reach + self.params.collision.wall_distance_px;
        let reach2 = reach * reach;
        let mut success = false;
        let mut collided = false;
        let mut field = std::mem::take(&mut self.field_checkpoints);
        field.clear();
        field.extend(self.checkpoints.iter().map(|&o| self.to_field(o)));
        for &p in &field {
            success |= p[0] > finish;
            collided |= near(p, self.obstacle, self.obstacle_distance2);
        }
        if !collided {
            'walls: for &w in &self.wall_points {
                if near(w, self.centre, reach2) {
                    for &p in &field {
                        if near(p, w, self.wall_distance2) {
                            collided = true;
                            break 'walls;
                        }
                    }
                }
            }
        }
        self.field_checkpoints = field;
        (success, collided)
    }

    /// The goal by checkpoints (the corners are checkpoints, so this is
    /// also the rectangle's), the collision by [`CollisionRule::Exact`].
    fn goal_and_exact_collision(&self) -> (bool, bool) {
        let finish = self.target[0] + self.params.target.finish_margin_px;
        let success = self
            .checkpoints
            .iter()
            .any(|&o| self.to_field(o)[0] > finish);
        let half = [
            0.5 * self.params.box_.depth_px,
            0.5 * self.params.box_.width_px,
        ];
        let local = |p: [f64; 2]| self.to_box([p[0] - self.centre[0], p[1] - self.centre[1]]);
        let c = local(self.obstacle);
        let radius = self.params.obstacle.radius_px;
        let hits_obstacle = aabb_hits_disc(
            Vector2::new(-half[0], -half[1]),
            Vector2::new(half[0], half[1]),
            Vector2::new(c[0], c[1]),
            radius * radius,
        );
        let hits_wall = self
            .wall_segments
            .iter()
            .any(|w| segment_meets_rectangle(local([w[0], w[1]]), local([w[2], w[3]]), half));
        (success, hits_obstacle || hits_wall)
    }
}

#[cfg(test)]
mod tests;
