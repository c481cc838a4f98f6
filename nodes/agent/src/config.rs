//! Every hyperparameter of the agent's learning, in one documented struct each
//! ([`DqnConfig`], [`TrainerParams`]): they live in the serde-only
//! `boxpush_params::agent` and are re-exported here.

pub use boxpush_params::agent::*;
