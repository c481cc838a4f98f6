//! The in-process trainer: the teams of S seeds trained as one stack, each
//! in E box worlds side by side, with a checkpoint per seed.
//!
//! Each seed (a *member* of the stack) goes in rounds. A round starts
//! `min(E, episodes left)` episodes together, one per world, each from
//! initial regions drawn from the seed's regions stream; every step, the
//! member's agents act in every world still running ([`Learner::act`]: one
//! forward pass of the member's slice of the stacked networks, each agent
//! exploring with its own generator), each world steps, and each transition
//! is stored in the member's replay memories ([`Learner::store`]). Gradient
//! steps ([`Learner::update`]) follow the
//! transitions: one per `train_every_steps` transitions, over the member's
//! worlds, once its memories hold `learning_starts`, at the learning rate
//! of the round's first episode (see [`crate::dqn::learning_rate`]);
//! exploration uses each episode's own epsilon. The round ends when its
//! last episode ends. Between its rounds, when the member's episode count
//! has reached the next multiple of `checkpoint_every_episodes` (or the
//! end), it writes its checkpoint and `episodes.csv`.
//!
//! The members run in lockstep: one tick steps every running world of
//! every member, then runs the gradient steps they owe as stacked updates,
//! the j-th update of a tick serving every member that owes at least j + 1.
//! Each member sees exactly the sequence of draws, transitions and updates
//! it would see alone, and the learner keeps members' arithmetic apart (see
//! [`crate::dqn`]), so a seed's files are the same bits whichever seeds
//! share its stack, and however many (tested below and in
//! `tests/train_cli.rs`). A member that finishes leaves the stack's work;
//! the others go on.
//!
//! Episodes end at the goal (a terminal transition: no bootstrap) or at
//! the step limit (a truncation: the state has no clock, so the target
//! still bootstraps). The kernels sum in one fixed order (see
//! [`crate::kernels`]), so the same inputs give the same bits.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

use boxpush_box_world::{BoxWorld, Region, WorldParams};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::checkpoint::{
    read_checkpoint, write_checkpoint, Checkpoint, CheckpointCounters, EpisodeRecord,
    CHECKPOINT_FILE,
};
use crate::dqn::{learning_rate, Learner, MemberState};
use crate::epsilon::{epsilon, epsilon_at_step};
use crate::error::AgentError;
use crate::network::{layer_specs, TeamWeights, STATE_DIM};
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
    pub team: TeamWeights,
    /// The episode count the run resumed from, if it resumed.
    pub resumed_from: Option<u32>,
    /// Seconds of training in this session: the seed's share of its
    /// stack's time (the stack's time divided by its members).
    pub session_secs: f64,
    /// Seconds of training over all sessions, counted the same way.
    pub total_train_secs: f64,
    /// Gradient steps taken, over all sessions.
    pub gradient_steps: u64,
}

/// Agents a default stack holds at most: seeds of a team are stacked only
/// while the stack has at most this many agents. Each agent's update reads
/// and writes about 105 KB (parameters, target, Adam moments, gradients at
/// the default network), so larger stacks fall out of the caches: at team
/// 20 one seed a stack ran 30.8 us an agent update against 40.4 us for ten
/// (`boxpush-bench update --teams 20 --stack 1` and `--stack 10`, fastest
/// of 6 alternating runs, docs/profile.md); at teams 1 and 2 stacks of up
/// to 20 agents cost nothing. A seed's bits do not depend on its stack.
pub const DEFAULT_STACK_AGENTS: usize = 20;

/// The default number of seeds a stack of `team`-agent teams holds, for
/// `seeds` seeds spread over `jobs` threads: at most
/// [`DEFAULT_STACK_AGENTS`] agents, and (where that splits the seeds into
/// more stacks than jobs) a size whose stack count is a multiple of the
/// jobs, so that no thread is left with one stack more than the others.
pub fn default_stack_size(team: usize, seeds: usize, jobs: usize) -> usize {
    let (seeds, jobs) = (seeds.max(1), jobs.max(1));
    let even = seeds.div_ceil(jobs);
    let cap = (DEFAULT_STACK_AGENTS / team.max(1)).max(1);
    if even <= cap {
        return even;
    }
    (1..=cap)
        .rev()
        .find(|&size| seeds.div_ceil(size) % jobs == 0)
        .unwrap_or(1)
}

