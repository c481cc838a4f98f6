//! Training checkpoints: everything a run needs to continue exactly where
//! it stopped, in one `checkpoint.safetensors` written atomically.
//!
//! Saved: the online and target networks, Adam's moments and step count,
//! the replay memories (shared columns and every agent's actions), the word
//! position of every random stream (agents' and initial regions'), the
//! counters (episodes, environment steps, gradient steps, steps owed to the
//! update schedule), the episode log, and the run's resolved config text.
//! Checkpoints are only taken between rounds of episodes, when no episode
//! is in flight, so the worlds need no saving: the next round starts them
//! afresh, and the learning rate and epsilon follow from the episode count.
//! Nothing is left out, so a resumed run continues bit for bit as
//! if it had never stopped (the integration tests check exactly that).
//!
//! Layout: float32 tensors `online`, `target`, `adam_m`, `adam_v` (the
//! flat team buffers), `replay_states`, `replay_next_states`,
//! `replay_rewards`, `replay_terminals`, u8 `replay_actions`, and the
//! episode log `episode_return` (f64), `episode_length` (i64),
//! `episode_success` (u8), `episode_epsilon` (f64); everything else
//! (format, counters, generator positions, replay write position, config
//! text) is JSON under the metadata key `boxpush`.

use std::path::Path;

use safetensors::tensor::{Dtype, SafeTensors};
use serde::{Deserialize, Serialize};

use crate::error::AgentError;
use crate::network::STATE_DIM;
use crate::replay::ReplayContents;
use crate::weights::{
    f32_bytes, f32_tensor, parse_safetensors, read_file, safetensors_metadata, write_safetensors,
    RawTensor, METADATA_KEY,
};

/// File name of a run's checkpoint.
pub const CHECKPOINT_FILE: &str = "checkpoint.safetensors";

/// Version of the checkpoint layout.
const FORMAT: &str = "boxpush checkpoint v1";

/// One finished training episode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeRecord {
    /// Sum of the team rewards of the episode (undiscounted).
    pub episode_return: f64,
    /// Steps taken.
    pub length: u32,
    /// Whether the box reached the finish line.
    pub success: bool,
    /// Exploration rate the episode ran with.
    pub epsilon: f64,
}

/// The counters and generator positions, stored as JSON metadata.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CheckpointCounters {
    /// Root seed of the run.
    pub seed: u64,
    /// Agents in the team.
    pub team_size: usize,
    /// Episodes finished.
    pub episodes_done: u32,
    /// Environment steps (team transitions) taken, over all worlds.
    pub env_steps: u64,
    /// Transitions collected since the last gradient step was due.
    pub steps_owed: u64,
    /// Gradient steps taken.
    pub gradient_steps: u64,
    /// Adam's step count.
    pub adam_steps: u64,
    /// Word position of each agent's generator, as decimal text (u128).
    pub agent_rng_words: Vec<String>,
    /// Word position of the initial-regions generator, as decimal text.
    pub regions_rng_word: String,
    /// Seconds spent training up to this checkpoint, over all sessions.
    pub train_secs: f64,
}

/// The checkpoint's metadata entry.
#[derive(Serialize, Deserialize)]
struct About {
    format: String,
    counters: CheckpointCounters,
    replay_next: usize,
    config_yaml: String,
}

/// Everything a checkpoint holds.
#[derive(Debug, Clone, PartialEq)]
pub struct Checkpoint {
    /// Counters and generator positions.
    pub counters: CheckpointCounters,
    /// The online networks' flat buffer.
    pub online: Vec<f32>,
    /// The target networks' flat buffer.
    pub target: Vec<f32>,
    /// Adam's first moments.
    pub adam_m: Vec<f32>,
    /// Adam's second moments.
    pub adam_v: Vec<f32>,
    /// The replay memories.
    pub replay: ReplayContents,
    /// Every finished episode, in order.
    pub episodes: Vec<EpisodeRecord>,
    /// The resolved config of the run, as text; a resume with any other
    /// config is refused.
    pub config_yaml: String,
}

fn raw(name: &str, dtype: Dtype, shape: Vec<usize>, bytes: Vec<u8>) -> RawTensor {
    RawTensor {
        name: name.to_owned(),
        dtype,
        shape,
        bytes,
    }
}

fn corrupt(path: &Path, reason: impl Into<String>) -> AgentError {
    AgentError::Corrupt {
        path: path.to_path_buf(),
        reason: reason.into(),
    }
}

