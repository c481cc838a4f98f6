//! Box-pushing agents: independent deep Q-learners in plain Rust, the
//! in-process trainer that drives them against the box world, their greedy
//! evaluation, their weight files and checkpoints. libtorch is only the
//! tests' reference (`network/reference.rs`): nothing here links it, so
//! training, evaluation and the nodes never load it.
//!
//! Every agent is an independent learner (paper, Sec. 3): it sees the
//! shared state and the team reward, and owns its Q-network, its target
//! network, its replay memory, its epsilon-greedy exploration and its Adam
//! optimiser; it shares no parameters with its teammates.
//!
//! - [`dqn`]: the algorithm, top to bottom in CleanRL's order (act, store, update, sync
//!   the target), and the agent's two names: the learner, [`Learner`], and the frozen
//!   policy, [`Policy`]. Its parts: [`epsilon`] (exploration), [`replay`] (the memories),
//!   [`adam`] (the optimiser).
//! - Its optimisations, each with its equivalence tests: agents stacked on an agent axis
//!   ([`network`]: the stacked weights; [`kernels`]: their arithmetic), and the frozen
//!   policy's plain-Rust greedy pass ([`policy`]).
//! - [`trainer`]: training one seed in E worlds side by side, seeds stacked.
//! - [`evaluate`]: greedy score (its Wilson interval is the analysis' `wilson_interval`), random baseline.
//! - [`protocol`]: the agent node's side of the lockstep protocol, without DDS; `node`:
//!   that node over DDS, built only with the `ros` feature (the crate's one dependency on
//!   DDS and tokio).
//! - [`weights`], [`checkpoint`]: the files. [`rng`]: the seed streams.
//! - [`cpu`]: the allocator and subnormal settings that make updates cheaper.
//!
//! What it must not do, outside `node`: talk to ROS, read configs (it gets parameters
//! from the config crate through its caller), or draw from any generator but
//! its own seeded streams (see [`rng`]). Results depend only on the parameters
//! and the seed, never on threads or timing.

#![deny(missing_docs)]

pub mod adam;
pub mod checkpoint;
mod config;
pub mod cpu;
pub mod dqn;
pub mod epsilon;
pub mod error;
pub mod evaluate;
pub mod kernels;
pub mod network;
#[cfg(feature = "ros")]
pub mod node;
pub mod policy;
pub mod protocol;
pub mod replay;
pub mod rng;
pub mod trainer;
pub mod weights;

#[cfg(test)]
pub(crate) mod test_support;

pub use checkpoint::{EpisodeRecord, CHECKPOINT_FILE};
pub use config::{
    AdamForm, DqnConfig, LayerDraw, TdLoss, TerminalTarget, TrainerParams, WeightInit, TF1_BIAS,
    TF1_WEIGHT_STD,
};
pub use dqn::Learner;
pub use error::AgentError;
pub use evaluate::{
    evaluate_greedy, evaluate_random, GreedyScoreFile, Score, StepRecord, GREEDY_SCORE_JSON,
};
pub use network::{layer_specs, LayerSpec, TeamWeights, NUM_ACTIONS, STATE_DIM};
pub use policy::Policy;
pub use replay::TeamReplay;
pub use trainer::{train_run, write_episodes_csv, RunOutcome, RunSpec, EPISODES_CSV};
pub use weights::{agent_file_name, load_team, save_team};
