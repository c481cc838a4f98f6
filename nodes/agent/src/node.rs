//! The agent ROS 2 node, `/team/agent_<id>`: one agent in its own process, with its own
//! learner, in lockstep with box_world (docs/lockstep.md).
//!
//! What it does with each state, what it publishes and when it learns is
//! [`crate::protocol`]'s, without DDS; this module is the DDS around it: the topics, the
//! parameters, and a short select loop that feeds the protocol the states waiting and
//! publishes its answers.
//!
//! Parameters, declared up front: `id`, `team_size`, `weights_path` and `seed` (read-only),
//! and `mode` (`greedy` or `train`), `epsilon` (a rate in [0, 1], or -1 for the config's
//! schedule in train mode and 0 in greedy mode) and `publish_decisions` (Q-values and choice
//! of every step on `/team/agent_<id>/decision`), which `ros2 param set` changes while it
//! runs.

use std::future::Future;
use std::path::PathBuf;
use std::pin::Pin;
use std::sync::{Arc, Mutex};

use boxpush_msgs::{
    agent_decision_topic, agent_node_name, AgentDecision, BoxState, PushChoice, PUSH_CHOICE_TOPIC,
    STATE_TOPIC, TEAM_NAMESPACE,
};
use boxpush_node::ros2_client::{Node, ParameterValue, Publisher, Subscription};
use boxpush_node::{ros_log, topic, NodeError, NodeParameters, RosLogger, RosNode};
use futures::StreamExt;
use tokio::signal::unix::Signal;

use crate::protocol::{check_epsilon, Protocol, Settings};
pub use crate::protocol::{AgentRunSummary, Mode};
use crate::{DqnConfig, Learner};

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

/// Runs the agent until `stop` completes. Must run inside a tokio runtime with time
/// enabled.
pub async fn run<F: Future<Output = ()>>(
    options: AgentNodeOptions,
    learner: Learner,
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
    let mut protocol = Protocol::new(
        options.id,
        &options.dqn,
        options.planned_episodes,
        options.mode,
        learner,
    );
    let mut stop = std::pin::pin!(stop);
    // RustDDS's event loop ends when its poll is interrupted, which Linux does after a
    // SIGSTOP and SIGCONT (signal(7): epoll_wait fails with EINTR). So on SIGCONT the
    // agent builds a new participant and rejoins at the next step, as a restarted agent
    // would.
    let mut resumed =
        tokio::signal::unix::signal(tokio::signal::unix::SignalKind::from_raw(libc_sigcont()))
            .map_err(NodeError::Signals)?;
    while session(
        &options,
        &settings,
        &mut protocol,
        stop.as_mut(),
        &mut resumed,
    )
    .await?
    {
        tracing::warn!(
            "resumed after a stop (SIGCONT): rebuilding the DDS participant; rejoining at the \
             next step"
        );
    }
    Ok(protocol.summary())
}

/// One DDS participant's life: its topics, then states served until `stop` completes
/// (`false`) or a SIGCONT arrives on `resumed` (`true`: a session anew).
async fn session<F: Future<Output = ()>>(
    options: &AgentNodeOptions,
    settings: &Arc<Mutex<Settings>>,
    protocol: &mut Protocol,
    stop: Pin<&mut F>,
    resumed: &mut Signal,
) -> Result<bool, AgentNodeError> {
    let mut ros = RosNode::start(
        options.domain_id,
        TEAM_NAMESPACE,
        &agent_node_name(options.id),
        node_options(options, settings),
    )?;
    let log = ros.logger();
    let topics = Topics::open(ros.node_mut(), options.id)?;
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
    let outcome = serve(&topics, &log, settings, protocol, stop, resumed).await;
    // Entities before the participant, or RustDDS complains about orphaned writers.
    drop(topics);
    drop(log);
    ros.shutdown().await;
    outcome
}

/// The agent's topics.
struct Topics {
    states: Subscription<BoxState>,
    choices: Publisher<PushChoice>,
    decisions: Publisher<AgentDecision>,
    decision_topic: String,
}

impl Topics {
    fn open(node: &mut Node, id: u32) -> Result<Self, NodeError> {
        // The state subscription first: once box_world sees our choice publisher, it can
        // count on our state reader too (docs/lockstep.md, start-up).
        let states = topic::subscription::<BoxState>(node, STATE_TOPIC)?;
        let decision_topic = agent_decision_topic(id);
        let decisions = topic::publisher::<AgentDecision>(node, &decision_topic)?;
        let choices = topic::publisher::<PushChoice>(node, PUSH_CHOICE_TOPIC)?;
        Ok(Self {
            states,
            choices,
            decisions,
            decision_topic,
        })
    }
}

/// The select loop: each state, with any newer ones already waiting, goes to the
/// protocol, and its answer out on the topics; until `stop` (`false`) or SIGCONT
/// (`true`).
async fn serve<F: Future<Output = ()>>(
    topics: &Topics,
    log: &RosLogger,
    settings: &Arc<Mutex<Settings>>,
    protocol: &mut Protocol,
    mut stop: Pin<&mut F>,
    resumed: &mut Signal,
) -> Result<bool, AgentNodeError> {
    let mut stream = Box::pin(topics.states.async_stream());
    loop {
        let sample = tokio::select! {
            biased;
            () = stop.as_mut() => return Ok(false),
            Some(()) = resumed.recv() => return Ok(true),
            sample = stream.next() => sample,
        };
        let Some(sample) = sample else {
            return Ok(false);
        };
        let Ok((state, _)) = sample else {
            tracing::debug!("an undecodable state");
            continue;
        };
        let mut waiting = vec![state];
        while let Ok(Some((newer, _))) = topics.states.take() {
            waiting.push(newer);
        }
        let now = settings.lock().map(|s| s.clone()).unwrap_or(Settings {
            mode: Mode::Greedy,
            epsilon: 0.0,
            publish_decisions: false,
        });
        let reply = protocol.on_states(waiting, &now);
        if let Some(mode) = reply.mode_changed {
            ros_log!(log, Info, "mode is now {}", mode.as_str());
        }
        let Some(answer) = reply.answer else {
            continue;
        };
        match topic::publish(&topics.choices, PUSH_CHOICE_TOPIC, answer.choice.clone()).await {
            Ok(true) => protocol.published(&answer),
            Ok(false) => tracing::warn!("DDS did not take a choice in time; dropped it"),
            Err(err) => return Err(err.into()),
        }
        if let Some(decision) = answer.decision {
            topic::publish(&topics.decisions, &topics.decision_topic, decision).await?;
        }
    }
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
