//! The box_world ROS 2 node, `/box_world`: runs [`BoxWorld`] in lockstep with the team over
//! DDS (docs/lockstep.md).
//!
//! Each step it publishes the [`BoxState`] on `/box_world/state`, collects one
//! [`PushChoice`] per agent from `/team/push_choice` through
//! [`Lockstep`](crate::lockstep::Lockstep) (up to `lockstep.choice_timeout_ms`; a missing
//! agent does not push), steps the world, and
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
//! `WATCH_CHECK_STEPS` steps).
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
//!
//! What happens at each turn of a run is [`WorldStepper`]'s, without DDS; this module waits
//! for the team and is the select loop around it.

use std::future::Future;
use std::pin::Pin;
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
    Message, MessageInfo, Name, ParameterValue, Publisher, RmwRequestId, Server, ServiceMapping,
    ServiceTypeName, Subscription,
};
use boxpush_node::{ros_log, topic, NodeError, NodeParameters, RosLogger, RosNode};
use futures::{Stream, StreamExt};
use serde::{Deserialize, Serialize};

use crate::lockstep::Verdict;
use crate::markers::{
    box_transform, moving_markers, scenery_markers, trace_markers, trace_width_m, TRACE_EVERY_STEPS,
};
use crate::stepper::{ClosedStep, WorldStepper};
use crate::{BoxWorld, Region, WorldError, WorldParams};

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
    /// Step nothing and stop ([`WorldStop::TeamNotWhole`]) when the team is not whole at
    /// the end of `lockstep.startup_timeout_s`, instead of starting without the rest: for
    /// runs that must be the whole team's (`predict`'s), where a member stuck in its DDS
    /// start-up would otherwise hold every step for the choice timeout.
    pub whole_team: bool,
}

/// Why the node stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WorldStop {
    /// The planned episodes are done.
    EpisodesDone,
    /// The caller's stop future completed (a signal).
    Stopped,
    /// The team was not whole at the end of the start-up wait and
    /// [`WorldNodeOptions::whole_team`] asked for it: nothing was stepped.
    TeamNotWhole,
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

/// The node's readers, writers and service, besides the markers'.
struct Endpoints {
    state_pub: Publisher<BoxState>,
    rotation_pub: Publisher<RotationEvent>,
    diagnostics_pub: Publisher<LockstepStatus>,
    choices: Subscription<PushChoice>,
    reset_server: Server<ResetRequest, ResetResponse>,
}

impl Endpoints {
    /// The endpoints and the markers' publishers, created in this order.
    fn new(
        node: &mut boxpush_node::ros2_client::Node,
        options: &WorldNodeOptions,
    ) -> Result<(Self, Visuals), NodeError> {
        let state_pub = topic::publisher::<BoxState>(node, STATE_TOPIC)?;
        let rotation_pub = topic::publisher::<RotationEvent>(node, ROTATION_TOPIC)?;
        let diagnostics_pub = topic::publisher::<LockstepStatus>(node, DIAGNOSTICS_TOPIC)?;
        let choices = choice_subscription(node)?;
        let visuals = Visuals::new(node, options)?;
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
        let endpoints = Self {
            state_pub,
            rotation_pub,
            diagnostics_pub,
            choices,
            reset_server,
        };
        Ok((endpoints, visuals))
    }
}

