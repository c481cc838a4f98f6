//! `boxpush render`: one GIF frame per step rendered, frame 0 showing the box
//! at the start pose (a pixel check where the renderer's own layout puts the
//! box centre), the regions of a bag's push choices, the run's config.yaml
//! found beside the input, and bad input (a missing episode, an unreadable
//! bag or step log) refused with exit status 2 and a message naming the
//! file.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::Output;

use boxpush_analyst::render::{BOX_RGB, CHOSEN_REGION_RGB};
use boxpush_analyst::FrameLayout;
use boxpush_config::TaskConfig;
use boxpush_msgs::{PushChoice, RotationEvent, PUSH_CHOICE_TOPIC, ROTATION_TOPIC};
use boxpush_recorder::{BagWriter, WriterOptions};

use crate::util::{boxpush, config, ok, text};

const T0: u64 = 1_704_067_200_000_000_000;

/// A GIF's frames composed onto its canvas, each as RGBA.
struct Decoded {
    width: u16,
    frames: Vec<Vec<u8>>,
}

impl Decoded {
    fn read(path: &Path) -> Decoded {
        let mut options = gif::DecodeOptions::new();
        options.set_color_output(gif::ColorOutput::RGBA);
        let mut decoder = options
            .read_info(File::open(path).expect("the GIF opens"))
            .expect("a GIF");
        let (w, h) = (usize::from(decoder.width()), usize::from(decoder.height()));
        let width = decoder.width();
        let mut canvas = vec![0u8; w * h * 4];
        let mut frames = Vec::new();
        while let Some(frame) = decoder.read_next_frame().expect("a frame decodes") {
            let (fw, left, top) = (
                usize::from(frame.width),
                usize::from(frame.left),
                usize::from(frame.top),
            );
            for (i, px) in frame.buffer.chunks_exact(4).enumerate() {
                // Transparent pixels leave the previous frame showing.
                if px[3] != 0 {
                    let at = 4 * ((top + i / fw) * w + left + i % fw);
                    canvas[at..at + 4].copy_from_slice(px);
                }
            }
            frames.push(canvas.clone());
        }
        Decoded { width, frames }
    }

    fn pixel(&self, frame: usize, (x, y): (i32, i32)) -> (u8, u8, u8) {
        let at = 4 * (y as usize * usize::from(self.width) + x as usize);
        let f = &self.frames[frame];
        (f[at], f[at + 1], f[at + 2])
    }
}

fn arg(path: &Path) -> &str {
    path.to_str().expect("a UTF-8 path")
}

/// The frame layout `boxpush render --width width` uses for a config's field.
fn layout_for(config: &Path, width: u32) -> FrameLayout {
    let task = TaskConfig::load(config).expect("config");
    let (w, h) = task.world().field_size_m();
    FrameLayout::new(w, h, width).expect("layout")
}

/// Rows per run of a step log, in run order.
fn steps_per_run(log: &Path) -> Vec<(u32, usize)> {
    let text = std::fs::read_to_string(log).expect("step log");
    let mut runs: Vec<(u32, usize)> = Vec::new();
    for line in text.lines().skip(1) {
        let run: u32 = line.split(',').next().expect("run").parse().expect("run");
        match runs.last_mut() {
            Some((r, n)) if *r == run => *n += 1,
            _ => runs.push((run, 1)),
        }
    }
    runs
}

fn assert_refused(output: &Output, names: &[&str]) {
    let stderr = text(&output.stderr);
    assert_eq!(output.status.code(), Some(2), "stderr: {stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    for name in names {
        assert!(stderr.contains(name), "`{name}` not in: {stderr}");
    }
}

