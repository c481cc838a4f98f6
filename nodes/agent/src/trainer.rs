//! The in-process trainer: one seed's team trained in E box worlds side by
//! side, with checkpoints.
//!
//! A run goes in rounds. A round starts `min(E, episodes left)` episodes
//! together, one per world, each from initial regions drawn from the run's
//! regions stream; every step, ONE forward pass of the stacked networks
//! gives the greedy actions of every agent in every world still running,
//! each agent explores with its own generator, each world steps, and each
//! transition goes to the team's replay memories. Gradient steps follow
//! the transitions: one per `train_every_steps` transitions, over all
//! worlds, once the memories hold `learning_starts`, at the learning rate
//! of the round's first episode (see [`crate::learner::learning_rate`]);
//! exploration uses each episode's own epsilon. The round ends when
//! its last episode ends. Between rounds, when the episode count has
//! reached the next multiple of `checkpoint_every_episodes` (or the end),
//! the run writes its checkpoint and `episodes.csv`.
//!
//! Episodes end at the goal (a terminal transition: no bootstrap) or at
//! the step limit (a truncation: the state has no clock, so the target
//! still bootstraps). Nothing in a run depends on the thread it runs on or
//! on other runs: with libtorch on one thread, the same inputs give the
//! same bits.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use boxpush_analyst::write_bytes_atomically;
use boxpush_box_world::{BoxWorld, Region, WorldParams};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::checkpoint::{
    read_checkpoint, write_checkpoint, Checkpoint, CheckpointCounters, EpisodeRecord,
    CHECKPOINT_FILE,
};
use crate::epsilon::{epsilon, epsilon_greedy};
use crate::error::AgentError;
use crate::learner::{learning_rate, TeamLearner};
use crate::network::{TeamQNetwork, STATE_DIM};
use crate::replay::TeamReplay;
use crate::rng::{stream_rng, team_rngs, REGIONS_STREAM};
use crate::weights::save_team;
use crate::{DqnConfig, TrainerParams};

/// File name of the episode log.
pub const EPISODES_CSV: &str = "episodes.csv";
/// Header of the episode log.
pub const EPISODES_CSV_HEADER: &str = "episode,return,length,success,epsilon";

/// One seed's training run.
#[derive(Debug, Clone)]
pub struct RunSpec<'a> {
    /// The world.
    pub world: &'a WorldParams,
    /// The agents' hyperparameters.
    pub dqn: &'a DqnConfig,
    /// The run's length and layout; its `team_size` and `episodes` are the
    /// ones used.
    pub trainer: &'a TrainerParams,
    /// Root seed.
    pub seed: u64,
    /// Where the checkpoint, weights and episode log go.
    pub run_dir: &'a Path,
    /// The resolved config as text, saved in the checkpoint: a resume
    /// under any other text is refused.
    pub config_yaml: &'a str,
    /// Continue from `run_dir`'s checkpoint, if it has one.
    pub resume: bool,
}

/// What a run produced.
#[derive(Debug)]
pub struct RunOutcome {
    /// Every episode of the run, in order (resumed ones included).
    pub episodes: Vec<EpisodeRecord>,
    /// The trained team.
    pub team: TeamQNetwork,
    /// The episode count the run resumed from, if it resumed.
    pub resumed_from: Option<u32>,
    /// Seconds of training in this session.
    pub session_secs: f64,
    /// Seconds of training over all sessions.
    pub total_train_secs: f64,
    /// Gradient steps taken, over all sessions.
    pub gradient_steps: u64,
}

/// Everything that evolves during a run; what a checkpoint saves.
struct RunState {
    learner: TeamLearner,
    replay: TeamReplay,
    agent_rngs: Vec<ChaCha8Rng>,
    regions_rng: ChaCha8Rng,
    episodes: Vec<EpisodeRecord>,
    env_steps: u64,
    steps_owed: u64,
    train_secs_before: f64,
}