/// Writes `checkpoint` to `path` atomically (temporary file, then rename).
pub fn write_checkpoint(path: &Path, checkpoint: &Checkpoint) -> Result<(), AgentError> {
    let state = STATE_DIM as usize;
    let replay = &checkpoint.replay;
    let team = checkpoint.counters.team_size;
    let n_episodes = checkpoint.episodes.len();
    let episodes = &checkpoint.episodes;
    let tensors = vec![
        raw(
            "online",
            Dtype::F32,
            vec![checkpoint.online.len()],
            f32_bytes(&checkpoint.online),
        ),
        raw(
            "target",
            Dtype::F32,
            vec![checkpoint.target.len()],
            f32_bytes(&checkpoint.target),
        ),
        raw(
            "adam_m",
            Dtype::F32,
            vec![checkpoint.adam_m.len()],
            f32_bytes(&checkpoint.adam_m),
        ),
        raw(
            "adam_v",
            Dtype::F32,
            vec![checkpoint.adam_v.len()],
            f32_bytes(&checkpoint.adam_v),
        ),
        raw(
            "replay_states",
            Dtype::F32,
            vec![replay.len, state],
            f32_bytes(&replay.states),
        ),
        raw(
            "replay_next_states",
            Dtype::F32,
            vec![replay.len, state],
            f32_bytes(&replay.next_states),
        ),
        raw(
            "replay_rewards",
            Dtype::F32,
            vec![replay.len],
            f32_bytes(&replay.rewards),
        ),
        raw(
            "replay_terminals",
            Dtype::F32,
            vec![replay.len],
            f32_bytes(&replay.terminals),
        ),
        raw(
            "replay_actions",
            Dtype::U8,
            vec![replay.len, team],
            replay.actions.clone(),
        ),
        raw(
            "episode_return",
            Dtype::F64,
            vec![n_episodes],
            episodes
                .iter()
                .flat_map(|e| e.episode_return.to_le_bytes())
                .collect(),
        ),
        raw(
            "episode_length",
            Dtype::I64,
            vec![n_episodes],
            episodes
                .iter()
                .flat_map(|e| i64::from(e.length).to_le_bytes())
                .collect(),
        ),
        raw(
            "episode_success",
            Dtype::U8,
            vec![n_episodes],
            episodes.iter().map(|e| u8::from(e.success)).collect(),
        ),
        raw(
            "episode_epsilon",
            Dtype::F64,
            vec![n_episodes],
            episodes
                .iter()
                .flat_map(|e| e.epsilon.to_le_bytes())
                .collect(),
        ),
    ];
    let about = About {
        format: FORMAT.to_owned(),
        counters: checkpoint.counters.clone(),
        replay_next: replay.next,
        config_yaml: checkpoint.config_yaml.clone(),
    };
    // Serialising a struct of numbers and strings cannot fail.
    let about = serde_json::to_string(&about).unwrap_or_default();
    write_safetensors(path, &tensors, &about)
}

/// The raw bytes of a tensor of the given type and shape, or an error.
fn bytes_of<'a>(
    path: &Path,
    file: &'a SafeTensors<'a>,
    name: &str,
    dtype: Dtype,
    shape: &[usize],
) -> Result<&'a [u8], AgentError> {
    let view = file
        .tensor(name)
        .map_err(|_| corrupt(path, format!("has no tensor `{name}`")))?;
    if view.dtype() != dtype || view.shape() != shape {
        return Err(corrupt(
            path,
            format!(
                "tensor `{name}` is {:?} {:?}, expected {dtype:?} {shape:?}",
                view.dtype(),
                view.shape()
            ),
        ));
    }
    Ok(view.data())
}