#[test]
fn one_frame_per_step_and_frame_0_shows_the_start_pose() {
    let dir = tempfile::tempdir().expect("tempdir");
    let run = dir.path().join("run");
    std::fs::create_dir(&run).expect("mkdir");
    let log = run.join("steps.csv");
    // A random team of the default task (the authors' world): real steps from
    // the real world, each episode from the fixed start.
    ok(&boxpush(
        dir.path(),
        &[
            "baseline",
            "--team",
            "5",
            "--runs",
            "2",
            "--step-log",
            arg(&log),
        ],
    ));
    let runs = steps_per_run(&log);
    assert_eq!(runs.len(), 2, "{runs:?}");

    let gif = dir.path().join("out/both.gif");
    let stdout = ok(&boxpush(
        dir.path(),
        &["render", arg(&log), "--episodes", "all", "--out", arg(&gif)],
    ));
    let total = runs[0].1 + runs[1].1;
    assert!(
        stdout.contains(&format!("wrote {}: {total} frames", gif.display())),
        "{stdout}"
    );
    let decoded = Decoded::read(&gif);
    assert_eq!(decoded.frames.len(), total);

    let strong = config("strong.yaml");
    let layout = layout_for(&strong, 640);
    let task = TaskConfig::load(&strong).expect("config");
    let authors = &task.world().authors;
    let m = authors.metres_per_px;
    let start = (authors.box_.start_x_px * m, authors.box_.start_y_px * m);
    assert_eq!(decoded.pixel(0, layout.pixel_of(start)), BOX_RGB);
    // The target is far from the box's start.
    let target = (authors.target.x_px * m, authors.target.y_px * m + 0.3);
    assert_ne!(decoded.pixel(0, layout.pixel_of(target)), BOX_RGB);
    // The second episode starts from the same pose again.
    assert_eq!(decoded.pixel(runs[0].1, layout.pixel_of(start)), BOX_RGB);

    // One episode, at another size and rate.
    let one = dir.path().join("one.gif");
    let stdout = ok(&boxpush(
        dir.path(),
        &[
            "render",
            arg(&log),
            "--episodes",
            "1",
            "--width",
            "320",
            "--fps",
            "25",
            "--out",
            arg(&one),
        ],
    ));
    assert!(stdout.contains("at 25 fps"), "{stdout}");
    let decoded = Decoded::read(&one);
    assert_eq!(decoded.frames.len(), runs[1].1);
    assert_eq!(decoded.width, 320);
    let small = layout_for(&strong, 320);
    assert_eq!(decoded.pixel(0, small.pixel_of(start)), BOX_RGB);
}

/// `steps` steps of one episode of the reconstruction's world moving the box
/// +0.25 m in x a step from its start, with agents 0 and 1 choosing R5 and
/// agent 2 R1 at even steps, everyone R3 at odd ones.
fn write_bag(path: &Path, steps: u32, with_choices: bool) {
    let mut bag = BagWriter::create(path, WriterOptions::default()).expect("create bag");
    let mut t = T0;
    for step in 0..steps {
        if with_choices {
            for agent_id in 0..3u32 {
                let region = match (step % 2, agent_id) {
                    (0, 0 | 1) => PushChoice::REGION_5,
                    (0, _) => PushChoice::REGION_1,
                    _ => PushChoice::REGION_3,
                };
                let choice = PushChoice {
                    agent_id,
                    episode: 0,
                    step,
                    region,
                };
                bag.write(PUSH_CHOICE_TOPIC, t, &choice).expect("write");
                t += 1000;
            }
        }
        let event = RotationEvent {
            episode: 0,
            step,
            rotation_deg: 0.0,
            box_x_m: 4.0 + 0.25 * f64::from(step),
            box_y_m: 5.0,
            heading_deg: 0.0,
            collided: false,
            team_size: 3,
            pushing_agents: 3,
        };
        bag.write(ROTATION_TOPIC, t, &event).expect("write");
        t += 1000;
    }
    bag.finish().expect("finish");
}

#[test]
fn a_bag_gives_the_regions_and_its_run_config_is_found() {
    let dir = tempfile::tempdir().expect("tempdir");
    let run = dir.path().join("run");
    std::fs::create_dir(&run).expect("mkdir");
    let recon = config("reconstruction.yaml");
    // As a run folder would have it: the config beside the bag.
    std::fs::copy(&recon, run.join("config.yaml")).expect("copy config");
    let bag = run.join("bag");
    write_bag(&bag, 6, true);

    let gif = dir.path().join("bag.gif");
    let stdout = ok(&boxpush(
        dir.path(),
        &["render", arg(&bag), "--out", arg(&gif)],
    ));
    assert!(stdout.contains("regions from the push choices"), "{stdout}");
    assert!(stdout.contains("config.yaml"), "{stdout}");
    let decoded = Decoded::read(&gif);
    assert_eq!(decoded.frames.len(), 6);
    let layout = layout_for(&recon, 640);
    assert_eq!(decoded.pixel(0, layout.pixel_of((4.0, 5.0))), BOX_RGB);
    // R5 is the strip off the box's +y face (its long side is 4 m along y
    // at heading 0): chosen by two agents at step 0, by none at step 1.
    let r5 = layout.pixel_of((4.0, 5.0 + 2.0 + 5.0 / layout.px_per_m()));
    assert_eq!(decoded.pixel(0, r5), CHOSEN_REGION_RGB);
    let r5_then = layout.pixel_of((4.25, 5.0 + 2.0 + 5.0 / layout.px_per_m()));
    assert_ne!(decoded.pixel(1, r5_then), CHOSEN_REGION_RGB);

    // Without the choices the steps still render, without regions, and say so.
    let bare = run.join("bare");
    write_bag(&bare, 4, false);
    let stdout = ok(&boxpush(
        dir.path(),
        &["render", arg(&bare), "--out", arg(&gif)],
    ));
    assert!(stdout.contains("no regions are drawn"), "{stdout}");
    assert_eq!(Decoded::read(&gif).frames.len(), 4);
}

