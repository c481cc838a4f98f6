//! The box_world ROS 2 node, `/box_world`: runs [`BoxWorld`] in lockstep with the team over
//! DDS (docs/lockstep.md).
//!
//! Each step it publishes the [`BoxState`] on `/box_world/state`, collects one
//! [`PushChoice`] per agent from `/team/push_choice` through [`Lockstep`] (up to
//! `lockstep.choice_timeout_ms`; a missing agent does not push), steps the world, and
//! publishes the step's [`RotationEvent`] on `/box_world/rotation`. Absent agents and dropped
//! choices go to `/box_world/diagnostics` ([`LockstepStatus`]) and to rosout. The service
//! `/box_world/reset` reseeds the world and starts a new episode.
//!
//! For RViz and Foxglove ([`crate::markers`]) it publishes `/box_world/markers` (the
//! scenery once, transient-local; the box and the agents at their regions after every
//! state; the box's trace every 10 steps) and `/tf` (`world` → `box`), unless
//! `publish_markers` is false. They
//! are sent without waiting, so a slow viewer loses markers, never a lockstep step, and
//! the moving parts and `/tf` only while someone subscribes (checked every
//! [`WATCH_CHECK_STEPS`] steps).
//!
//! Parameters: every leaf of the config's `box_world` section (`push.unit_rotation_deg`,
//! `lockstep.choice_timeout_ms`, ...), declared with the config's values; `ros2 param set`
//! is checked by the same rules as the file ([`BoxWorld::new`]) and takes effect at the next
//! episode (the world is rebuilt and its random stream replayed to where it was, so a change
//! alters nothing but the parameter). `team_size`, `seed` and `episodes` are declared too,
//! read-only, and `publish_markers`, which takes effect at once.
//!
//! The world is the same [`BoxWorld`] the in-process trainer and evaluator run, created with
//! the same seed and reset once per episode, so with the same agents the node gives the same
//! trajectories as `boxpush eval`.

use std::future::Future;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use boxpush_msgs::{
    BoxState, LockstepStatus, MarkerArray, PushChoice, ResetWorldRequest, ResetWorldResponse,
    RotationEvent, TFMessage, DIAGNOSTICS_TOPIC, MARKERS_TOPIC, PUSH_CHOICE_TOPIC, RESET_SERVICE,
    ROTATION_TOPIC, STATE_TOPIC, TF_TOPIC,
};
use boxpush_node::params::{declare, with_parameter};
use boxpush_node::ros2_client::{
    Message, Name, ParameterValue, Publisher, ServiceMapping, ServiceTypeName,
};
use boxpush_node::{ros_log, topic, NodeError, NodeParameters, RosNode};
use futures::StreamExt;
use serde::{Deserialize, Serialize};

use crate::lockstep::{Lockstep, Verdict};
use crate::markers::{
    box_transform, moving_markers, scenery_markers, trace_markers, trace_width_m, TRACE_EVERY_STEPS,
};
use crate::{BoxWorld, Observation, Region, StepOutcome, WorldError, WorldParams};

/// The node's name (no namespace: `/box_world`).
pub const NODE_NAME: &str = "box_world";

/// The line the world prints on stderr once its topics and service exist, before it waits
/// for the team. `boxpush launch` waits for it: RustDDS 0.15.1 can deadlock while a node
/// creates its endpoints during heavy discovery (Atostek/RustDDS#440), and a world stuck
/// there prints nothing and never times out.
pub const WORLD_UP_LINE: &str = "box_world is up";

/// How the node is run.
#[derive(Debug, Clone)]
pub struct WorldNodeOptions {
    /// The world (the config's `box_world` section).
    pub params: WorldParams,
    /// Agents in the team: ids `0..team_size`.
    pub team_size: usize,
    /// Seed of the world's random stream (initial regions).
    pub seed: u64,
    /// Stop after this many episodes; `None` runs until stopped.
    pub episodes: Option<u64>,
    /// The DDS domain.
    pub domain_id: u16,
    /// Readers of the state topic besides the team (a recorder, an analyst) to wait for
    /// at start-up with the team: nodes start in milliseconds, so without this the world
    /// could publish its first states before they have matched its writers.
    pub observers: usize,
    /// Publish the markers and `/tf` (the `publish_markers` parameter's first value).
    pub publish_markers: bool,
    /// The analyst's learning region, drawn with the scenery: one outline per shape,
    /// metres (empty: none drawn).
    pub learning_region_m: Vec<Vec<(f64, f64)>>,
}

