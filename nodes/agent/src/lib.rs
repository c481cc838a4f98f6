//! One box-pushing agent: the hyperparameters of its deep Q-learning
//! ([`DqnConfig`]) and its Q-network ([`QNetwork`]) in libtorch.
//!
//! Every agent is an independent learner: it owns its network and shares no
//! parameters with its teammates. This crate never talks to ROS and never
//! steps the world; the trainer and the agent node drive it.

#![deny(missing_docs)]

mod config;
mod network;

pub use config::{DqnConfig, TrainerParams};
pub use network::{QNetwork, NUM_ACTIONS, STATE_DIM};
