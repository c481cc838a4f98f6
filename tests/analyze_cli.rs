//! `boxpush analyze`: the numbers it reports (counts per magnitude, the
//! threshold, the optimum, the entropy rows) against values this test
//! computes on its own from the messages it wrote, for bags written by
//! boxpush_recorder and by Python rosbags (MCAP and sqlite3); a changed
//! world or learning region changes the counts; the visualization topics
//! `boxpush record` also records change nothing; bad input gets exit status
//! 2 naming the file and the topic or offset, and partial results only with
//! --partial.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use boxpush_box_world::{BoxWorld, Region};
use boxpush_config::TaskConfig;
use boxpush_msgs::{
    BoxState, PushChoice, RosMessage, RotationEvent, PUSH_CHOICE_TOPIC, ROTATION_TOPIC, STATE_TOPIC,
};
use boxpush_recorder::{BagWriter, WriterOptions};

use crate::util::{boxpush, config, root, text};

const T0: u64 = 1_704_067_200_000_000_000;
const UNIT_DEG: f64 = 5.0;
/// config/reconstruction.yaml's min_count_per_run.
const LIMIT_PER_RUN: f64 = 0.25;

/// One message of a test run, in log-time order.
#[derive(Debug, Clone)]
pub(crate) enum Msg {
    Rotation(RotationEvent),
    State(BoxState),
}

/// A small deterministic generator, so the data need no crate.
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> u64 {
        self.0 = self
            .0
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        self.0 >> 33
    }
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next() % 1_000_000) as f64 / 1_000_000.0
    }
}

/// 30 episodes of 20 steps; every fifth episode fails. Magnitudes 0..=3
/// mostly happen in the approach to the gaps (x 8..12), 4..=6 mostly far
/// from it, so strong.yaml's rule should find 3 units (15 deg).
pub(crate) fn synthetic_run() -> Vec<Msg> {
    let mut rng = Lcg(7);
    let mut out = Vec::new();
    for episode in 0..30u32 {
        for step in 0..20u32 {
            let units = [0u32, 1, 1, 1, 2, 2, 2, 3, 3, 4, 5, 6][(rng.next() % 12) as usize];
            let sign = if rng.next().is_multiple_of(2) {
                1.0
            } else {
                -1.0
            };
            let near = if units <= 3 {
                rng.next() % 10 < 6
            } else {
                rng.next().is_multiple_of(40)
            };
            let x = if near {
                rng.uniform(8.0, 12.0)
            } else {
                rng.uniform(1.0, 7.5)
            };
            out.push(Msg::Rotation(RotationEvent {
                episode,
                step,
                rotation_deg: sign * f64::from(units) * UNIT_DEG,
                box_x_m: x,
                box_y_m: rng.uniform(0.5, 9.5),
                heading_deg: 0.0,
                collided: rng.next().is_multiple_of(10),
                team_size: 10,
                pushing_agents: 10,
            }));
            let last = step == 19;
            out.push(Msg::State(BoxState {
                episode,
                step: step + 1,
                x_m: x,
                y_m: 5.0,
                done: last,
                success: last && episode % 5 != 4,
                ..BoxState::default()
            }));
        }
    }
    out
}

/// What the analysis should find, computed here from the messages.
#[derive(Debug, PartialEq)]
struct Expected {
    /// (magnitude, inside, outside, collided inside + outside).
    rows: Vec<(u32, u64, u64, u64)>,
    threshold_units: u32,
    optimum: usize,
    episodes: u64,
    effective_entropy_bits: Vec<f64>,
}

/// The default learning region of config/reconstruction.yaml.
fn in_default_region(x: f64, y: f64) -> bool {
    (8.0..=12.0).contains(&x) && (0.0..=10.0).contains(&y)
}

