//! Offline bag analysis, what `boxpush analyze` runs: the world's rotation events and
//! states read from bags in log-time order and fed to [`ActionMaps`] through
//! [`crate::feed::feed`], as the live node feeds them; then the same [`analyse`] and the
//! same files ([`write_analysis`]), and the bootstrap of the threshold.
//!
//! A bag is a directory (MCAP or sqlite3 storage) or a bare `.mcap` or `.db3` file. Each
//! bag is a source of its own ([`ActionMaps::begin_source`]). A damaged or foreign bag is
//! refused, naming the file and the place, unless `partial` is asked for: then topics of
//! unknown types, messages that do not decode and damaged events are skipped, a read that
//! fails stops the bag there, and a bag that cannot even be opened is first rewritten from
//! its complete chunks (`boxpush_recorder::recover`); [`BagsRead::source`] says what was
//! left out.

use std::path::{Path, PathBuf};
use std::time::Instant;

use boxpush_msgs::{from_cdr, BoxState, RotationEvent, ROTATION_TOPIC, STATE_TOPIC};
use boxpush_recorder::{recover, BagError, BagMessage, BagReader, ProjectType, ReadOptions};

use crate::action_map::ActionMaps;
use crate::analysis::{
    analyse, write_analysis, write_undetermined_analysis, AnalysisError, AnalysisReport,
    AnalysisSource, UndeterminedAnalysis, WrittenFiles,
};
use crate::bootstrap::{bootstrap_threshold, BootstrapError, ThresholdBootstrap, BOOTSTRAP_JSON};
use crate::feed::{feed, WorldMessage};
use crate::params::EntropyParams;
use crate::plot::FieldDrawing;
use crate::report::OutputError;