/// Runs `work` on every stack, `jobs` threads at a time, each thread taking the next
/// stack when it is free (stacks of big teams or seeds that learn late take longer, so a
/// fixed split would leave threads idle); the results in the stacks' order. `work` reports
/// progress from its thread as it goes.
pub fn run_stacks<S: Sync, R: Send>(
    stacks: &[S],
    jobs: usize,
    work: impl Fn(&S) -> R + Sync,
) -> Vec<R> {
    let next = AtomicUsize::new(0);
    let done: Mutex<Vec<(usize, R)>> = Mutex::new(Vec::with_capacity(stacks.len()));
    std::thread::scope(|scope| {
        for _ in 0..jobs.clamp(1, stacks.len().max(1)) {
            scope.spawn(|| loop {
                let index = next.fetch_add(1, Ordering::SeqCst);
                let Some(stack) = stacks.get(index) else {
                    break;
                };
                let result = work(stack);
                // A poisoned lock means another thread panicked, which the scope reports
                // anyway; keep the results we have.
                done.lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .push((index, result));
            });
        }
    });
    let mut done = done.into_inner().unwrap_or_else(|e| e.into_inner());
    done.sort_by_key(|(index, _)| *index);
    done.into_iter().map(|(_, result)| result).collect()
}

/// Bytes a stack of `members` teams of `trainer.team_size` agents needs
/// while it trains: per agent its parameters five times over (online,
/// target, two Adam moments, gradients), its minibatch rows and its action
/// column in the replay memory; per member the memory's shared columns
/// (states, next states, reward, terminal) and its worlds' greedy rows. The
/// kernels' activations are one agent's at a time. An estimate, within tens
/// of percent of the measured peak, for refusing a run that cannot fit
/// before it starts (docs/reproducibility.md, "Memory").
pub fn estimate_stack_bytes(dqn: &DqnConfig, trainer: &TrainerParams, members: usize) -> u64 {
    let params: u64 = layer_specs(dqn).iter().map(|s| s.numel() as u64).sum();
    let state = STATE_DIM as u64;
    let batch = dqn.batch_size as u64;
    let capacity = dqn.replay_capacity as u64;
    let envs = u64::from(trainer.envs_per_seed.get());
    let per_agent = 4 * 5 * params + batch * (4 * (2 * state + 2) + 8) + capacity + 8 * envs;
    let per_member = 4 * capacity * (2 * state + 2) + 4 * envs * state;
    let team = u64::from(trainer.team_size);
    members as u64 * (team * per_agent + per_member)
}