fn expected(
    messages: &[Msg],
    successful_only: bool,
    inside: impl Fn(f64, f64) -> bool,
    max_team: usize,
) -> Expected {
    let successful: std::collections::BTreeSet<u32> = messages
        .iter()
        .filter_map(|m| match m {
            Msg::State(s) if s.done && s.success => Some(s.episode),
            _ => None,
        })
        .collect();
    let mut rows: Vec<(u32, u64, u64, u64)> = Vec::new();
    let mut episodes = std::collections::BTreeSet::new();
    for m in messages {
        let Msg::Rotation(e) = m else { continue };
        if successful_only && !successful.contains(&e.episode) {
            continue;
        }
        episodes.insert(e.episode);
        let units = (e.rotation_deg.abs() / UNIT_DEG).round() as u32;
        if units == 0 {
            continue;
        }
        while rows.len() < units as usize {
            rows.push((rows.len() as u32 + 1, 0, 0, 0));
        }
        let row = &mut rows[units as usize - 1];
        if e.collided {
            row.3 += 1;
        } else if inside(e.box_x_m, e.box_y_m) {
            row.1 += 1;
        } else {
            row.2 += 1;
        }
    }
    // The rule: the last magnitude before the first with fewer than
    // LIMIT_PER_RUN x runs applied rotations inside (the generated runs all
    // differ, so every counted episode is a run).
    let limit = LIMIT_PER_RUN * episodes.len() as f64;
    let threshold_units = (1..)
        .find(|&m: &u32| (rows.get(m as usize - 1).map_or(0, |r| r.1) as f64) < limit)
        .map_or(0, |m| m - 1);
    // Exact effective entropy of n agents, each turning -1, 0 or +1 unit
    // with probability 1/3, within +/- threshold_units.
    let mut dist = vec![1.0f64];
    let mut ee = Vec::new();
    for _ in 1..=max_team {
        let mut next = vec![0.0; dist.len() + 2];
        for (i, p) in dist.iter().enumerate() {
            for j in 0..3 {
                next[i + j] += p / 3.0;
            }
        }
        dist = next;
        let half = (dist.len() / 2) as i64;
        ee.push(
            dist.iter()
                .enumerate()
                .filter(|(i, _)| (*i as i64 - half).unsigned_abs() <= u64::from(threshold_units))
                .filter(|(_, p)| **p > 0.0)
                .map(|(_, p)| -p * p.log2())
                .sum::<f64>(),
        );
    }
    let optimum = 1 + (0..ee.len()).fold(0, |best, i| if ee[i] > ee[best] { i } else { best });
    Expected {
        rows,
        threshold_units,
        optimum,
        episodes: episodes.len() as u64,
        effective_entropy_bits: ee,
    }
}

pub(crate) fn write_bag(dir: &Path, messages: &[Msg]) {
    let mut bag = BagWriter::create(
        dir,
        WriterOptions {
            chunk_size_bytes: 4096,
            ..WriterOptions::default()
        },
    )
    .expect("create bag");
    for (i, m) in messages.iter().enumerate() {
        let t = T0 + i as u64 * 1000;
        match m {
            Msg::Rotation(e) => bag.write(ROTATION_TOPIC, t, e),
            Msg::State(s) => bag.write(STATE_TOPIC, t, s),
        }
        .expect("write");
    }
    bag.finish().expect("finish");
}

/// strong.yaml with a quick Monte Carlo and the given replacements, as
/// `dir/<name>`.
pub(crate) fn config_with(dir: &Path, name: &str, edits: &[(&str, &str)]) -> PathBuf {
    let mut text =
        std::fs::read_to_string(config("reconstruction.yaml")).expect("reconstruction.yaml");
    for (from, to) in [("monte_carlo_samples: 200000", "monte_carlo_samples: 3000")]
        .iter()
        .chain(edits)
    {
        assert!(
            text.contains(from),
            "`{from}` is not in reconstruction.yaml"
        );
        text = text.replacen(from, to, 1);
    }
    let path = dir.join(name);
    std::fs::write(&path, text).expect("write config");
    path
}

pub(crate) fn analyze(cwd: &Path, bag: &Path, config: &Path, out: &Path, extra: &[&str]) -> Output {
    let mut args = vec![
        "analyze",
        bag.to_str().expect("utf-8"),
        "--config",
        config.to_str().expect("utf-8"),
        "--out-dir",
        out.to_str().expect("utf-8"),
    ];
    args.extend_from_slice(extra);
    boxpush(cwd, &args)
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(path).expect("report.json")).expect("valid JSON")
}