/// Runs the node until the planned episodes are done or `stop` completes; `on_step` sees
/// every rotation event as it is published. Must run inside a tokio runtime with time
/// enabled.
pub async fn run<F: Future<Output = ()>>(
    options: WorldNodeOptions,
    stop: F,
    on_step: &mut dyn FnMut(&RotationEvent),
) -> Result<WorldRunSummary, WorldNodeError> {
    let mut stepper = WorldStepper::new(
        options.params.clone(),
        options.team_size,
        options.seed,
        options.episodes,
    )?;
    let live = Arc::new(LiveParams {
        pending: Mutex::new(options.params.clone()),
        publish_markers: AtomicBool::new(options.publish_markers),
    });
    let mut ros = RosNode::start(
        options.domain_id,
        "/",
        NODE_NAME,
        node_options(&options, &live)?,
    )?;
    let log = ros.logger();
    let (endpoints, mut visuals) = Endpoints::new(ros.node_mut(), &options)?;
    // Plain stderr, not the log: it must show whatever RUST_LOG filters out.
    eprintln!(
        "{WORLD_UP_LINE} on ROS domain {}: topics and service created, waiting for the team",
        options.domain_id
    );
    let scenery_sent = live.publish_markers.load(Ordering::Relaxed);
    if scenery_sent {
        visuals.publish_scenery(&options.params);
    }
    let mut stop = std::pin::pin!(stop);
    let mut choice_stream = Box::pin(endpoints.choices.async_stream());
    let mut reset_stream = Box::pin(endpoints.reset_server.receive_request_stream());
    let seen = wait_for_team(&ros, &log, &options, stop.as_mut()).await;
    let stopped_before_stepping = match seen {
        None => Some(WorldStop::Stopped),
        Some(false) if options.whole_team => {
            ros_log!(
                log,
                Error,
                "the team is not whole and it must be (whole_team): stepping nothing"
            );
            Some(WorldStop::TeamNotWhole)
        }
        Some(_) => None,
    };
    if let Some(stop) = stopped_before_stepping {
        drop((choice_stream, reset_stream));
        drop((endpoints, log, visuals));
        ros.shutdown().await;
        return Ok(WorldRunSummary {
            episodes: 0,
            successes: 0,
            status: stepper.status(),
            stop,
            team_seen_at_start: false,
            stepping_secs: 0.0,
            undecodable_choices: 0,
        });
    }
    let team_seen_at_start = seen == Some(true);
    let mut stepping = Stepping {
        ros: &ros,
        log: &log,
        endpoints: &endpoints,
        live: &live,
        visuals: &mut visuals,
        scenery_sent,
    };
    stepping.log_start(&options, &stepper);
    let stepping_started = tokio::time::Instant::now();
    let stop = stepping
        .run_episodes(
            &mut stepper,
            stop.as_mut(),
            on_step,
            &mut choice_stream,
            &mut reset_stream,
        )
        .await?;
    let stepping_secs = stepping_started.elapsed().as_secs_f64();
    ros_log!(
        log,
        Info,
        "box_world: undecodable choice samples dropped: {}; marker and tf samples DDS would \
         not take at once, dropped: {}",
        stepper.undecodable_choices(),
        visuals.dropped
    );
    // The last diagnostics, states and rotations must reach the readers before we leave.
    // A reader on a busy host may have lost some; RustDDS repairs them after a heartbeat,
    // sent every 100 ms while a reader is behind, so stay for a few (ros2-client does not
    // expose the writers' wait for acknowledgments).
    tokio::time::sleep(Duration::from_millis(500)).await;
    // Entities before the participant, or RustDDS complains about orphaned writers.
    drop((reset_stream, choice_stream));
    drop((endpoints, log, visuals));
    ros.shutdown().await;
    Ok(WorldRunSummary {
        episodes: u64::from(stepper.episode()),
        successes: stepper.successes(),
        status: stepper.status(),
        stop,
        team_seen_at_start,
        stepping_secs,
        undecodable_choices: stepper.undecodable_choices(),
    })
}