/// Everything that evolves during one member's run but its learner's share
/// (networks, optimiser, memory, agents' generators); what its checkpoint saves,
/// with that share.
struct Member<'s, 'a> {
    spec: &'s RunSpec<'a>,
    regions_rng: ChaCha8Rng,
    episodes: Vec<EpisodeRecord>,
    env_steps: u64,
    steps_owed: u64,
    train_secs_before: f64,
    resumed_from: Option<u32>,
    slots: Vec<Slot>,
    /// Worlds of the round in flight (0: between rounds).
    round: usize,
    next_checkpoint: u64,
    /// Set when the member has stopped: finished, or failed.
    finished: Option<Result<(), AgentError>>,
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

fn parse_word(path: &Path, text: &str) -> Result<u128, AgentError> {
    text.parse().map_err(|e| AgentError::Corrupt {
        path: path.to_path_buf(),
        reason: format!("unreadable generator position `{text}`: {e}"),
    })
}

/// A member's fresh start: its agents' initial networks and generators.
fn fresh_network(spec: &RunSpec<'_>) -> (TeamWeights, Vec<ChaCha8Rng>) {
    let mut agent_rngs = team_rngs(spec.seed, spec.trainer.team_size as usize);
    let online = TeamWeights::new_random(spec.dqn, &mut agent_rngs);
    (online, agent_rngs)
}

/// Reads and checks `spec`'s checkpoint at `path`.
fn read_member_checkpoint(spec: &RunSpec<'_>, path: &Path) -> Result<Checkpoint, AgentError> {
    let team = spec.trainer.team_size as usize;
    let numel = team
        * layer_specs(spec.dqn)
            .iter()
            .map(|s| s.numel() as usize)
            .sum::<usize>();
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
    if c.seed != spec.seed || c.team_size != team {
        return Err(mismatch(format!(
            "belongs to seed {} with {} agents, not seed {} with {team}",
            c.seed, c.team_size, spec.seed
        )));
    }
    if c.agent_rng_words.len() != team {
        return Err(mismatch(format!(
            "holds {} agent generators for a team of {team}",
            c.agent_rng_words.len()
        )));
    }
    if saved.episodes.len() as u32 > spec.trainer.episodes {
        return Err(mismatch(format!(
            "holds {} episodes, more than the {} planned",
            saved.episodes.len(),
            spec.trainer.episodes
        )));
    }
    Ok(saved)
}

/// A member's share of the learner when it opens: its weights and generators to
/// stack and, when it resumes, what its checkpoint restores.
struct LearnerShare {
    weights: TeamWeights,
    rngs: Vec<ChaCha8Rng>,
    restored: Option<(MemberState, TeamReplay)>,
}

impl<'s, 'a> Member<'s, 'a> {
    /// The member's state and its share of the learner: fresh, or from its
    /// checkpoint when resuming.
    fn open(spec: &'s RunSpec<'a>) -> Result<(Self, LearnerShare), AgentError> {
        let team = spec.trainer.team_size as usize;
        std::fs::create_dir_all(spec.run_dir).map_err(|source| AgentError::Read {
            path: spec.run_dir.to_path_buf(),
            source,
        })?;
        remove_stale_temporaries(spec.run_dir)?;
        let (weights, mut rngs) = fresh_network(spec);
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
        let mut member = Self {
            spec,
            regions_rng: stream_rng(spec.seed, REGIONS_STREAM),
            episodes: Vec::new(),
            env_steps: 0,
            steps_owed: 0,
            train_secs_before: 0.0,
            resumed_from: None,
            slots,
            round: 0,
            next_checkpoint: 0,
            finished: None,
        };
        let path = spec.run_dir.join(CHECKPOINT_FILE);
        let mut restored = None;
        if spec.resume && path.exists() {
            let saved = read_member_checkpoint(spec, &path)?;
            let c = &saved.counters;
            let mut replay = TeamReplay::new(spec.dqn.replay_capacity, team);
            replay
                .restore(&saved.replay)
                .map_err(|reason| AgentError::Mismatch {
                    path: path.clone(),
                    reason,
                })?;
            for (rng, word) in rngs.iter_mut().zip(&c.agent_rng_words) {
                rng.set_word_pos(parse_word(&path, word)?);
            }
            member
                .regions_rng
                .set_word_pos(parse_word(&path, &c.regions_rng_word)?);
            member.env_steps = c.env_steps;
            member.steps_owed = c.steps_owed;
            member.train_secs_before = c.train_secs;
            member.resumed_from = Some(saved.episodes.len() as u32);
            let state = MemberState {
                online: saved.online,
                target: saved.target,
                adam_m: saved.adam_m,
                adam_v: saved.adam_v,
                adam_steps: c.adam_steps,
                gradient_steps: c.gradient_steps,
            };
            restored = Some((state, replay));
            member.episodes = saved.episodes;
        }
        let every = u64::from(spec.trainer.checkpoint_every_episodes.max(1));
        member.next_checkpoint = (member.episodes.len() as u64 / every + 1) * every;
        let share = LearnerShare {
            weights,
            rngs,
            restored,
        };
        Ok((member, share))
    }

    fn planned(&self) -> u32 {
        self.spec.trainer.episodes
    }

    fn checkpoint(&self, learner: &Learner, index: usize, train_secs: f64) -> Checkpoint {
        let state = learner.member_state(index);
        Checkpoint {
            counters: CheckpointCounters {
                seed: self.spec.seed,
                team_size: learner.team_size(),
                episodes_done: self.episodes.len() as u32,
                env_steps: self.env_steps,
                steps_owed: self.steps_owed,
                gradient_steps: state.gradient_steps,
                adam_steps: state.adam_steps,
                agent_rng_words: learner
                    .rngs(index)
                    .iter()
                    .map(|r| r.get_word_pos().to_string())
                    .collect(),
                regions_rng_word: self.regions_rng.get_word_pos().to_string(),
                train_secs,
            },
            online: state.online,
            target: state.target,
            adam_m: state.adam_m,
            adam_v: state.adam_v,
            replay: learner.replay(index).contents(),
            episodes: self.episodes.clone(),
            config_yaml: self.spec.config_yaml.to_owned(),
        }
    }

