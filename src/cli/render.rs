//! `boxpush render`: recorded episodes animated as a GIF. This module reads a
//! step log's rows (a bag's episodes come from `boxpush_analyst::recording`),
//! picks the episodes and hands the steps to the analyst's renderer
//! (`boxpush_analyst::render`), which draws them on the same field as `boxpush
//! field`.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{anyhow, Context};
use boxpush_agent::StepRecord;
use boxpush_analyst::recording::{read_bag, Collect, Episode, Recording};
use boxpush_analyst::{render_gif, BoxShape, RenderOptions, RenderStep};
use boxpush_box_world::WorldModel;
use boxpush_config::TaskConfig;
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};

use super::lists::parse_list;
use super::{load_config, resolve_config, Failure};

/// Animates recorded episodes as a GIF: one frame per step, showing the
/// field and obstacle, the box at the step's pose, the push regions the
/// agents chose, the trace of the box centre so far in the episode (a dot
/// per step, coloured by the sign of the step's rotation) and the episode,
/// step and rotation as text. The last frame of each episode stays a
/// second.
///
/// The input is a bag (a directory, .mcap or .db3 file, as `boxpush record`
/// or `boxpush launch --record` write them) or a step log (the CSV of `boxpush
/// eval --step-log` and of launch's runs/launch/<run>/steps.csv). A bag's
/// /box_world/rotation events give the steps and its /team/push_choice
/// messages the regions, each with the number of agents that chose it; a
/// step log has no choices, so from one the regions are not drawn. A
/// damaged bag is refused (`boxpush bag recover` rescues what it can).
#[derive(Debug, Args)]
pub struct RenderArgs {
    /// The bag directory, .mcap or .db3 file, or step-log CSV.
    input: PathBuf,
    /// The GIF to write.
    #[arg(long, default_value = "runs/render.gif")]
    out: PathBuf,
    /// Task config the run used, for the field and the box [default:
    /// config.yaml in the input's folder or the folder above it (a `boxpush
    /// train` run folder has one), else config/strong.yaml].
    #[arg(long)]
    config: Option<PathBuf>,
    /// Episodes to render, in the order given: `N` (that one), `A..B` (A to B, both
    /// included; `A..=B` is the same), a comma list of those, or `all` [default: the
    /// first episode recorded].
    #[arg(long, value_parser = parse_episodes)]
    episodes: Option<EpisodeList>,
    /// Frames (steps) per second, 1 to 50.
    #[arg(long, default_value_t = 10)]
    fps: u32,
    /// Frame width in pixels (200 to 4096); the height follows the field,
    /// one metre being as many pixels along x as along y.
    #[arg(long, default_value_t = 640)]
    width: u32,
}

/// Which episodes `--episodes` names.
#[derive(Debug, Clone, PartialEq)]
pub enum EpisodeList {
    /// Every episode recorded, in recorded order.
    All,
    /// These, in this order.
    These(Vec<u32>),
}

fn parse_episodes(text: &str) -> Result<EpisodeList, String> {
    if text.trim() == "all" {
        return Ok(EpisodeList::All);
    }
    parse_list(text, "episode")?
        .into_iter()
        .map(|e| u32::try_from(e).map_err(|_| format!("episode {e} is beyond {}", u32::MAX)))
        .collect::<Result<Vec<_>, _>>()
        .map(EpisodeList::These)
}

/// Frames from which a render shows a progress bar (on a terminal).
const PROGRESS_FROM_FRAMES: usize = 100;

/// The step log's header line, without its end: the columns of [`StepRecord`].
fn step_log_header() -> String {
    boxpush_files::csv::header_line::<StepRecord>()
        .map(|line| String::from_utf8_lossy(&line).trim_end().to_owned())
        .unwrap_or_default()
}