/// Waits for the team: every agent's choice publisher discovered, and as many state
/// readers matched (plus the observers'), or the startup timeout. `Some(whether the whole
/// team was seen)`, or `None` when `stop` came first.
async fn wait_for_team<F: Future<Output = ()>>(
    ros: &RosNode,
    log: &RosLogger,
    options: &WorldNodeOptions,
    mut stop: Pin<&mut F>,
) -> Option<bool> {
    let team_size = options.team_size;
    let startup = Duration::from_secs_f64(options.params.lockstep.startup_timeout_s);
    let started = tokio::time::Instant::now();
    loop {
        let writers = ros.node().publisher_count(PUSH_CHOICE_TOPIC);
        // By topic name: a GUID lookup errors until the spinner has seen our own writer.
        let readers = ros.node().subscription_count(STATE_TOPIC);
        if writers >= team_size && readers >= team_size + options.observers {
            // Discovery runs both ways: give the agents a moment to match our state writer.
            tokio::time::sleep(Duration::from_millis(200)).await;
            return Some(true);
        }
        if started.elapsed() >= startup {
            ros_log!(
                log,
                Warn,
                "only {writers} of {team_size} agents discovered after {:.1} s; starting without \
                 the rest (they join at the next step they see)",
                startup.as_secs_f64()
            );
            return Some(false);
        }
        tokio::select! {
            () = stop.as_mut() => return None,
            () = tokio::time::sleep(Duration::from_millis(20)) => {}
        }
    }
}

/// How a step's collection of choices ended.
enum Collected {
    /// Every choice is in, or the timeout passed.
    Closed,
    /// A reset request: a new episode starts.
    Reset,
    /// The caller's stop.
    Stopped,
}

/// The node while it steps: what it publishes on and logs to.
struct Stepping<'a> {
    ros: &'a RosNode,
    log: &'a RosLogger,
    endpoints: &'a Endpoints,
    live: &'a LiveParams,
    visuals: &'a mut Visuals,
    /// The scenery of the running parameters is out.
    scenery_sent: bool,
}