#[test]
fn bad_input_is_refused_naming_the_file() {
    let dir = tempfile::tempdir().expect("tempdir");
    let recon = config("reconstruction.yaml");
    let out: PathBuf = dir.path().join("never.gif");
    let render = |input: &Path, extra: &[&str]| {
        let mut args = vec![
            "render",
            arg(input),
            "--config",
            arg(&recon),
            "--out",
            arg(&out),
        ];
        args.extend_from_slice(extra);
        boxpush(dir.path(), &args)
    };

    // A missing episode.
    let bag = dir.path().join("bag");
    write_bag(&bag, 3, true);
    assert_refused(
        &render(&bag, &["--episodes", "0,4"]),
        &[arg(&bag), "no episode 4", "only episode 0"],
    );

    // A file that is no bag.
    let broken = dir.path().join("broken.mcap");
    std::fs::write(&broken, b"this is not an MCAP file at all").expect("write");
    assert_refused(&render(&broken, &[]), &["broken.mcap"]);
    // A bag without the rotation events.
    let empty = dir.path().join("empty");
    BagWriter::create(&empty, WriterOptions::default())
        .expect("create")
        .finish()
        .expect("finish");
    assert_refused(&render(&empty, &[]), &[arg(&empty), ROTATION_TOPIC]);

    // Step logs: a foreign CSV, a bad row, a missing file.
    let foreign = dir.path().join("foreign.csv");
    std::fs::write(&foreign, "a,b,c\n1,2,3\n").expect("write");
    assert_refused(&render(&foreign, &[]), &["foreign.csv", "line 1", "header"]);
    let bad_row = dir.path().join("bad_row.csv");
    std::fs::write(
        &bad_row,
        "run,step,box_x_m,box_y_m,heading_deg,rotation_deg,collided\n0,0,4,5,0,5,0\n0,1,4,x,0,5,0\n",
    )
    .expect("write");
    assert_refused(
        &render(&bad_row, &[]),
        &["bad_row.csv", "line 3", "column `box_y_m`"],
    );
    // A step log whose column was renamed: the column it lacks is named.
    let renamed = dir.path().join("renamed.csv");
    std::fs::write(
        &renamed,
        "run,step,box_x_m,box_y_m,heading_deg,rotation_deg,hit\n0,0,4,5,0,5,0\n",
    )
    .expect("write");
    assert_refused(
        &render(&renamed, &[]),
        &["renamed.csv", "line 1", "no column `collided`"],
    );
    let missing = dir.path().join("missing.csv");
    assert_refused(&render(&missing, &[]), &["missing.csv", "does not exist"]);
    // A step log of another world than the config's.
    let wrong_world = dir.path().join("far.csv");
    std::fs::write(
        &wrong_world,
        "run,step,box_x_m,box_y_m,heading_deg,rotation_deg,collided\n0,0,40,5,0,5,0\n",
    )
    .expect("write");
    assert_refused(
        &render(&wrong_world, &[]),
        &["far.csv", "outside", "--config"],
    );
    // Options out of range.
    assert_refused(&render(&bag, &["--fps", "0"]), &["--fps"]);
    assert_refused(&render(&bag, &["--width", "50"]), &["--width"]);
    assert!(!out.exists(), "a refused render wrote its output");
    let left: Vec<_> = std::fs::read_dir(dir.path())
        .expect("read dir")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .filter(|name| name.contains(".tmp"))
        .collect();
    assert!(left.is_empty(), "temporary files left: {left:?}");
}
