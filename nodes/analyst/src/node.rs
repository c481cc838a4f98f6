//! The analyst ROS 2 node, `/analyst`: builds the action maps live from `/box_world/rotation`
//! and `/box_world/state` and, after every batch of episodes, publishes the effective-entropy
//! report on `/analyst/entropy_report` (transient-local, so a late subscriber gets the
//! latest).
//!
//! It runs the very code `boxpush analyze` runs on a bag: every message goes into one
//! [`ActionMaps`] through [`crate::feed::feed`] and each report is [`crate::analyse`] of it,
//! so a run recorded while the analyst
//! listened gives the same numbers offline (tested). The analysis of a batch runs on a
//! blocking thread while the node keeps reading, so a long Monte Carlo estimate never makes
//! it drop events. Until the data give a threshold (the first episodes may have no
//! successful run, or fewer runs than the threshold rule needs:
//! [`crate::analysis::min_runs_for_threshold`]), it says why on rosout once and publishes
//! nothing.
//!
//! With each report it publishes the action maps and the effective-entropy curve as images
//! (`/analyst/action_maps`, `/analyst/effective_entropy`; [`crate::images`]), and after each
//! batch before the threshold is determined the action maps alone, while its
//! `publish_images` parameter is true (the default), it was given the field to draw on, and
//! someone subscribes to them; they are drawn on a thread of their own, one report's at a
//! time, and never with the final report at the stop, which must be quick.
//!
//! What to do with each message and analysis is [`LiveAnalyst`]'s, without DDS; this module
//! is the select loop around it.

use std::future::Future;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use boxpush_msgs::{
    BoxState, EntropyReport, Image, RotationEvent, ACTION_MAP_IMAGE_TOPIC, ENTROPY_IMAGE_TOPIC,
    ENTROPY_REPORT_TOPIC, ROTATION_TOPIC, STATE_TOPIC,
};
use boxpush_node::ros2_client::{ParameterValue, Publisher, Subscription};
use boxpush_node::{ros_log, topic, NodeError, NodeParameters, RosLogger, RosNode};
use futures::StreamExt;

use crate::feed::WorldMessage;
use crate::images::{report_images, undetermined_images, ReportImages};
use crate::live::{LiveAnalyst, ToDraw};
use crate::plot::FieldDrawing;
use crate::{ActionMaps, AnalysisError, AnalysisReport, EntropyParams};

/// History depth of the analyst's state and rotation readers.
pub const READER_DEPTH: usize = 10_000;

/// The parameter that turns the images on and off.
pub const PUBLISH_IMAGES: &str = "publish_images";

/// The node's name (no namespace: `/analyst`).
pub const NODE_NAME: &str = "analyst";

/// How the node is run.
#[derive(Debug, Clone)]
pub struct AnalystNodeOptions {
    /// Episodes between two reports.
    pub episodes_per_report: u64,
    /// The entropy settings (the config's `analyst.entropy`).
    pub entropy: EntropyParams,
    /// The DDS domain.
    pub domain_id: u16,
    /// The field the action-map images are drawn on (the world's scenery); `None`: no
    /// images.
    pub field: Option<FieldDrawing>,
    /// The `publish_images` parameter's first value.
    pub publish_images: bool,
}

/// Draws a report's images on a thread of their own and sends them to `done`. Not a
/// runtime task: a stop must never wait for pictures (the runtime waits for its blocking
/// tasks when it shuts down, and drawing takes seconds in a debug build).
fn draw_in_background(
    what: ToDraw,
    maps: ActionMaps,
    field: FieldDrawing,
    mut done: futures::channel::mpsc::Sender<ReportImages>,
    busy: Arc<AtomicBool>,
) {
    busy.store(true, Ordering::Relaxed);
    let spawned = std::thread::Builder::new()
        .name("analyst-images".into())
        .spawn({
            let busy = Arc::clone(&busy);
            move || {
                let started = std::time::Instant::now();
                let drawn = match &what {
                    ToDraw::Report(report) => {
                        report_images(report, &maps, &field, boxpush_node::stamp_now())
                    }
                    ToDraw::Undetermined(u) => {
                        undetermined_images(u, &maps, &field, boxpush_node::stamp_now())
                    }
                };
                match drawn {
                    Ok(images) => {
                        tracing::debug!(
                            seconds = started.elapsed().as_secs_f64(),
                            "drew the images"
                        );
                        // Room for one, and one drawing at a time; a node that stopped
                        // meanwhile wants none.
                        let _ = done.try_send(images);
                    }
                    Err(err) => tracing::warn!("no images with this report: {err}"),
                }
                busy.store(false, Ordering::Relaxed);
            }
        });
    if let Err(err) = spawned {
        tracing::warn!("no images with this report: cannot start a thread: {err}");
        busy.store(false, Ordering::Relaxed);
    }
}