    /// Starts the member's next round (ALGO LOGIC), or marks it finished.
    fn start_round(&mut self, learner: &mut Learner, index: usize) -> Result<(), AgentError> {
        let done = self.episodes.len();
        let planned = self.planned() as usize;
        if done >= planned {
            self.finished = Some(Ok(()));
            return Ok(());
        }
        let dqn = self.spec.dqn;
        let team = learner.team_size();
        let first = done as u64;
        let round = (planned - done).min(self.slots.len());
        let mut regions = vec![Region::R1; team];
        for (k, slot) in self.slots.iter_mut().take(round).enumerate() {
            for r in regions.iter_mut() {
                *r = Region::ALL[self.regions_rng.random_range(0..Region::ALL.len())];
            }
            let observation = slot.world.reset_with_regions(&regions)?;
            slot.episode = first + k as u64;
            slot.epsilon = epsilon(dqn, slot.episode);
            slot.state = to_f32(&observation);
            slot.episode_return = 0.0;
            slot.running = true;
            slot.record = None;
        }
        self.round = round;
        learner.set_member_learning_rate(index, learning_rate(dqn, first, self.planned()));
        Ok(())
    }

    /// Steps every running world of the member once (act, step, store); returns the
    /// gradient steps it now owes.
    fn step_worlds(
        &mut self,
        learner: &mut Learner,
        index: usize,
        on_episode: &dyn Fn(),
    ) -> Result<u64, AgentError> {
        let running: Vec<usize> = (0..self.round).filter(|&k| self.slots[k].running).collect();
        let width = running.len();
        let mut states = Vec::with_capacity(width * STATE_DIM as usize);
        let mut epsilons = Vec::with_capacity(width);
        for (j, &k) in running.iter().enumerate() {
            let slot = &mut self.slots[k];
            if let Some(e) = epsilon_at_step(self.spec.dqn, self.env_steps + j as u64) {
                slot.epsilon = e;
            }
            states.extend_from_slice(&slot.state);
            epsilons.push(slot.epsilon);
        }
        // Act: one forward pass of the member's agents over its running worlds.
        let actions = learner.act(index, &states, &epsilons);
        let team = learner.team_size();
        let mut regions = vec![Region::R1; team];
        for (j, &k) in running.iter().enumerate() {
            let slot = &mut self.slots[k];
            let actions = &actions[j * team..(j + 1) * team];
            for (region, &a) in regions.iter_mut().zip(actions) {
                *region = Region::ALL[a as usize];
            }
            let outcome = slot.world.step(&regions)?;
            let next = to_f32(&outcome.observation);
            let reward = outcome.reward.total as f32;
            learner.store(index, &slot.state, actions, reward, &next, outcome.terminal);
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
        // Gradient steps owed to the transitions just collected; those owed
        // before `learning_starts` transitions were collected are dropped.
        let train_every = u64::from(self.spec.dqn.train_every_steps.max(1));
        self.env_steps += width as u64;
        self.steps_owed += width as u64;
        let owed = self.steps_owed / train_every;
        self.steps_owed -= owed * train_every;
        let learning = self.env_steps >= self.spec.dqn.learning_starts as u64;
        Ok(if learning { owed } else { 0 })
    }

    /// Ends the member's round if its last episode has ended, writing its
    /// checkpoint when one is due (TRY NOT TO MODIFY: checkpoint between
    /// rounds).
    fn end_round_if_over(
        &mut self,
        learner: &Learner,
        index: usize,
        secs_now: f64,
    ) -> Result<bool, AgentError> {
        if self.slots.iter().take(self.round).any(|slot| slot.running) {
            return Ok(false);
        }
        self.episodes.extend(
            self.slots
                .iter()
                .take(self.round)
                .filter_map(|slot| slot.record),
        );
        self.round = 0;
        let done = self.episodes.len() as u64;
        if done >= self.next_checkpoint || done == u64::from(self.planned()) {
            let secs = self.train_secs_before + secs_now;
            // The CSV first: once a checkpoint exists, so does a whole CSV
            // (at most one checkpoint ahead of it, and a resume rewrites it
            // from the checkpoint's own log).
            write_episodes_csv(&self.spec.run_dir.join(EPISODES_CSV), &self.episodes)?;
            write_checkpoint(
                &self.spec.run_dir.join(CHECKPOINT_FILE),
                &self.checkpoint(learner, index, secs),
            )?;
            let every = u64::from(self.spec.trainer.checkpoint_every_episodes.max(1));
            self.next_checkpoint = (done / every + 1) * every;
        }
        Ok(true)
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
    boxpush_files::write_bytes(path, &text)?;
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
    let saved = read_member_checkpoint(spec, &path)?;
    Ok(Some(saved.episodes.len() as u32))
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
    train_stack(std::slice::from_ref(spec), on_episode)
        .pop()
        .unwrap_or_else(|| Err(AgentError::Stack("no run to train".to_owned())))
}

/// Trains the teams of `specs` as one stack (see the module docs); the
/// specs must share their world, DQN and trainer parameters, and differ in
/// seed and folder. Returns one result per spec, in order: a seed whose
/// checkpoint or world fails stops alone, the others go on.
pub fn train_stack(
    specs: &[RunSpec<'_>],
    on_episode: &dyn Fn(),
) -> Vec<Result<RunOutcome, AgentError>> {
    let started = Instant::now();
    let Some(first) = specs.first() else {
        return Vec::new();
    };
    let mismatched = specs
        .iter()
        .any(|s| s.dqn != first.dqn || s.trainer != first.trainer || s.world != first.world);
    if mismatched {
        return specs
            .iter()
            .map(|_| {
                Err(AgentError::Stack(
                    "the runs of one stack must share their world, DQN and trainer parameters"
                        .to_owned(),
                ))
            })
            .collect();
    }
    let mut results: Vec<Option<Result<RunOutcome, AgentError>>> =
        (0..specs.len()).map(|_| None).collect();
    let (mut members, spec_of, mut learner) = open_stack(specs, &mut results);

    // Lockstep ticks until every member has finished. Each member is
    // charged an equal share of the stack's time.
    let stack_size = members.len().max(1) as f64;
    while members.iter().any(|m| m.finished.is_none()) {
        tick(&mut members, &mut learner, on_episode, || {
            started.elapsed().as_secs_f64() / stack_size
        });
    }
    let share = started.elapsed().as_secs_f64() / stack_size;
    for (index, member) in members.into_iter().enumerate() {
        let spec = spec_of[index];
        results[spec] = Some(member.outcome(&learner, index, share));
    }
    results
        .into_iter()
        .map(|r| r.unwrap_or_else(|| Err(AgentError::Stack("run not trained".to_owned()))))
        .collect()
}

/// Opens every member of `specs` and stacks their shares in one learner; a member that
/// cannot open is reported in `results` and left out. Returns the members, the index in
/// `specs` of each, and the learner.
fn open_stack<'s, 'a>(
    specs: &'s [RunSpec<'a>],
    results: &mut [Option<Result<RunOutcome, AgentError>>],
) -> (Vec<Member<'s, 'a>>, Vec<usize>, Learner) {
    let mut members = Vec::with_capacity(specs.len());
    let mut shares = Vec::with_capacity(specs.len());
    let mut restored = Vec::with_capacity(specs.len());
    let mut spec_of = Vec::with_capacity(specs.len());
    for (i, spec) in specs.iter().enumerate() {
        match Member::open(spec) {
            Ok((member, share)) => {
                members.push(member);
                shares.push((share.weights, share.rngs));
                restored.push(share.restored);
                spec_of.push(i);
            }
            Err(error) => results[i] = Some(Err(error)),
        }
    }
    let mut learner = Learner::stacked(specs[0].dqn, shares);
    for (index, restored) in restored.into_iter().enumerate() {
        if let Some((state, replay)) = restored {
            learner.restore_member(index, &state);
            *learner.replay_mut(index) = replay;
        }
    }
    (members, spec_of, learner)
}

/// One lockstep tick of the stack: every running member steps its worlds, then the
/// gradient steps they owe run as stacked updates (the j-th serving every member that
/// owes more than j), then rounds that ended write their checkpoints. `secs_now` is
/// each member's share of the stack's time so far.
fn tick(
    members: &mut [Member<'_, '_>],
    learner: &mut Learner,
    on_episode: &dyn Fn(),
    secs_now: impl Fn() -> f64,
) {
    let owed: Vec<u64> = members
        .iter_mut()
        .enumerate()
        .map(|(index, member)| member.step(learner, index, on_episode))
        .collect();
    let most = owed.iter().copied().max().unwrap_or(0);
    for j in 0..most {
        let work: Vec<usize> = (0..members.len()).filter(|&m| owed[m] > j).collect();
        let _losses = learner.update(&work);
    }
    let secs_now = secs_now();
    for (index, member) in members.iter_mut().enumerate() {
        if member.finished.is_some() || member.round == 0 {
            continue;
        }
        if let Err(error) = member.end_round_if_over(learner, index, secs_now) {
            member.finished = Some(Err(error));
        }
    }
}

impl Member<'_, '_> {
    /// The member's part of a tick: its next round if it is between rounds, then a step
    /// of its worlds. Returns the gradient steps it owes (none once finished).
    fn step(&mut self, learner: &mut Learner, index: usize, on_episode: &dyn Fn()) -> u64 {
        if self.finished.is_some() {
            return 0;
        }
        if self.round == 0 {
            if let Err(error) = self.start_round(learner, index) {
                self.finished = Some(Err(error));
            }
            if self.finished.is_some() {
                return 0;
            }
        }
        match self.step_worlds(learner, index, on_episode) {
            Ok(owed) => owed,
            Err(error) => {
                self.finished = Some(Err(error));
                0
            }
        }
    }

    /// The finished member's outputs: its weights saved, its episodes and times;
    /// `share` is its share of the stack's time in this session.
    fn outcome(
        mut self,
        learner: &Learner,
        index: usize,
        share: f64,
    ) -> Result<RunOutcome, AgentError> {
        let spec = self.spec;
        self.finished.take().unwrap_or(Ok(()))?;
        let planned = self.planned();
        let complete_before = self.resumed_from == Some(planned);
        if complete_before {
            // Already complete: rewrite the outputs from the checkpoint.
            write_episodes_csv(&spec.run_dir.join(EPISODES_CSV), &self.episodes)?;
        }
        let team = learner.member_network(index);
        save_team(spec.run_dir, &team)?;
        let session_secs = if complete_before { 0.0 } else { share };
        Ok(RunOutcome {
            episodes: self.episodes,
            team,
            resumed_from: self.resumed_from,
            session_secs,
            total_train_secs: self.train_secs_before + session_secs,
            gradient_steps: learner.member_gradient_steps(index),
        })
    }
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

    #[test]
    fn default_stacks_stay_within_the_cache_budget_and_balance_the_jobs() {
        // One agent a team: every seed of a job in one stack.
        assert_eq!(default_stack_size(1, 10, 2), 5);
        assert_eq!(default_stack_size(1, 100, 1), 20);
        // 20 agents: one seed a stack.
        assert_eq!(default_stack_size(20, 10, 2), 1);
        // 10 agents, 10 seeds, 2 jobs: stacks of 2 would make 5 stacks
        // (3 on one thread, 2 on the other); stacks of 1 make 10.
        assert_eq!(default_stack_size(10, 10, 2), 1);
        assert_eq!(default_stack_size(5, 12, 2), 3);
        assert_eq!(default_stack_size(5, 8, 1), 4);
        for team in [1, 3, 7, 20, 500] {
            for seeds in [1, 2, 9, 10, 100] {
                for jobs in [1, 2, 3] {
                    let size = default_stack_size(team, seeds, jobs);
                    assert!(size >= 1 && size <= seeds);
                    assert!(size * team <= DEFAULT_STACK_AGENTS || size == 1);
                }
            }
        }
    }

    #[test]
    fn every_stack_runs_once_and_results_come_in_stack_order() {
        let stacks: Vec<u64> = (0..23).collect();
        let runs = AtomicUsize::new(0);
        let results = run_stacks(&stacks, 4, |&stack| {
            runs.fetch_add(1, Ordering::SeqCst);
            // Later stacks finish first, so completion order is not stack order.
            std::thread::sleep(std::time::Duration::from_millis(23 - stack));
            stack * 10
        });
        assert_eq!(runs.load(Ordering::SeqCst), 23);
        assert_eq!(results, (0..23).map(|s| s * 10).collect::<Vec<_>>());
        assert!(run_stacks(&[] as &[u64], 3, |&s| s).is_empty());
    }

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

    fn spec<'a>(
        world: &'a WorldParams,
        dqn: &'a DqnConfig,
        trainer: &'a TrainerParams,
        seed: u64,
        dir: &'a Path,
        resume: bool,
    ) -> RunSpec<'a> {
        RunSpec {
            world,
            dqn,
            trainer,
            seed,
            run_dir: dir,
            config_yaml: "test",
            resume,
        }
    }

