//! `boxpush record`: the recorder node. Subscribes, as `/boxpush/recorder`, to every boxpush
//! topic and writes what arrives into a rosbag2 bag (Jazzy, MCAP). The node is
//! `boxpush_recorder::node`; this module resolves arguments, runs it and prints its summary.

use std::path::PathBuf;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use anyhow::Context as _;
use boxpush_node::{ShutdownSignal, ShutdownSignals};
use boxpush_recorder::node::{
    domain_id_from_env, parse_domain_id, record, RecordSummary, RecorderOptions, StopReason,
};
use clap::Args;

use super::Failure;

/// Record every boxpush topic into a rosbag2 bag until Ctrl-C (SIGINT) or SIGTERM.
///
/// Subscribes to /box_world/state, /team/push_choice, /box_world/rotation,
/// /analyst/entropy_report and /box_world/diagnostics, and to the
/// visualization topics /box_world/markers (visualization_msgs/MarkerArray),
/// /tf (tf2_msgs/TFMessage), /analyst/action_maps and
/// /analyst/effective_entropy (sensor_msgs/Image), with reliable readers
/// (best-effort publishers are not matched; the latched topics are read
/// transient-local) and writes every message, with its receive time as log time
/// and the sender's DDS timestamp as publish time. The bag is flushed every
/// second: if the recorder is killed, `boxpush bag recover` saves all but the
/// last second. On SIGINT or SIGTERM the bag is finished and a summary printed.
///
/// Exit status: 0 when every received message was recorded, 1 when some did
/// not decode (they are counted in the summary; the bag is still finished),
/// 2 for bad arguments or an existing --out.
#[derive(Debug, Args)]
pub struct RecordArgs {
    /// The bag directory to create; it must not exist [default:
    /// bags/record__<unix seconds>].
    #[arg(long)]
    out: Option<PathBuf>,
    /// The ROS 2 domain to record (0 to 232) [default: $ROS_DOMAIN_ID, else 0].
    #[arg(long, value_parser = parse_domain_id)]
    domain_id: Option<u16>,
    /// Stop on its own after this many seconds.
    #[arg(long, value_parser = parse_duration_secs)]
    duration_secs: Option<Duration>,
    /// Stop on its own after recording this many messages.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    max_messages: Option<u64>,
}

fn parse_duration_secs(text: &str) -> Result<Duration, String> {
    text.trim()
        .parse::<f64>()
        .ok()
        .filter(|secs| *secs > 0.0)
        .and_then(|secs| Duration::try_from_secs_f64(secs).ok())
        .ok_or_else(|| format!("{text:?} is not a positive number of seconds"))
}

/// `record__<unix seconds>`: the run name of a recording started now.
fn default_run_name(now: SystemTime) -> String {
    let secs = now
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    format!("record__{secs}")
}

pub fn run(args: RecordArgs) -> Result<(), Failure> {
    let domain_id = match args.domain_id {
        Some(id) => id,
        None => domain_id_from_env().map_err(Failure::bad_input)?,
    };
    let out = args
        .out
        .unwrap_or_else(|| PathBuf::from("bags").join(default_run_name(SystemTime::now())));
    let mut options = RecorderOptions::new(&out, domain_id);
    options.duration = args.duration_secs;
    options.max_messages = args.max_messages;

    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("starting the async runtime")?;
    let summary = runtime.block_on(async {
        let signals = ShutdownSignals::install().map_err(|err| {
            boxpush_recorder::node::RecorderError::Signals(std::io::Error::other(err.to_string()))
        })?;
        let mut signals = signals;
        let stop = async move {
            match signals.recv().await {
                ShutdownSignal::Interrupt => StopReason::Interrupt,
                ShutdownSignal::Terminate => StopReason::Terminate,
            }
        };
        record(options, stop).await
    });
    let summary = summary.map_err(|err| {
        let bad_input = err.is_bad_input();
        let error = anyhow::Error::from(err).context(format!("recording into {}", out.display()));
        Failure {
            error,
            bad_input,
            node_never_came_up: false,
        }
    })?;
    print_summary(&summary);
    let rejected = summary.rejected();
    if rejected > 0 {
        return Err(Failure::from(anyhow::anyhow!(
            "{rejected} received messages could not be recorded (see the summary); the bag \
             holds the rest"
        )));
    }
    Ok(())
}

fn print_summary(summary: &RecordSummary) {
    println!(
        "recorded {} messages into {} in {:.1} s (stop: {})",
        summary.bag.message_count,
        summary.bag.dir.display(),
        summary.elapsed.as_secs_f64(),
        summary.stop
    );
    let width = summary
        .topics
        .iter()
        .map(|t| t.topic.len())
        .max()
        .unwrap_or(0);
    let type_width = summary
        .topics
        .iter()
        .map(|t| t.type_name.len())
        .max()
        .unwrap_or(0);
    for topic in &summary.topics {
        print!(
            "  {:width$}  {:type_width$}  {:>9}",
            topic.topic, topic.type_name, topic.written
        );
        if topic.undecodable > 0 {
            print!("  undecodable: {}", topic.undecodable);
        }
        if topic.read_errors > 0 {
            print!("  read errors: {}", topic.read_errors);
        }
        if let Some(first) = &topic.first_error {
            print!("  (first: {first})");
        }
        println!();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_names_and_durations() {
        let t = UNIX_EPOCH + Duration::from_secs(1_718_000_000);
        assert_eq!(default_run_name(t), "record__1718000000");
        assert_eq!(parse_duration_secs("1.5"), Ok(Duration::from_millis(1500)));
        for bad in ["0", "-1", "x", "inf", "NaN"] {
            assert!(parse_duration_secs(bad).is_err(), "{bad}");
        }
    }
}