/// What a run of the node did.
#[derive(Debug, Clone)]
pub struct AnalystRunSummary {
    /// Everything received.
    pub maps: ActionMaps,
    /// The analysis of everything received, if the data gave a threshold.
    pub report: Result<AnalysisReport, String>,
    /// Reports published while running.
    pub reports_published: u64,
    /// Rotation events refused as damaged ([`crate::feed`]: a repeat is not refused, but
    /// dropped and counted in the maps' [`ActionMaps::rejected`]).
    pub refused_events: u64,
}

/// Why the node failed.
#[derive(Debug, thiserror::Error)]
pub enum AnalystNodeError {
    /// DDS set-up or publishing failed.
    #[error(transparent)]
    Node(#[from] NodeError),
}

/// The node's parameters: `episodes_per_report` (read-only) and `publish_images`, whose
/// changes go to `images_on`.
fn node_parameters(
    batch: u64,
    publish_images: bool,
    images_on: &Arc<AtomicBool>,
) -> NodeParameters {
    let declared = ParameterValue::Integer(i64::try_from(batch).unwrap_or(i64::MAX));
    let allowed = declared.clone();
    let set_images = Arc::clone(images_on);
    NodeParameters::new()
        .declare_parameter("episodes_per_report", declared)
        .declare_parameter(PUBLISH_IMAGES, ParameterValue::Boolean(publish_images))
        .read_only(&["episodes_per_report"])
        .parameter_validator(Box::new(move |name, value| {
            if name == PUBLISH_IMAGES {
                return match value {
                    ParameterValue::Boolean(_) => Ok(()),
                    _ => Err(format!("{PUBLISH_IMAGES} takes true or false")),
                };
            }
            // The declared value passes once, at creation.
            if *value == allowed {
                return Ok(());
            }
            Err(format!(
                "{name} is read-only: restart the analyst to change it"
            ))
        }))
        .parameter_set_action(Box::new(move |name, value| {
            if let (PUBLISH_IMAGES, ParameterValue::Boolean(on)) = (name, value) {
                set_images.store(*on, Ordering::Relaxed);
            }
            Ok(())
        }))
}

/// The node's readers and writers.
struct Endpoints {
    rotations: Subscription<RotationEvent>,
    states: Subscription<BoxState>,
    reports: Publisher<EntropyReport>,
    map_images: Publisher<Image>,
    entropy_images: Publisher<Image>,
}

impl Endpoints {
    fn new(node: &mut boxpush_node::ros2_client::Node) -> Result<Self, NodeError> {
        // Deeper than the topics' 100: drawing a report's images, a Monte Carlo table or a
        // busy host must not make the node drop samples it has not read yet (a state is
        // ~150 bytes). A CI run lost 49 of 12,000 rotations from a fast rclpy publisher at
        // 100.
        Ok(Self {
            rotations: topic::deep_subscription(node, ROTATION_TOPIC, READER_DEPTH)?,
            states: topic::deep_subscription(node, STATE_TOPIC, READER_DEPTH)?,
            reports: topic::publisher(node, ENTROPY_REPORT_TOPIC)?,
            map_images: topic::publisher(node, ACTION_MAP_IMAGE_TOPIC)?,
            entropy_images: topic::publisher(node, ENTROPY_IMAGE_TOPIC)?,
        })
    }