fn parse_word(path: &Path, text: &str) -> Result<u128, AgentError> {
    text.parse().map_err(|e| AgentError::Corrupt {
        path: path.to_path_buf(),
        reason: format!("unreadable generator position `{text}`: {e}"),
    })
}

impl RunState {
    fn fresh(spec: &RunSpec<'_>) -> Self {
        let team = spec.trainer.team_size as usize;
        let mut agent_rngs = team_rngs(spec.seed, team);
        let online = TeamQNetwork::new_random(spec.dqn, &mut agent_rngs, true);
        Self {
            learner: TeamLearner::new(spec.dqn, online),
            replay: TeamReplay::new(spec.dqn.replay_capacity, team),
            agent_rngs,
            regions_rng: stream_rng(spec.seed, REGIONS_STREAM),
            episodes: Vec::new(),
            env_steps: 0,
            steps_owed: 0,
            train_secs_before: 0.0,
        }
    }

    fn from_checkpoint(spec: &RunSpec<'_>, path: &Path) -> Result<Self, AgentError> {
        let mut state = Self::fresh(spec);
        let numel = state.learner.online().numel() as usize;
        let saved = read_checkpoint(path, numel)?;
        let c = &saved.counters;
        let mismatch = |reason: String| AgentError::Mismatch {
            path: path.to_path_buf(),
            reason,
        };
        if saved.config_yaml != spec.config_yaml {
            return Err(mismatch(
                "was written under another config (or team size or episode count) than this \
                 run's; resume with the same config and arguments, or start again"
                    .to_owned(),
            ));
        }
        if c.seed != spec.seed || c.team_size != state.agent_rngs.len() {
            return Err(mismatch(format!(
                "belongs to seed {} with {} agents, not seed {} with {}",
                c.seed,
                c.team_size,
                spec.seed,
                state.agent_rngs.len()
            )));
        }
        state.learner.restore(
            &saved.online,
            &saved.target,
            &saved.adam_m,
            &saved.adam_v,
            c.adam_steps,
            c.gradient_steps,
        );
        state.replay.restore(&saved.replay).map_err(mismatch)?;
        for (rng, word) in state.agent_rngs.iter_mut().zip(&c.agent_rng_words) {
            rng.set_word_pos(parse_word(path, word)?);
        }
        state
            .regions_rng
            .set_word_pos(parse_word(path, &c.regions_rng_word)?);
        state.env_steps = c.env_steps;
        state.steps_owed = c.steps_owed;
        state.train_secs_before = c.train_secs;
        state.episodes = saved.episodes;
        Ok(state)
    }

    fn checkpoint(&self, spec: &RunSpec<'_>, train_secs: f64) -> Checkpoint {
        let (m, v) = self.learner.adam().moments();
        let values = |t: &tch::Tensor| Vec::<f32>::try_from(t).unwrap_or_default();
        Checkpoint {
            counters: CheckpointCounters {
                seed: spec.seed,
                team_size: self.agent_rngs.len(),
                episodes_done: self.episodes.len() as u32,
                env_steps: self.env_steps,
                steps_owed: self.steps_owed,
                gradient_steps: self.learner.gradient_steps(),
                adam_steps: self.learner.adam().steps(),
                agent_rng_words: self
                    .agent_rngs
                    .iter()
                    .map(|r| r.get_word_pos().to_string())
                    .collect(),
                regions_rng_word: self.regions_rng.get_word_pos().to_string(),
                train_secs,
            },
            online: self.learner.online().flat_values(),
            target: self.learner.target().flat_values(),
            adam_m: values(m),
            adam_v: values(v),
            replay: self.replay.contents(),
            episodes: self.episodes.clone(),
            config_yaml: spec.config_yaml.to_owned(),
        }
    }
}