/// Why the node stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WorldStop {
    /// The planned episodes are done.
    EpisodesDone,
    /// The caller's stop future completed (a signal).
    Stopped,
}

/// What a run of the node did.
#[derive(Debug, Clone, PartialEq)]
pub struct WorldRunSummary {
    /// Episodes completed.
    pub episodes: u64,
    /// Of them, at the goal.
    pub successes: u64,
    /// The lockstep counters at the end.
    pub status: LockstepStatus,
    /// Why it stopped.
    pub stop: WorldStop,
    /// Whether the whole team was discovered before the first step.
    pub team_seen_at_start: bool,
    /// Time from the first state published to the last step, seconds.
    pub stepping_secs: f64,
    /// Samples on `/team/push_choice` that did not decode as a [`PushChoice`] (garbage from a
    /// foreign or broken peer): dropped, counted here and logged once, never applied.
    pub undecodable_choices: u64,
}

/// Why the node failed.
#[derive(Debug, thiserror::Error)]
pub enum WorldNodeError {
    /// DDS set-up or publishing failed.
    #[error(transparent)]
    Node(#[from] NodeError),
    /// The world refused its parameters or a step.
    #[error("the world: {0}")]
    World(String),
}

impl From<WorldError> for WorldNodeError {
    fn from(err: WorldError) -> Self {
        WorldNodeError::World(err.to_string())
    }
}

// ros2-client's services need its `Message` trait, which boxpush_msgs (a leaf crate) does
// not know; these transparent wrappers put the same bytes on the wire.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(transparent)]
struct ResetRequest(ResetWorldRequest);
impl Message for ResetRequest {}
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(transparent)]
struct ResetResponse(ResetWorldResponse);
impl Message for ResetResponse {}

/// The parameters `ros2 param set` may not change while the node runs.
const READ_ONLY: [&str; 3] = ["team_size", "seed", "episodes"];

/// The parameter that turns the markers and `/tf` on and off.
pub const PUBLISH_MARKERS: &str = "publish_markers";

/// The world's parameters as the node holds them: what is running and what `ros2 param
/// set` asked for.
struct LiveParams {
    pending: Mutex<WorldParams>,
    publish_markers: AtomicBool,
}

fn node_options(
    options: &WorldNodeOptions,
    live: &Arc<LiveParams>,
) -> Result<NodeParameters, NodeError> {
    let as_int = |v: u64| ParameterValue::Integer(i64::try_from(v).unwrap_or(i64::MAX));
    let mut node_options = NodeParameters::new()
        .read_only(&READ_ONLY)
        .declare_parameter("team_size", as_int(options.team_size as u64))
        .declare_parameter("seed", as_int(options.seed))
        .declare_parameter("episodes", as_int(options.episodes.unwrap_or(0)))
        .declare_parameter(
            PUBLISH_MARKERS,
            ParameterValue::Boolean(options.publish_markers),
        );
    node_options = declare(node_options, "", &options.params).map_err(|reason| {
        NodeError::dds(
            "declaring the world's parameters",
            std::io::Error::other(reason),
        )
    })?;
    let (team_size, seed) = (options.team_size, options.seed);
    let initial = (
        options.team_size as u64,
        options.seed,
        options.episodes.unwrap_or(0),
    );
    let check = Arc::clone(live);
    let apply = Arc::clone(live);
    Ok(node_options
        .parameter_validator(Box::new(move |name, value| {
            if READ_ONLY.contains(&name) {
                let unchanged = match (name, value) {
                    ("team_size", ParameterValue::Integer(v)) => *v as u64 == initial.0,
                    ("seed", ParameterValue::Integer(v)) => *v as u64 == initial.1,
                    ("episodes", ParameterValue::Integer(v)) => *v as u64 == initial.2,
                    _ => false,
                };
                return if unchanged {
                    Ok(())
                } else {
                    Err(format!(
                        "{name} is read-only: restart box_world to change it"
                    ))
                };
            }
            if name == PUBLISH_MARKERS {
                return match value {
                    ParameterValue::Boolean(_) => Ok(()),
                    _ => Err(format!("{PUBLISH_MARKERS} takes true or false")),
                };
            }
            let pending = check.pending.lock().map_err(|_| "poisoned".to_owned())?;
            let candidate = with_parameter(&*pending, name, value)?;
            BoxWorld::new(candidate, team_size, seed)
                .map(|_| ())
                .map_err(|err| format!("{name}: {err}"))
        }))
        .parameter_set_action(Box::new(move |name, value| {
            if READ_ONLY.contains(&name) {
                return Ok(());
            }
            if let (PUBLISH_MARKERS, ParameterValue::Boolean(on)) = (name, value) {
                apply.publish_markers.store(*on, Ordering::Relaxed);
                return Ok(());
            }
            let mut pending = apply.pending.lock().map_err(|_| "poisoned".to_owned())?;
            *pending = with_parameter(&*pending, name, value)?;
            Ok(())
        })))
}