/// Checks an analysis output folder against `want`.
fn check_outputs(out: &Path, want: &Expected, stdout: &str) {
    let csv = std::fs::read_to_string(out.join("action_map_counts.csv")).expect("counts csv");
    let mut lines = csv.lines();
    assert_eq!(
        lines.next(),
        Some("magnitude_units,degrees,inside,outside,collided_inside,collided_outside")
    );
    let rows: Vec<(u32, u64, u64, u64)> = lines
        .map(|line| {
            let f: Vec<&str> = line.split(',').collect();
            assert_eq!(f.len(), 6, "{line}");
            let n = |i: usize| f[i].parse::<u64>().expect("count");
            assert_eq!(
                f[1].parse::<f64>().expect("degrees"),
                n(0) as f64 * UNIT_DEG
            );
            (n(0) as u32, n(2), n(3), n(4) + n(5))
        })
        .collect();
    assert_eq!(rows, want.rows, "counts per magnitude");

    let report = json(&out.join("report.json"));
    assert_eq!(report["threshold_units"], want.threshold_units);
    assert_eq!(
        report["threshold_deg"].as_f64(),
        Some(f64::from(want.threshold_units) * UNIT_DEG)
    );
    assert_eq!(report["optimal_team_size"], want.optimum);
    let message = &report["entropy_report"];
    assert_eq!(message["optimal_team_size"], want.optimum);
    assert_eq!(message["unit_rotation_deg"].as_f64(), Some(UNIT_DEG));
    assert_eq!(message["episodes_analysed"], want.episodes);
    let rows = message["rows"].as_array().expect("rows");
    assert_eq!(rows.len(), want.effective_entropy_bits.len());
    for (i, (row, ee)) in rows.iter().zip(&want.effective_entropy_bits).enumerate() {
        assert_eq!(row["team_size"], i + 1);
        let got = row["effective_entropy_bits"].as_f64().expect("EE");
        assert!((got - ee).abs() < 1e-12, "n = {}: {got} vs {ee}", i + 1);
        assert!(row["monte_carlo_effective_entropy_bits"].is_f64());
    }
    let rule = &report["threshold_rule"];
    assert_eq!(rule["min_count_per_run"], LIMIT_PER_RUN);
    assert_eq!(rule["runs_counted"], want.episodes);
    assert_eq!(
        rule["limit"].as_f64(),
        Some(LIMIT_PER_RUN * want.episodes as f64)
    );
    assert_eq!(rule["first_beyond_units"], want.threshold_units + 1);

    let entropy_csv = std::fs::read_to_string(out.join("entropy.csv")).expect("entropy.csv");
    assert_eq!(
        entropy_csv.lines().count(),
        want.effective_entropy_bits.len() + 1
    );
    let largest = want
        .rows
        .iter()
        .filter(|r| r.1 + r.2 > 0)
        .map(|r| r.0)
        .max();
    for m in 1..=largest.expect("some magnitude") {
        let png = out.join(format!("action_map_{m:02}u.png"));
        let bytes = std::fs::read(&png).unwrap_or_else(|_| panic!("no {}", png.display()));
        assert_eq!(&bytes[..4], b"\x89PNG");
    }
    assert!(
        stdout.contains(&format!(
            "threshold:  {} deg ({} units)",
            f64::from(want.threshold_units) * UNIT_DEG,
            want.threshold_units
        )),
        "{stdout}"
    );
    assert!(
        stdout.contains(&format!("optimum:    team size {}", want.optimum)),
        "{stdout}"
    );
}

