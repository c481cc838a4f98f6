//! Every parameter of a boxpush task, as a task config's YAML holds it (a ROS 2
//! parameter file: `box_world`, `agent` and `analyst` sections): plain serde types, their
//! defaults and what each value means, with no behaviour of the world, the learner or the
//! analysis. It is the bottom layer: it depends on serde alone, so anything that only
//! reads or writes a config builds without the world, libtorch, plotters or DDS.
//!
//! - [`world`]: the box world's parameters (`box_world: ros__parameters:`), which world
//!   runs ([`world::WorldModel`]) and our reconstruction's sections;
//! - [`authors`]: the authors' own environment (`box_world: ... authors:`);
//! - [`agent`]: every hyperparameter of the learning and the trainer (`agent: ... dqn:`,
//!   `trainer:`), in one documented struct each;
//! - [`analyst`]: the action map's learning region and threshold rule and the entropy
//!   table (`analyst: ...`).
//!
//! Loading a file, and the checks that need the world's geometry, belong to
//! `boxpush_config`; each library re-exports the types it runs on.

pub mod agent;
pub mod analyst;
pub mod authors;
pub mod world;
