//! The agent ROS 2 node, `/team/agent_<id>`: one agent in its own process, with its own
//! Q-network ([`LoneAgent`]), in lockstep with box_world (docs/lockstep.md).
//!
//! It answers every `/box_world/state` that is not the end of an episode with a
//! [`PushChoice`] for that state's episode and step on `/team/push_choice`. In greedy mode it
//! acts on the trainer's weights; in train mode it also learns online from the state and
//! reward stream with the trainer's algorithm ([`LoneAgent::learn`]). When it has fallen
//! behind (stopped, or slow), it answers only the newest state it holds, so it rejoins at
//! the next step instead of sending late choices.
//!
//! Parameters, declared up front: `id`, `team_size`, `weights_path` and `seed` (read-only),
//! and `mode` (`greedy` or `train`), `epsilon` (a rate in [0, 1], or -1 for the config's
//! schedule in train mode and 0 in greedy mode) and `publish_decisions` (Q-values and choice
//! of every step on `/team/agent_<id>/decision`), which `ros2 param set` changes while it
//! runs.

use std::future::Future;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};

use boxpush_msgs::{
    agent_decision_topic, agent_node_name, AgentDecision, BoxState, PushChoice, PUSH_CHOICE_TOPIC,
    STATE_TOPIC, TEAM_NAMESPACE,
};
use boxpush_node::ros2_client::ParameterValue;
use boxpush_node::{ros_log, topic, NodeError, NodeParameters, RosNode};
use futures::StreamExt;

use crate::epsilon::epsilon;
use crate::{DqnConfig, LoneAgent};

/// How the agent acts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Acts on its network, learns nothing.
    Greedy,
    /// Explores and learns online.
    Train,
}

impl Mode {
    /// The parameter's spelling.
    pub fn as_str(self) -> &'static str {
        match self {
            Mode::Greedy => "greedy",
            Mode::Train => "train",
        }
    }

    /// Parses the parameter's spelling.
    pub fn parse(text: &str) -> Result<Mode, String> {
        match text {
            "greedy" => Ok(Mode::Greedy),
            "train" => Ok(Mode::Train),
            other => Err(format!(
                "mode must be \"greedy\" or \"train\", got {other:?}"
            )),
        }
    }
}

/// How the node is run.
#[derive(Debug, Clone)]
pub struct AgentNodeOptions {
    /// The agent's id within the team, `0..team_size`.
    pub id: u32,
    /// Agents in the team.
    pub team_size: u32,
    /// The learning hyperparameters (the config's `agent` section).
    pub dqn: DqnConfig,
    /// The mode it starts in.
    pub mode: Mode,
    /// Exploration rate; negative for the schedule (see the module docs).
    pub epsilon: f64,
    /// Where its weights came from (reported as a parameter), if anywhere.
    pub weights_path: Option<PathBuf>,
    /// The run's root seed (the agent draws from its own stream of it).
    pub seed: u64,
    /// Training episodes planned (for the learning-rate schedule).
    pub planned_episodes: u32,
    /// Publish every decision on the debug topic from the start.
    pub publish_decisions: bool,
    /// The DDS domain.
    pub domain_id: u16,
}

/// What a run of the node did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AgentRunSummary {
    /// Choices published.
    pub choices: u64,
    /// Of them, drawn at random (exploration).
    pub explored: u64,
    /// States skipped because a newer one was already waiting.
    pub skipped_states: u64,
    /// Transitions learned from.
    pub transitions: u64,
    /// Gradient steps taken.
    pub gradient_steps: u64,
}

/// The settings `ros2 param set` can change while the node runs.
#[derive(Debug, Clone)]
struct Settings {
    mode: Mode,
    epsilon: f64,
    publish_decisions: bool,
}

fn check_epsilon(value: f64) -> Result<f64, String> {
    if value == -1.0 || (0.0..=1.0).contains(&value) {
        Ok(value)
    } else {
        Err(format!(
            "epsilon must be within [0, 1], or -1 for the schedule; got {value}"
        ))
    }
}

fn apply_setting(
    settings: &mut Settings,
    name: &str,
    value: &ParameterValue,
) -> Result<(), String> {
    match (name, value) {
        ("mode", ParameterValue::String(text)) => settings.mode = Mode::parse(text)?,
        ("epsilon", ParameterValue::Double(v)) => settings.epsilon = check_epsilon(*v)?,
        ("publish_decisions", ParameterValue::Boolean(b)) => settings.publish_decisions = *b,
        ("id" | "team_size" | "weights_path" | "seed", _) => {
            return Err(format!(
                "{name} is read-only: restart the agent to change it"
            ))
        }
        _ => return Err(format!("{name} cannot be set to {value:?}")),
    }
    Ok(())
}

/// The parameters a set may not change while the agent runs (the first ones declared).
const READ_ONLY: [&str; 4] = ["id", "team_size", "weights_path", "seed"];