fn state_message(
    episode: u32,
    step: u32,
    observation: &Observation,
    world: &BoxWorld,
    outcome: Option<&StepOutcome>,
) -> BoxState {
    let pose = world.pose();
    BoxState {
        episode,
        step,
        state: *observation,
        x_m: pose.x_m,
        y_m: pose.y_m,
        heading_deg: pose.heading_deg,
        reward: outcome.map_or(0.0, |o| o.reward.total),
        done: outcome.is_some_and(|o| o.done),
        success: outcome.is_some_and(|o| o.success),
    }
}

async fn send<T: Serialize>(
    publisher: &Publisher<T>,
    topic_name: &str,
    message: T,
) -> Result<(), NodeError> {
    if !topic::publish(publisher, topic_name, message).await? {
        tracing::warn!(
            topic = topic_name,
            "DDS did not take a sample in time; dropped it"
        );
    }
    Ok(())
}

/// The markers' and `/tf`'s publishers, and what they need between steps.
struct Visuals {
    scenery: Publisher<MarkerArray>,
    moving: Publisher<MarkerArray>,
    trace: Publisher<MarkerArray>,
    tf: Publisher<TFMessage>,
    learning_region_m: Vec<Vec<(f64, f64)>>,
    /// The box's extents and the trace's width, from the parameters the scenery was drawn
    /// with.
    box_size_m: (f64, f64),
    trace_width_m: f64,
    /// The box centre at every state of this episode.
    trace_m: Vec<(f64, f64)>,
    /// Whether anyone subscribes to the markers, and to `/tf`, as of the last look.
    markers_watched: bool,
    tf_watched: bool,
    /// Samples DDS would not take at once (a slow viewer), dropped.
    dropped: u64,
}

/// Steps between two looks at who subscribes to the markers and `/tf`: the look lists
/// every discovered reader, and a viewer that joins waits at most this long for its first
/// moving parts (the scenery it gets at once, transient-local).
const WATCH_CHECK_STEPS: u32 = 25;

/// Now, for the markers' headers: viewers show them against the wall clock.
impl Visuals {
    fn new(
        node: &mut boxpush_node::ros2_client::Node,
        options: &WorldNodeOptions,
    ) -> Result<Self, NodeError> {
        Ok(Self {
            scenery: topic::publisher::<MarkerArray>(node, MARKERS_TOPIC)?,
            moving: topic::publisher::<MarkerArray>(node, MARKERS_TOPIC)?,
            // A writer of its own: in the moving parts' keep-last-1 history a trace would
            // push out the step's box before a slow reader had it.
            trace: topic::publisher::<MarkerArray>(node, MARKERS_TOPIC)?,
            tf: topic::publisher::<TFMessage>(node, TF_TOPIC)?,
            learning_region_m: options.learning_region_m.clone(),
            box_size_m: options.params.box_size_m(),
            trace_width_m: trace_width_m(crate::scenery(&options.params).width_m),
            trace_m: Vec::new(),
            markers_watched: false,
            tf_watched: false,
            dropped: 0,
        })
    }