#[test]
fn counts_threshold_and_optimum_match_an_independent_count() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let messages = synthetic_run();
    let want = expected(&messages, true, in_default_region, 20);
    // The data are built so the rule has something to decide.
    assert_eq!(want.threshold_units, 3, "{want:?}");
    assert_eq!(want.optimum, 5);
    assert_eq!(want.episodes, 24);

    let bag = tmp.path().join("run");
    write_bag(&bag, &messages);
    let cfg = config_with(tmp.path(), "quick.yaml", &[]);
    let out = tmp.path().join("out");
    let output = analyze(tmp.path(), &bag, &cfg, &out, &[]);
    let stdout = text(&output.stdout);
    assert!(output.status.success(), "stderr: {}", text(&output.stderr));
    check_outputs(&out, &want, &stdout);
    assert!(stdout.contains("episodes ended, 24 successful"), "{stdout}");
    // The bootstrap over episodes tallies every resample, and mostly finds the threshold
    // the whole data give.
    let stability = json(&out.join("bootstrap.json"));
    let report = json(&out.join("report.json"));
    let threshold = report["threshold_units"]
        .as_u64()
        .expect("threshold_units")
        .to_string();
    let tally = stability["threshold_units"].as_object().expect("a tally");
    let drawn: u64 = tally
        .values()
        .map(|n| n.as_u64().expect("a count"))
        .sum::<u64>()
        + stability["without_threshold"].as_u64().expect("a count");
    assert_eq!(drawn, 200, "{stability}");
    assert!(
        tally[&threshold].as_u64().expect("a count") > 50,
        "{stability}"
    );
    assert_eq!(stability["runs"], serde_json::json!(24), "{stability}");
    assert_eq!(stability["sources"], serde_json::json!(1), "{stability}");
    assert!(
        stdout.contains("stability:  over 200 bootstrap resamples"),
        "{stdout}"
    );

    // Two runs analysed together (the same run twice here) count as twice the episodes:
    // each bag's episode numbers are moved past the previous bags'.
    let out_two = tmp.path().join("out_two");
    let second = bag.join("run_0.mcap");
    let output = analyze(
        tmp.path(),
        &bag,
        &cfg,
        &out_two,
        &[second.to_str().expect("utf-8"), "--bootstrap", "0"],
    );
    assert!(output.status.success(), "stderr: {}", text(&output.stderr));
    let counts = |dir: &Path| -> Vec<Vec<u64>> {
        std::fs::read_to_string(dir.join("action_map_counts.csv"))
            .expect("counts")
            .lines()
            .skip(1)
            .map(|l| l.split(',').filter_map(|f| f.parse().ok()).collect())
            .collect()
    };
    let doubled: Vec<Vec<u64>> = counts(&out)
        .into_iter()
        .map(|row| {
            // magnitude and degrees stay; inside, outside and the collided counts double.
            row[..2]
                .iter()
                .copied()
                .chain(row[2..].iter().map(|n| 2 * n))
                .collect()
        })
        .collect();
    assert_eq!(counts(&out_two), doubled);
    assert_eq!(
        json(&out_two.join("report.json"))["entropy_report"]["episodes_analysed"],
        serde_json::json!(48)
    );
    assert!(!out_two.join("bootstrap.json").exists());

    // The bare .mcap reads the same.
    let out_mcap = tmp.path().join("out_mcap");
    let output = analyze(tmp.path(), &bag.join("run_0.mcap"), &cfg, &out_mcap, &[]);
    assert!(output.status.success(), "stderr: {}", text(&output.stderr));
    assert_eq!(
        json(&out.join("report.json"))["entropy_report"],
        json(&out_mcap.join("report.json"))["entropy_report"]
    );

    // Counting every episode changes the counts, and the test agrees.
    let all = config_with(
        tmp.path(),
        "all.yaml",
        &[(
            "successful_episodes_only: true",
            "successful_episodes_only: false",
        )],
    );
    let out_all = tmp.path().join("out_all");
    let output = analyze(tmp.path(), &bag, &all, &out_all, &[]);
    assert!(output.status.success(), "stderr: {}", text(&output.stderr));
    let want_all = expected(&messages, false, in_default_region, 20);
    assert_ne!(want_all.rows, want.rows);
    check_outputs(&out_all, &want_all, &text(&output.stdout));

    // Default output folder: runs/analyze/<bag name>, under the cwd.
    let output = boxpush(
        tmp.path(),
        &["analyze", "run", "--config", cfg.to_str().expect("utf-8")],
    );
    assert!(output.status.success(), "stderr: {}", text(&output.stderr));
    assert!(tmp.path().join("runs/analyze/run/report.json").exists());
}

/// A rotation event recorded twice, next to the first copy or long after it, counts once
/// and is not damage: no `--partial` needed, the same counts as the bag without the
/// copies, and the copies counted in report.json and on stdout (the live analyst feeds
/// its maps through the same `boxpush_analyst::feed`).
#[test]
fn a_rotation_event_recorded_twice_counts_once_and_is_not_refused() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let messages = synthetic_run();
    let rotations: Vec<Msg> = messages
        .iter()
        .filter(|m| matches!(m, Msg::Rotation(_)))
        .cloned()
        .collect();
    let mut repeated = messages.clone();
    repeated.insert(1, rotations[0].clone());
    repeated.push(rotations[rotations.len() / 2].clone());
    let bag = tmp.path().join("repeated");
    write_bag(&bag, &repeated);
    let cfg = config_with(tmp.path(), "quick.yaml", &[]);
    let out = tmp.path().join("out");
    let output = analyze(tmp.path(), &bag, &cfg, &out, &["--bootstrap", "0"]);
    let stdout = text(&output.stdout);
    assert!(output.status.success(), "stderr: {}", text(&output.stderr));
    check_outputs(
        &out,
        &expected(&messages, true, in_default_region, 20),
        &stdout,
    );
    assert!(
        stdout.contains("dropped:    2 repeated rotation events (same episode and step)"),
        "{stdout}"
    );
    let report = json(&out.join("report.json"));
    assert_eq!(report["rejected_events"]["duplicate"], 2, "{report}");
    assert!(report["source"]["partial"].is_null(), "{report}");
    assert_eq!(report["source"]["skipped_messages"], 0, "{report}");
}