fn node_options(options: &AgentNodeOptions, settings: &Arc<Mutex<Settings>>) -> NodeParameters {
    // Declared with the values in force, so a rebuilt node (after SIGCONT) keeps what
    // `ros2 param set` changed.
    let now = settings.lock().map(|s| s.clone()).unwrap_or(Settings {
        mode: options.mode,
        epsilon: options.epsilon,
        publish_decisions: options.publish_decisions,
    });
    let check = Arc::clone(settings);
    let apply = Arc::clone(settings);
    // The values declared here pass through the validator and set action once, at
    // creation; read-only ones must be let through then.
    let declared: Vec<(String, ParameterValue)> = vec![
        ("id".into(), ParameterValue::Integer(i64::from(options.id))),
        (
            "team_size".into(),
            ParameterValue::Integer(i64::from(options.team_size)),
        ),
        (
            "weights_path".into(),
            ParameterValue::String(
                options
                    .weights_path
                    .as_ref()
                    .map(|p| p.display().to_string())
                    .unwrap_or_default(),
            ),
        ),
        (
            "seed".into(),
            ParameterValue::Integer(i64::try_from(options.seed).unwrap_or(i64::MAX)),
        ),
        (
            "mode".into(),
            ParameterValue::String(now.mode.as_str().into()),
        ),
        ("epsilon".into(), ParameterValue::Double(now.epsilon)),
        (
            "publish_decisions".into(),
            ParameterValue::Boolean(now.publish_decisions),
        ),
    ];
    let read_only: Vec<(String, ParameterValue)> = declared[..READ_ONLY.len()].to_vec();
    let read_only_check = read_only.clone();
    let mut node_options = NodeParameters::new().read_only(&READ_ONLY);
    for (name, value) in &declared {
        node_options = node_options.declare_parameter(name, value.clone());
    }
    node_options
        .parameter_validator(Box::new(move |name, value| {
            if read_only_check.iter().any(|(n, v)| n == name && v == value) {
                return Ok(());
            }
            let mut trial = check.lock().map_err(|_| "poisoned".to_owned())?.clone();
            apply_setting(&mut trial, name, value)
        }))
        .parameter_set_action(Box::new(move |name, value| {
            if read_only.iter().any(|(n, v)| n == name && v == value) {
                return Ok(());
            }
            let mut settings = apply.lock().map_err(|_| "poisoned".to_owned())?;
            apply_setting(&mut settings, name, value)
        }))
}

