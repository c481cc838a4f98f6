//! The prediction's phases: train one team over seeds, keep the seeds that learned,
//! run each as ROS 2 nodes, analyse the recorded rotations and write the verdict.
//!
//! Each phase is a `boxpush` command run as a child process (through
//! `boxpush_supervisor`), so that every phase is also something a user can run alone:
//!
//! 1. `train` the large team on K seeds ([`plan`]);
//! 2. keep the seeds whose `greedy_score.json` meets `trainer.success_score` ([`keep`]);
//! 3. `launch --record` each kept team greedily through the ROS 2 node set, one bag per
//!    seed, again when a team member ran absent or the world never came up
//!    ([`team_check`]);
//! 4. `analyze` all the bags together (each bag one source: repeats of a run within it
//!    fold), with the bootstrap over seeds and runs;
//!
//! then writes `predict.json` ([`summary`]) and `report.md` ([`markdown`]) beside the
//! analysis's files ([`run`]).

mod children;
mod error;
pub mod keep;
pub mod markdown;
pub mod plan;
mod run;
pub mod summary;
pub mod team_check;

pub use error::{ErrorKind, PhaseError};
pub use plan::{Programs, Request};
pub use run::{run, Outcome};
pub use team_check::{absent_agent_steps, ABSENT_AGENT_STEPS};

/// The exit status of `boxpush launch` when its world never came up: nothing ran, so
/// the same launch can run again.
pub const NEVER_CAME_UP_EXIT_CODE: u8 = 3;