    /// The authors' schedule: epsilon per environment step after a random
    /// warm-up, and no gradient step before `learning_starts` transitions,
    /// even when that exceeds the replay memory.
    #[test]
    fn the_step_schedule_explores_at_random_through_the_warmup_then_decays() {
        let mut dqn = tiny_config(true);
        dqn.epsilon_decay_steps = 30;
        dqn.random_steps = 36; // three 12-step episodes in one world
        dqn.epsilon_end = 0.0;
        dqn.replay_capacity = 8;
        dqn.learning_starts = 36;
        let trainer = tiny_trainer(6, 1);
        let world = world();
        let dir = tempfile::tempdir().expect("dir");
        let out =
            train_run(&spec(&world, &dqn, &trainer, 2, dir.path(), false), &|| {}).expect("train");
        let eps: Vec<f64> = out.episodes.iter().map(|e| e.epsilon).collect();
        let lengths: Vec<u32> = out.episodes.iter().map(|e| e.length).collect();
        assert!(lengths[..3].iter().all(|&l| l == 12), "{lengths:?}");
        // An episode records the epsilon of its last step.
        assert_eq!(&eps[..3], &[1.0, 1.0, 1.0]);
        let steps: u64 = lengths[..4].iter().map(|&l| u64::from(l)).sum();
        let expected = 1.0 - (steps - 36) as f64 / 30.0;
        assert!((eps[3] - expected.max(0.0)).abs() < 1e-12, "{eps:?}");
        // One gradient step per transition from the 36th on (train every step).
        let total: u64 = lengths.iter().map(|&l| u64::from(l)).sum();
        assert_eq!(out.gradient_steps, total - 35);
    }