    /// What the readers already hold: it arrived before the stop.
    fn drain_into(&self, analyst: &mut LiveAnalyst) {
        while let Ok(Some((event, _))) = self.rotations.take() {
            analyst.take(WorldMessage::Rotation(event));
        }
        while let Ok(Some((state, _))) = self.states.take() {
            analyst.take(WorldMessage::State(state));
        }
    }
}

/// The images' switch, their drawer's state and where drawn images go.
struct Images {
    field: Option<FieldDrawing>,
    on: Arc<AtomicBool>,
    drawing: Arc<AtomicBool>,
    done: futures::channel::mpsc::Sender<ReportImages>,
}

/// The analysis running on a blocking thread, if any.
type Pending = Option<tokio::task::JoinHandle<Result<AnalysisReport, AnalysisError>>>;

/// Runs the node until `stop` completes, feeding `maps` (empty, configured by the caller).
/// Must run inside a tokio runtime with time enabled.
pub async fn run<F: Future<Output = ()>>(
    options: AnalystNodeOptions,
    maps: ActionMaps,
    stop: F,
) -> Result<AnalystRunSummary, AnalystNodeError> {
    let mut analyst = LiveAnalyst::new(maps, options.episodes_per_report, options.entropy);
    let batch = analyst.batch();
    let images_on = Arc::new(AtomicBool::new(options.publish_images));
    let parameters = node_parameters(batch, options.publish_images, &images_on);
    let mut ros = RosNode::start(options.domain_id, "/", NODE_NAME, parameters)?;
    let log = ros.logger();
    let endpoints = Endpoints::new(ros.node_mut())?;
    let (images_done, mut images_ready) = futures::channel::mpsc::channel::<ReportImages>(1);
    let images = Images {
        field: options.field,
        on: images_on,
        drawing: Arc::new(AtomicBool::new(false)),
        done: images_done,
    };
    ros_log!(
        log,
        Info,
        "analyst: a report every {batch} episodes on {ENTROPY_REPORT_TOPIC}"
    );
    let mut pending: Pending = None;
    let node = Serving {
        ros: &ros,
        log: &log,
        endpoints: &endpoints,
        images: &images,
    };
    node.serve(&mut analyst, &mut pending, &mut images_ready, stop)
        .await?;
    endpoints.drain_into(&mut analyst);
    let report = final_report(&mut analyst, pending, &endpoints.reports).await?;
    drop((endpoints, log, images));
    ros.shutdown().await;
    Ok(AnalystRunSummary {
        report,
        reports_published: analyst.published(),
        refused_events: analyst.refused(),
        maps: analyst.into_maps(),
    })
}

/// The analysis of everything received, published. A blocking task cannot be aborted
/// (abort() was a no-op here, and the runtime then waited for it on exit after the final
/// analysis): the running one finishes first, so that the final analysis can reuse its
/// entropy table instead of computing a second one. No images with the final report:
/// drawing them would hold up the stop, and the last report's images are already out.
async fn final_report(
    analyst: &mut LiveAnalyst,
    pending: Pending,
    reports: &Publisher<EntropyReport>,
) -> Result<Result<AnalysisReport, String>, NodeError> {
    if let Some(task) = pending {
        if let Ok(done) = task.await {
            analyst.settle(done);
        }
    }
    let job = analyst.final_analysis();
    let report = match tokio::task::spawn_blocking(move || job.run()).await {
        Ok(analysed) => analysed.map_err(|err| err.to_string()),
        Err(err) => Err(format!("the analysis task failed: {err}")),
    };
    if let Ok(report) = &report {
        if topic::publish(reports, ENTROPY_REPORT_TOPIC, report.message.clone()).await? {
            analyst.report_published();
        }
    }
    Ok(report)
}

/// The running node, as its select loop sees it.
struct Serving<'a> {
    ros: &'a RosNode,
    log: &'a RosLogger,
    endpoints: &'a Endpoints,
    images: &'a Images,
}

