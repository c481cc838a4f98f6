//! The world's parameters, as they appear under `box_world: ros__parameters:`
//! in a task config. Every number is a reconstruction unless its doc says it
//! comes from the paper.

use serde::{Deserialize, Serialize};

/// Everything the box world needs to know about one task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldParams {
    /// The corridor the box is pushed along.
    pub field: FieldParams,
    /// The disc obstacle in the middle of the corridor.
    pub obstacle: ObstacleParams,
    /// The box's size and starting pose.
    #[serde(rename = "box")]
    pub box_: BoxParams,
    /// Where the box has to go.
    pub goal: GoalParams,
    /// What one agent's push does.
    pub push: PushParams,
    /// The 8 obstacle-sensing segments around the box.
    pub sensing: SensingParams,
    /// Episode length.
    pub episode: EpisodeParams,
    /// Weights of the four reward terms (paper: R = w1 R_dis + w2 R_rot + w3 R_col + w4 R_goal).
    pub reward: RewardParams,
    /// How the box_world node waits for the team over DDS (not used by the world itself).
    pub lockstep: LockstepParams,
}

/// The field: a corridor with walls along y = 0 and y = height_m, closed at
/// x = 0 and x = width_m.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FieldParams {
    /// Length of the corridor along x, metres.
    pub width_m: f64,
    /// Distance between the two side walls, metres.
    pub height_m: f64,
}

/// The disc obstacle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstacleParams {
    /// Centre x, metres.
    pub centre_x_m: f64,
    /// Centre y, metres.
    pub centre_y_m: f64,
    /// Radius, metres.
    pub radius_m: f64,
}

/// The rectangular box. In the box frame, x is across the short side
/// (the long faces, regions R1-R4, are at x = +/- width_m / 2) and y runs
/// along the long side (the short faces, R5 and R6, are at y = +/- length_m / 2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxParams {
    /// Extent along the box's own x axis (the short side), metres.
    pub width_m: f64,
    /// Extent along the box's own y axis (the long side), metres.
    pub length_m: f64,
    /// Starting centre x, metres.
    pub start_x_m: f64,
    /// Starting centre y, metres.
    pub start_y_m: f64,
    /// Starting heading: angle from world x to box x, degrees, counter-clockwise.
    /// Must be a multiple of `push.unit_rotation_deg`.
    pub start_heading_deg: f64,
}

/// The goal: a point marked '+' and the finish line the box centre must cross.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GoalParams {
    /// Goal point x, metres (the distance reward pulls towards it).
    pub x_m: f64,
    /// Goal point y, metres.
    pub y_m: f64,
    /// The episode succeeds when the box centre reaches x >= finish_x_m.
    pub finish_x_m: f64,
}

/// What a single agent's push does to the box.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PushParams {
    /// Rotation of one unit push, degrees (paper: 5 for strong agents, 2.5 for weak).
    /// Must divide 360.
    pub unit_rotation_deg: f64,
    /// Translation of one unit push along the box axis, metres.
    pub translation_m: f64,
    /// How many ring steps an agent may move per time step towards the region
    /// it chose (ring R1-R5-R4-R3-R6-R2-R1). 3 reaches any region at once;
    /// 1 is the paper's "one step per neighbouring region" read literally.
    pub ring_moves_per_step: u32,
}

/// The 8 sensing segments.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensingParams {
    /// How far each segment reaches out from the box faces, metres.
    pub range_m: f64,
}

/// Episode length.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EpisodeParams {
    /// The episode ends unsuccessfully after this many steps.
    pub max_steps: u32,
}

/// Reward weights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RewardParams {
    /// w1: weight of the distance term (metres of progress towards the goal point).
    pub w_distance: f64,
    /// w2: weight of the rotation term (progress of the long side towards the corridor axis).
    pub w_rotation: f64,
    /// w3: weight of the collision term (-1 when a move is rejected for a collision).
    pub w_collision: f64,
    /// w4: weight of the goal term (+1 when the finish line is reached).
    pub w_goal: f64,
}

/// The box_world node's lockstep over DDS (docs/lockstep.md): how long it waits for the
/// team. The in-process trainer and evaluator never wait, so they ignore it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LockstepParams {
    /// How long the world waits for a step's choices before counting the missing agents
    /// as not pushing, milliseconds.
    pub choice_timeout_ms: u32,
    /// How long the world waits, before its first step, for every agent of the team to be
    /// discovered on DDS; after it, the world starts with whoever is there, seconds.
    pub startup_timeout_s: f64,
}
