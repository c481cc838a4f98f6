//! The world's parameters, as they appear under `box_world: ros__parameters:`
//! in a task config. Every number is a reconstruction unless its doc says it
//! comes from the paper.

use serde::{Deserialize, Serialize};

use crate::authors::AuthorsParams;

/// Which world a task runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WorldModel {
    /// Our reconstruction from the paper's text (the world crate's `world`): metres, a
    /// corridor with a disc, rejected colliding moves, agents walking the ring.
    #[default]
    Reconstruction,
    /// The authors' own environment ([`crate::authors`]; the world crate's `authors` runs it), restated from their
    /// public code: pixels, a room, a funnel and a corridor, collisions that
    /// end the episode.
    Authors,
}

/// Everything the box world needs to know about one task.
///
/// `model` picks the world. The reconstruction reads `field` .. `reward`;
/// the authors' world reads `authors`. A config names only the sections of
/// its model (the config crate refuses the others), and a saved config
/// writes only those, so the sections not read never pose as settings.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WorldParams {
    /// Which world: `reconstruction` (when absent) or `authors`.
    pub model: WorldModel,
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
    /// The authors' world, read when `model` is `authors`.
    pub authors: AuthorsParams,
    /// How the box_world node waits for the team over DDS (not used by the world itself).
    pub lockstep: LockstepParams,
}

/// The reconstruction's sections within [`WorldParams`], in file order.
pub const RECONSTRUCTION_SECTIONS: [&str; 8] = [
    "field", "obstacle", "box", "goal", "push", "sensing", "episode", "reward",
];

/// The authors' world's section within [`WorldParams`].
pub const AUTHORS_SECTION: &str = "authors";

impl Serialize for WorldParams {
    /// Writes `model`, the sections its world reads, then `lockstep`.
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeStruct;
        let mut out = serializer.serialize_struct("WorldParams", 11)?;
        out.serialize_field("model", &self.model)?;
        match self.model {
            WorldModel::Reconstruction => {
                out.serialize_field("field", &self.field)?;
                out.serialize_field("obstacle", &self.obstacle)?;
                out.serialize_field("box", &self.box_)?;
                out.serialize_field("goal", &self.goal)?;
                out.serialize_field("push", &self.push)?;
                out.serialize_field("sensing", &self.sensing)?;
                out.serialize_field("episode", &self.episode)?;
                out.serialize_field("reward", &self.reward)?;
            }
            WorldModel::Authors => out.serialize_field(AUTHORS_SECTION, &self.authors)?,
        }
        out.serialize_field("lockstep", &self.lockstep)?;
        out.end()
    }
}

impl Default for WorldParams {
    /// The reconstruction's strong task (`config/reconstruction.yaml`), with
    /// the authors' numbers in `authors`.
    fn default() -> WorldParams {
        WorldParams {
            model: WorldModel::Reconstruction,
            field: FieldParams {
                width_m: 24.0,
                height_m: 10.0,
            },
            obstacle: ObstacleParams {
                centre_x_m: 12.0,
                centre_y_m: 5.0,
                radius_m: 2.0,
            },
            box_: BoxParams {
                width_m: 1.0,
                length_m: 4.0,
                start_x_m: 4.0,
                start_y_m: 5.0,
                start_heading_deg: 0.0,
            },
            goal: GoalParams {
                x_m: 21.0,
                y_m: 5.0,
                finish_x_m: 21.0,
            },
            push: PushParams {
                unit_rotation_deg: 5.0,
                translation_m: 0.25,
                ring_moves_per_step: 3,
            },
            sensing: SensingParams { range_m: 1.0 },
            episode: EpisodeParams { max_steps: 150 },
            reward: RewardParams {
                w_distance: 1.0,
                w_rotation: 1.0,
                w_collision: 1.0,
                w_goal: 10.0,
            },
            authors: AuthorsParams::default(),
            lockstep: LockstepParams {
                choice_timeout_ms: 1000,
                startup_timeout_s: 30.0,
            },
        }
    }
}

impl WorldParams {
    /// Degrees of one unit push rotation in the world in use.
    pub fn unit_rotation_deg(&self) -> f64 {
        match self.model {
            WorldModel::Reconstruction => self.push.unit_rotation_deg,
            WorldModel::Authors => self.authors.push.unit_rotation_deg,
        }
    }

    /// The step limit of an episode in the world in use.
    pub fn max_steps(&self) -> u32 {
        match self.model {
            WorldModel::Reconstruction => self.episode.max_steps,
            WorldModel::Authors => self.authors.max_steps,
        }
    }

    /// The field extent `(width, height)` in metres.
    pub fn field_size_m(&self) -> (f64, f64) {
        match self.model {
            WorldModel::Reconstruction => (self.field.width_m, self.field.height_m),
            WorldModel::Authors => {
                let m = self.authors.metres_per_px;
                (self.authors.field_px[0] * m, self.authors.field_px[1] * m)
            }
        }
    }

    /// Whether each episode starts from initial regions drawn at random (the
    /// reconstruction) or from one fixed start (the authors' world), where a
    /// greedy team's every run is the same run.
    pub fn random_starts(&self) -> bool {
        self.model == WorldModel::Reconstruction
    }

    /// The box's extents in its own frame, metres: along its x axis (the short side,
    /// the heading's axis) and along its y axis (the long side).
    pub fn box_size_m(&self) -> (f64, f64) {
        match self.model {
            WorldModel::Reconstruction => (self.box_.width_m, self.box_.length_m),
            WorldModel::Authors => {
                let m = self.authors.metres_per_px;
                (
                    self.authors.box_.depth_px * m,
                    self.authors.box_.width_px * m,
                )
            }
        }
    }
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
