//! The analyst node's body without DDS: [`LiveAnalyst`] takes the world's messages as
//! they arrive, says when a batch of episodes is due for analysis, and what to do with
//! each analysis that comes back (publish it, draw it, say once why there is none). The
//! node (`node`, with the `ros` feature) is a select loop around it that reads the topics,
//! runs each [`AnalysisJob`] on a blocking thread and publishes; tested here without DDS.
//!
//! Messages go into the maps through [`crate::feed::feed`], as offline: a repeated
//! rotation event is dropped and counted by the maps, and only a damaged one is refused
//! ([`LiveAnalyst::refused`]).

use crate::action_map::ActionMaps;
use crate::analysis::{analyse_reusing, AnalysisError, AnalysisReport, UndeterminedAnalysis};
use crate::feed::{feed, WorldMessage};
use crate::params::EntropyParams;

/// One analysis to run, off the node's thread: a snapshot of the maps and the last
/// analysis, whose entropy table it reuses if the threshold holds.
#[derive(Debug, Clone)]
pub struct AnalysisJob {
    maps: ActionMaps,
    entropy: EntropyParams,
    previous: Option<AnalysisReport>,
}

impl AnalysisJob {
    /// The maps analysed.
    pub fn maps(&self) -> &ActionMaps {
        &self.maps
    }

    /// Runs the analysis ([`analyse_reusing`]).
    pub fn run(self) -> Result<AnalysisReport, AnalysisError> {
        analyse_reusing(&self.maps, &self.entropy, self.previous.as_ref())
    }
}

/// What to draw after an analysis: a report, or the action maps of an analysis with no
/// threshold yet.
#[derive(Debug, Clone)]
pub enum ToDraw {
    /// A report's action maps and effective-entropy curve.
    Report(Box<AnalysisReport>),
    /// The action maps alone, while the threshold waits for more runs.
    Undetermined(Box<UndeterminedAnalysis>),
}

/// What to do with an analysis that came back.
#[derive(Debug, Clone)]
pub struct Analysed {
    /// It can be drawn (whether it is, is the node's to decide: someone must look).
    pub to_draw: Option<ToDraw>,
    /// It is a report: publish [`LiveAnalyst::last_report`].
    pub publish: bool,
    /// Say this on rosout: why there is no report, the first time there is none.
    pub say_why: Option<String>,
}

/// The analyst's state between messages; see the module documentation.
#[derive(Debug, Clone)]
pub struct LiveAnalyst {
    maps: ActionMaps,
    entropy: EntropyParams,
    batch: u64,
    next_report_at: u64,
    analysing: bool,
    /// The last report: the next analysis reuses its entropy table if the threshold holds.
    last: Option<AnalysisReport>,
    said_why: bool,
    refused: u64,
    published: u64,
}

impl LiveAnalyst {
    /// An analyst feeding `maps` (empty, configured by the caller) and analysing after
    /// every `episodes_per_report` (at least 1) ended episodes.
    pub fn new(maps: ActionMaps, episodes_per_report: u64, entropy: EntropyParams) -> Self {
        let batch = episodes_per_report.max(1);
        Self {
            maps,
            entropy,
            batch,
            next_report_at: batch,
            analysing: false,
            last: None,
            said_why: false,
            refused: 0,
            published: 0,
        }
    }

    /// Episodes between two reports.
    pub fn batch(&self) -> u64 {
        self.batch
    }

    /// Takes one message; a damaged rotation event is refused and counted.
    pub fn take(&mut self, message: WorldMessage) {
        if feed(&mut self.maps, message, 0).is_err() {
            self.refused += 1;
        }
    }

    /// The next analysis, once a batch of episodes has ended since the last one was asked
    /// for and none is running; the one after waits for the next whole batch.
    pub fn next_analysis(&mut self) -> Option<AnalysisJob> {
        let ended = self.maps.episodes_ended();
        if self.analysing || ended < self.next_report_at {
            return None;
        }
        self.next_report_at = (ended / self.batch + 1) * self.batch;
        self.analysing = true;
        Some(self.job())
    }

    fn job(&self) -> AnalysisJob {
        AnalysisJob {
            maps: self.maps.clone(),
            entropy: self.entropy.clone(),
            previous: self.last.clone(),
        }
    }

    /// An analysis came back: what to draw, publish and say.
    pub fn analysed(&mut self, done: Result<AnalysisReport, AnalysisError>) -> Analysed {
        self.analysing = false;
        let to_draw = match &done {
            Ok(report) => Some(ToDraw::Report(Box::new(report.clone()))),
            Err(AnalysisError::ThresholdNotDetermined(u)) => Some(ToDraw::Undetermined(u.clone())),
            Err(_) => None,
        };
        let mut analysed = Analysed {
            to_draw,
            publish: false,
            say_why: None,
        };
        match done {
            Ok(report) => {
                self.last = Some(report);
                analysed.publish = true;
            }
            Err(why) if !self.said_why => {
                self.said_why = true;
                analysed.say_why = Some(why.to_string());
            }
            Err(_) => {}
        }
        analysed
    }

    /// The analysis that was running is lost (its thread failed): the next batch asks for
    /// another.
    pub fn analysis_lost(&mut self) {
        self.analysing = false;
    }

    /// The analysis that was running when the node stopped: a report is kept, so the final
    /// analysis can reuse its entropy table.
    pub fn settle(&mut self, done: Result<AnalysisReport, AnalysisError>) {
        self.analysing = false;
        if let Ok(report) = done {
            self.last = Some(report);
        }
    }

    /// The final analysis, of everything taken.
    pub fn final_analysis(&self) -> AnalysisJob {
        self.job()
    }