/// Reads a checkpoint written by [`write_checkpoint`]. `numel` is the
/// parameter count the current config gives the team; a checkpoint of
/// another network is refused.
pub fn read_checkpoint(path: &Path, numel: usize) -> Result<Checkpoint, AgentError> {
    let bytes = read_file(path)?;
    let file = parse_safetensors(path, &bytes)?;
    let metadata = safetensors_metadata(path, &bytes)?;
    let about = metadata
        .get(METADATA_KEY)
        .ok_or_else(|| corrupt(path, format!("has no `{METADATA_KEY}` metadata")))?;
    let about: About = serde_json::from_str(about)
        .map_err(|e| corrupt(path, format!("unreadable `{METADATA_KEY}` metadata: {e}")))?;
    if about.format != FORMAT {
        return Err(corrupt(path, format!("is not a `{FORMAT}` file")));
    }
    let About {
        counters,
        replay_next,
        config_yaml,
        ..
    } = about;

    let params = |name: &str| {
        f32_tensor(
            path,
            &file,
            name,
            &[numel],
            "the network of the current config",
        )
    };
    let (online, target, adam_m, adam_v) = (
        params("online")?,
        params("target")?,
        params("adam_m")?,
        params("adam_v")?,
    );

    let len = file
        .tensor("replay_rewards")
        .map_err(|_| corrupt(path, "has no tensor `replay_rewards`"))?
        .shape()
        .first()
        .copied()
        .unwrap_or(0);
    let state = STATE_DIM as usize;
    let team = counters.team_size;
    let f32s = |name: &str, shape: &[usize]| {
        bytes_of(path, &file, name, Dtype::F32, shape).map(crate::weights::f32_values)
    };
    let replay = ReplayContents {
        len,
        next: replay_next,
        states: f32s("replay_states", &[len, state])?,
        next_states: f32s("replay_next_states", &[len, state])?,
        rewards: f32s("replay_rewards", &[len])?,
        terminals: f32s("replay_terminals", &[len])?,
        actions: bytes_of(path, &file, "replay_actions", Dtype::U8, &[len, team])?.to_vec(),
    };

    let n = counters.episodes_done as usize;
    let f64s = |name: &str| -> Result<Vec<f64>, AgentError> {
        Ok(bytes_of(path, &file, name, Dtype::F64, &[n])?
            .chunks_exact(8)
            .map(|b| f64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]))
            .collect())
    };
    let returns = f64s("episode_return")?;
    let epsilons = f64s("episode_epsilon")?;
    let lengths: Vec<u32> = bytes_of(path, &file, "episode_length", Dtype::I64, &[n])?
        .chunks_exact(8)
        .map(|b| i64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]))
        .map(|l| u32::try_from(l).unwrap_or(u32::MAX))
        .collect();
    let successes = bytes_of(path, &file, "episode_success", Dtype::U8, &[n])?;
    let episodes = (0..n)
        .map(|i| EpisodeRecord {
            episode_return: returns[i],
            length: lengths[i],
            success: successes[i] != 0,
            epsilon: epsilons[i],
        })
        .collect();
    if counters.agent_rng_words.len() != team {
        return Err(corrupt(
            path,
            format!(
                "holds {} agent generators for a team of {team}",
                counters.agent_rng_words.len()
            ),
        ));
    }
    Ok(Checkpoint {
        counters,
        online,
        target,
        adam_m,
        adam_v,
        replay,
        episodes,
        config_yaml,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Checkpoint {
        Checkpoint {
            counters: CheckpointCounters {
                seed: 4,
                team_size: 2,
                episodes_done: 2,
                env_steps: 30,
                steps_owed: 1,
                gradient_steps: 25,
                adam_steps: 25,
                agent_rng_words: vec![
                    "123".into(),
                    "340282366920938463463374607431768211455".into(),
                ],
                regions_rng_word: "8".into(),
                train_secs: 1.5,
            },
            online: vec![1.0, 2.0, 3.0],
            target: vec![4.0, 5.0, 6.0],
            adam_m: vec![0.1, 0.2, 0.3],
            adam_v: vec![0.01, 0.02, 0.03],
            replay: ReplayContents {
                len: 1,
                next: 1,
                states: vec![0.5; 9],
                next_states: vec![0.25; 9],
                rewards: vec![-1.0],
                terminals: vec![0.0],
                actions: vec![3, 5],
            },
            episodes: vec![
                EpisodeRecord {
                    episode_return: -3.5,
                    length: 150,
                    success: false,
                    epsilon: 1.0,
                },
                EpisodeRecord {
                    episode_return: 12.25,
                    length: 17,
                    success: true,
                    epsilon: 0.5,
                },
            ],
            config_yaml: "a: 1\n".into(),
        }
    }

    #[test]
    fn a_checkpoint_reads_back_identical() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join(CHECKPOINT_FILE);
        write_checkpoint(&path, &sample()).expect("write");
        assert_eq!(read_checkpoint(&path, 3).expect("read"), sample());
    }

    #[test]
    fn a_truncated_or_foreign_checkpoint_is_refused() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join(CHECKPOINT_FILE);
        write_checkpoint(&path, &sample()).expect("write");
        let error = read_checkpoint(&path, 4).expect_err("other network");
        assert!(error.to_string().contains("needs [4]"), "{error}");
        let bytes = std::fs::read(&path).expect("read");
        std::fs::write(&path, &bytes[..bytes.len() / 2]).expect("truncate");
        let error = read_checkpoint(&path, 3).expect_err("truncated");
        assert!(matches!(error, AgentError::Corrupt { .. }), "{error}");
        assert!(error.to_string().contains(CHECKPOINT_FILE), "{error}");
    }
}
