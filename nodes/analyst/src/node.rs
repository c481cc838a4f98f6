//! The analyst ROS 2 node, `/analyst`: builds the action maps live from `/box_world/rotation`
//! and `/box_world/state` and, after every batch of episodes, publishes the effective-entropy
//! report on `/analyst/entropy_report` (transient-local, so a late subscriber gets the
//! latest).
//!
//! It runs the very code `boxpush analyze` runs on a bag: every message goes into one
//! [`ActionMaps`] and each report is [`analyse`] of it, so a run recorded while the analyst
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

use std::future::Future;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use boxpush_msgs::{
    BoxState, EntropyReport, Image, RotationEvent, ACTION_MAP_IMAGE_TOPIC, ENTROPY_IMAGE_TOPIC,
    ENTROPY_REPORT_TOPIC, ROTATION_TOPIC, STATE_TOPIC,
};
use boxpush_node::ros2_client::ParameterValue;
use boxpush_node::{ros_log, topic, NodeError, NodeParameters, RosNode};
use futures::StreamExt;

use crate::images::{report_images, undetermined_images, ReportImages};
use crate::plot::FieldDrawing;
use crate::{analyse_reusing, ActionMaps, AnalysisError, AnalysisReport, EntropyParams};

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

/// Analyses `maps` on a blocking thread, reusing `previous`'s table where it can.
fn analyse_in_background(
    maps: ActionMaps,
    entropy: EntropyParams,
    previous: Option<AnalysisReport>,
) -> tokio::task::JoinHandle<Result<AnalysisReport, AnalysisError>> {
    tokio::task::spawn_blocking(move || analyse_reusing(&maps, &entropy, previous.as_ref()))
}

/// What to draw: a report, or the action maps of an analysis with no threshold yet.
enum ToDraw {
    Report(Box<AnalysisReport>),
    Undetermined(Box<crate::UndeterminedAnalysis>),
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
    /// Rotation events the maps refused (damaged or repeated).
    pub refused_events: u64,
}

