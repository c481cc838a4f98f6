//! Errors: parameters the world cannot work with, and misuse of a world.

use thiserror::Error;

/// Why [`crate::BoxWorld::new`] refused its parameters.
///
/// The config crate validates parameters for the user; these are the cases
/// in which the world itself could not run, so it refuses rather than panic
/// or produce meaningless episodes.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum WorldError {
    /// A number that must be finite (and, where stated, positive or
    /// non-negative) is not.
    #[error("{name} = {value} is invalid: it must be {requirement}")]
    InvalidNumber {
        /// Parameter path, e.g. `box.width_m`.
        name: &'static str,
        /// The value given.
        value: f64,
        /// What it must be.
        requirement: &'static str,
    },
    /// `push.unit_rotation_deg` does not divide 360 into a whole number of units.
    #[error("push.unit_rotation_deg = {0} does not divide 360 deg into a whole number of units")]
    UnitRotationNotDivisor(f64),
    /// `box.start_heading_deg` is not a whole number of rotation units.
    #[error("box.start_heading_deg = {heading_deg} is not a multiple of push.unit_rotation_deg = {unit_deg}")]
    StartHeadingNotMultiple {
        /// The start heading given.
        heading_deg: f64,
        /// The unit rotation given.
        unit_deg: f64,
    },
    /// The team has no agents.
    #[error("team size must be at least 1")]
    EmptyTeam,
    /// The team is larger than [`crate::MAX_TEAM_SIZE`].
    #[error("team size {0} exceeds the supported maximum {max}", max = crate::MAX_TEAM_SIZE)]
    TeamTooLarge(usize),
    /// `push.ring_moves_per_step` is 0: agents could never leave their
    /// initial regions, so their actions would do nothing.
    #[error("push.ring_moves_per_step must be at least 1")]
    NoRingMoves,
    /// `authors.wall_points: chained` cannot chain the walls: `wall_chain`
    /// does not name every wall of `walls_px` exactly once, or the spacing
    /// is not a whole number of pixels.
    #[error("authors.wall_chain: {0}")]
    WallChain(String),
    /// `episode.max_steps` is 0.
    #[error("episode.max_steps must be at least 1")]
    NoSteps,
    /// The box's start pose already touches the obstacle or a wall.
    #[error(
        "the box's start pose ({x_m}, {y_m}, {heading_deg} deg) touches the obstacle or a wall"
    )]
    StartPoseCollides {
        /// Start centre x, metres.
        x_m: f64,
        /// Start centre y, metres.
        y_m: f64,
        /// Start heading, degrees.
        heading_deg: f64,
    },
    /// The box starts on or beyond the finish line, so every episode would
    /// succeed before anyone pushes.
    #[error("the box starts at x = {start_x_m}, on or beyond the finish line x = {finish_x_m}")]
    StartsAtFinish {
        /// Start centre x, metres.
        start_x_m: f64,
        /// Finish line x, metres.
        finish_x_m: f64,
    },
}

/// Why a [`crate::BoxWorld`] refused a `step` or `reset_with_regions` call.
/// The world is left unchanged.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
pub enum StepError {
    /// `step` was called before the first `reset`.
    #[error("no episode has started: call reset first")]
    NotStarted,
    /// `step` was called after the episode ended (success or step limit).
    #[error("the episode is over: call reset to start the next one")]
    EpisodeDone,
    /// The slice did not hold one region per agent.
    #[error("expected one region per agent ({expected}), got {got}")]
    WrongTeamSize {
        /// The world's team size.
        expected: usize,
        /// The slice length given.
        got: usize,
    },
}
