//! Small configs for the unit tests.

use std::num::NonZeroU32;

use crate::{DqnConfig, TrainerParams};

/// A tiny network and short schedules, so tests run in milliseconds.
pub fn tiny_config(dueling: bool) -> DqnConfig {
    DqnConfig {
        hidden_sizes: vec![16, 8],
        dueling,
        learning_rate: 1e-2,
        learning_rate_end: 1e-2,
        gamma: 0.9,
        init: crate::WeightInit::TorchDefault,
        loss: crate::TdLoss::Huber,
        huber_delta: 1.0,
        terminal_target: crate::TerminalTarget::Reward,
        adam: crate::AdamForm::Pytorch,
        epsilon_start: 1.0,
        epsilon_end: 0.1,
        epsilon_decay_episodes: 10,
        epsilon_decay_steps: 0,
        random_steps: 0,
        replay_capacity: 100,
        batch_size: 4,
        learning_starts: 4,
        train_every_steps: 1,
        target_update_steps: 10,
    }
}

/// A short training run.
pub fn tiny_trainer(episodes: u32, envs: u32) -> TrainerParams {
    TrainerParams {
        team_size: 3,
        episodes,
        seeds: 1,
        checkpoint_every_episodes: 2,
        envs_per_seed: NonZeroU32::new(envs).unwrap_or(NonZeroU32::MIN),
        success_score: 0.8,
    }
}

/// The world of the shipped `config/reconstruction.yaml`.
pub fn strong_world() -> boxpush_box_world::WorldParams {
    #[derive(serde::Deserialize)]
    struct Section {
        #[serde(rename = "ros__parameters")]
        params: boxpush_box_world::WorldParams,
    }
    #[derive(serde::Deserialize)]
    struct File {
        box_world: Section,
    }
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/reconstruction.yaml");
    let text = std::fs::read_to_string(&path).expect("config/reconstruction.yaml");
    let file: File = serde_yaml_ng::from_str(&text).expect("reconstruction.yaml parses");
    file.box_world.params
}