/// Removes temporary files a killed writer left in `dir` (hidden names
/// with `.tmp`, as the atomic writers make them).
fn remove_stale_temporaries(dir: &Path) -> Result<(), AgentError> {
    let entries = std::fs::read_dir(dir).map_err(|source| AgentError::Read {
        path: dir.to_path_buf(),
        source,
    })?;
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        if name.starts_with('.') && name.contains(".tmp") {
            // A temporary that is already gone is what we wanted.
            let _ = std::fs::remove_file(entry.path());
        }
    }
    Ok(())
}

/// Writes the episode log as CSV (see [`EPISODES_CSV_HEADER`]), atomically.
pub fn write_episodes_csv(path: &Path, episodes: &[EpisodeRecord]) -> Result<(), AgentError> {
    let mut text = Vec::with_capacity(32 * (episodes.len() + 1));
    // Writing into a Vec cannot fail.
    let _ = writeln!(text, "{EPISODES_CSV_HEADER}");
    for (i, e) in episodes.iter().enumerate() {
        let _ = writeln!(
            text,
            "{i},{},{},{},{}",
            e.episode_return,
            e.length,
            u8::from(e.success),
            e.epsilon
        );
    }
    write_bytes_atomically(path, &text)?;
    Ok(())
}

/// Checks, before any work, that `spec` can run: with `resume`, that the
/// run folder's checkpoint (if any) is readable and belongs to this run.
/// Returns the episode count a resume would continue from (`None`: the
/// run starts afresh).
pub fn preflight(spec: &RunSpec<'_>) -> Result<Option<u32>, AgentError> {
    let path = spec.run_dir.join(CHECKPOINT_FILE);
    if !(spec.resume && path.exists()) {
        return Ok(None);
    }
    let state = RunState::from_checkpoint(spec, &path)?;
    let done = state.episodes.len() as u32;
    if done > spec.trainer.episodes {
        return Err(AgentError::Mismatch {
            path,
            reason: format!(
                "holds {done} episodes, more than the {} planned",
                spec.trainer.episodes
            ),
        });
    }
    Ok(Some(done))
}

/// One world of a round and its running episode.
struct Slot {
    world: BoxWorld,
    episode: u64,
    epsilon: f64,
    state: [f32; STATE_DIM as usize],
    episode_return: f64,
    running: bool,
    record: Option<EpisodeRecord>,
}

fn to_f32(observation: &[f64]) -> [f32; STATE_DIM as usize] {
    let mut out = [0.0; STATE_DIM as usize];
    for (o, &v) in out.iter_mut().zip(observation) {
        *o = v as f32;
    }
    out
}