    #[test]
    fn a_seed_learns_the_same_bits_whichever_seeds_share_its_stack() {
        let dqn = tiny_config(true);
        let trainer = tiny_trainer(7, 2);
        let world = world();
        let dirs: Vec<tempfile::TempDir> =
            (0..6).map(|_| tempfile::tempdir().expect("dir")).collect();
        let alone = run(dirs[0].path(), 3, 7, 2, false);
        // Seed 3 in the middle of three, then first of two beside a seed
        // that resumes half-way (so their rounds, and their updates, are out
        // of step: some updates serve one member only).
        let middle = train_stack(
            &[
                spec(&world, &dqn, &trainer, 1, dirs[1].path(), false),
                spec(&world, &dqn, &trainer, 3, dirs[2].path(), false),
                spec(&world, &dqn, &trainer, 5, dirs[3].path(), false),
            ],
            &|| {},
        );
        let _partial = run(dirs[4].path(), 8, 4, 2, false);
        let beside_resumed = train_stack(
            &[
                spec(&world, &dqn, &trainer, 3, dirs[5].path(), false),
                spec(&world, &dqn, &trainer, 8, dirs[4].path(), true),
            ],
            &|| {},
        );
        let middle: Vec<RunOutcome> = middle.into_iter().map(|r| r.expect("train")).collect();
        let pair: Vec<RunOutcome> = beside_resumed
            .into_iter()
            .map(|r| r.expect("train"))
            .collect();
        for (what, outcome) in [
            ("middle of three", &middle[1]),
            ("beside a resumed seed", &pair[0]),
        ] {
            assert_eq!(
                outcome.team.flat_values(),
                alone.team.flat_values(),
                "{what}"
            );
            assert_eq!(outcome.episodes, alone.episodes, "{what}");
            assert_eq!(outcome.gradient_steps, alone.gradient_steps, "{what}");
        }
        assert_eq!(pair[1].resumed_from, Some(4));
        let seed8 = run(dirs[0].path().join("8").as_path(), 8, 7, 2, false);
        assert_eq!(pair[1].team.flat_values(), seed8.team.flat_values());
        assert_ne!(middle[0].team.flat_values(), middle[1].team.flat_values());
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