/// A bag laid out as `boxpush record` lays it out (every recorded topic
/// declared, the visualization topics too) with a marker array, a transform
/// and an image after each rotation event: `analyze` passes over them and
/// reports the numbers of the bare run.
#[test]
fn the_recorded_visualization_topics_change_nothing() {
    use boxpush_msgs::{
        Image, Marker, MarkerArray, TFMessage, TransformStamped, ACTION_MAP_IMAGE_TOPIC,
        MARKERS_TOPIC, TF_TOPIC,
    };
    let tmp = tempfile::tempdir().expect("tempdir");
    let messages = synthetic_run();
    let want = expected(&messages, true, in_default_region, 20);
    let bag = tmp.path().join("run");
    let mut writer = BagWriter::create(&bag, WriterOptions::default()).expect("create bag");
    boxpush_recorder::node::add_recorded_topics(&mut writer).expect("topics");
    for (i, m) in messages.iter().enumerate() {
        let t = T0 + i as u64 * 1000;
        match m {
            Msg::Rotation(e) => {
                writer.write(ROTATION_TOPIC, t, e).expect("write");
                let markers = MarkerArray {
                    markers: vec![Marker {
                        id: e.step as i32,
                        text: "θ".to_owned(),
                        ..Marker::default()
                    }],
                };
                writer.write(MARKERS_TOPIC, t + 1, &markers).expect("write");
                let tf = TFMessage {
                    transforms: vec![TransformStamped::default()],
                };
                writer.write(TF_TOPIC, t + 1, &tf).expect("write");
                let image = Image {
                    height: 1,
                    width: 2,
                    encoding: Image::RGB8.to_owned(),
                    step: 6,
                    data: vec![7; 6],
                    ..Image::default()
                };
                writer
                    .write(ACTION_MAP_IMAGE_TOPIC, t + 2, &image)
                    .expect("write");
            }
            Msg::State(s) => writer.write(STATE_TOPIC, t, s).expect("write"),
        }
    }
    writer.finish().expect("finish");
    let cfg = config_with(tmp.path(), "quick.yaml", &[]);
    let out = tmp.path().join("out");
    let output = analyze(tmp.path(), &bag, &cfg, &out, &[]);
    let stdout = text(&output.stdout);
    assert!(output.status.success(), "stderr: {}", text(&output.stderr));
    check_outputs(&out, &want, &stdout);
}

#[test]
fn another_learning_region_changes_the_counts_and_the_threshold() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let messages = synthetic_run();
    let bag = tmp.path().join("run");
    write_bag(&bag, &messages);
    // The open field behind the start instead of the gaps: big rotations
    // happen there, so the threshold is larger.
    let cfg = config_with(
        tmp.path(),
        "region.yaml",
        &[
            (
                "rectangle_m: [8.0, 12.0, 0.0, 5.0]",
                "polygon_m: [1.0, 0.0, 7.5, 0.0, 7.5, 10.0, 1.0, 10.0]",
            ),
            (
                "rectangle_m: [8.0, 12.0, 5.0, 10.0]",
                "rectangle_m: [1.0, 7.5, 4.0, 6.0]",
            ),
        ],
    );
    let out = tmp.path().join("out");
    let output = analyze(tmp.path(), &bag, &cfg, &out, &[]);
    assert!(output.status.success(), "stderr: {}", text(&output.stderr));
    let inside = |x: f64, y: f64| (1.0..=7.5).contains(&x) && (0.0..=10.0).contains(&y);
    let want = expected(&messages, true, inside, 20);
    let default = expected(&messages, true, in_default_region, 20);
    assert_ne!(want.rows, default.rows);
    assert!(want.threshold_units > default.threshold_units, "{want:?}");
    check_outputs(&out, &want, &text(&output.stdout));
}

/// Runs `episodes` episodes of a team of 4 in the world of `config` and
/// returns the world node's messages for them. The team drives the box
/// along +x at full speed (every agent on R3 or R4), steering its heading
/// back towards 0 with some noise, and backs off one step after each
/// collision, so the box keeps running into the gap approach and the disc
/// with turns of up to 4 units.
fn world_episodes(config: &Path, episodes: u32) -> Vec<Msg> {
    let task = TaskConfig::load(config).expect("config");
    let params = task.world().clone();
    let unit = params.push.unit_rotation_deg;
    let mut world = BoxWorld::new(params, 4, 3).expect("world");
    let turn = i64::from(world.units_per_turn());
    let mut rng = Lcg(11);
    let mut out = Vec::new();
    for episode in 0..episodes {
        world.reset();
        let mut step = 0;
        let mut backing_off = false;
        loop {
            let before = world.pose();
            let mut heading = i64::from(before.heading_units);
            if heading > turn / 2 {
                heading -= turn;
            }
            // k agents on the +1-unit region, 4 - k on the -1-unit one:
            // forwards on R3/R4, or backwards on R1/R2 after a collision.
            let wanted = -heading + (rng.next() % 5) as i64 - 2;
            let k = ((wanted + 4) / 2).clamp(0, 4);
            let (plus, minus) = if backing_off {
                (Region::R1, Region::R2)
            } else {
                (Region::R3, Region::R4)
            };
            let mut regions: Vec<Region> =
                (0..4).map(|i| if i < k { plus } else { minus }).collect();
            // Every other step one agent pushes sideways instead, so odd
            // magnitudes happen too.
            if step % 2 == 1 {
                regions[3] = if rng.next().is_multiple_of(2) {
                    Region::R5
                } else {
                    Region::R6
                };
            }
            let outcome = world.step(&regions).expect("step");
            backing_off = outcome.collided;
            out.push(Msg::Rotation(RotationEvent {
                episode,
                step,
                rotation_deg: f64::from(outcome.rotation_units) * unit,
                box_x_m: before.x_m,
                box_y_m: before.y_m,
                heading_deg: before.heading_deg,
                collided: outcome.collided,
                team_size: 4,
                pushing_agents: 4,
            }));
            step += 1;
            out.push(Msg::State(BoxState {
                episode,
                step,
                x_m: outcome.pose.x_m,
                y_m: outcome.pose.y_m,
                heading_deg: outcome.pose.heading_deg,
                done: outcome.done,
                success: outcome.success,
                ..BoxState::default()
            }));
            if outcome.done {
                break;
            }
        }
    }
    out
}

