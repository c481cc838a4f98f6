//! The box-pushing world of Ji & Jin (2024): a rectangular box pushed along
//! a walled corridor past a disc obstacle by a team of agents, each pushing
//! from one of six regions around the box.
//!
//! This crate is the task model and nothing else: regions and the ring
//! agents walk to change region ([`region`]), the summed push and the
//! collision-checked move ([`world`]), exact rectangle/disc/wall tests
//! ([`geometry`]), the shared state s1..s9 ([`sensing`]) and the team reward
//! ([`reward`]). [`params`] holds its parameters as they appear in a task
//! config.
//!
//! What the task model must not do: it never talks to ROS, reads or writes
//! files, reads the clock or the environment, or draws randomness from
//! anywhere but the seed it is given. Loading and validating configs belongs
//! to the config crate, learning to the agent node, and analysis and plotting
//! to the analyst; they all drive this crate through [`BoxWorld`]. Given the
//! same parameters, team size, seed and actions it produces bit-identical
//! episodes, and [`BoxWorld::step`] does not allocate.
//!
//! The one exception is the box_world ROS 2 node, `node`, built only with the `ros`
//! feature (the crate's one dependency on DDS and tokio), which runs the
//! same [`BoxWorld`] in lockstep with the agents over DDS; [`stepper`] is its
//! body (episodes, steps, resets, parameter changes, what to publish) and
//! [`lockstep`] its protocol (which choices count), both kept free of DDS so
//! they are unit-tested on their own, as [`markers`] is what it shows RViz and
//! Foxglove.
//!
//! Which numbers come from the paper and which are reconstructions is
//! documented on each item (and in the project's `docs/`).

pub mod authors;
pub mod error;
pub mod geometry;
pub mod lockstep;
pub mod markers;
#[cfg(feature = "ros")]
pub mod node;
pub mod params;
pub mod region;
pub mod reward;
pub mod sensing;
pub mod stepper;
pub mod task;
pub mod world;

#[cfg(test)]
pub(crate) mod test_support;

pub use error::{StepError, WorldError};
pub use geometry::{box_corners_world, OrientedRect};
pub use params::{scenery, Scenery, WorldModel, WorldParams};
pub use region::{random_regions, Region};
pub use reward::Reward;
pub use sensing::{sensing_cells_world, Observation, OBSERVATION_LEN};
pub use task::BoxWorld;
pub use world::{
    BoxPose, ReconstructionWorld, StepOutcome, MAX_SUBSTEP_TRAVEL_FRACTION, MAX_TEAM_SIZE,
};