    /// Looks at who subscribes: moving parts and transforms nobody reads are not built.
    fn look_for_viewers(&mut self, node: &boxpush_node::ros2_client::Node) {
        self.markers_watched = node.subscription_count(MARKERS_TOPIC) > 0;
        self.tf_watched = node.subscription_count(TF_TOPIC) > 0;
    }

    /// Once, and again when the parameters change: a transient-local writer of its own
    /// keeps it for late joiners while the moving parts replace each other.
    fn publish_scenery(&mut self, params: &WorldParams) {
        let scenery = crate::scenery(params);
        self.box_size_m = params.box_size_m();
        self.trace_width_m = trace_width_m(scenery.width_m);
        let markers = scenery_markers(&scenery, &self.learning_region_m, boxpush_node::stamp_now());
        self.offer(|v| v.scenery.publish(markers).is_ok());
    }

    /// After every state: the box and the agents, and `/tf`, each if someone reads it;
    /// the trace every [`TRACE_EVERY_STEPS`] steps and at the end of the episode. Starts
    /// a new trace at step 0.
    fn publish_moving(&mut self, world: &BoxWorld, step: u32, absent: &[u32]) {
        let pose = world.pose();
        if step == 0 {
            self.trace_m.clear();
        }
        self.trace_m.push((pose.x_m, pose.y_m));
        let stamp = boxpush_node::stamp_now();
        if self.markers_watched {
            let regions: Vec<Option<Region>> = world
                .regions()
                .iter()
                .enumerate()
                .map(|(id, r)| (!absent.contains(&(id as u32))).then_some(*r))
                .collect();
            let markers = moving_markers(&pose, self.box_size_m, &regions, stamp);
            self.offer(|v| v.moving.publish(markers).is_ok());
            if step.is_multiple_of(TRACE_EVERY_STEPS) || world.is_done() {
                let trace = trace_markers(&self.trace_m, self.trace_width_m, stamp);
                self.offer(|v| v.trace.publish(trace).is_ok());
            }
        }
        if self.tf_watched {
            let tf = box_transform(&pose, stamp);
            self.offer(|v| v.tf.publish(tf).is_ok());
        }
    }

    /// One try: these are for people watching, and the lockstep must not wait on them.
    fn offer(&mut self, publish: impl FnOnce(&Self) -> bool) {
        if !publish(self) {
            self.dropped += 1;
        }
    }
}

/// History depth of the world's reader of `/team/push_choice`: far deeper than the topic's
/// (64, room for a team's choices). Anyone on the domain can write to the topic, and a
/// burst of foreign samples (a broken or hostile peer: tests/faults.rs sends 10,000) must not
/// push the team's own choices out of the reader before the world takes them; the world
/// drains the reader at every step, so the depth only bounds what a flood can cost in memory.
pub const CHOICE_READER_DEPTH: usize = 1 << 16;

/// The world's reader of the team's choices: the topic's QoS with [`CHOICE_READER_DEPTH`].
fn choice_subscription(
    node: &mut boxpush_node::ros2_client::Node,
) -> Result<boxpush_node::ros2_client::Subscription<PushChoice>, NodeError> {
    use boxpush_msgs::RosMessage;
    use boxpush_node::ros2_client::{qos::History, MessageTypeName};
    let name = Name::parse(PUSH_CHOICE_TOPIC)
        .map_err(|err| NodeError::dds(format!("naming topic {PUSH_CHOICE_TOPIC}"), err))?;
    let qos = topic::qos(PUSH_CHOICE_TOPIC);
    let dds = node
        .create_topic(
            &name,
            MessageTypeName::new(PushChoice::PACKAGE, PushChoice::NAME),
            &qos,
        )
        .map_err(|err| NodeError::dds(format!("creating topic {PUSH_CHOICE_TOPIC}"), err))?;
    let reader_qos = qos.history(History::KeepLast {
        depth: CHOICE_READER_DEPTH,
    });
    node.create_subscription::<PushChoice>(&dds, Some(reader_qos))
        .map_err(|err| {
            NodeError::dds(
                format!("creating the subscription to {PUSH_CHOICE_TOPIC}"),
                err,
            )
        })
}