fn counts_csv(out: &Path) -> String {
    std::fs::read_to_string(out.join("action_map_counts.csv")).expect("counts csv")
}

#[test]
fn a_wider_gap_changes_the_measured_counts() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let every_episode = (
        "successful_episodes_only: true",
        "successful_episodes_only: false",
    );
    // Few episodes: every magnitude seen once in the region is enough.
    let limit = ("min_count_per_run: 0.25", "min_count_per_run: 0.1");
    let narrow = config_with(tmp.path(), "narrow.yaml", &[every_episode, limit]);
    // A smaller disc leaves two 4 m gaps, wider than the box's long side.
    let wide = config_with(
        tmp.path(),
        "wide.yaml",
        &[every_episode, limit, ("radius_m: 2.0", "radius_m: 1.0")],
    );
    let mut csvs = Vec::new();
    for (name, cfg) in [("narrow", &narrow), ("wide", &wide)] {
        let messages = world_episodes(cfg, 6);
        let bag = tmp.path().join(format!("bag_{name}"));
        write_bag(&bag, &messages);
        let out = tmp.path().join(format!("out_{name}"));
        let output = analyze(tmp.path(), &bag, cfg, &out, &[]);
        assert!(
            output.status.success(),
            "{name}: {}\n{}",
            text(&output.stderr),
            text(&output.stdout)
        );
        let csv = counts_csv(&out);
        let inside: u64 = json(&out.join("report.json"))["counts"]["rows"]
            .as_array()
            .expect("rows")
            .iter()
            .map(|r| r["inside"].as_u64().expect("count"))
            .sum();
        csvs.push((csv, inside));
    }
    assert_ne!(
        csvs[0].0, csvs[1].0,
        "the counts did not change with the gap"
    );
    // With the smaller disc the box gets further into the approach before
    // it hits the disc, so more of its turns happen there.
    assert!(csvs[1].1 > csvs[0].1, "{csvs:?}");
}

fn python() -> PathBuf {
    let python = match std::env::var_os("BOXPUSH_PYTHON") {
        Some(path) => PathBuf::from(path),
        None => root().join(".venv/bin/python"),
    };
    assert!(
        python.exists(),
        "no Python at {}: source scripts/env.sh (it installs the venv with rosbags), or point \
         BOXPUSH_PYTHON at a python with rosbags==0.11.9",
        python.display()
    );
    python
}

fn message_json(m: &Msg, t: u64) -> serde_json::Value {
    let (topic, type_name, value) = match m {
        Msg::Rotation(e) => (
            ROTATION_TOPIC,
            RotationEvent::ros_type_name(),
            serde_json::to_value(e),
        ),
        Msg::State(s) => (
            STATE_TOPIC,
            BoxState::ros_type_name(),
            serde_json::to_value(s),
        ),
    };
    serde_json::json!({
        "topic": topic,
        "type": type_name,
        "log_time_ns": t,
        "value": value.expect("message as JSON"),
    })
}