/// Trains one seed's team (see the module docs). `on_episode` is called
/// once per finished episode, for progress display.
pub fn train_run(spec: &RunSpec<'_>, on_episode: &dyn Fn()) -> Result<RunOutcome, AgentError> {
    let started = Instant::now();
    let team = spec.trainer.team_size as usize;
    let planned = spec.trainer.episodes;
    let dqn = spec.dqn;
    std::fs::create_dir_all(spec.run_dir).map_err(|source| AgentError::Read {
        path: spec.run_dir.to_path_buf(),
        source,
    })?;
    remove_stale_temporaries(spec.run_dir)?;
    let checkpoint_path = spec.run_dir.join(CHECKPOINT_FILE);
    let (mut s, resumed_from) = if spec.resume && checkpoint_path.exists() {
        let state = RunState::from_checkpoint(spec, &checkpoint_path)?;
        let at = state.episodes.len() as u32;
        (state, Some(at))
    } else {
        (RunState::fresh(spec), None)
    };
    if s.episodes.len() as u32 > planned {
        return Err(AgentError::Mismatch {
            path: checkpoint_path,
            reason: format!(
                "holds {} episodes, more than the {planned} planned",
                s.episodes.len()
            ),
        });
    }

    let envs = spec.trainer.envs_per_seed.get() as usize;
    let mut slots = Vec::with_capacity(envs);
    for _ in 0..envs {
        // The worlds' own generators are never used: initial regions come
        // from the run's regions stream, which checkpoints can restore.
        slots.push(Slot {
            world: BoxWorld::new(spec.world.clone(), team, spec.seed)?,
            episode: 0,
            epsilon: 0.0,
            state: [0.0; STATE_DIM as usize],
            episode_return: 0.0,
            running: false,
            record: None,
        });
    }
    let every = u64::from(spec.trainer.checkpoint_every_episodes.max(1));
    let mut next_checkpoint = (s.episodes.len() as u64 / every + 1) * every;
    let mut regions = vec![Region::R1; team];
    let mut states: Vec<f32> = Vec::with_capacity(envs * STATE_DIM as usize);
    let mut running: Vec<usize> = Vec::with_capacity(envs);
    let mut actions: Vec<u8> = vec![0; team];
    let train_every = u64::from(dqn.train_every_steps.max(1));

    while (s.episodes.len() as u32) < planned {
        // ALGO LOGIC: start a round of episodes, one per world.
        let first = s.episodes.len() as u64;
        let round = (planned as usize - s.episodes.len()).min(envs);
        for (k, slot) in slots.iter_mut().take(round).enumerate() {
            for r in regions.iter_mut() {
                *r = Region::ALL[s.regions_rng.random_range(0..Region::ALL.len())];
            }
            let observation = slot.world.reset_with_regions(&regions)?;
            slot.episode = first + k as u64;
            slot.epsilon = epsilon(dqn, slot.episode);
            slot.state = to_f32(&observation);
            slot.episode_return = 0.0;
            slot.running = true;
            slot.record = None;
        }
        s.learner
            .set_learning_rate(learning_rate(dqn, first, planned));
        loop {
            running.clear();
            running.extend((0..round).filter(|&k| slots[k].running));
            if running.is_empty() {
                break;
            }
            // One forward pass: greedy actions [A][running worlds].
            states.clear();
            for &k in &running {
                states.extend_from_slice(&slots[k].state);
            }
            let greedy = s.learner.online().greedy_actions(&states);
            let width = running.len();
            for (j, &k) in running.iter().enumerate() {
                let slot = &mut slots[k];
                for (agent, rng) in s.agent_rngs.iter_mut().enumerate() {
                    let a = epsilon_greedy(rng, slot.epsilon, greedy[agent * width + j]);
                    actions[agent] = a as u8;
                    regions[agent] = Region::ALL[a as usize];
                }
                let outcome = slot.world.step(&regions)?;
                let next = to_f32(&outcome.observation);
                s.replay.push(
                    &slot.state,
                    &actions,
                    outcome.reward.total as f32,
                    &next,
                    outcome.success,
                );
                slot.state = next;
                slot.episode_return += outcome.reward.total;
                if outcome.done {
                    slot.running = false;
                    slot.record = Some(EpisodeRecord {
                        episode_return: slot.episode_return,
                        length: outcome.step_index,
                        success: outcome.success,
                        epsilon: slot.epsilon,
                    });
                    on_episode();
                }
            }
            // Gradient steps owed to the transitions just collected.
            s.env_steps += width as u64;
            s.steps_owed += width as u64;
            while s.steps_owed >= train_every {
                s.steps_owed -= train_every;
                if s.replay.len() >= dqn.learning_starts {
                    let _losses = s.learner.update(&s.replay, &mut s.agent_rngs);
                }
            }
        }
        s.episodes
            .extend(slots.iter().take(round).filter_map(|slot| slot.record));

        // TRY NOT TO MODIFY: checkpoint between rounds.
        let done = s.episodes.len() as u64;
        if done >= next_checkpoint || done == u64::from(planned) {
            let secs = s.train_secs_before + started.elapsed().as_secs_f64();
            // The CSV first: once a checkpoint exists, so does a whole CSV
            // (at most one checkpoint ahead of it, and a resume rewrites it
            // from the checkpoint's own log).
            write_episodes_csv(&spec.run_dir.join(EPISODES_CSV), &s.episodes)?;
            write_checkpoint(&checkpoint_path, &s.checkpoint(spec, secs))?;
            next_checkpoint = (done / every + 1) * every;
        }
    }

    if resumed_from == Some(planned) {
        // Already complete: rewrite the outputs from the checkpoint.
        write_episodes_csv(&spec.run_dir.join(EPISODES_CSV), &s.episodes)?;
    }
    save_team(spec.run_dir, s.learner.online())?;
    let session_secs = started.elapsed().as_secs_f64();
    let total_train_secs = if resumed_from == Some(planned) {
        s.train_secs_before
    } else {
        s.train_secs_before + session_secs
    };
    let gradient_steps = s.learner.gradient_steps();
    Ok(RunOutcome {
        episodes: s.episodes,
        team: s.learner.online().duplicate(dqn, false),
        resumed_from,
        session_secs,
        total_train_secs,
        gradient_steps,
    })
}

