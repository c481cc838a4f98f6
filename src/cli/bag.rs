//! `boxpush bag`: recorded runs (rosbag2 bags) offline, without ROS: what a bag holds, and
//! the recovery of one whose recorder was killed. The work is `boxpush_recorder`'s; this
//! module only parses arguments and prints.

use std::path::PathBuf;

use boxpush_recorder::{
    default_recovery_dir, recover, BagInfo, BagReader, ReadOptions, RecoveryReport,
};
use clap::{Args, Subcommand};

use super::Failure;

/// Recorded runs: rosbag2 bags (a bag directory, or a bare .mcap or .db3 file).
#[derive(Debug, Subcommand)]
pub enum BagCommand {
    Info(InfoArgs),
    Recover(RecoverArgs),
}

/// Topics, types, message counts, duration, start and end of a bag.
///
/// Reads bag directories with MCAP or sqlite3 storage (as `ros2 bag record`
/// and Python rosbags write them) and bare .mcap or .db3 files. Topics that
/// are not boxpush's are listed as skipped rather than refused. Counts come
/// from the files' summaries; --check also reads and decodes every message.
#[derive(Debug, Args)]
pub struct InfoArgs {
    /// The bag directory or storage file.
    path: PathBuf,
    /// Also read and decode every message, which finds damaged chunks.
    #[arg(long)]
    check: bool,
}

/// Rewrite what survives of a bag whose recorder was killed into a new bag.
///
/// Keeps every complete chunk that passes its CRC, writes them into a new
/// bag directory and prints how many messages were recovered and how many
/// were lost, as far as the file can tell. The source is not modified.
#[derive(Debug, Args)]
pub struct RecoverArgs {
    /// The unfinished bag directory or .mcap file.
    path: PathBuf,
    /// The new bag directory (must not exist) [default: <PATH>_recovered,
    /// next to PATH].
    #[arg(long)]
    out: Option<PathBuf>,
}

pub fn run(command: BagCommand) -> Result<(), Failure> {
    match command {
        BagCommand::Info(args) => info(args),
        BagCommand::Recover(args) => recover_bag(args),
    }
}

fn info(args: InfoArgs) -> Result<(), Failure> {
    // Partial: `info` describes any bag; foreign topics are shown as skipped.
    let reader = BagReader::open_with(&args.path, ReadOptions::partial()).map_err(Failure::from)?;
    print_info(reader.info());
    if args.check {
        let mut decoded = reader.decoded();
        let mut count = 0u64;
        for item in decoded.by_ref() {
            item.map_err(Failure::from)?;
            count += 1;
        }
        if let Some(err) = decoded.first_decode_error() {
            let mut first = err.to_string();
            let mut source = std::error::Error::source(err);
            while let Some(cause) = source {
                first = format!("{first}: {cause}");
                source = cause.source();
            }
            return Err(Failure::bad_input(anyhow::anyhow!(
                "{} of the messages do not decode; the first: {first}",
                decoded.skipped_undecodable()
            )));
        }
        println!("check:       all {count} messages of boxpush topics decode");
    }
    Ok(())
}

fn print_info(info: &BagInfo) {
    println!("bag:         {}", info.path.display());
    let files: Vec<String> = info.files.iter().map(|f| f.display().to_string()).collect();
    println!(
        "storage:     {} ({})",
        info.storage.identifier(),
        files.join(", ")
    );
    if let Some(distro) = info.ros_distro.as_deref().filter(|d| !d.is_empty()) {
        println!("ros distro:  {distro}");
    }
    println!("messages:    {}", info.message_count);
    println!("duration:    {}", seconds(info.duration_ns()));
    match (info.start_ns, info.end_ns) {
        (Some(start), Some(end)) => {
            println!("start:       {} ({start} ns)", utc(start));
            println!("end:         {} ({end} ns)", utc(end));
        }
        _ => println!("start, end:  none (the bag has no messages)"),
    }
    println!("topics:      {}", info.topics.len());
    let width = info.topics.iter().map(|t| t.name.len()).max().unwrap_or(0);
    let type_width = info
        .topics
        .iter()
        .map(|t| t.type_name.len())
        .max()
        .unwrap_or(0);
    for topic in &info.topics {
        let note = if topic.project_type.is_some() {
            ""
        } else {
            "  (skipped: not readable as a boxpush message)"
        };
        println!(
            "  {:width$}  {:type_width$}  {:>9}{note}",
            topic.name, topic.type_name, topic.message_count
        );
    }
    for skipped in &info.skipped_topics {
        println!("skipped:     {}: {}", skipped.topic, skipped.reason);
    }
    if !info.topics.iter().any(|t| {
        t.project_type.is_some() && boxpush_recorder::ProjectType::of_topic(&t.name).is_some()
    }) {
        println!("note:        this bag has none of boxpush's topics");
    }
}

fn recover_bag(args: RecoverArgs) -> Result<(), Failure> {
    let out = args.out.unwrap_or_else(|| default_recovery_dir(&args.path));
    let report = recover(&args.path, &out).map_err(Failure::from)?;
    print_recovery(&report);
    Ok(())
}

fn print_recovery(report: &RecoveryReport) {
    println!(
        "recovered {} messages from {} into {}",
        report.messages_recovered(),
        report.source.display(),
        report.output.dir.display()
    );
    for file in &report.files {
        let state = match &file.torn_tail {
            None if file.was_complete => "finished".to_owned(),
            None => "unfinished".to_owned(),
            Some(tail) => format!("unfinished at byte {}: {}", tail.offset, tail.detail),
        };
        println!(
            "  {}: {state}; chunks kept: {}, damaged: {}",
            file.path.display(),
            file.chunks_kept,
            file.damaged_chunks.len()
        );
        for chunk in &file.damaged_chunks {
            println!(
                "    damaged chunk at byte {}: {}",
                chunk.offset, chunk.reason
            );
        }
        if let Some(reason) = &file.unusable_reason {
            println!(
                "    {} messages could not be rewritten; the first because {reason}",
                file.messages_unusable
            );
        }
    }
    println!("lost: {}", report.lost());
    if report.source_was_intact() {
        println!("the source bag was finished and undamaged: nothing was lost");
    }
}

/// Nanoseconds as seconds with all nine decimals.
fn seconds(ns: u64) -> String {
    format!("{}.{:09} s", ns / 1_000_000_000, ns % 1_000_000_000)
}

/// Nanoseconds since the Unix epoch as an ISO 8601 UTC time.
fn utc(ns: u64) -> String {
    let secs = ns / 1_000_000_000;
    let days = (secs / 86_400) as i64;
    let time = secs % 86_400;
    // Howard Hinnant's civil-from-days algorithm (proleptic Gregorian calendar).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}.{:09}Z",
        time / 3600,
        time / 60 % 60,
        time % 60,
        ns % 1_000_000_000
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn times_print_as_utc_and_seconds() {
        assert_eq!(utc(0), "1970-01-01T00:00:00.000000000Z");
        assert_eq!(
            utc(1_704_067_200_000_000_001),
            "2024-01-01T00:00:00.000000001Z"
        );
        // A leap day, late in the day.
        assert_eq!(
            utc(1_709_251_199_123_456_789),
            "2024-02-29T23:59:59.123456789Z"
        );
        assert_eq!(seconds(12_000_000_345), "12.000000345 s");
    }
}