impl Stepping<'_> {
    fn markers_on(&self) -> bool {
        self.live.publish_markers.load(Ordering::Relaxed)
    }

    fn log_start(&self, options: &WorldNodeOptions, stepper: &WorldStepper) {
        ros_log!(
            self.log,
            Info,
            "box_world: team of {}, seed {}, {} episodes, choice timeout {} ms",
            options.team_size,
            options.seed,
            options
                .episodes
                .map_or("unlimited".to_owned(), |e| e.to_string()),
            stepper.running_params().lockstep.choice_timeout_ms
        );
    }

    /// Episodes until the planned ones are done or `stop`.
    async fn run_episodes<F, C, R, CE, RE>(
        &mut self,
        stepper: &mut WorldStepper,
        mut stop: Pin<&mut F>,
        on_step: &mut dyn FnMut(&RotationEvent),
        choices: &mut C,
        resets: &mut R,
    ) -> Result<WorldStop, WorldNodeError>
    where
        F: Future<Output = ()>,
        C: Stream<Item = Result<(PushChoice, MessageInfo), CE>> + Unpin,
        R: Stream<Item = Result<(RmwRequestId, ResetRequest), RE>> + Unpin,
        CE: std::fmt::Display,
    {
        'episodes: loop {
            // A parameter change takes effect here: a new world at the old one's place in
            // its random stream.
            let asked = self.live.pending.lock().map(|p| p.clone()).ok();
            let Some((state, rebuilt)) = stepper.begin_episode(asked)? else {
                return Ok(WorldStop::EpisodesDone);
            };
            if rebuilt {
                self.scenery_sent = false;
                let episode = stepper.episode();
                ros_log!(
                    self.log,
                    Info,
                    "new parameters take effect from episode {episode}"
                );
            }
            send(&self.endpoints.state_pub, STATE_TOPIC, state).await?;
            if self.markers_on() {
                if !self.scenery_sent {
                    self.visuals.publish_scenery(stepper.running_params());
                    self.scenery_sent = true;
                }
                self.visuals.look_for_viewers(self.ros.node());
                self.visuals.publish_moving(stepper.world(), 0, &[]);
            }
            loop {
                stepper.begin_step();
                match self
                    .collect(stepper, stop.as_mut(), choices, resets)
                    .await?
                {
                    Collected::Closed => {}
                    Collected::Reset => continue 'episodes,
                    Collected::Stopped => return Ok(WorldStop::Stopped),
                }
                let closed = stepper
                    .close_step()
                    .map_err(|err| WorldNodeError::World(err.to_string()))?;
                on_step(&closed.event);
                self.publish_step(stepper, &closed).await?;
                if closed.done {
                    break;
                }
                // Let the spinner (parameter and reset services) in even when every choice
                // is always already waiting.
                tokio::task::yield_now().await;
            }
        }
    }

    /// Collects the choices of the current step until all are in or the choice timeout
    /// passes, answering a reset request (which abandons the episode) and `stop`.
    async fn collect<F, C, R, CE, RE>(
        &self,
        stepper: &mut WorldStepper,
        mut stop: Pin<&mut F>,
        choices: &mut C,
        resets: &mut R,
    ) -> Result<Collected, WorldNodeError>
    where
        F: Future<Output = ()>,
        C: Stream<Item = Result<(PushChoice, MessageInfo), CE>> + Unpin,
        R: Stream<Item = Result<(RmwRequestId, ResetRequest), RE>> + Unpin,
        CE: std::fmt::Display,
    {
        let deadline = tokio::time::sleep(stepper.choice_timeout());
        let mut deadline = std::pin::pin!(deadline);
        let log = self.log;
        while !stepper.is_complete() {
            tokio::select! {
                biased;
                () = stop.as_mut() => return Ok(Collected::Stopped),
                request = resets.next() => {
                    let Some(Ok((id, ResetRequest(request)))) = request else { continue };
                    let episode = stepper.reset(request.seed)?;
                    let response = ResetResponse(ResetWorldResponse { accepted: true, episode });
                    if let Err(err) = self.endpoints.reset_server.send_response(id, response) {
                        ros_log!(log, Warn, "answering {RESET_SERVICE}: {err}");
                    }
                    ros_log!(log, Info, "reset with seed {}: episode {episode} starts", request.seed);
                    return Ok(Collected::Reset);
                }
                choice = choices.next() => match choice {
                    Some(Ok((choice, _info))) => {
                        if let Verdict::Rejected { why, first_of_kind: true } = stepper.offer(&choice) {
                            ros_log!(log,
                                Warn,
                                "dropped a choice that {} ({choice:?}); further ones of this \
                                 kind are counted on {DIAGNOSTICS_TOPIC}, not logged",
                                why.describe()
                            );
                        }
                    }
                    Some(Err(err)) => {
                        if stepper.undecodable_choice() {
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
        Ok(Collected::Closed)
    }

    /// A closed step out: the next state first (the agents decide while the world does
    /// its bookkeeping; their choices wait in the reader until the next step's collection
    /// begins), the rotation event, the markers, who went missing or came back, and the
    /// diagnostics.
    async fn publish_step(
        &mut self,
        stepper: &WorldStepper,
        closed: &ClosedStep,
    ) -> Result<(), NodeError> {
        let endpoints = self.endpoints;
        send(&endpoints.state_pub, STATE_TOPIC, closed.state.clone()).await?;
        send(
            &endpoints.rotation_pub,
            ROTATION_TOPIC,
            closed.event.clone(),
        )
        .await?;
        let step = closed.state.step;
        if self.markers_on() {
            if step.is_multiple_of(WATCH_CHECK_STEPS) {
                self.visuals.look_for_viewers(self.ros.node());
            }
            self.visuals
                .publish_moving(stepper.world(), step, &closed.absent);
        }
        let (episode, pushed_step) = (closed.event.episode, closed.pushed_step);
        let timeout = stepper.choice_timeout();
        for change in &closed.presence {
            let id = change.agent;
            if change.absent {
                ros_log!(
                    self.log,
                    Warn,
                    "agent {id} sent no choice for episode {episode} step {pushed_step} \
                     within {} ms: counted as not pushing until it answers again",
                    timeout.as_millis()
                );
            } else {
                ros_log!(
                    self.log,
                    Info,
                    "agent {id} is back at episode {episode} step {pushed_step}"
                );
            }
        }
        if let Some(status) = &closed.diagnostics {
            send(
                &endpoints.diagnostics_pub,
                DIAGNOSTICS_TOPIC,
                status.clone(),
            )
            .await?;
        }
        Ok(())
    }
}