impl Serving<'_> {
    /// The select loop: messages into the analyst, analyses off the thread, reports and
    /// images out, until `stop` or a topic ends.
    async fn serve<F: Future<Output = ()>>(
        &self,
        analyst: &mut LiveAnalyst,
        pending: &mut Pending,
        images_ready: &mut futures::channel::mpsc::Receiver<ReportImages>,
        stop: F,
    ) -> Result<(), NodeError> {
        let mut stop = std::pin::pin!(stop);
        let mut rotation_stream = Box::pin(self.endpoints.rotations.async_stream());
        let mut state_stream = Box::pin(self.endpoints.states.async_stream());
        loop {
            tokio::select! {
                biased;
                () = &mut stop => break,
                rotation = rotation_stream.next() => match rotation {
                    Some(Ok((event, _))) => analyst.take(WorldMessage::Rotation(event)),
                    Some(Err(err)) => tracing::debug!("an undecodable rotation event: {err}"),
                    None => break,
                },
                state = state_stream.next() => match state {
                    Some(Ok((state, _))) => analyst.take(WorldMessage::State(state)),
                    Some(Err(err)) => tracing::debug!("an undecodable state: {err}"),
                    None => break,
                },
                images = images_ready.next() => {
                    if let Some(images) = images {
                        let endpoints = self.endpoints;
                        publish_images(&endpoints.map_images, &endpoints.entropy_images, images)
                            .await?;
                    }
                },
                done = async { pending.as_mut().expect("guarded").await }, if pending.is_some() => {
                    *pending = None;
                    match done {
                        Ok(done) => self.analysed(analyst, done).await?,
                        Err(err) => {
                            analyst.analysis_lost();
                            ros_log!(self.log, Error, "the analysis task failed: {err}");
                            continue;
                        }
                    }
                }
            }
            if let Some(job) = analyst.next_analysis() {
                *pending = Some(tokio::task::spawn_blocking(move || job.run()));
            }
        }
        Ok(())
    }

    /// An analysis is back: its images drawn for someone who looks, one drawing at a time
    /// (a report's, or the action maps alone while the threshold waits for more runs); a
    /// report published; why there is none said once.
    async fn analysed(
        &self,
        analyst: &mut LiveAnalyst,
        done: Result<AnalysisReport, AnalysisError>,
    ) -> Result<(), NodeError> {
        let analysed = analyst.analysed(done);
        let node = self.ros.node();
        let watched = node.subscription_count(ACTION_MAP_IMAGE_TOPIC) > 0
            || node.subscription_count(ENTROPY_IMAGE_TOPIC) > 0;
        let images = self.images;
        let field = images.field.as_ref().filter(|_| {
            watched && images.on.load(Ordering::Relaxed) && !images.drawing.load(Ordering::Relaxed)
        });
        if let (Some(field), Some(what)) = (field, analysed.to_draw) {
            draw_in_background(
                what,
                analyst.maps().clone(),
                field.clone(),
                images.done.clone(),
                Arc::clone(&images.drawing),
            );
        }
        if let Some(why) = analysed.say_why {
            ros_log!(self.log, Warn, "no report yet: {why}");
        }
        let Some(report) = analyst.last_report().filter(|_| analysed.publish) else {
            return Ok(());
        };
        let message = report.message.clone();
        let (episodes, threshold_deg, optimal) = (
            report.episodes_analysed,
            report.message.threshold_deg,
            report.message.optimal_team_size,
        );
        if topic::publish(&self.endpoints.reports, ENTROPY_REPORT_TOPIC, message).await? {
            let published = analyst.report_published();
            ros_log!(
                self.log,
                Info,
                "report {published}: {episodes} episodes, threshold {threshold_deg} deg, \
                 optimal team size {optimal}"
            );
        }
        Ok(())
    }
}

/// The images before the report they go with, so a viewer that reacts to the report finds
/// them.
async fn publish_images(
    map_images: &boxpush_node::ros2_client::Publisher<Image>,
    entropy_images: &boxpush_node::ros2_client::Publisher<Image>,
    images: ReportImages,
) -> Result<(), NodeError> {
    let drawn = [
        (map_images, ACTION_MAP_IMAGE_TOPIC, Some(images.action_maps)),
        (
            entropy_images,
            ENTROPY_IMAGE_TOPIC,
            images.effective_entropy,
        ),
    ];
    for (publisher, topic_name, image) in drawn {
        let Some(image) = image else { continue };
        if topic::publish(publisher, topic_name, image).await? {
            tracing::debug!(topic = topic_name, "published an image");
        } else {
            tracing::warn!(
                topic = topic_name,
                "DDS did not take an image in time; dropped it"
            );
        }
    }
    Ok(())
}