#[test]
fn bags_written_by_python_rosbags_give_the_same_numbers() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let messages = synthetic_run();
    let input: Vec<serde_json::Value> = messages
        .iter()
        .enumerate()
        .map(|(i, m)| message_json(m, T0 + i as u64 * 1000))
        .collect();
    std::fs::write(
        tmp.path().join("input.json"),
        serde_json::to_vec(&serde_json::json!({ "messages": input })).expect("json"),
    )
    .expect("write input.json");
    let status = Command::new(python())
        .arg(root().join("nodes/recorder/tests/read_with_python.py"))
        .arg("write")
        .arg(tmp.path())
        .status()
        .expect("python runs");
    assert!(status.success(), "rosbags could not write the bags");

    let want = expected(&messages, true, in_default_region, 20);
    let cfg = config_with(tmp.path(), "quick.yaml", &[]);
    for bag in ["bag_mcap", "bag_sqlite3"] {
        let out = tmp.path().join(format!("out_{bag}"));
        let output = analyze(tmp.path(), &tmp.path().join(bag), &cfg, &out, &[]);
        assert!(
            output.status.success(),
            "{bag}: stderr: {}",
            text(&output.stderr)
        );
        check_outputs(&out, &want, &text(&output.stdout));
    }
    // The sqlite3 database alone, too.
    let db3 = std::fs::read_dir(tmp.path().join("bag_sqlite3"))
        .expect("bag dir")
        .map(|e| e.expect("entry").path())
        .find(|p| p.extension().is_some_and(|e| e == "db3"))
        .expect("a .db3 file");
    let out = tmp.path().join("out_db3");
    let output = analyze(tmp.path(), &db3, &cfg, &out, &[]);
    assert!(output.status.success(), "stderr: {}", text(&output.stderr));
    check_outputs(&out, &want, &text(&output.stdout));
}

/// Asserts exit status 2, one error naming each of `needles`, and no
/// output folder.
#[track_caller]
fn assert_refused(output: &Output, out: &Path, needles: &[&str]) {
    let stderr = text(&output.stderr);
    assert_eq!(output.status.code(), Some(2), "stderr: {stderr}");
    for needle in needles {
        assert!(stderr.contains(needle), "no `{needle}` in: {stderr}");
    }
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(!out.exists(), "output was written: {stderr}");
}

#[test]
fn bad_input_is_refused_with_file_and_place() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path().to_path_buf();
    let cfg = config_with(&dir, "quick.yaml", &[]);
    let out = dir.join("out");
    let messages = synthetic_run();
    let good = dir.join("good");
    write_bag(&good, &messages);
    let mcap = std::fs::read(good.join("good_0.mcap")).expect("mcap");
    let c = BadInputs {
        dir,
        cfg,
        out,
        messages,
        mcap,
    };
    refuses_what_is_no_bag_and_what_is_missing(&c);
    refuses_a_cut_bag_and_reads_its_start_with_partial(&c);
    refuses_a_chunk_whose_crc_fails(&c);
    refuses_a_bag_without_the_rotation_topic(&c);
    refuses_an_unknown_type_and_skips_it_with_partial(&c);
    refuses_an_off_grid_rotation_and_skips_it_with_partial(&c);
    refuses_a_bag_without_a_successful_episode(&c);
}

/// What every bad-input case starts from: the folder, the config, where a report would
/// go (each case leaves it absent), the good run's messages and its bag file's bytes.
struct BadInputs {
    dir: PathBuf,
    cfg: PathBuf,
    out: PathBuf,
    messages: Vec<Msg>,
    mcap: Vec<u8>,
}

/// Not a bag at all.
fn refuses_what_is_no_bag_and_what_is_missing(c: &BadInputs) {
    let junk = c.dir.join("junk.mcap");
    std::fs::write(&junk, b"this is not a bag, just some text\n").expect("write");
    assert_refused(
        &analyze(&c.dir, &junk, &c.cfg, &c.out, &[]),
        &c.out,
        &["junk.mcap"],
    );
    assert_refused(
        &analyze(&c.dir, &c.dir.join("missing"), &c.cfg, &c.out, &[]),
        &c.out,
        &["missing"],
    );
}

/// Cut short: refused with the offset; --partial analyses the part
/// before the cut and says so.
fn refuses_a_cut_bag_and_reads_its_start_with_partial(c: &BadInputs) {
    let cut = c.dir.join("cut.mcap");
    std::fs::write(&cut, &c.mcap[..c.mcap.len() * 2 / 3]).expect("write");
    let output = analyze(&c.dir, &cut, &c.cfg, &c.out, &[]);
    assert_refused(&output, &c.out, &["cut.mcap", "byte"]);
    let output = analyze(&c.dir, &cut, &c.cfg, &c.out, &["--partial"]);
    let stderr = text(&output.stderr);
    assert!(output.status.success(), "--partial: {stderr}");
    assert!(stderr.contains("partial results"), "{stderr}");
    let report = json(&c.out.join("report.json"));
    assert!(report["source"]["partial"].is_string(), "{report}");
    std::fs::remove_dir_all(&c.out).expect("clean");
}