/// Tracks which agents are absent, so the log says when one goes missing and when it is
/// back rather than every step.
struct AbsenceLog {
    absent: Vec<bool>,
}

/// Runs the node until the planned episodes are done or `stop` completes; `on_step` sees
/// every rotation event as it is published. Must run inside a tokio runtime with time
/// enabled.
pub async fn run<F: Future<Output = ()>>(
    options: WorldNodeOptions,
    stop: F,
    on_step: &mut dyn FnMut(&RotationEvent),
) -> Result<WorldRunSummary, WorldNodeError> {
    let team_size = options.team_size;
    let live = Arc::new(LiveParams {
        pending: Mutex::new(options.params.clone()),
        publish_markers: AtomicBool::new(options.publish_markers),
    });
    let mut world = BoxWorld::new(options.params.clone(), team_size, options.seed)?;
    let mut running_params = options.params.clone();
    let mut ros = RosNode::start(
        options.domain_id,
        "/",
        NODE_NAME,
        node_options(&options, &live)?,
    )?;
    let log = ros.logger();
    let node = ros.node_mut();
    let state_pub = topic::publisher::<BoxState>(node, STATE_TOPIC)?;
    let rotation_pub = topic::publisher::<RotationEvent>(node, ROTATION_TOPIC)?;
    let diagnostics_pub = topic::publisher::<LockstepStatus>(node, DIAGNOSTICS_TOPIC)?;
    let choices = choice_subscription(node)?;
    let mut visuals = Visuals::new(node, &options)?;
    let markers_on = || live.publish_markers.load(Ordering::Relaxed);
    let mut scenery_sent = false;
    let service_qos = boxpush_node::ros2_client::QosProfile::publisher_default()
        .history(boxpush_node::ros2_client::qos::History::KeepLast { depth: 10 });
    let service_name = Name::parse(RESET_SERVICE)
        .map_err(|err| NodeError::dds(format!("naming {RESET_SERVICE}"), err))?;
    let reset_server = node
        .create_server::<ResetRequest, ResetResponse>(
            ServiceMapping::Enhanced,
            &service_name,
            &ServiceTypeName::new(boxpush_msgs::PACKAGE_NAME, "ResetWorld"),
            service_qos.clone(),
            service_qos,
        )
        .map_err(|err| NodeError::dds(format!("creating the service {RESET_SERVICE}"), err))?;
    // Plain stderr, not the log: it must show whatever RUST_LOG filters out.
    eprintln!(
        "{WORLD_UP_LINE} on ROS domain {}: topics and service created, waiting for the team",
        options.domain_id
    );

    if markers_on() {
        visuals.publish_scenery(&options.params);
        scenery_sent = true;
    }
    let mut stop = std::pin::pin!(stop);
    let mut choice_stream = Box::pin(choices.async_stream());
    let mut reset_stream = Box::pin(reset_server.receive_request_stream());

    // Wait for the team: every agent's choice publisher discovered, and as many state
    // readers matched (plus the observers'), or the startup timeout.
    let startup = Duration::from_secs_f64(options.params.lockstep.startup_timeout_s);
    let started = tokio::time::Instant::now();
    let team_seen_at_start = loop {
        let writers = ros.node().publisher_count(PUSH_CHOICE_TOPIC);
        // By topic name: a GUID lookup errors until the spinner has seen our own writer.
        let readers = ros.node().subscription_count(STATE_TOPIC);
        if writers >= team_size && readers >= team_size + options.observers {
            // Discovery runs both ways: give the agents a moment to match our state writer.
            tokio::time::sleep(Duration::from_millis(200)).await;
            break true;
        }
        if started.elapsed() >= startup {
            ros_log!(
                log,
                Warn,
                "only {writers} of {team_size} agents discovered after {:.1} s; starting without \
                 the rest (they join at the next step they see)",
                startup.as_secs_f64()
            );
            break false;
        }
        tokio::select! {
            () = &mut stop => {
                drop((choice_stream, reset_stream));
                drop((state_pub, rotation_pub, diagnostics_pub, choices, reset_server, log, visuals));
                ros.shutdown().await;
                return Ok(WorldRunSummary {
                    episodes: 0,
                    successes: 0,
                    status: Lockstep::new(team_size).status(Vec::new()),
                    stop: WorldStop::Stopped,
                    team_seen_at_start: false,
                    stepping_secs: 0.0,
                    undecodable_choices: 0,
                });
            }
            () = tokio::time::sleep(Duration::from_millis(20)) => {}
        }
    };
    ros_log!(
        log,
        Info,
        "box_world: team of {team_size}, seed {}, {} episodes, choice timeout {} ms",
        options.seed,
        options
            .episodes
            .map_or("unlimited".to_owned(), |e| e.to_string()),
        running_params.lockstep.choice_timeout_ms
    );

    let mut lockstep = Lockstep::new(team_size);
    let mut absence = AbsenceLog {
        absent: vec![false; team_size],
    };
    let (mut episode, mut successes, mut resets_in_world) = (0u32, 0u64, 0u64);
    let mut undecodable_choices = 0u64;
    let mut world_seed = options.seed;
    let stepping_started = tokio::time::Instant::now();
    let result: Result<WorldStop, WorldNodeError> = 'episodes: loop {
        if options
            .episodes
            .is_some_and(|planned| u64::from(episode) >= planned)
        {
            break Ok(WorldStop::EpisodesDone);
        }
        // A parameter change takes effect here: a new world at the old one's place in its
        // random stream.
        let pending = live.pending.lock().map(|p| p.clone()).ok();
        if let Some(pending) = pending.filter(|p| *p != running_params) {
            let mut rebuilt = BoxWorld::new(pending.clone(), team_size, world_seed)?;
            for _ in 0..resets_in_world {
                rebuilt.reset();
            }
            world = rebuilt;
            running_params = pending;
            scenery_sent = false;
            ros_log!(
                log,
                Info,
                "new parameters take effect from episode {episode}"
            );
        }
        let timeout = Duration::from_millis(u64::from(running_params.lockstep.choice_timeout_ms));
        let mut observation = world.reset();
        resets_in_world += 1;
        let mut step = 0u32;
        send(
            &state_pub,
            STATE_TOPIC,
            state_message(episode, step, &observation, &world, None),
        )
        .await?;
        if markers_on() {
            if !scenery_sent {
                visuals.publish_scenery(&running_params);
                scenery_sent = true;
            }
            visuals.look_for_viewers(ros.node());
            visuals.publish_moving(&world, step, &[]);
        }
        loop {
            lockstep.begin(episode, step);
            let deadline = tokio::time::sleep(timeout);
            let mut deadline = std::pin::pin!(deadline);
            while !lockstep.is_complete() {
                tokio::select! {
                    biased;
                    () = &mut stop => break 'episodes Ok(WorldStop::Stopped),
                    request = reset_stream.next() => {
                        let Some(Ok((id, ResetRequest(request)))) = request else { continue };
                        world_seed = request.seed;
                        world = BoxWorld::new(running_params.clone(), team_size, world_seed)?;
                        resets_in_world = 0;
                        episode = episode.saturating_add(1);
                        let response = ResetResponse(ResetWorldResponse { accepted: true, episode });
                        if let Err(err) = reset_server.send_response(id, response) {
                            ros_log!(log, Warn, "answering {RESET_SERVICE}: {err}");
                        }
                        ros_log!(log, Info, "reset with seed {world_seed}: episode {episode} starts");
                        continue 'episodes;
                    }
                    choice = choice_stream.next() => match choice {
                        Some(Ok((choice, _info))) => {
                            if let Verdict::Rejected { why, first_of_kind: true } = lockstep.offer(&choice) {
                                ros_log!(log,
                                    Warn,
                                    "dropped a choice that {} ({choice:?}); further ones of this \
                                     kind are counted on {DIAGNOSTICS_TOPIC}, not logged",
                                    why.describe()
                                );
                            }
                        }
                        Some(Err(err)) => {
                            undecodable_choices += 1;
                            if undecodable_choices == 1 {
                                ros_log!(log,
                                    Warn,
                                    "dropped a sample on {PUSH_CHOICE_TOPIC} that does not decode \
                                     as a PushChoice ({err}); further ones are counted, not logged"
                                );
                            }
                        }
                        None => break,
                    },
                    () = &mut deadline => break,
                }
            }
            let rejected_before = lockstep.rejected_total();
            let (regions, absent) = lockstep.close();
            let before = world.pose();
            let outcome = world
                .step_with_absent(regions)
                .map_err(|err| WorldNodeError::World(err.to_string()))?;
            let unit_deg = running_params.unit_rotation_deg();
            let event = RotationEvent {
                episode,
                step,
                rotation_deg: f64::from(outcome.rotation_units) * unit_deg,
                box_x_m: before.x_m,
                box_y_m: before.y_m,
                heading_deg: before.heading_deg,
                collided: outcome.collided,
                team_size: team_size as u32,
                pushing_agents: (team_size - absent.len()) as u32,
            };
            on_step(&event);
            // The next state first: the agents decide while the world does its bookkeeping.
            // Their choices wait in the reader until the next step's collection begins.
            observation = outcome.observation;
            let pushed_step = step;
            step += 1;
            send(
                &state_pub,
                STATE_TOPIC,
                state_message(episode, step, &observation, &world, Some(&outcome)),
            )
            .await?;
            send(&rotation_pub, ROTATION_TOPIC, event).await?;
            if markers_on() {
                if step.is_multiple_of(WATCH_CHECK_STEPS) {
                    visuals.look_for_viewers(ros.node());
                }
                visuals.publish_moving(&world, step, &absent);
            }
            for id in 0..team_size {
                let now_absent = absent.contains(&(id as u32));
                if now_absent != absence.absent[id] {
                    absence.absent[id] = now_absent;
                    if now_absent {
                        ros_log!(
                            log,
                            Warn,
                            "agent {id} sent no choice for episode {episode} step {pushed_step} \
                             within {} ms: counted as not pushing until it answers again",
                            timeout.as_millis()
                        );
                    } else {
                        ros_log!(
                            log,
                            Info,
                            "agent {id} is back at episode {episode} step {pushed_step}"
                        );
                    }
                }
            }
            let newly_rejected = lockstep.rejected_total() != rejected_before;
            let report = !absent.is_empty() || newly_rejected || outcome.done;
            if report {
                send(&diagnostics_pub, DIAGNOSTICS_TOPIC, lockstep.status(absent)).await?;
            }
            if outcome.done {
                successes += u64::from(outcome.success);
                break;
            }
            // Let the spinner (parameter and reset services) in even when every choice is
            // always already waiting.
            tokio::task::yield_now().await;
        }
        episode = episode.saturating_add(1);
    };
    let stepping_secs = stepping_started.elapsed().as_secs_f64();
    let status = lockstep.status(Vec::new());
    ros_log!(
        log,
        Info,
        "box_world: undecodable choice samples dropped: {undecodable_choices}; marker and tf \
         samples DDS would not take at once, dropped: {}",
        visuals.dropped
    );
    // The last diagnostics, states and rotations must reach the readers before we leave.
    // A reader on a busy host may have lost some; RustDDS repairs them after a heartbeat,
    // sent every 100 ms while a reader is behind, so stay for a few (ros2-client does not
    // expose the writers' wait for acknowledgments).
    tokio::time::sleep(Duration::from_millis(500)).await;
    // Entities before the participant, or RustDDS complains about orphaned writers.
    drop(reset_stream);
    drop(choice_stream);
    drop((
        state_pub,
        rotation_pub,
        diagnostics_pub,
        choices,
        reset_server,
        log,
        visuals,
    ));
    ros.shutdown().await;
    let stop = result?;
    Ok(WorldRunSummary {
        episodes: u64::from(episode),
        successes,
        status,
        stop,
        team_seen_at_start,
        stepping_secs,
        undecodable_choices,
    })
}
