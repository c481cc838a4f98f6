//! The four phases in order, each with its progress line, and the files they end in.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{anyhow, Context as _};
use boxpush_analyst::bootstrap::{ThresholdBootstrap, BOOTSTRAP_JSON};
use boxpush_analyst::{ReportFile, REPORT_JSON};

use crate::children::Children;
use crate::keep::{select, KeptSeed, Selection};
use crate::markdown::report_markdown;
use crate::plan::{self, analyze_args, launch_args, train_args};
use crate::summary::{paper_comparison, Gathered, PhaseSeconds, PredictSummary};
use crate::team_check::full_team_ran;
use crate::{ErrorKind, PhaseError, Programs, Request};

/// Tries per kept seed at `launch`, for a world that never comes up (exit status 3) or a
/// team member that ran absent.
pub const LAUNCH_ATTEMPTS: u32 = 3;

/// What a finished prediction wrote.
#[derive(Debug)]
pub struct Outcome {
    /// predict.json's content.
    pub summary: PredictSummary,
    /// report.json, as phase 4 wrote it.
    pub report: ReportFile,
    /// report.md.
    pub report_md: PathBuf,
}

impl Outcome {
    /// The line predict closes with.
    pub fn closing_line(&self) -> String {
        self.summary.closing_line(&self.report, &self.report_md)
    }
}

fn phase(number: u32, title: &str) {
    eprintln!("predict: [{number}/4] {title}");
}

/// Runs the prediction `request` asks for, each phase a child process of `programs`.
/// Writes OUT/report/ (report.md, predict.json, and the analysis's report.json,
/// bootstrap.json, maps, entropy curve and tables), OUT/train/ (one folder per seed) and
/// OUT/runs/ (one launch and bag per kept seed).
pub fn run(request: &Request, programs: &Programs) -> Result<Outcome, PhaseError> {
    let started = Instant::now();
    let mut seconds = PhaseSeconds::default();
    let mut children = Children::new()?;

    let clock = Instant::now();
    train(request, programs, &mut children)?;
    seconds.train = clock.elapsed().as_secs_f64();

    let selection = keep(request)?;

    let clock = Instant::now();
    let bags = run_kept_teams(request, programs, &mut children, &selection.kept)?;
    seconds.run = clock.elapsed().as_secs_f64();

    let clock = Instant::now();
    phase(
        4,
        &format!(
            "analysing the {} bags together, with {} bootstrap resamples",
            bags.len(),
            request.bootstrap
        ),
    );
    let args = analyze_args(request, &bags);
    children.run(&programs.boxpush, "boxpush analyze", &args, None)?;
    seconds.analyse = clock.elapsed().as_secs_f64();
    seconds.total = started.elapsed().as_secs_f64();

    write_summary(request, &selection, seconds)
}

/// Phase 1: trains every seed.
fn train(
    request: &Request,
    programs: &Programs,
    children: &mut Children,
) -> Result<(), PhaseError> {
    let trainer = request.config.trainer();
    phase(
        1,
        &format!(
            "training a team of {} on seeds {}, {} episodes each",
            trainer.team_size, request.seed_list, trainer.episodes
        ),
    );
    children.run(
        &programs.boxpush,
        "boxpush train",
        &train_args(request),
        None,
    )
}

/// Phase 2: keeps the seeds that learned; none is a failure.
fn keep(request: &Request) -> Result<Selection, PhaseError> {
    let trainer = request.config.trainer();
    phase(
        2,
        &format!(
            "keeping the seeds with a greedy score of at least {:.0} % (trainer.success_score)",
            100.0 * trainer.success_score
        ),
    );
    let train_dir = plan::train_dir(&request.out);
    let stem = plan::config_stem(&request.config_path);
    let selection = select(&train_dir, &stem, trainer.team_size, &request.seeds)?;
    eprintln!(
        "predict:   kept {} of {} seeds: {}",
        selection.kept.len(),
        request.seeds.len(),
        selection.kept_words()
    );
    if selection.kept.is_empty() {
        return Err(PhaseError::from(anyhow!(
            "no seed reached trainer.success_score = {}; train longer or more seeds (see {})",
            trainer.success_score,
            train_dir.display()
        )));
    }
    Ok(selection)
}

/// Phase 3: runs each kept team through the node set; the bags, in seed order.
fn run_kept_teams(
    request: &Request,
    programs: &Programs,
    children: &mut Children,
    kept: &[KeptSeed],
) -> Result<Vec<String>, PhaseError> {
    phase(
        3,
        &format!(
            "running the {} kept teams through the ROS 2 node set (ROS domain {}), {} \
             greedy episodes each, recorded",
            kept.len(),
            request.domain_id,
            request.episodes
        ),
    );
    let mut bags = Vec::new();
    for (i, kept_seed) in kept.iter().enumerate() {
        let seed = kept_seed.seed;
        let run_dir = plan::run_dir(&request.out, seed);
        let one = Instant::now();
        let args = launch_args(request, seed, &kept_seed.dir);
        let what = format!("boxpush launch (seed {seed})");
        launch_until_whole(seed, |_attempt| {
            fresh_dir(&run_dir)?;
            children.run(
                &programs.node,
                &what,
                &args,
                Some(&run_dir.join("launch.log")),
            )?;
            // A team member that never got a state (RustDDS stuck) runs absent and does
            // not push: the recorded run is then not this team's, so run it again.
            full_team_ran(&run_dir)
        })?;
        eprintln!(
            "predict:   seed {seed} ({}/{}): {} episodes through {} nodes in {:.1} s",
            i + 1,
            kept.len(),
            request.episodes,
            request.config.trainer().team_size + 2,
            one.elapsed().as_secs_f64()
        );
        bags.push(run_dir.join("bag").display().to_string());
    }
    Ok(bags)
}