/// A flipped byte inside the second chunk's data: its CRC no longer
/// matches. MCAP records are opcode (1 byte), length (u64 LE), body,
/// after the 8-byte magic; 0x06 is a chunk.
fn refuses_a_chunk_whose_crc_fails(c: &BadInputs) {
    let mut flipped = c.mcap.clone();
    let mut at = 8;
    let mut chunks_seen = 0;
    let target = loop {
        let len = u64::from_le_bytes(c.mcap[at + 1..at + 9].try_into().expect("8 bytes")) as usize;
        if c.mcap[at] == 0x06 {
            chunks_seen += 1;
            if chunks_seen == 2 {
                break at + 9 + len - 8;
            }
        }
        at += 9 + len;
    };
    flipped[target] ^= 0xff;
    let corrupt = c.dir.join("corrupt.mcap");
    std::fs::write(&corrupt, &flipped).expect("write");
    assert_refused(
        &analyze(&c.dir, &corrupt, &c.cfg, &c.out, &[]),
        &c.out,
        &["corrupt.mcap"],
    );
}

/// A bag of the project without the rotation topic.
fn refuses_a_bag_without_the_rotation_topic(c: &BadInputs) {
    let choices = c.dir.join("choices");
    let mut bag = BagWriter::create(&choices, WriterOptions::default()).expect("create");
    for step in 0..5 {
        let choice = PushChoice {
            agent_id: 0,
            episode: 0,
            step,
            region: PushChoice::REGION_1,
        };
        bag.write(PUSH_CHOICE_TOPIC, T0 + u64::from(step), &choice)
            .expect("write");
    }
    bag.finish().expect("finish");
    assert_refused(
        &analyze(&c.dir, &choices, &c.cfg, &c.out, &[]),
        &c.out,
        &["choices", ROTATION_TOPIC, PUSH_CHOICE_TOPIC],
    );
}

/// An unknown message type: refused naming the topic; --partial skips
/// the topic and analyses the rest.
fn refuses_an_unknown_type_and_skips_it_with_partial(c: &BadInputs) {
    let foreign = c.dir.join("foreign");
    let mut bag = BagWriter::create(&foreign, WriterOptions::default()).expect("create");
    bag.write_raw(
        "/chatter",
        "std_msgs/msg/String",
        "string data\n",
        &[0, 1, 0, 0, 3, 0, 0, 0, b'h', b'i', 0],
        T0,
    )
    .expect("write raw");
    for (i, m) in c.messages.iter().enumerate() {
        let t = T0 + 1 + i as u64;
        match m {
            Msg::Rotation(e) => bag.write(ROTATION_TOPIC, t, e),
            Msg::State(s) => bag.write(STATE_TOPIC, t, s),
        }
        .expect("write");
    }
    bag.finish().expect("finish");
    assert_refused(
        &analyze(&c.dir, &foreign, &c.cfg, &c.out, &[]),
        &c.out,
        &["/chatter", "std_msgs/msg/String"],
    );
    let output = analyze(&c.dir, &foreign, &c.cfg, &c.out, &["--partial"]);
    assert!(output.status.success(), "stderr: {}", text(&output.stderr));
    check_outputs(
        &c.out,
        &expected(&c.messages, true, in_default_region, 20),
        &text(&output.stdout),
    );
    std::fs::remove_dir_all(&c.out).expect("clean");
}

/// A rotation that is not a whole number of units: refused naming the
/// topic and the message; --partial skips it.
fn refuses_an_off_grid_rotation_and_skips_it_with_partial(c: &BadInputs) {
    let mut damaged = c.messages.clone();
    if let Some(Msg::Rotation(e)) = damaged.get_mut(40) {
        e.rotation_deg = 7.0;
    }
    let off_grid = c.dir.join("off_grid");
    write_bag(&off_grid, &damaged);
    assert_refused(
        &analyze(&c.dir, &off_grid, &c.cfg, &c.out, &[]),
        &c.out,
        &["off_grid_0.mcap", ROTATION_TOPIC, "message 40", "7 deg"],
    );
    let output = analyze(&c.dir, &off_grid, &c.cfg, &c.out, &["--partial"]);
    assert!(output.status.success(), "stderr: {}", text(&output.stderr));
    assert_eq!(
        json(&c.out.join("report.json"))["source"]["skipped_messages"],
        1
    );
    std::fs::remove_dir_all(&c.out).expect("clean");
}

/// No successful episode: nothing to measure, and no made-up threshold.
fn refuses_a_bag_without_a_successful_episode(c: &BadInputs) {
    let failed: Vec<Msg> = c
        .messages
        .iter()
        .cloned()
        .map(|m| match m {
            Msg::State(mut s) => {
                s.success = false;
                Msg::State(s)
            }
            other => other,
        })
        .collect();
    let unsuccessful = c.dir.join("unsuccessful");
    write_bag(&unsuccessful, &failed);
    assert_refused(
        &analyze(&c.dir, &unsuccessful, &c.cfg, &c.out, &[]),
        &c.out,
        &[
            "unsuccessful",
            "no rotation to measure",
            "successful_episodes_only",
        ],
    );
}