/// Why the node failed.
#[derive(Debug, thiserror::Error)]
pub enum AnalystNodeError {
    /// DDS set-up or publishing failed.
    #[error(transparent)]
    Node(#[from] NodeError),
}

/// Runs the node until `stop` completes, feeding `maps` (empty, configured by the caller).
/// Must run inside a tokio runtime with time enabled.
pub async fn run<F: Future<Output = ()>>(
    options: AnalystNodeOptions,
    mut maps: ActionMaps,
    stop: F,
) -> Result<AnalystRunSummary, AnalystNodeError> {
    let batch = options.episodes_per_report.max(1);
    let declared = ParameterValue::Integer(i64::try_from(batch).unwrap_or(i64::MAX));
    let allowed = declared.clone();
    let images_on = Arc::new(AtomicBool::new(options.publish_images));
    let set_images = Arc::clone(&images_on);
    let mut ros = RosNode::start(
        options.domain_id,
        "/",
        NODE_NAME,
        NodeParameters::new()
            .declare_parameter("episodes_per_report", declared)
            .declare_parameter(
                PUBLISH_IMAGES,
                ParameterValue::Boolean(options.publish_images),
            )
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
            })),
    )?;
    let log = ros.logger();
    let node = ros.node_mut();
    // Deeper than the topics' 100: drawing a report's images, a Monte Carlo table or a
    // busy host must not make the node drop samples it has not read yet (a state is ~150
    // bytes). A CI run lost 49 of 12,000 rotations from a fast rclpy publisher at 100.
    let rotations = topic::deep_subscription::<RotationEvent>(node, ROTATION_TOPIC, READER_DEPTH)?;
    let states = topic::deep_subscription::<BoxState>(node, STATE_TOPIC, READER_DEPTH)?;
    let reports = topic::publisher::<EntropyReport>(node, ENTROPY_REPORT_TOPIC)?;
    let map_images = topic::publisher::<Image>(node, ACTION_MAP_IMAGE_TOPIC)?;
    let entropy_images = topic::publisher::<Image>(node, ENTROPY_IMAGE_TOPIC)?;
    let (images_done, mut images_ready) = futures::channel::mpsc::channel::<ReportImages>(1);
    let drawing = Arc::new(AtomicBool::new(false));
    ros_log!(
        log,
        Info,
        "analyst: a report every {batch} episodes on {ENTROPY_REPORT_TOPIC}"
    );

    let mut stop = std::pin::pin!(stop);
    let mut rotation_stream = Box::pin(rotations.async_stream());
    let mut state_stream = Box::pin(states.async_stream());
    let mut next_report_at = batch;
    let mut pending: Option<tokio::task::JoinHandle<Result<AnalysisReport, AnalysisError>>> = None;
    let (mut published, mut refused, mut said_why) = (0u64, 0u64, false);
    // The last analysis done: the next one reuses its entropy table if the threshold holds.
    let mut last: Option<AnalysisReport> = None;
    let entropy = options.entropy.clone();
    loop {
        tokio::select! {
            biased;
            () = &mut stop => break,
            rotation = rotation_stream.next() => match rotation {
                Some(Ok((event, _))) => {
                    if maps.add_rotation(&event).is_err() {
                        refused += 1;
                    }
                }
                Some(Err(err)) => tracing::debug!("an undecodable rotation event: {err}"),
                None => break,
            },
            state = state_stream.next() => match state {
                Some(Ok((state, _))) => maps.add_state(&state),
                Some(Err(err)) => tracing::debug!("an undecodable state: {err}"),
                None => break,
            },
            images = images_ready.next() => {
                if let Some(images) = images {
                    publish_images(&map_images, &entropy_images, images).await?;
                }
            },
            done = async { pending.as_mut().expect("guarded").await }, if pending.is_some() => {
                pending = None;
                let done = match done {
                    Ok(done) => done,
                    Err(err) => {
                        ros_log!(log, Error, "the analysis task failed: {err}");
                        continue;
                    }
                };
                // Pictures only for someone who looks, one drawing at a time: a report's,
                // or the action maps alone while the threshold waits for more runs.
                let watched = ros.node().subscription_count(ACTION_MAP_IMAGE_TOPIC) > 0
                    || ros.node().subscription_count(ENTROPY_IMAGE_TOPIC) > 0;
                let field = options.field.as_ref().filter(|_| {
                    watched && images_on.load(Ordering::Relaxed) && !drawing.load(Ordering::Relaxed)
                });
                let to_draw = match &done {
                    Ok(report) => Some(ToDraw::Report(Box::new(report.clone()))),
                    Err(AnalysisError::ThresholdNotDetermined(u)) => {
                        Some(ToDraw::Undetermined(u.clone()))
                    }
                    Err(_) => None,
                };
                if let (Some(field), Some(what)) = (field, to_draw) {
                    draw_in_background(
                        what,
                        maps.clone(),
                        field.clone(),
                        images_done.clone(),
                        Arc::clone(&drawing),
                    );
                }
                match done {
                    Ok(report) => {
                        let message = report.message.clone();
                        if topic::publish(&reports, ENTROPY_REPORT_TOPIC, message).await? {
                            published += 1;
                            ros_log!(
                                log,
                                Info,
                                "report {published}: {} episodes, threshold {} deg, optimal team size {}",
                                report.episodes_analysed,
                                report.message.threshold_deg,
                                report.message.optimal_team_size
                            );
                        }
                        last = Some(report);
                    }
                    Err(why) if !said_why => {
                        said_why = true;
                        ros_log!(log, Warn, "no report yet: {why}");
                    }
                    Err(_) => {}
                }
            }
        }
        if pending.is_none() && maps.episodes_ended() >= next_report_at {
            next_report_at = (maps.episodes_ended() / batch + 1) * batch;
            pending = Some(analyse_in_background(
                maps.clone(),
                entropy.clone(),
                last.clone(),
            ));
        }
    }
    // What the readers already hold arrived before the stop.
    while let Ok(Some((event, _))) = rotations.take() {
        if maps.add_rotation(&event).is_err() {
            refused += 1;
        }
    }
    while let Ok(Some((state, _))) = states.take() {
        maps.add_state(&state);
    }
    // A blocking task cannot be aborted (abort() was a no-op here, and the runtime then
    // waited for it on exit after the final analysis): let it finish, so that the final
    // analysis can reuse its entropy table instead of computing a second one.
    if let Some(task) = pending.take() {
        if let Ok(Ok(report)) = task.await {
            last = Some(report);
        }
    }
    // No images with the final report: drawing them would hold up the stop, and the last
    // report's images are already out.
    let report = match analyse_in_background(maps.clone(), entropy, last).await {
        Ok(analysed) => analysed.map_err(|err| err.to_string()),
        Err(err) => Err(format!("the analysis task failed: {err}")),
    };
    if let Ok(report) = &report {
        if topic::publish(&reports, ENTROPY_REPORT_TOPIC, report.message.clone()).await? {
            published += 1;
        }
    }
    drop((rotation_stream, state_stream));
    drop((rotations, states, reports, map_images, entropy_images, log));
    ros.shutdown().await;
    Ok(AnalystRunSummary {
        maps,
        report,
        reports_published: published,
        refused_events: refused,
    })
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