/// Whether `path` is read as a step log (else as a bag): by its extension,
/// else by whether it starts with the step log's header.
fn is_step_log(path: &Path) -> bool {
    if path.is_dir() {
        return false;
    }
    match path.extension().and_then(|e| e.to_str()) {
        Some(e) if e.eq_ignore_ascii_case("csv") => true,
        Some(e)
            if ["mcap", "db3", "yaml"]
                .iter()
                .any(|b| e.eq_ignore_ascii_case(b)) =>
        {
            false
        }
        _ => {
            use std::io::Read as _;
            let header = step_log_header();
            let mut start = vec![0u8; header.len()];
            std::fs::File::open(path)
                .and_then(|mut f| f.read_exact(&mut start))
                .is_ok_and(|()| start == header.as_bytes())
        }
    }
}

/// Refuses a file whose first line lacks a column of the step log, naming the column:
/// a CSV of another table is no step log.
fn check_step_log_header(path: &Path) -> Result<(), Failure> {
    use std::io::BufRead as _;
    let bad = |what: String| Failure::bad_input(anyhow!("{}: line 1: {what}", path.display()));
    let file = std::fs::File::open(path)
        .with_context(|| format!("reading the step log {}", path.display()))
        .map_err(Failure::bad_input)?;
    let mut first = Vec::new();
    std::io::BufReader::new(file)
        .read_until(b'\n', &mut first)
        .with_context(|| format!("reading the step log {}", path.display()))
        .map_err(Failure::bad_input)?;
    if first.is_empty() {
        return Err(bad("the file is empty, not a step log".to_owned()));
    }
    let line = String::from_utf8_lossy(&first);
    let columns: Vec<&str> = line.trim_end().split(',').map(str::trim).collect();
    let header = step_log_header();
    if let Some(missing) = header.split(',').find(|c| !columns.contains(c)) {
        let shown: String = line.trim_end().chars().take(80).collect();
        return Err(bad(format!(
            "the header `{shown}` has no column `{missing}`: a step log's header is `{header}`"
        )));
    }
    Ok(())
}

/// A step log's steps: its rows as [`StepRecord`]s (`boxpush_files::csv`, which names the
/// line and column of a field that does not read), each with finite numbers and each
/// (run, step) once.
fn read_step_log(path: &Path) -> Result<Recording, Failure> {
    check_step_log_header(path)?;
    let rows: Vec<StepRecord> =
        boxpush_files::csv::read_csv(path).map_err(|e| Failure::bad_input(anyhow!(e)))?;
    let bad = |line: usize, what: String| {
        Failure::bad_input(anyhow!("{}: line {line}: {what}", path.display()))
    };
    let mut collect = Collect::default();
    // The header is line 1.
    for (row, line) in rows.iter().zip(2..) {
        let numbers = [
            ("box_x_m", row.box_x_m),
            ("box_y_m", row.box_y_m),
            ("heading_deg", row.heading_deg),
            ("rotation_deg", row.rotation_deg),
        ];
        if let Some((column, value)) = numbers.iter().find(|(_, v)| !v.is_finite()) {
            return Err(bad(
                line,
                format!("{column} `{value}` is not a finite number"),
            ));
        }
        let added = collect.add(RenderStep {
            episode: row.run,
            step: row.step,
            centre_m: (row.box_x_m, row.box_y_m),
            heading_deg: row.heading_deg,
            rotation_deg: row.rotation_deg,
            collided: row.collided,
            agents_per_region: None,
        });
        if !added {
            return Err(bad(
                line,
                format!("run {} step {} appears a second time", row.run, row.step),
            ));
        }
    }
    let episodes = collect.into_episodes();
    if episodes.is_empty() {
        return Err(Failure::bad_input(anyhow!(
            "{}: the step log has a header but no steps",
            path.display()
        )));
    }
    Ok(Recording {
        episodes,
        has_regions: false,
        notes: Vec::new(),
    })
}

