//! Arguments more than one subcommand resolves the same way: the ROS 2 domain, the config
//! beside a team's weights, the team size, and how an agent acts.

use std::path::PathBuf;

use anyhow::anyhow;
use boxpush_node::domain_id_from_env;
use clap::ValueEnum;

use super::{resolve_config, Failure};

/// The DDS domain: the one given, else `ROS_DOMAIN_ID`, else 0.
pub fn resolve_domain(given: Option<u16>) -> Result<u16, Failure> {
    match given {
        Some(id) => Ok(id),
        None => domain_id_from_env().map_err(Failure::bad_input),
    }
}

/// The config a command runs with: `--config` if given, else the `config.yaml` of the
/// `--weights` run folder (the config the team was trained with), else the default.
pub fn config_for(config: Option<&PathBuf>, weights: Option<&PathBuf>) -> PathBuf {
    match (config, weights) {
        (Some(path), _) => path.clone(),
        (None, Some(dir)) => dir.join("config.yaml"),
        (None, None) => resolve_config(None),
    }
}

/// The team size a command runs with: `--team` if given, else the config's, checked.
pub fn team_size(given: Option<u32>, config: &boxpush_config::TaskConfig) -> Result<u32, Failure> {
    let team = given.unwrap_or(config.trainer().team_size);
    if team == 0 || team as usize > boxpush_box_world::MAX_TEAM_SIZE {
        return Err(Failure::bad_input(anyhow!(
            "--team must be from 1 to {}, got {team}",
            boxpush_box_world::MAX_TEAM_SIZE
        )));
    }
    Ok(team)
}

/// How an agent acts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ModeArg {
    /// Act on the weights, learn nothing.
    Greedy,
    /// Explore and learn online with the trainer's algorithm.
    Train,
}
