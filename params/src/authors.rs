//! The authors' own environment's parameters (`box_world: ros__parameters: authors:`),
//! pixels with y pointing down; every default is the authors' number, with the file of
//! their public code it comes from (`jihao2021/box-pushing`, `old_code/`). The world
//! crate's `authors` module runs them.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

/// The authors' environment, as it appears under `box_world:
/// ros__parameters: authors:` in a task config. Pixels, y pointing down;
/// every default is the authors' number.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AuthorsParams {
    /// The box and where it starts.
    #[serde(rename = "box")]
    pub box_: AuthorsBox,
    /// The disc obstacle.
    pub obstacle: AuthorsObstacle,
    /// The target and the finish rule.
    pub target: AuthorsTarget,
    /// Field extent `[width, height]`, pixels (authors: 600 x 480); only
    /// pictures use it, the walls bound the box.
    pub field_px: [f64; 2],
    /// Wall segments by name, each `[x0, y0, x1, y1]` in pixels. Named so
    /// each is one ROS 2 parameter (`authors.walls_px.room_left`).
    pub walls_px: BTreeMap<String, [f64; 4]>,
    /// Spacing of the collision points along each wall's longer axis, pixels.
    pub wall_point_spacing_px: f64,
    /// How the walls become collision points: `chained` (the authors' list,
    /// the default) or `per_wall` (each wall on its own). A config without
    /// the key reads `per_wall`, the rule of every config written before
    /// the key existed, and a `per_wall` config is written without it, so
    /// old configs and run folders keep their meaning.
    #[serde(
        default = "WallPointRule::when_absent",
        skip_serializing_if = "WallPointRule::is_per_wall"
    )]
    pub wall_points: WallPointRule,
    /// The walls in the order of the authors' chained list (`room_top`
    /// first); only `wall_points: chained` reads it. Left out of written
    /// configs at its default.
    #[serde(
        default = "default_wall_chain",
        skip_serializing_if = "is_default_wall_chain"
    )]
    pub wall_chain: Vec<String>,
    /// What one push does.
    pub push: AuthorsPush,
    /// Checkpoints on the box's edges and the collision distances.
    pub collision: AuthorsCollision,
    /// Reach of the sector state, pixels from the box centre.
    pub sensing_range_px: f64,
    /// The reward's terms and weights.
    pub reward: AuthorsReward,
    /// Steps before an episode is cut off (not a terminal transition).
    pub max_steps: u32,
    /// Ours, not the authors': metres per pixel when poses, action maps and
    /// learning regions are reported (0.01: the 600 x 480 px field is
    /// 6 x 4.8 m). The world itself runs in pixels.
    #[serde(default = "default_metres_per_px")]
    pub metres_per_px: f64,
}

fn default_metres_per_px() -> f64 {
    0.01
}

/// The authors' walls in the order `setup_background.py` lists them.
pub const AUTHORS_WALL_CHAIN: [&str; 7] = [
    "room_top",
    "room_bottom",
    "room_left",
    "funnel_top",
    "funnel_bottom",
    "corridor_top",
    "corridor_bottom",
];

fn default_wall_chain() -> Vec<String> {
    AUTHORS_WALL_CHAIN.iter().map(|&w| w.to_owned()).collect()
}

fn is_default_wall_chain(chain: &[String]) -> bool {
    chain.iter().map(String::as_str).eq(AUTHORS_WALL_CHAIN)
}

/// Where a wall's collision points lie.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WallPointRule {
    /// Ours (the default until commit d5d611a): each wall on its own, a
    /// point every `wall_point_spacing_px` along its longer axis from its
    /// first end, on the exact line.
    PerWall,
    /// The authors' (`setup_background.py`): each wall rasterised to one
    /// whole-pixel point per pixel of its longer axis (the other coordinate
    /// cut down to a whole pixel), in ascending order; a point already on
    /// an earlier wall of `wall_chain` is not repeated; the walls' points
    /// are chained in `wall_chain` order and every `wall_point_spacing_px`-th
    /// point of the chain is kept, so the phase carries from wall to wall.
    Chained,
}

impl WallPointRule {
    /// The rule of a config that has no `wall_points` key: `per_wall`.
    pub fn when_absent() -> WallPointRule {
        WallPointRule::PerWall
    }

    /// Whether this is `per_wall`, which written configs leave out.
    pub fn is_per_wall(&self) -> bool {
        *self == WallPointRule::PerWall
    }
}

/// The box: a rectangle `depth_px` along its heading and `width_px` across.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AuthorsBox {
    /// Extent along the heading, pixels (authors: 60).
    pub depth_px: f64,
    /// Extent across the heading, pixels (authors: 150).
    pub width_px: f64,
    /// Start centre x, pixels (authors: 120).
    pub start_x_px: f64,
    /// Start centre y, pixels (authors: 240).
    pub start_y_px: f64,
    /// Start heading, degrees from +x towards +y (authors: 0).
    pub start_heading_deg: f64,
}

/// The disc obstacle. Under the authors' checkpoint rule only its centre
/// matters (the collision distance is
/// [`AuthorsCollision::obstacle_distance_px`]); the exact rule uses its radius.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AuthorsObstacle {
    /// Centre x, pixels (authors: 270).
    pub centre_x_px: f64,
    /// Centre y, pixels (authors: 240).
    pub centre_y_px: f64,
    /// Radius, pixels (authors: 15): drawn, and the disc of the exact rule.
    pub radius_px: f64,
}