/// The run's config.yaml in `input`'s folder (the bag directory itself, or
/// the file's folder) or the folder above it.
fn config_beside(input: &Path) -> Option<PathBuf> {
    let folder = if input.is_dir() {
        input
    } else {
        input.parent()?
    };
    [Some(folder), folder.parent()]
        .into_iter()
        .flatten()
        .map(|dir| dir.join("config.yaml"))
        .find(|candidate| candidate.is_file())
}

/// The box's start pose (centre, heading) in the config's world, metres.
fn start_pose(config: &TaskConfig) -> ((f64, f64), f64) {
    let world = config.world();
    match world.model {
        WorldModel::Reconstruction => {
            let b = &world.box_;
            ((b.start_x_m, b.start_y_m), b.start_heading_deg)
        }
        WorldModel::Authors => {
            let b = &world.authors.box_;
            let m = world.authors.metres_per_px;
            ((b.start_x_px * m, b.start_y_px * m), b.start_heading_deg)
        }
    }
}

pub fn run(args: RenderArgs) -> Result<(), Failure> {
    let input = &args.input;
    if !input.exists() {
        return Err(Failure::bad_input(anyhow!(
            "{} does not exist (give a bag directory, .mcap or .db3 file, or a step-log CSV)",
            input.display()
        )));
    }
    let config_path = args
        .config
        .clone()
        .or_else(|| config_beside(input))
        .unwrap_or_else(|| resolve_config(None));
    let config = load_config(&config_path)?;
    // Before reading the input, so a bad request costs no read of a big bag.
    check_frames(args.fps, args.width)?;

    let started = Instant::now();
    let recording = if is_step_log(input) {
        read_step_log(input)?
    } else {
        read_bag(input)?
    };
    let chosen = choose_episodes(&recording.episodes, args.episodes.as_ref(), input)?;
    let steps: Vec<RenderStep> = chosen
        .iter()
        .flat_map(|e| e.steps.iter().cloned())
        .collect();
    check_steps_fit(&steps, &config, input, &config_path)?;

    let numbers: Vec<u32> = chosen.iter().map(|e| e.number).collect();
    println!(
        "rendering {} steps of {} from {} ({}) on the field of {}",
        steps.len(),
        episode_words(&numbers),
        input.display(),
        if recording.has_regions {
            "regions from the push choices"
        } else if is_step_log(input) {
            "a step log: no regions"
        } else {
            "no regions"
        },
        config_path.display()
    );
    draw(&args, &config, &steps)?;
    let bytes = std::fs::metadata(&args.out).map_or(0, |m| m.len());
    let (field_w, field_h) = config.world().field_size_m();
    let layout = boxpush_analyst::FrameLayout::new(field_w, field_h, args.width)
        .map_err(|e| anyhow!("{e}"))?;
    let (w, h) = layout.size_px();
    println!(
        "wrote {}: {} frames, {w} x {h} px at {} fps, {:.0} kB, in {:.2} s",
        args.out.display(),
        steps.len(),
        args.fps,
        bytes as f64 / 1000.0,
        started.elapsed().as_secs_f64()
    );
    for note in &recording.notes {
        println!("note: {note}");
    }
    Ok(())
}

/// Refuses a frame rate or width the renderer cannot draw.
fn check_frames(fps: u32, width: u32) -> Result<(), Failure> {
    if !boxpush_analyst::render::FPS_RANGE.contains(&fps) {
        return Err(Failure::bad_input(anyhow!(
            "--fps {fps}: must be 1 to 50 (a GIF's delays are hundredths of a second)"
        )));
    }
    let widths = boxpush_analyst::render::MIN_WIDTH_PX..=boxpush_analyst::render::MAX_WIDTH_PX;
    if !widths.contains(&width) {
        return Err(Failure::bad_input(anyhow!(
            "--width {width}: must be {} to {} pixels",
            widths.start(),
            widths.end()
        )));
    }
    Ok(())
}