/// Why offline analysis stopped.
#[derive(Debug, thiserror::Error)]
pub enum OfflineError {
    /// The bag could not be opened or read.
    #[error(transparent)]
    Bag(#[from] BagError),
    /// The bag lacks what the analysis needs, or a message in it is damaged: the input's
    /// fault (the message says which file and where).
    #[error("{0}")]
    Refused(String),
    /// The maps gave no analysis at all (not even an undetermined threshold).
    #[error("{bags}: {error}")]
    Analysis {
        /// The bags analysed.
        bags: String,
        /// Why.
        error: AnalysisError,
    },
    /// A temporary folder for a recovered bag could not be made.
    #[error("creating a folder for the recovered bag")]
    RecoveryFolder(#[source] std::io::Error),
    /// The output folder could not be made.
    #[error("creating {}", .0.display())]
    OutputFolder(PathBuf, #[source] std::io::Error),
    /// Writing the maps, counts, tables or report failed.
    #[error("writing the analysis")]
    Write(#[source] OutputError),
    /// The bootstrap of the threshold failed.
    #[error("the bootstrap of the threshold")]
    Bootstrap(#[source] BootstrapError),
    /// bootstrap.json did not encode.
    #[error("encoding bootstrap.json")]
    EncodeBootstrap(#[source] serde_json::Error),
    /// bootstrap.json could not be written.
    #[error("writing {}", .0.display())]
    WriteBootstrap(
        PathBuf,
        #[source] boxpush_files::AtomicWriteError<std::io::Error>,
    ),
}

impl OfflineError {
    /// True when the input (a bag, the settings) is at fault rather than the system.
    pub fn is_bad_input(&self) -> bool {
        match self {
            OfflineError::Bag(err) => err.is_bad_input(),
            OfflineError::Refused(_) | OfflineError::Analysis { .. } => true,
            _ => false,
        }
    }
}

/// An error with its causes on one line, `error: cause: cause`.
pub fn chain(err: &dyn std::error::Error) -> String {
    let mut line = err.to_string();
    let mut cause = err.source();
    while let Some(next) = cause {
        line.push_str(": ");
        line.push_str(&next.to_string());
        cause = next.source();
    }
    line
}

/// What reading the bags found besides the maps.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ReadStats {
    /// Messages read, every topic.
    pub messages: u64,
    /// Of them, on the rotation topic.
    pub rotations: u64,
    /// Of them, on the state topic.
    pub states: u64,
    /// Messages skipped as damaged (`partial` only).
    pub skipped: u64,
    /// The first of them, located.
    pub first_skipped: Option<String>,
    /// Why a bag's read stopped before its end (`partial` only).
    pub stopped_early: Option<String>,
}

impl ReadStats {
    /// Adds another bag's figures (the first skip and early stop are kept).
    fn add(&mut self, other: ReadStats) {
        self.messages += other.messages;
        self.rotations += other.rotations;
        self.states += other.states;
        self.skipped += other.skipped;
        if self.first_skipped.is_none() {
            self.first_skipped = other.first_skipped;
        }
        if self.stopped_early.is_none() {
            self.stopped_early = other.stopped_early;
        }
    }
}

/// What [`read_bags`] read.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BagsRead {
    /// The bags, as one line for messages and the report (`a, b, c`).
    pub description: String,
    /// Every bag's figures together.
    pub stats: ReadStats,
    /// Seconds spent in the read loops.
    pub read_s: f64,
    /// What recovering damaged bags lost, one note per recovered bag.
    pub recovery_notes: Vec<String>,
}

impl BagsRead {
    /// The analysis' source: the bags, and with `partial`, everything left out.
    pub fn source(&self) -> AnalysisSource {
        let stats = &self.stats;
        let skipped = stats
            .first_skipped
            .as_ref()
            .map(|first| format!("{} messages skipped; the first: {first}", stats.skipped));
        let notes: Vec<String> = self
            .recovery_notes
            .iter()
            .cloned()
            .chain([stats.stopped_early.clone(), skipped].into_iter().flatten())
            .collect();
        AnalysisSource {
            description: self.description.clone(),
            partial: (!notes.is_empty()).then(|| notes.join("; ")),
            skipped_messages: stats.skipped,
        }
    }
}

/// Reads every bag into `maps` (empty, made with the run's settings), each a source of its
/// own. `settings_from` names where the maps' settings came from (the config file), for
/// the message when a bag lacks the states they need.
pub fn read_bags(
    bags: &[PathBuf],
    maps: &mut ActionMaps,
    partial: bool,
    settings_from: &Path,
) -> Result<BagsRead, OfflineError> {
    let options = if partial {
        ReadOptions::partial()
    } else {
        ReadOptions::default()
    };
    let mut read = BagsRead::default();
    for bag in bags {
        // `_recovered` holds the temporary copy a damaged bag is read from.
        let (reader, _recovered, recovery_note) = open_bag(bag, options, partial)?;
        read.recovery_notes.extend(recovery_note);
        check_topics(&reader, maps, settings_from)?;
        reserve_for_bag(maps, &reader);
        // Every bag is a source of its own (one trained team: repeats of a run within it
        // fold), its episodes after the previous bags' (a run numbers its own from 0).
        let episode_offset = maps.begin_source();
        let started = Instant::now();
        let bag_stats = read_into(&reader, maps, partial, episode_offset)?;
        read.read_s += started.elapsed().as_secs_f64();
        read.stats.add(bag_stats);
    }
    read.description = bags
        .iter()
        .map(|b| b.display().to_string())
        .collect::<Vec<_>>()
        .join(", ");
    Ok(read)
}

/// A bag opened for reading: the reader, the temporary folder a damaged bag was recovered
/// into (keep it while reading), and what the recovery lost.
pub type OpenedBag = (BagReader, Option<tempfile::TempDir>, Option<String>);

/// Opens the bag. With `partial`, a file that cannot even be opened because it is cut
/// short or damaged (a recorder killed mid-write, a torn copy) is first rewritten from its
/// readable chunks by `boxpush bag recover`'s library into a temporary bag, which is then
/// read; the note says what was lost.
pub fn open_bag(
    bag: &Path,
    options: ReadOptions,
    partial: bool,
) -> Result<OpenedBag, OfflineError> {
    let err = match BagReader::open_with(bag, options) {
        Ok(reader) => return Ok((reader, None, None)),
        Err(err) => err,
    };
    let damaged = matches!(
        err,
        BagError::Truncated { .. } | BagError::Corrupt { .. } | BagError::Unfinished { .. }
    );
    if !(partial && damaged) {
        return Err(err.into());
    }
    let temp = tempfile::tempdir().map_err(OfflineError::RecoveryFolder)?;
    let recovered = temp.path().join("recovered");
    // If even recovery fails, the original error says best what is wrong.
    let Ok(report) = recover(bag, &recovered) else {
        return Err(err.into());
    };
    let reader = BagReader::open_with(&recovered, options)?;
    let lost = report.lost();
    let lost_note = if lost.counted > 0 {
        format!(", {} messages lost", lost.counted)
    } else {
        String::new()
    };
    let note = format!(
        "{}; analysed the {} messages of its complete chunks{lost_note}",
        chain(&err),
        report.messages_recovered(),
    );
    Ok((reader, Some(temp), Some(note)))
}

/// The bag must have the rotation topic, and the state topic when only successful
/// episodes count; anything else would give an empty or meaningless analysis.
fn check_topics(
    reader: &BagReader,
    maps: &ActionMaps,
    settings_from: &Path,
) -> Result<(), OfflineError> {
    let info = reader.info();
    let has = |topic: &str, kind: ProjectType| {
        info.topics
            .iter()
            .any(|t| t.name == topic && t.project_type == Some(kind))
    };
    let found = || {
        let names: Vec<&str> = info.topics.iter().map(|t| t.name.as_str()).collect();
        if names.is_empty() {
            "no topics".to_owned()
        } else {
            names.join(", ")
        }
    };
    if !has(ROTATION_TOPIC, ProjectType::RotationEvent) {
        return Err(OfflineError::Refused(format!(
            "{}: no {ROTATION_TOPIC} topic of type {} to analyse (found {}); record the world's \
             rotation events",
            info.path.display(),
            ProjectType::RotationEvent.type_name(),
            found()
        )));
    }
    if maps.params().successful_episodes_only && !has(STATE_TOPIC, ProjectType::BoxState) {
        return Err(OfflineError::Refused(format!(
            "{}: no {STATE_TOPIC} topic of type {} (found {}), which says which episodes \
             succeeded; analyst.action_map.successful_episodes_only is true in {}",
            info.path.display(),
            ProjectType::BoxState.type_name(),
            found(),
            settings_from.display()
        )));
    }
    Ok(())
}

/// Makes room for the bag's rotation events up front, so the read loop does not
/// reallocate. The count comes from the file and a damaged one may claim anything, so it
/// is capped by what the files could hold (a RotationEvent takes well over 32 bytes on
/// disk).
fn reserve_for_bag(maps: &mut ActionMaps, reader: &BagReader) {
    let info = reader.info();
    let claimed = info
        .topics
        .iter()
        .filter(|t| t.name == ROTATION_TOPIC)
        .map(|t| t.message_count)
        .sum::<u64>();
    let file_bytes: u64 = info
        .files
        .iter()
        .filter_map(|f| std::fs::metadata(f).ok())
        .map(|m| m.len())
        .sum();
    let events = claimed.min(file_bytes / 32);
    maps.reserve(usize::try_from(events).unwrap_or(0));
}

/// Where a message is, for errors: file, topic, log time and its place in the bag.
pub fn locate(message: &BagMessage, index: u64) -> String {
    format!(
        "{}: topic {}: message {index} (log time {} ns)",
        message.file.display(),
        message.topic,
        message.log_time_ns
    )
}

/// One message's rotation event or state, decoded straight from its CDR; `None` for other
/// topics, which are passed over without decoding. Only the project's own topics: a
/// RotationEvent recorded under another name is someone else's data.
fn world_message(
    message: &BagMessage,
    stats: &mut ReadStats,
) -> Option<Result<WorldMessage, String>> {
    let undecodable = |err| format!("does not decode: {err}");
    match message.project_type {
        Some(ProjectType::RotationEvent) if &*message.topic == ROTATION_TOPIC => {
            stats.rotations += 1;
            Some(
                from_cdr::<RotationEvent>(&message.data)
                    .map(WorldMessage::Rotation)
                    .map_err(undecodable),
            )
        }
        Some(ProjectType::BoxState) if &*message.topic == STATE_TOPIC => {
            stats.states += 1;
            Some(
                from_cdr::<BoxState>(&message.data)
                    .map(WorldMessage::State)
                    .map_err(undecodable),
            )
        }
        _ => None,
    }
}

/// The read loop: every message in log-time order, the world's fed to `maps`.
fn read_into(
    reader: &BagReader,
    maps: &mut ActionMaps,
    partial: bool,
    episode_offset: u32,
) -> Result<ReadStats, OfflineError> {
    let mut stats = ReadStats::default();
    for item in reader.messages() {
        let message = match item {
            Ok(message) => message,
            Err(err) if partial => {
                stats.stopped_early = Some(format!(
                    "stopped after {} messages: {}",
                    stats.messages,
                    chain(&err)
                ));
                break;
            }
            Err(err) => return Err(err.into()),
        };
        let index = stats.messages;
        stats.messages += 1;
        let problem = match world_message(&message, &mut stats) {
            None => None,
            Some(Ok(world)) => feed(maps, world, episode_offset)
                .err()
                .map(|err| err.to_string()),
            Some(Err(undecodable)) => Some(undecodable),
        };
        if let Some(problem) = problem {
            let at = format!("{}: {problem}", locate(&message, index));
            if !partial {
                return Err(OfflineError::Refused(format!(
                    "{at} (--partial skips such messages)"
                )));
            }
            stats.skipped += 1;
            stats.first_skipped.get_or_insert(at);
        }
    }
    Ok(stats)
}

/// The analysis of the bags' maps: a report, or, when the runs are too few to name a
/// threshold, the counts and the rule's reading without one (not an error: the files say
/// "threshold not determined").
#[derive(Debug, Clone)]
pub enum BagAnalysis {
    /// The threshold, the entropy table and the optimum.
    Report(Box<AnalysisReport>),
    /// No threshold yet.
    Undetermined(Box<UndeterminedAnalysis>),
}

/// [`analyse`] of the maps; `read` names the bags in the error when there is nothing to
/// analyse at all.
pub fn analyse_bags(
    maps: &ActionMaps,
    entropy: &EntropyParams,
    read: &BagsRead,
) -> Result<BagAnalysis, OfflineError> {
    match analyse(maps, entropy) {
        Ok(report) => Ok(BagAnalysis::Report(Box::new(report))),
        Err(AnalysisError::ThresholdNotDetermined(undetermined)) => {
            Ok(BagAnalysis::Undetermined(undetermined))
        }
        Err(error) => Err(OfflineError::Analysis {
            bags: read.description.clone(),
            error,
        }),
    }
}

/// Writes the analysis' files to `out_dir` (made if missing): [`write_analysis`] or, with
/// no threshold, [`write_undetermined_analysis`].
pub fn write_bag_analysis(
    out_dir: &Path,
    analysis: &BagAnalysis,
    maps: &ActionMaps,
    field: &FieldDrawing,
    source: &AnalysisSource,
) -> Result<WrittenFiles, OfflineError> {
    std::fs::create_dir_all(out_dir)
        .map_err(|err| OfflineError::OutputFolder(out_dir.to_path_buf(), err))?;
    match analysis {
        BagAnalysis::Report(report) => write_analysis(out_dir, report, maps, field, source),
        BagAnalysis::Undetermined(undetermined) => {
            write_undetermined_analysis(out_dir, undetermined, maps, field, source)
        }
    }
    .map_err(OfflineError::Write)
}

/// The bootstrap of the threshold over `resamples` resamples, written to
/// `out_dir/bootstrap.json`.
pub fn write_bootstrap(
    out_dir: &Path,
    maps: &ActionMaps,
    entropy: &EntropyParams,
    resamples: u32,
    seed: u64,
) -> Result<ThresholdBootstrap, OfflineError> {
    let stability =
        bootstrap_threshold(maps, entropy, resamples, seed).map_err(OfflineError::Bootstrap)?;
    let json = serde_json::to_vec_pretty(&stability).map_err(OfflineError::EncodeBootstrap)?;
    let path = out_dir.join(BOOTSTRAP_JSON);
    boxpush_files::write_bytes(&path, &json)
        .map_err(|err| OfflineError::WriteBootstrap(path.clone(), err))?;
    Ok(stability)
}

#[cfg(test)]
// In a test a panic is the failure report, so unwrapping is the point.
#[allow(clippy::unwrap_used)]
mod tests {
    use std::collections::BTreeMap;

    use boxpush_msgs::{PushChoice, PUSH_CHOICE_TOPIC};
    use boxpush_recorder::{BagWriter, WriterOptions};

    use super::*;
    use crate::params::{ActionMapParams, RegionShape};

    fn maps() -> ActionMaps {
        let params = ActionMapParams {
            learning_region: BTreeMap::from([(
                "all".to_owned(),
                RegionShape {
                    rectangle_m: Some(vec![0.0, 10.0, 0.0, 10.0]),
                    polygon_m: None,
                },
            )]),
            min_count_per_run: 1.0,
            successful_episodes_only: true,
            distinct_runs_only: true,
        };
        ActionMaps::new(5.0, &params, 10.0, 10.0).unwrap()
    }

    fn rotation(episode: u32, step: u32, rotation_deg: f64) -> WorldMessage {
        WorldMessage::Rotation(RotationEvent {
            episode,
            step,
            rotation_deg,
            box_x_m: 5.0,
            box_y_m: 5.0,
            ..RotationEvent::default()
        })
    }

    fn done(episode: u32) -> WorldMessage {
        WorldMessage::State(BoxState {
            episode,
            done: true,
            success: true,
            ..BoxState::default()
        })
    }

    /// Two episodes, identical: the second is a repeat of the first.
    fn run() -> Vec<WorldMessage> {
        let mut messages = Vec::new();
        for episode in 0..2 {
            messages.push(rotation(episode, 0, 5.0));
            messages.push(rotation(episode, 1, -10.0));
            messages.push(done(episode));
        }
        messages
    }

    fn write_bag(dir: &Path, messages: &[WorldMessage]) -> PathBuf {
        let mut bag = BagWriter::create(dir, WriterOptions::default()).unwrap();
        for (i, message) in messages.iter().enumerate() {
            let t = 1_000 + i as u64;
            match message {
                WorldMessage::Rotation(e) => bag.write(ROTATION_TOPIC, t, e),
                WorldMessage::State(s) => bag.write(STATE_TOPIC, t, s),
            }
            .unwrap();
        }
        bag.finish().unwrap();
        dir.to_path_buf()
    }

    #[test]
    fn bags_are_sources_of_their_own_and_a_repeated_message_is_not_damage() {
        let tmp = tempfile::tempdir().unwrap();
        let mut second = run();
        // The same message recorded twice.
        second.insert(1, rotation(0, 0, 5.0));
        let bags = [
            write_bag(&tmp.path().join("a"), &run()),
            write_bag(&tmp.path().join("b"), &second),
        ];
        let mut maps = maps();
        let read = read_bags(&bags, &mut maps, false, Path::new("c.yaml")).unwrap();
        assert_eq!(
            (read.stats.messages, read.stats.rotations, read.stats.states),
            (13, 9, 4)
        );
        assert_eq!(maps.rejected().duplicate, 1);
        let counts = maps.counts();
        // Each bag's repeat folds; the two bags' identical runs both count.
        assert_eq!((counts.episodes_counted, counts.repeats_folded), (2, 2));
        assert_eq!(counts.sources, 2);
        let source = read.source();
        assert_eq!(source.partial, None);
        assert_eq!(
            source.description,
            format!("{}, {}", bags[0].display(), bags[1].display())
        );
    }

    #[test]
    fn a_damaged_event_is_refused_by_place_unless_partial() {
        let tmp = tempfile::tempdir().unwrap();
        let mut messages = run();
        messages[4] = rotation(1, 1, 7.0);
        let bag = [write_bag(&tmp.path().join("off_grid"), &messages)];
        let err = read_bags(&bag, &mut maps(), false, Path::new("c.yaml")).unwrap_err();
        assert!(err.is_bad_input());
        let text = err.to_string();
        for needle in [ROTATION_TOPIC, "message 4 ", "7 deg", "--partial"] {
            assert!(text.contains(needle), "{needle}: {text}");
        }
        let mut maps = maps();
        let read = read_bags(&bag, &mut maps, true, Path::new("c.yaml")).unwrap();
        assert_eq!(read.stats.skipped, 1);
        assert_eq!(maps.rejected().off_grid, 1);
        let source = read.source();
        assert_eq!(source.skipped_messages, 1);
        assert!(source
            .partial
            .unwrap()
            .starts_with("1 messages skipped; the first: "));
    }

    #[test]
    fn a_bag_without_the_topics_the_settings_need_is_refused() {
        let tmp = tempfile::tempdir().unwrap();
        let rotations_only: Vec<WorldMessage> = run()
            .into_iter()
            .filter(|m| matches!(m, WorldMessage::Rotation(_)))
            .collect();
        let bag = [write_bag(&tmp.path().join("no_states"), &rotations_only)];
        let err = read_bags(&bag, &mut maps(), false, Path::new("c.yaml")).unwrap_err();
        assert!(err.is_bad_input());
        assert!(err
            .to_string()
            .contains("successful_episodes_only is true in c.yaml"));

        let choices = tmp.path().join("choices");
        let mut writer = BagWriter::create(&choices, WriterOptions::default()).unwrap();
        let choice = PushChoice {
            agent_id: 0,
            episode: 0,
            step: 0,
            region: PushChoice::REGION_1,
        };
        writer.write(PUSH_CHOICE_TOPIC, 1, &choice).unwrap();
        writer.finish().unwrap();
        let err = read_bags(&[choices], &mut maps(), false, Path::new("c.yaml")).unwrap_err();
        let text = err.to_string();
        assert!(
            text.contains(&format!("no {ROTATION_TOPIC} topic")),
            "{text}"
        );
        assert!(text.contains(PUSH_CHOICE_TOPIC), "{text}");
    }

    #[test]
    fn too_few_runs_are_an_undetermined_analysis_and_none_an_error() {
        let tmp = tempfile::tempdir().unwrap();
        let bag = [write_bag(&tmp.path().join("a"), &run())];
        let mut maps = maps();
        let read = read_bags(&bag, &mut maps, false, Path::new("c.yaml")).unwrap();
        let entropy = EntropyParams {
            max_team_size: 4,
            monte_carlo_samples: 100,
            seed: 0,
            paper_threshold_deg: 15.0,
        };
        // One distinct run at 1 rotation a run: too few to name a threshold.
        assert!(matches!(
            analyse_bags(&maps, &entropy, &read).unwrap(),
            BagAnalysis::Undetermined(_)
        ));
        let empty = self::maps();
        let err = analyse_bags(&empty, &entropy, &read).unwrap_err();
        assert!(err.is_bad_input());
        assert!(err.to_string().starts_with(&read.description), "{err}");
    }

    #[test]
    fn a_chain_is_every_cause_on_one_line() {
        let err = OfflineError::RecoveryFolder(std::io::Error::other("disk full"));
        assert_eq!(
            chain(&err),
            "creating a folder for the recovered bag: disk full"
        );
        assert!(!err.is_bad_input());
    }
}