/// Why the node failed.
#[derive(Debug, thiserror::Error)]
pub enum AgentNodeError {
    /// DDS set-up or publishing failed.
    #[error(transparent)]
    Node(#[from] NodeError),
    /// A bad option.
    #[error("{0}")]
    Options(String),
}

/// The previous step's state and action, for the next transition.
struct Pending {
    episode: u32,
    step: u32,
    state: [f32; 9],
    action: u8,
}

fn to_f32(state: &[f64; 9]) -> [f32; 9] {
    state.map(|v| v as f32)
}

/// Runs the agent until `stop` completes. Must run inside a tokio runtime with time
/// enabled.
pub async fn run<F: Future<Output = ()>>(
    options: AgentNodeOptions,
    mut agent: LoneAgent,
    stop: F,
) -> Result<AgentRunSummary, AgentNodeError> {
    if options.id >= options.team_size {
        return Err(AgentNodeError::Options(format!(
            "agent id {} is not in a team of {} (ids 0..{})",
            options.id,
            options.team_size,
            options.team_size.saturating_sub(1)
        )));
    }
    check_epsilon(options.epsilon).map_err(AgentNodeError::Options)?;
    let settings = Arc::new(Mutex::new(Settings {
        mode: options.mode,
        epsilon: options.epsilon,
        publish_decisions: options.publish_decisions,
    }));
    let mut summary = AgentRunSummary {
        choices: 0,
        explored: 0,
        skipped_states: 0,
        transitions: 0,
        gradient_steps: 0,
    };
    let mut pending: Option<Pending> = None;
    let mut last_mode = options.mode;
    let mut stop = std::pin::pin!(stop);
    // RustDDS's event loop ends when its poll is interrupted, which Linux does after a
    // SIGSTOP and SIGCONT (signal(7): epoll_wait fails with EINTR). So on SIGCONT the
    // agent builds a new participant and rejoins at the next step, as a restarted agent
    // would.
    let mut resumed =
        tokio::signal::unix::signal(tokio::signal::unix::SignalKind::from_raw(libc_sigcont()))
            .map_err(NodeError::Signals)?;
    let result: Result<(), AgentNodeError> = 'session: loop {
        let mut ros = match RosNode::start(
            options.domain_id,
            TEAM_NAMESPACE,
            &agent_node_name(options.id),
            node_options(&options, &settings),
        ) {
            Ok(ros) => ros,
            Err(err) => break 'session Err(err.into()),
        };
        let log = ros.logger();
        let node = ros.node_mut();
        // The state subscription first: once box_world sees our choice publisher, it can
        // count on our state reader too (docs/lockstep.md, start-up).
        let states = match topic::subscription::<BoxState>(node, STATE_TOPIC) {
            Ok(x) => x,
            Err(err) => break 'session Err(err.into()),
        };
        let decision_topic = agent_decision_topic(options.id);
        let decisions = match topic::publisher::<AgentDecision>(node, &decision_topic) {
            Ok(x) => x,
            Err(err) => break 'session Err(err.into()),
        };
        let choices = match topic::publisher::<PushChoice>(node, PUSH_CHOICE_TOPIC) {
            Ok(x) => x,
            Err(err) => break 'session Err(err.into()),
        };
        ros_log!(
            log,
            Info,
            "{} ready: mode {}, epsilon {}, weights {}",
            ros.fully_qualified_name(),
            options.mode.as_str(),
            options.epsilon,
            options
                .weights_path
                .as_ref()
                .map_or("none (fresh network)".to_owned(), |p| p
                    .display()
                    .to_string())
        );

        let mut stream = Box::pin(states.async_stream());
        let outcome: Result<bool, AgentNodeError> = loop {
            let sample = tokio::select! {
                biased;
                () = &mut stop => break Ok(false),
                Some(()) = resumed.recv() => break Ok(true),
                sample = stream.next() => sample,
            };
            let Some(sample) = sample else {
                break Ok(false);
            };
            let Ok((mut state, _)) = sample else {
                tracing::debug!("an undecodable state");
                continue;
            };
            // Several states waiting: the episode's last state arrives with the next episode's
            // first, or the agent fell behind. Learn from each in order, answer only the newest.
            let mut waiting = vec![state];
            while let Ok(Some((newer, _))) = states.take() {
                waiting.push(newer);
            }
            let settings = settings.lock().map(|s| s.clone()).unwrap_or(Settings {
                mode: Mode::Greedy,
                epsilon: 0.0,
                publish_decisions: false,
            });
            if settings.mode != last_mode {
                ros_log!(log, Info, "mode is now {}", settings.mode.as_str());
                last_mode = settings.mode;
            }
            let newest = waiting.len() - 1;
            summary.skipped_states += waiting[..newest].iter().filter(|s| !s.done).count() as u64;
            for older in &waiting {
                if settings.mode == Mode::Train {
                    if let Some(p) = pending.take() {
                        if p.episode == older.episode && p.step + 1 == older.step {
                            agent.learn(
                                (
                                    &p.state,
                                    p.action,
                                    older.reward as f32,
                                    &to_f32(&older.state),
                                    older.success,
                                ),
                                u64::from(older.episode),
                                options.planned_episodes,
                            );
                        }
                    }
                }
            }
            if settings.mode != Mode::Train {
                pending = None;
            }
            state = waiting.swap_remove(newest);
            let observation = to_f32(&state.state);
            if state.done {
                continue;
            }
            let rate = match (settings.mode, settings.epsilon) {
                (_, e) if e >= 0.0 => e,
                (Mode::Train, _) => epsilon(&options.dqn, u64::from(state.episode)),
                (Mode::Greedy, _) => 0.0,
            };
            let decision = if settings.mode == Mode::Greedy && rate == 0.0 {
                // The evaluator's forward pass; it draws nothing, so a greedy agent's stream
                // stays where training left it.
                agent.greedy(&observation)
            } else {
                agent.decide(&observation, rate)
            };
            let region = decision.action + 1;
            let choice = PushChoice {
                agent_id: options.id,
                episode: state.episode,
                step: state.step,
                region,
            };
            match topic::publish(&choices, PUSH_CHOICE_TOPIC, choice).await {
                Ok(true) => {
                    summary.choices += 1;
                    summary.explored += u64::from(decision.explored);
                }
                Ok(false) => tracing::warn!("DDS did not take a choice in time; dropped it"),
                Err(err) => break Err(err.into()),
            }
            if settings.publish_decisions {
                let message = AgentDecision {
                    agent_id: options.id,
                    episode: state.episode,
                    step: state.step,
                    q_values: decision.q_values.map(f64::from),
                    region,
                    explored: decision.explored,
                    epsilon: rate,
                };
                if let Err(err) = topic::publish(&decisions, &decision_topic, message).await {
                    break Err(err.into());
                }
            }
            if settings.mode == Mode::Train {
                pending = Some(Pending {
                    episode: state.episode,
                    step: state.step,
                    state: observation,
                    action: decision.action,
                });
            }
        };
        // Entities before the participant, or RustDDS complains about orphaned writers.
        drop(stream);
        drop((states, decisions, choices));
        drop(log);
        ros.shutdown().await;
        match outcome {
            Ok(true) => tracing::warn!(
                "resumed after a stop (SIGCONT): rebuilding the DDS participant; rejoining at \
                 the next step"
            ),
            Ok(false) => break Ok(()),
            Err(err) => break Err(err),
        }
    };
    summary.transitions = agent.transitions();
    summary.gradient_steps = agent.gradient_steps();
    result.map(|()| summary)
}

/// SIGCONT's number (18 on every Linux architecture boxpush runs on, 19 on the BSDs and
/// macOS).
fn libc_sigcont() -> i32 {
    if cfg!(any(
        target_os = "macos",
        target_os = "freebsd",
        target_os = "openbsd"
    )) {
        19
    } else {
        18
    }
}