/// The episodes `--episodes` names, in its order [default: the first recorded].
fn choose_episodes<'a>(
    episodes: &'a [Episode],
    asked: Option<&EpisodeList>,
    input: &Path,
) -> Result<Vec<&'a Episode>, Failure> {
    match asked {
        None => Ok(episodes.iter().take(1).collect()),
        Some(EpisodeList::All) => Ok(episodes.iter().collect()),
        Some(EpisodeList::These(numbers)) => numbers
            .iter()
            .map(|&n| {
                episodes.iter().find(|e| e.number == n).ok_or_else(|| {
                    Failure::bad_input(anyhow!(
                        "{}: no episode {n}; it has {}",
                        input.display(),
                        describe_episodes(episodes)
                    ))
                })
            })
            .collect(),
    }
}

/// Refuses steps whose box lies outside the config's field (another config's run), and
/// warns of an episode that does not start at the config's start pose (the picture is
/// still drawn).
fn check_steps_fit(
    steps: &[RenderStep],
    config: &TaskConfig,
    input: &Path,
    config_path: &Path,
) -> Result<(), Failure> {
    let (field_w, field_h) = config.world().field_size_m();
    if let Some(s) = steps.iter().find(|s| {
        let (x, y) = s.centre_m;
        !((0.0..=field_w).contains(&x) && (0.0..=field_h).contains(&y))
    }) {
        return Err(Failure::bad_input(anyhow!(
            "{}: episode {} step {} has the box centre at ({}, {}) m, outside the {field_w} x \
             {field_h} m field of {}: is that the config the run used? (--config)",
            input.display(),
            s.episode,
            s.step,
            s.centre_m.0,
            s.centre_m.1,
            config_path.display()
        )));
    }
    // Every episode starts from the same pose in both worlds, so a first step
    // elsewhere means another config.
    let (start_centre, start_heading) = start_pose(config);
    if let Some(s) = steps.iter().find(|s| {
        s.step == 0
            && ((s.centre_m.0 - start_centre.0).abs() > 1e-6
                || (s.centre_m.1 - start_centre.1).abs() > 1e-6
                || (s.heading_deg - start_heading).abs() > 1e-6)
    }) {
        eprintln!(
            "boxpush: warning: episode {} starts at ({}, {}) m heading {} deg, not at the start \
             pose of {} (({}, {}) m heading {} deg): is that the config the run used?",
            s.episode,
            s.centre_m.0,
            s.centre_m.1,
            s.heading_deg,
            config_path.display(),
            start_centre.0,
            start_centre.1,
            start_heading
        );
    }
    Ok(())
}

/// Draws `steps` into the GIF at `--out`, with a progress bar for long renders.
fn draw(args: &RenderArgs, config: &TaskConfig, steps: &[RenderStep]) -> Result<(), Failure> {
    let (box_x, box_y) = config.world().box_size_m();
    let options = RenderOptions {
        width_px: args.width,
        fps: args.fps,
        box_shape: BoxShape {
            half_x_m: box_x / 2.0,
            half_y_m: box_y / 2.0,
        },
    };
    let field = super::scene::field_drawing(config);
    if let Some(dir) = args.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let bar = if steps.len() >= PROGRESS_FROM_FRAMES {
        ProgressBar::new(steps.len() as u64)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{wide_bar}] {pos}/{len} frames, eta {eta}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    render_gif(&args.out, &field, steps, &options, &mut |done| {
        bar.set_position(done as u64)
    })
    .context("rendering the episodes")?;
    bar.finish_and_clear();
    Ok(())
}

/// "episode 3" or "episodes 0, 1, 4".
fn episode_words(numbers: &[u32]) -> String {
    let list: Vec<String> = numbers.iter().map(u32::to_string).collect();
    match list.len() {
        1 => format!("episode {}", list[0]),
        _ => format!("episodes {}", list.join(", ")),
    }
}