    /// A report went out; returns how many have.
    pub fn report_published(&mut self) -> u64 {
        self.published += 1;
        self.published
    }

    /// The last report.
    pub fn last_report(&self) -> Option<&AnalysisReport> {
        self.last.as_ref()
    }

    /// The maps, as fed so far.
    pub fn maps(&self) -> &ActionMaps {
        &self.maps
    }

    /// The maps, for the run's summary.
    pub fn into_maps(self) -> ActionMaps {
        self.maps
    }

    /// Rotation events refused as damaged.
    pub fn refused(&self) -> u64 {
        self.refused
    }

    /// Reports published.
    pub fn published(&self) -> u64 {
        self.published
    }
}

#[cfg(test)]
// In a test a panic is the failure report, so unwrapping is the point.
#[allow(clippy::unwrap_used)]
mod tests {
    use std::collections::BTreeMap;

    use boxpush_msgs::{BoxState, RotationEvent};

    use super::*;
    use crate::params::{ActionMapParams, RegionShape};

    fn analyst(batch: u64) -> LiveAnalyst {
        let params = ActionMapParams {
            learning_region: BTreeMap::from([(
                "all".to_owned(),
                RegionShape {
                    rectangle_m: Some(vec![0.0, 10.0, 0.0, 10.0]),
                    polygon_m: None,
                },
            )]),
            // Four runs name a threshold at 1 a run (`min_runs_for_threshold`).
            min_count_per_run: 1.0,
            successful_episodes_only: true,
            distinct_runs_only: true,
        };
        let maps = ActionMaps::new(5.0, &params, 10.0, 10.0).unwrap();
        let entropy = EntropyParams {
            max_team_size: 4,
            monte_carlo_samples: 200,
            seed: 0,
            paper_threshold_deg: 15.0,
        };
        LiveAnalyst::new(maps, batch, entropy)
    }

    /// One successful episode of two one-unit turns, its own run (the centre depends on
    /// the episode).
    fn episode(analyst: &mut LiveAnalyst, episode: u32) {
        for step in 0..2 {
            analyst.take(WorldMessage::Rotation(RotationEvent {
                episode,
                step,
                rotation_deg: 5.0,
                box_x_m: 1.0 + f64::from(episode),
                box_y_m: 5.0,
                ..RotationEvent::default()
            }));
        }
        analyst.take(WorldMessage::State(BoxState {
            episode,
            done: true,
            success: true,
            ..BoxState::default()
        }));
    }

    #[test]
    fn an_analysis_is_due_after_each_batch_and_one_runs_at_a_time() {
        let mut analyst = analyst(2);
        episode(&mut analyst, 0);
        assert!(analyst.next_analysis().is_none());
        episode(&mut analyst, 1);
        let job = analyst.next_analysis().unwrap();
        assert_eq!(job.maps().episodes_ended(), 2);
        for e in 2..5 {
            episode(&mut analyst, e);
        }
        assert!(analyst.next_analysis().is_none(), "one is running");
        let analysed = analyst.analysed(job.run());
        assert!(!analysed.publish, "two runs name no threshold");
        assert!(matches!(analysed.to_draw, Some(ToDraw::Undetermined(_))));
        assert!(analysed.say_why.unwrap().contains("not determined"));
        // Five ended: the batch of four is due now, the next at six.
        let job = analyst.next_analysis().unwrap();
        assert_eq!(job.maps().episodes_ended(), 5);
        let analysed = analyst.analysed(job.run());
        assert!(analysed.publish);
        assert!(matches!(analysed.to_draw, Some(ToDraw::Report(_))));
        assert_eq!(analyst.last_report().unwrap().episodes_analysed, 5);
        assert_eq!(analyst.report_published(), 1);
        assert!(analyst.next_analysis().is_none());
        episode(&mut analyst, 5);
        assert!(analyst.next_analysis().is_some());
    }

    #[test]
    fn why_there_is_no_report_is_said_once() {
        let mut analyst = analyst(1);
        episode(&mut analyst, 0);
        let done = analyst.next_analysis().unwrap().run();
        let first = analyst.analysed(done);
        assert!(first.say_why.is_some());
        episode(&mut analyst, 1);
        let done = analyst.next_analysis().unwrap().run();
        let second = analyst.analysed(done);
        assert!(second.say_why.is_none());
        assert!(!second.publish);
    }

    #[test]
    fn a_lost_analysis_frees_the_next_and_a_settled_one_is_kept_for_reuse() {
        let mut analyst = analyst(4);
        for e in 0..4 {
            episode(&mut analyst, e);
        }
        let job = analyst.next_analysis().unwrap();
        analyst.analysis_lost();
        episode(&mut analyst, 4);
        assert!(analyst.next_analysis().is_none(), "the next batch is at 8");
        analyst.settle(job.run());
        assert_eq!(analyst.last_report().unwrap().episodes_analysed, 4);
        let last = analyst.final_analysis().run().unwrap();
        assert_eq!(last.episodes_analysed, 5);
    }

    #[test]
    fn only_damaged_events_are_refused_repeats_are_counted_by_the_maps() {
        let mut analyst = analyst(1);
        episode(&mut analyst, 0);
        episode(&mut analyst, 0);
        analyst.take(WorldMessage::Rotation(RotationEvent {
            episode: 0,
            step: 9,
            rotation_deg: 7.0,
            ..RotationEvent::default()
        }));
        assert_eq!(analyst.refused(), 1);
        assert_eq!(analyst.maps().rejected().duplicate, 2);
        assert_eq!(analyst.maps().episodes_ended(), 1);
    }
}