/// The run folder of `seed`: `<root>/<config stem>__team<N>__seed<S>`.
pub fn run_dir_name(root: &Path, config_stem: &str, team_size: usize, seed: u64) -> PathBuf {
    root.join(format!("{config_stem}__team{team_size}__seed{seed}"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::{tiny_config, tiny_trainer};
    use crate::weights::load_team;

    fn world() -> WorldParams {
        let mut params = crate::test_support::strong_world();
        params.episode.max_steps = 12;
        params
    }

    fn run(dir: &Path, seed: u64, episodes: u32, envs: u32, resume: bool) -> RunOutcome {
        let dqn = tiny_config(true);
        let trainer = tiny_trainer(episodes, envs);
        let world = world();
        let spec = RunSpec {
            world: &world,
            dqn: &dqn,
            trainer: &trainer,
            seed,
            run_dir: dir,
            config_yaml: "test",
            resume,
        };
        train_run(&spec, &|| {}).expect("train")
    }

    #[test]
    fn a_run_is_reproducible_and_seeds_differ() {
        let (a, b, c) = (
            tempfile::tempdir().expect("a"),
            tempfile::tempdir().expect("b"),
            tempfile::tempdir().expect("c"),
        );
        let one = run(a.path(), 0, 5, 2, false);
        let again = run(b.path(), 0, 5, 2, false);
        let other = run(c.path(), 1, 5, 2, false);
        assert_eq!(one.team.flat_values(), again.team.flat_values());
        assert_eq!(one.episodes, again.episodes);
        assert_ne!(one.team.flat_values(), other.team.flat_values());
        assert_eq!(one.episodes.len(), 5);
        assert!(one.gradient_steps > 0);
        let loaded = load_team(a.path(), &tiny_config(true), 3, Path::new("t")).expect("load");
        assert_eq!(loaded.flat_values(), one.team.flat_values());
    }

    #[test]
    fn a_resumed_run_ends_as_an_uninterrupted_one() {
        let (whole, parts) = (
            tempfile::tempdir().expect("whole"),
            tempfile::tempdir().expect("parts"),
        );
        let uninterrupted = run(whole.path(), 3, 7, 2, false);
        // Stop after 4 of 7 episodes (its last checkpoint), then resume to
        // 7. (Here the config text stays "test"; the CLI's includes the
        // episode count, so there only a killed run can be resumed.)
        let first = run(parts.path(), 3, 4, 2, false);
        assert_eq!(first.episodes.len(), 4);
        let resumed = run(parts.path(), 3, 7, 2, true);
        assert_eq!(resumed.resumed_from, Some(4));
        assert_eq!(resumed.episodes, uninterrupted.episodes);
        assert_eq!(resumed.team.flat_values(), uninterrupted.team.flat_values());
    }
}
