//! Whether a launched team ran whole: the world's closing summary counts the agent-steps
//! in which a team member sent no choice, and a run with any is not the team's.

use std::path::Path;

use anyhow::{anyhow, Context as _};

use crate::{ErrorKind, PhaseError};

/// What precedes the count of absent agent-steps in the world's closing summary line
/// (`box_world: ... absent agent-steps 0, dropped choices: ...`).
pub const ABSENT_AGENT_STEPS: &str = "absent agent-steps ";

/// The absent agent-steps that a world's log reports in its closing summary (the last
/// one, if the log holds several), or `None` when the log has no summary: the world did
/// not finish.
pub fn absent_agent_steps(world_log: &str) -> Option<u64> {
    let line = world_log
        .lines()
        .rev()
        .find(|l| l.starts_with("box_world: ") && l.contains(ABSENT_AGENT_STEPS))?;
    let after = &line[line.find(ABSENT_AGENT_STEPS)? + ABSENT_AGENT_STEPS.len()..];
    let digits: String = after.chars().take_while(char::is_ascii_digit).collect();
    digits.parse().ok()
}

/// Checks that every agent of the team launched into `run_dir` pushed at every step:
/// the world's log there must report no absent agent-steps. A run with some is
/// [`ErrorKind::TeamIncomplete`]; a log without a summary is a plain failure.
pub fn full_team_ran(run_dir: &Path) -> Result<(), PhaseError> {
    let log_path = run_dir.join("logs").join("world.log");
    let log = std::fs::read_to_string(&log_path)
        .with_context(|| format!("reading the world's log {}", log_path.display()))?;
    match absent_agent_steps(&log) {
        Some(0) => Ok(()),
        Some(absent) => Err(PhaseError::new(
            ErrorKind::TeamIncomplete,
            anyhow!(
                "the world counted {absent} absent agent-steps ({}): an agent did not push, so \
                 the bag is not this team's",
                log_path.display()
            ),
        )),
        None => Err(PhaseError::from(anyhow!(
            "{} has no closing summary (\"{ABSENT_AGENT_STEPS}...\"): the world did not finish",
            log_path.display()
        ))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The closing line of a real world log (predict_strong, seed 0), and variants.
    const CLEAN: &str = "box_world: 5 episodes (5 at the goal), 60 steps; absent agent-steps 0, \
         dropped choices: late 0, future 0, duplicate 0, invalid region 0, unknown agent 0; \
         407.0 steps/s (episodes done)";

    #[test]
    fn the_summary_gives_the_absent_agent_steps() {
        assert_eq!(absent_agent_steps(CLEAN), Some(0));
        let absent = CLEAN.replace("agent-steps 0,", "agent-steps 1234,");
        let log = format!("INFO box_world is up\n{absent}\n");
        assert_eq!(absent_agent_steps(&log), Some(1234));
        // The last summary counts; a log without one has none.
        assert_eq!(absent_agent_steps(&format!("{absent}\n{CLEAN}")), Some(0));
        assert_eq!(absent_agent_steps("INFO box_world is up\n"), None);
        assert_eq!(absent_agent_steps("box_world: absent agent-steps x"), None);
    }

    fn run_dir_with_world_log(text: Option<&str>) -> tempfile::TempDir {
        let dir = tempfile::tempdir().expect("tempdir");
        std::fs::create_dir_all(dir.path().join("logs")).expect("logs");
        if let Some(text) = text {
            std::fs::write(dir.path().join("logs/world.log"), text).expect("world.log");
        }
        dir
    }

    #[test]
    fn a_run_with_an_absent_agent_is_incomplete_and_one_without_a_summary_fails() {
        let summary =
            |absent: u64| CLEAN.replace("agent-steps 0,", &format!("agent-steps {absent},"));
        let clean = run_dir_with_world_log(Some(&summary(0)));
        assert!(full_team_ran(clean.path()).is_ok());

        let absent = run_dir_with_world_log(Some(&summary(60)));
        let failure = full_team_ran(absent.path()).expect_err("an absent agent");
        assert_eq!(failure.kind, ErrorKind::TeamIncomplete);
        assert!(format!("{:#}", failure.error).contains("60 absent agent-steps"));

        for dir in [
            run_dir_with_world_log(Some("INFO box_world is up\n")),
            run_dir_with_world_log(None),
        ] {
            let failure = full_team_ran(dir.path()).expect_err("no summary");
            assert_eq!(
                failure.kind,
                ErrorKind::Failed,
                "nothing says a rerun would help"
            );
            assert!(format!("{:#}", failure.error).contains("world.log"));
        }
    }
}