/// An empty `dir`, whatever an earlier try left there.
fn fresh_dir(dir: &Path) -> Result<(), PhaseError> {
    if dir.exists() {
        std::fs::remove_dir_all(dir)
            .with_context(|| format!("removing the earlier {}", dir.display()))?;
    }
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    Ok(())
}

/// Runs `launch` (given the try's number, from 1) up to [`LAUNCH_ATTEMPTS`] times while
/// it fails in a way another try can mend: a team member absent, or a world that never
/// came up (nothing ran). Says why before each new try.
pub fn launch_until_whole(
    seed: u64,
    mut launch: impl FnMut(u32) -> Result<(), PhaseError>,
) -> Result<(), PhaseError> {
    let mut attempt = 1;
    loop {
        let failure = match launch(attempt) {
            Ok(()) => return Ok(()),
            Err(failure) if attempt >= LAUNCH_ATTEMPTS => return Err(failure),
            Err(failure) => failure,
        };
        match failure.kind {
            ErrorKind::TeamIncomplete => eprintln!(
                "predict:   seed {seed}: {:#}; running it again ({}/{LAUNCH_ATTEMPTS})",
                failure.error,
                attempt + 1
            ),
            // Nothing ran (the RustDDS start-up deadlock), so a new try loses nothing.
            // The next try replaces the run folder and its launch.log, so say here what
            // it said.
            ErrorKind::NeverCameUp => eprintln!(
                "predict:   seed {seed}: nothing ran (the world never came up, or its team \
                 was not whole); trying again ({}/{LAUNCH_ATTEMPTS}). {:#}",
                attempt + 1,
                failure.error
            ),
            ErrorKind::BadInput | ErrorKind::Failed => return Err(failure),
        }
        attempt += 1;
    }
}

/// Reads the analysis back and writes predict.json and report.md beside it.
fn write_summary(
    request: &Request,
    selection: &Selection,
    seconds: PhaseSeconds,
) -> Result<Outcome, PhaseError> {
    let report_dir = plan::report_dir(&request.out);
    let report_path = report_dir.join(REPORT_JSON);
    let report: ReportFile =
        boxpush_files::read_json(&report_path).map_err(|e| PhaseError::from(anyhow!(e)))?;
    let stability: Option<ThresholdBootstrap> =
        if request.bootstrap > 0 && report.threshold_determined {
            Some(
                boxpush_files::read_json(&report_dir.join(BOOTSTRAP_JSON))
                    .map_err(|e| PhaseError::from(anyhow!(e)))?,
            )
        } else {
            None
        };
    let summary = PredictSummary::new(Gathered {
        request,
        selection,
        report: &report,
        report_path: &report_path,
        stability,
        paper: paper_comparison(&request.config)?,
        seconds,
    })?;
    let json = serde_json::to_vec_pretty(&summary).context("encoding predict.json")?;
    let path = report_dir.join("predict.json");
    boxpush_files::write_bytes(&path, &json)
        .with_context(|| format!("writing {}", path.display()))?;
    let stem = plan::config_stem(&request.config_path);
    let markdown = report_markdown(&stem, &summary, &report);
    let report_md = report_dir.join("report.md");
    boxpush_files::write_bytes(&report_md, markdown.as_bytes())
        .with_context(|| format!("writing {}", report_md.display()))?;
    Ok(Outcome {
        summary,
        report,
        report_md,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn failing(kinds: Vec<ErrorKind>) -> (Result<(), PhaseError>, Vec<u32>) {
        let mut tries = Vec::new();
        let result = launch_until_whole(0, |attempt| {
            tries.push(attempt);
            match kinds.get(attempt as usize - 1) {
                Some(&kind) => Err(PhaseError::new(kind, anyhow!("try {attempt}"))),
                None => Ok(()),
            }
        });
        (result, tries)
    }

    #[test]
    fn a_launch_is_tried_again_only_when_another_try_can_mend_it() {
        let (result, tries) = failing(vec![]);
        assert!(result.is_ok() && tries == [1]);
        let (result, tries) = failing(vec![ErrorKind::TeamIncomplete, ErrorKind::NeverCameUp]);
        assert!(result.is_ok() && tries == [1, 2, 3], "{tries:?}");
        let (result, tries) = failing(vec![ErrorKind::NeverCameUp; 3]);
        let err = result.expect_err("three tries failed");
        assert_eq!((err.kind, tries.len()), (ErrorKind::NeverCameUp, 3));
        assert_eq!(err.error.to_string(), "try 3");
        let (result, tries) = failing(vec![ErrorKind::Failed, ErrorKind::TeamIncomplete]);
        assert_eq!(result.expect_err("failed").kind, ErrorKind::Failed);
        assert_eq!(tries, [1]);
    }
}