/// The recording's episodes for an error: "episodes 0..=19" when they run
/// on without a gap, else the first few.
fn describe_episodes(episodes: &[Episode]) -> String {
    let mut numbers: Vec<u32> = episodes.iter().map(|e| e.number).collect();
    numbers.sort_unstable();
    let (Some(&first), Some(&last)) = (numbers.first(), numbers.last()) else {
        return "no episodes".to_owned();
    };
    if numbers.len() == 1 {
        return format!("only episode {first}");
    }
    if u64::from(last - first) + 1 == numbers.len() as u64 {
        return format!("episodes {first}..={last}");
    }
    let shown: Vec<String> = numbers.iter().take(10).map(u32::to_string).collect();
    let more = if numbers.len() > 10 { ", ..." } else { "" };
    format!("episodes {}{more}", shown.join(", "))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn step_log(text: &str) -> (tempfile::TempDir, PathBuf) {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("steps.csv");
        std::fs::write(&path, text).expect("write");
        (dir, path)
    }

    fn refusal(text: &str) -> String {
        let (_dir, path) = step_log(text);
        let failure = read_step_log(&path).expect_err("refused");
        assert!(failure.bad_input);
        let message = format!("{:#}", failure.error);
        assert!(message.contains("steps.csv"), "{message}");
        message
    }

    const HEADER: &str = "run,step,box_x_m,box_y_m,heading_deg,rotation_deg,collided";

    #[test]
    fn the_step_log_is_the_step_records_table() {
        assert_eq!(step_log_header(), HEADER);
        let (_dir, path) = step_log(&format!("{HEADER}\n0,0,4,5,0,5,0\n0,1,4.5,5,355,-5,1\n"));
        let recording = read_step_log(&path).expect("a step log");
        let steps = &recording.episodes[0].steps;
        assert_eq!(steps.len(), 2);
        assert_eq!(steps[1].centre_m, (4.5, 5.0));
        assert!(steps[1].collided && !steps[0].collided);
    }

    #[test]
    fn a_step_log_missing_a_column_or_a_number_is_refused_naming_it() {
        let renamed =
            refusal("run,step,box_x_m,box_y_m,heading_deg,rotation_deg,hit\n0,0,4,5,0,5,0\n");
        assert!(
            renamed.contains("line 1") && renamed.contains("no column `collided`"),
            "{renamed}"
        );
        let bad = refusal(&format!("{HEADER}\n0,0,4,5,0,5,0\n0,1,4,x,0,5,0\n"));
        assert!(bad.contains("line 3, column `box_y_m`"), "{bad}");
        let infinite = refusal(&format!("{HEADER}\n0,0,4,5,inf,5,0\n"));
        assert!(infinite.contains("line 2: heading_deg `inf`"), "{infinite}");
        let twice = refusal(&format!("{HEADER}\n0,0,4,5,0,5,0\n0,0,4,5,0,5,0\n"));
        assert!(
            twice.contains("line 3: run 0 step 0 appears a second time"),
            "{twice}"
        );
        let flag = refusal(&format!("{HEADER}\n0,0,4,5,0,5,2\n"));
        assert!(flag.contains("expected 0 or 1, found 2"), "{flag}");
        assert!(refusal("").contains("empty"));
        assert!(refusal(&format!("{HEADER}\n")).contains("no steps"));
    }

    #[test]
    fn episode_lists_parse_like_seed_lists() {
        assert_eq!(parse_episodes("all"), Ok(EpisodeList::All));
        assert_eq!(
            parse_episodes("3, 0..2,7..=8"),
            Ok(EpisodeList::These(vec![3, 0, 1, 2, 7, 8]))
        );
        assert!(parse_episodes("1,1").is_err_and(|e| e.contains("twice")));
        assert!(parse_episodes("x").is_err_and(|e| e.contains("`x`")));
        assert!(parse_episodes("4..3").is_err_and(|e| e.contains("empty")));
        assert!(parse_episodes("4294967296").is_err_and(|e| e.contains("beyond")));
    }
}