/// The target: the distance reward pulls the box centre towards it, and a
/// checkpoint beyond `x_px + finish_margin_px` is success.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AuthorsTarget {
    /// Centre x, pixels (authors: 450).
    pub x_px: f64,
    /// Centre y, pixels (authors: 240).
    pub y_px: f64,
    /// How far beyond the target's x a checkpoint must be (authors: 15).
    pub finish_margin_px: f64,
}

/// One push.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AuthorsPush {
    /// Box travel per push, pixels (authors: 5).
    pub translation_px: f64,
    /// Box rotation per corner push, degrees (authors: 5; the paper's weak
    /// agents: 2.5). Must divide 360.
    pub unit_rotation_deg: f64,
}

/// Which test decides that the box collided (either way the collision ends
/// the episode and the move stays).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CollisionRule {
    /// The authors': a checkpoint within `obstacle_distance_px` of the
    /// obstacle's centre or within `wall_distance_px` of a wall point.
    #[default]
    Checkpoints,
    /// Ours, exact: the box's rectangle touches or overlaps the obstacle's
    /// disc (`obstacle.radius_px`; the reconstruction's test) or a wall segment. No gaps between
    /// checkpoints or wall points; the two distances are not read.
    Exact,
}

/// The checkpoints and when they collide.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AuthorsCollision {
    /// The collision test: `checkpoints` (the authors', the default) or `exact`.
    #[serde(default)]
    pub rule: CollisionRule,
    /// Checkpoints on each face across the heading, ends included (authors: 9).
    pub points_per_long_face: u32,
    /// Checkpoints on each face along the heading, ends excluded (authors: 3).
    pub points_per_short_face: u32,
    /// A checkpoint closer than this to the obstacle's centre collides (authors: 15).
    pub obstacle_distance_px: f64,
    /// A checkpoint closer than this to a wall point collides (authors: 5).
    pub wall_distance_px: f64,
}

/// `R = w_goal goal + w_collision collision + w_rotation rotation + w_distance distance`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AuthorsReward {
    /// Weight of the goal term (authors: 0.6).
    pub w_goal: f64,
    /// Weight of the collision term (authors: 0.1).
    pub w_collision: f64,
    /// Weight of the rotation term (authors: 0.1).
    pub w_rotation: f64,
    /// Weight of the distance term (authors: 0.2).
    pub w_distance: f64,
    /// The goal term on reaching the goal (authors: 900).
    pub goal: f64,
    /// The collision term on a collision (authors: -900).
    pub collision: f64,
    /// The rotation term is `cos(step rotation) - rotation_offset` (authors: 0.98).
    pub rotation_offset: f64,
    /// The distance term is the decrease of the distance to the target x
    /// this (authors: 2.5 in `env/constant.py`, 1 in `old_code/constant.py`;
    /// 2.5 is the one that gives their brute-force series 1, docs/task-model.md).
    pub distance_coefficient: f64,
}

impl Default for AuthorsParams {
    /// The authors' numbers (`old_code/constant.py`, `pygame_env.py`,
    /// `Box.py`, `setup_background.py`; the distance coefficient from
    /// `env/constant.py`): the strong agents' task.
    fn default() -> AuthorsParams {
        AuthorsParams {
            box_: AuthorsBox {
                depth_px: 60.0,
                width_px: 150.0,
                start_x_px: 120.0,
                start_y_px: 240.0,
                start_heading_deg: 0.0,
            },
            obstacle: AuthorsObstacle {
                centre_x_px: 270.0,
                centre_y_px: 240.0,
                radius_px: 15.0,
            },
            target: AuthorsTarget {
                x_px: 450.0,
                y_px: 240.0,
                finish_margin_px: 15.0,
            },
            field_px: [600.0, 480.0],
            walls_px: [
                ("room_left", [20.0, 24.0, 20.0, 456.0]),
                ("room_top", [20.0, 24.0, 300.0, 24.0]),
                ("room_bottom", [20.0, 456.0, 300.0, 456.0]),
                ("funnel_top", [300.0, 24.0, 450.0, 120.0]),
                ("funnel_bottom", [300.0, 456.0, 450.0, 360.0]),
                ("corridor_top", [450.0, 120.0, 600.0, 120.0]),
                ("corridor_bottom", [450.0, 360.0, 600.0, 360.0]),
            ]
            .into_iter()
            .map(|(name, wall)| (name.to_owned(), wall))
            .collect(),
            wall_point_spacing_px: 10.0,
            wall_points: WallPointRule::Chained,
            wall_chain: default_wall_chain(),
            push: AuthorsPush {
                translation_px: 5.0,
                unit_rotation_deg: 5.0,
            },
            collision: AuthorsCollision {
                points_per_long_face: 9,
                points_per_short_face: 3,
                rule: CollisionRule::Checkpoints,
                obstacle_distance_px: 15.0,
                wall_distance_px: 5.0,
            },
            sensing_range_px: 150.0,
            reward: AuthorsReward {
                w_goal: 0.6,
                w_collision: 0.1,
                w_rotation: 0.1,
                w_distance: 0.2,
                goal: 900.0,
                collision: -900.0,
                rotation_offset: 0.98,
                distance_coefficient: 2.5,
            },
            max_steps: 500,
            metres_per_px: default_metres_per_px(),
        }
    }
}
