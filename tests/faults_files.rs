//! The file part of the fault suite (docs/faults.md): a corpus of corrupt and
//! truncated bags, weight files and configs, generated here from good ones, each fed to the
//! real `boxpush` command that reads it. Every case must end in either a complete success or
//! a clear refusal: exit status 1 or 2, one message naming the damaged file, no panic, and
//! no output left behind (no output folder, no step log, no half-written bag).
//!
//! The corpus: a finished MCAP bag cut at 36 offsets and with bytes overwritten at 36 more
//! (`boxpush analyze`), its metadata.yaml cut, emptied, mangled and missing each key
//! (`boxpush analyze`), the bare `.mcap` cut (`boxpush bag info`), cut bags recovered
//! (`boxpush bag recover`, whose output must then open), damaged `agent_<i>.safetensors`
//! files and run configs (`boxpush eval`), and task configs cut and mangled (`boxpush
//! entropy`).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use boxpush_msgs::{BoxState, RotationEvent, ROTATION_TOPIC, STATE_TOPIC};
use boxpush_recorder::{BagWriter, WriterOptions};

use crate::node_procs::{exe, greedy_weights};
use crate::util::{config, strong_config_edited, text};

const T0: u64 = 1_704_067_200_000_000_000;

/// How a case may end.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Expect {
    /// Refused: damage the command must notice.
    Refused,
    /// Either refused, or a complete success (e.g. a flipped byte inside a float).
    RefusedOrComplete,
}

/// One corrupt input and the command that reads it.
struct Case {
    name: String,
    args: Vec<String>,
    /// What the command writes on success; must not exist after a refusal.
    output: PathBuf,
    /// Any of these must appear in a refusal's message: the damaged file.
    names: Vec<String>,
    expect: Expect,
}

/// A finished bag of 8 episodes of 20 steps (a rotation event and a state per step), in
/// chunks of about 1 KiB: `dir/good/` with `good_0.mcap`.
fn good_bag(dir: &Path) -> PathBuf {
    let path = dir.join("good");
    let mut bag = BagWriter::create(
        &path,
        WriterOptions {
            chunk_size_bytes: 1024,
            ..WriterOptions::default()
        },
    )
    .expect("create bag");
    let mut t = T0;
    for episode in 0..8u32 {
        for step in 0..20u32 {
            let units = [0u32, 1, 1, 2, 2, 3][((episode * 7 + step * 3) % 6) as usize];
            let event = RotationEvent {
                episode,
                step,
                rotation_deg: 5.0 * f64::from(units),
                box_x_m: 4.0 + 0.3 * f64::from(step),
                box_y_m: 5.0,
                heading_deg: 0.0,
                collided: step % 9 == 8,
                team_size: 10,
                pushing_agents: 10,
            };
            bag.write(ROTATION_TOPIC, t, &event).expect("write");
            t += 1_000_000;
            let state = BoxState {
                episode,
                step: step + 1,
                x_m: event.box_x_m,
                y_m: 5.0,
                done: step == 19,
                success: step == 19,
                ..BoxState::default()
            };
            bag.write(STATE_TOPIC, t, &state).expect("write");
            t += 1_000_000;
        }
    }
    bag.finish().expect("finish");
    path
}

/// `n` offsets spread over `0..len`, plus the first and last few bytes.
fn offsets(len: usize, n: usize) -> Vec<usize> {
    let mut v: Vec<usize> = (0..n).map(|i| i * len / n).collect();
    v.extend([1, 4, 8, len.saturating_sub(1), len.saturating_sub(4)]);
    v.sort_unstable();
    v.dedup();
    v.retain(|&o| o < len);
    v
}

fn s(p: &Path) -> String {
    p.to_str().expect("utf-8 path").to_owned()
}

/// Copies a bag directory (flat) to `to`.
fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).expect("mkdir");
    for entry in std::fs::read_dir(from).expect("dir").flatten() {
        std::fs::copy(entry.path(), to.join(entry.file_name())).expect("copy");
    }
}

/// Runs every case on two threads; returns the failures, one line each.
fn run_cases(cwd: &Path, cases: &[Case]) -> (Vec<String>, usize, usize) {
    let next = AtomicUsize::new(0);
    let failures = Mutex::new(Vec::new());
    let (refused, succeeded) = (AtomicUsize::new(0), AtomicUsize::new(0));
    std::thread::scope(|scope| {
        for _ in 0..2 {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(case) = cases.get(i) else { break };
                let out = Command::new(exe())
                    .args(&case.args)
                    .current_dir(cwd)
                    .env("RUST_LOG", "warn")
                    .env("RUST_BACKTRACE", "0")
                    .output()
                    .expect("boxpush runs");
                let stderr = text(&out.stderr);
                let fail = |why: String| {
                    failures
                        .lock()
                        .expect("lock")
                        .push(format!("{}: {why}\n  stderr: {stderr}", case.name));
                };
                if stderr.contains("panicked") || stderr.contains("RUST_BACKTRACE") {
                    fail("panicked".into());
                    continue;
                }
                match out.status.code() {
                    Some(0) if case.expect == Expect::RefusedOrComplete => {
                        succeeded.fetch_add(1, Ordering::Relaxed);
                        if !case.output.exists() {
                            fail("succeeded without its output".into());
                        }
                    }
                    Some(1 | 2) => {
                        refused.fetch_add(1, Ordering::Relaxed);
                        if !case.names.iter().any(|n| stderr.contains(n.as_str())) {
                            fail(format!("the message names none of {:?}", case.names));
                        }
                        if !stderr.contains("error") {
                            fail("no `error` in the message".into());
                        }
                        if case.output.exists() {
                            fail(format!("left {} behind", case.output.display()));
                        }
                    }
                    other => fail(format!("exit status {other:?}")),
                }
            });
        }
    });
    (
        failures.into_inner().expect("lock"),
        refused.into_inner(),
        succeeded.into_inner(),
    )
}

#[test]
fn a_corpus_of_corrupt_bags_weights_and_configs_is_refused_cleanly() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let mut corpus = Corpus::new(d);
    let good = good_bag(d);
    let mcap = std::fs::read(good.join("good_0.mcap")).expect("mcap");
    let metadata = std::fs::read_to_string(good.join("metadata.yaml")).expect("metadata");
    corpus.assert_the_good_bag_analyses(&good);
    corpus.add_damaged_bags(&mcap, &metadata);
    corpus.add_damaged_metadata(&mcap, &metadata);
    corpus.add_cut_bare_mcaps(&mcap);
    let recovered = corpus.add_cut_bags_to_recover(&mcap, &metadata);
    let weights = greedy_weights(d, 2);
    corpus.add_damaged_weights(&weights);
    corpus.add_damaged_run_configs(&weights);
    corpus.add_damaged_task_configs();

    let cases = &corpus.cases;
    let total = cases.len();
    let (failures, refused, succeeded) = run_cases(d, cases);
    eprintln!("file corpus: {total} cases, {refused} refused, {succeeded} complete successes, {} failures", failures.len());
    assert!(total >= 200, "only {total} cases");
    assert!(
        failures.is_empty(),
        "{} of {total} cases failed:\n{}",
        failures.len(),
        failures.join("\n")
    );
    assert_recovered_bags_open(&recovered);
    assert_nothing_half_written(&corpus.outs);
}

/// The cases being gathered, the folders they live in, and the analysis config the bag cases
/// use.
struct Corpus {
    /// The damaged inputs.
    dir: PathBuf,
    /// Where the commands would write; each case its own path.
    outs: PathBuf,
    analysis: PathBuf,
    outputs_named: usize,
    cases: Vec<Case>,
}

impl Corpus {
    fn new(d: &Path) -> Self {
        let dir = d.join("corpus");
        let outs = d.join("outs");
        std::fs::create_dir_all(&dir).expect("mkdir");
        std::fs::create_dir_all(&outs).expect("mkdir");
        Self {
            dir,
            outs,
            analysis: whole_field_analysis(d),
            outputs_named: 0,
            cases: Vec::new(),
        }
    }

    /// A fresh output path, numbered in the order cases are made.
    fn out_path(&mut self, kind: &str) -> PathBuf {
        self.outputs_named += 1;
        self.outs.join(format!("{kind}_{:03}", self.outputs_named))
    }

    fn analyze(&self, bag: &Path, out: &Path) -> Vec<String> {
        [
            "analyze",
            &s(bag),
            "--config",
            &s(&self.analysis),
            "--out-dir",
            &s(out),
        ]
        .map(str::to_owned)
        .to_vec()
    }

    /// The good bag analyses: the corpus starts from something that works.
    fn assert_the_good_bag_analyses(&mut self, good: &Path) {
        let out = self.out_path("good");
        let ok = Command::new(exe())
            .args(self.analyze(good, &out))
            .env("RUST_LOG", "warn")
            .output()
            .expect("runs");
        assert!(ok.status.success(), "{}", text(&ok.stderr));
        assert!(out.join("report.json").exists());
    }

    /// Bags cut short, and with bytes overwritten.
    fn add_damaged_bags(&mut self, mcap: &[u8], metadata: &str) {
        for (kind, damage) in [("cut", 0u8), ("overwritten", 1)] {
            for at in offsets(mcap.len(), 32) {
                let bag = self.dir.join(format!("bag_{kind}_{at}"));
                std::fs::create_dir_all(&bag).expect("mkdir");
                std::fs::write(bag.join("metadata.yaml"), metadata).expect("write");
                let mut bytes = mcap.to_vec();
                if damage == 0 {
                    bytes.truncate(at);
                } else {
                    for b in bytes.iter_mut().skip(at).take(4) {
                        *b ^= 0xa5;
                    }
                }
                // The bag's file keeps its name (metadata.yaml lists it).
                std::fs::write(bag.join("good_0.mcap"), bytes).expect("write");
                let out = self.out_path("analyze");
                self.cases.push(Case {
                    name: format!("bag {kind} at byte {at}"),
                    args: self.analyze(&bag, &out),
                    output: out,
                    names: vec!["good_0.mcap".into(), "metadata.yaml".into()],
                    expect: if damage == 0 {
                        Expect::Refused
                    } else {
                        Expect::RefusedOrComplete
                    },
                });
            }
        }
    }

    /// The good bag's file beside each damaged metadata.yaml.
    fn add_damaged_metadata(&mut self, mcap: &[u8], metadata: &str) {
        for (what, body, expect) in metadata_variants(metadata) {
            let bag = self
                .dir
                .join(format!("metadata_{}", what.replace(' ', "_")));
            std::fs::create_dir_all(&bag).expect("mkdir");
            std::fs::write(bag.join("good_0.mcap"), mcap).expect("write");
            std::fs::write(bag.join("metadata.yaml"), body).expect("write");
            let out = self.out_path("analyze");
            self.cases.push(Case {
                name: format!("metadata.yaml {what}"),
                args: self.analyze(&bag, &out),
                output: out,
                names: vec![
                    "metadata.yaml".into(),
                    "gone_0.mcap".into(),
                    "good_0.mcap".into(),
                ],
                expect,
            });
        }
    }

    /// The bare .mcap, cut: `bag info` must say where.
    fn add_cut_bare_mcaps(&mut self, mcap: &[u8]) {
        for at in offsets(mcap.len(), 8) {
            let file = self.dir.join(format!("bare_{at}.mcap"));
            std::fs::write(&file, &mcap[..at]).expect("write");
            self.cases.push(Case {
                name: format!("bare mcap cut at {at}"),
                args: vec!["bag".into(), "info".into(), s(&file)],
                output: self.outs.join("never"),
                names: vec![format!("bare_{at}.mcap")],
                expect: Expect::Refused,
            });
        }
    }

    /// Cut bags recovered: refused, or recovered into a bag that opens (checked after the
    /// run, on the paths returned).
    fn add_cut_bags_to_recover(&mut self, mcap: &[u8], metadata: &str) -> Vec<PathBuf> {
        let mut recovered = Vec::new();
        for at in offsets(mcap.len(), 8) {
            let bag = self.dir.join(format!("recover_{at}"));
            std::fs::create_dir_all(&bag).expect("mkdir");
            std::fs::write(bag.join("metadata.yaml"), metadata).expect("write");
            std::fs::write(bag.join("good_0.mcap"), &mcap[..at]).expect("write");
            let out = self.out_path("recovered");
            recovered.push(out.clone());
            self.cases.push(Case {
                name: format!("bag recover of a bag cut at {at}"),
                args: vec![
                    "bag".into(),
                    "recover".into(),
                    s(&bag),
                    "--out".into(),
                    s(&out),
                ],
                output: out,
                names: vec!["good_0.mcap".into()],
                expect: Expect::RefusedOrComplete,
            });
        }
        recovered
    }

    /// Copies of the good run folder `weights` (a team of 2), each with a damaged
    /// `agent_0.safetensors`.
    fn add_damaged_weights(&mut self, weights: &Path) {
        let agent_file = std::fs::read(weights.join("agent_0.safetensors")).expect("weights");
        for (what, bytes, expect) in weight_variants(&agent_file) {
            let run = self.dir.join(format!(
                "weights_{}",
                what.replace([' ', '"', ':', '[', '>'], "_")
            ));
            copy_dir(weights, &run);
            std::fs::write(run.join("agent_0.safetensors"), bytes).expect("write");
            let out = self.out_path("steps");
            self.cases.push(Case {
                name: format!("agent_0.safetensors {what}"),
                args: eval_args(&run, &out),
                output: out,
                names: vec!["agent_0.safetensors".into()],
                expect,
            });
        }
    }

    /// The run folder's config.yaml, cut.
    fn add_damaged_run_configs(&mut self, weights: &Path) {
        let run_config = std::fs::read_to_string(weights.join("config.yaml")).expect("config");
        for at in offsets(run_config.len(), 6) {
            let run = self.dir.join(format!("run_config_cut_{at}"));
            copy_dir(weights, &run);
            std::fs::write(run.join("config.yaml"), &run_config[..at]).expect("write");
            let out = self.out_path("steps");
            self.cases.push(Case {
                name: format!("run config.yaml cut at {at}"),
                args: eval_args(&run, &out),
                output: out,
                names: vec!["config.yaml".into()],
                expect: Expect::RefusedOrComplete,
            });
        }
    }

    /// Task configs: cut, with bytes changed, and mangled.
    fn add_damaged_task_configs(&mut self) {
        let task =
            std::fs::read_to_string(config("reconstruction.yaml")).expect("reconstruction.yaml");
        for (what, body, expect) in task_config_variants(&task) {
            let file = self
                .dir
                .join(format!("config_{}.yaml", what.replace(' ', "_")));
            std::fs::write(&file, body).expect("write");
            let out = self.out_path("entropy");
            let name = file
                .file_name()
                .expect("name")
                .to_string_lossy()
                .into_owned();
            self.cases.push(Case {
                name: format!("task config {what}"),
                args: [
                    "entropy",
                    "--config",
                    &s(&file),
                    "--max-team",
                    "3",
                    "--samples",
                    "100",
                    "--out-dir",
                    &s(&out),
                ]
                .map(str::to_owned)
                .to_vec(),
                output: out,
                names: vec![name],
                expect,
            });
        }
    }
}

/// The strong config with every rotation counting wherever it happens, so the good bag
/// analyses to a threshold.
fn whole_field_analysis(d: &Path) -> PathBuf {
    strong_config_edited(
        d,
        "whole_field.yaml",
        &[
            (
                "successful_episodes_only: true",
                "successful_episodes_only: false",
            ),
            (
                "rectangle_m: [8.0, 12.0, 0.0, 5.0]",
                "rectangle_m: [0.0, 24.0, 0.0, 5.0]",
            ),
            (
                "rectangle_m: [8.0, 12.0, 5.0, 10.0]",
                "rectangle_m: [0.0, 24.0, 5.0, 10.0]",
            ),
            ("min_count_per_run: 0.25 ", "min_count_per_run: 0.1 "),
            ("distinct_runs_only: true", "distinct_runs_only: false"),
            ("monte_carlo_samples: 200000", "monte_carlo_samples: 2000"),
        ],
    )
}

/// `boxpush eval` of the run folder `run`, its step log at `out`.
fn eval_args(run: &Path, out: &Path) -> Vec<String> {
    [
        "eval",
        "--weights",
        &s(run),
        "--runs",
        "1",
        "--step-log",
        &s(out),
    ]
    .map(str::to_owned)
    .to_vec()
}

/// metadata.yaml: cut, emptied, not YAML, each top-level key missing, wrong values.
fn metadata_variants(metadata: &str) -> Vec<(String, String, Expect)> {
    let mut variants: Vec<(String, String, Expect)> = Vec::new();
    for at in offsets(metadata.len(), 8) {
        let cut: String = metadata.chars().take(at).collect();
        // A cut inside the last value may still be valid YAML that names the file.
        variants.push((format!("cut at {at}"), cut, Expect::RefusedOrComplete));
    }
    variants.push(("empty".into(), String::new(), Expect::Refused));
    variants.push((
        "binary".into(),
        "\u{0}\u{1}\u{2}\u{fffd}garbage".into(),
        Expect::Refused,
    ));
    variants.push(("a list".into(), "- 1\n- 2\n".into(), Expect::Refused));
    for key in [
        "version",
        "storage_identifier",
        "relative_file_paths",
        "duration",
        "starting_time",
        "message_count",
        "topics_with_message_count",
        "files",
    ] {
        if let Some(without) = without_key(metadata, key) {
            variants.push((format!("without {key}"), without, Expect::RefusedOrComplete));
        }
    }
    variants.push((
        "version 99".into(),
        metadata.replacen("version: 9", "version: 99", 1),
        Expect::RefusedOrComplete,
    ));
    variants.push((
        "storage sqlite3".into(),
        metadata.replacen("storage_identifier: mcap", "storage_identifier: sqlite3", 1),
        Expect::Refused,
    ));
    variants.push((
        "a file that is not there".into(),
        metadata.replace("good_0.mcap", "gone_0.mcap"),
        Expect::Refused,
    ));
    variants
}

/// `agent_file` cut, with header bytes changed, with impossible header lengths, and with
/// its header's dtypes and shapes edited.
fn weight_variants(agent_file: &[u8]) -> Vec<(String, Vec<u8>, Expect)> {
    let header_len = 8 + u64::from_le_bytes(agent_file[..8].try_into().expect("8 bytes")) as usize;
    let mut variants: Vec<(String, Vec<u8>, Expect)> = Vec::new();
    for at in offsets(agent_file.len(), 10) {
        variants.push((
            format!("cut at {at}"),
            agent_file[..at].to_vec(),
            Expect::Refused,
        ));
    }
    for at in offsets(header_len, 10) {
        let mut bytes = agent_file.to_vec();
        bytes[at] ^= 0x5a;
        variants.push((
            format!("header byte {at} changed"),
            bytes,
            Expect::RefusedOrComplete,
        ));
    }
    let mut huge = agent_file.to_vec();
    huge[..8].copy_from_slice(&u64::MAX.to_le_bytes());
    variants.push(("header length 2^64-1".into(), huge, Expect::Refused));
    variants.push(("empty".into(), Vec::new(), Expect::Refused));
    variants.push((
        "text".into(),
        b"not a safetensors file\n".to_vec(),
        Expect::Refused,
    ));
    let header = String::from_utf8_lossy(&agent_file[8..header_len]).into_owned();
    for (from, to) in [
        ("F32", "F64"),
        ("F32", "I8"),
        ("\"shape\":[", "\"shape\":[7,"),
    ] {
        if header.contains(from) {
            let edited = header.replacen(from, to, 1);
            let mut bytes = (edited.len() as u64).to_le_bytes().to_vec();
            bytes.extend_from_slice(edited.as_bytes());
            bytes.extend_from_slice(&agent_file[header_len..]);
            variants.push((format!("header {from} -> {to}"), bytes, Expect::Refused));
        }
    }
    variants
}

/// The task config `task` cut, with bytes changed, and mangled.
fn task_config_variants(task: &str) -> Vec<(String, Vec<u8>, Expect)> {
    let mut variants: Vec<(String, Vec<u8>, Expect)> = Vec::new();
    for at in offsets(task.len(), 14) {
        variants.push((
            format!("cut at {at}"),
            task.as_bytes()[..at].to_vec(),
            Expect::RefusedOrComplete,
        ));
    }
    let mut at = 97;
    while at < task.len() {
        let mut bytes = task.as_bytes().to_vec();
        bytes[at] = b"@:\t-[{9\"x\n"[at % 10];
        variants.push((
            format!("byte {at} changed"),
            bytes,
            Expect::RefusedOrComplete,
        ));
        at += task.len() / 12;
    }
    for (what, body) in [
        ("empty", String::new()),
        ("binary", "\u{0}\u{7f}\u{1b}[0m".to_owned()),
        ("not a mapping", "[1, 2, 3]\n".to_owned()),
        (
            "nested 200 deep",
            format!("{}1{}", "[".repeat(200), "]".repeat(200)),
        ),
        (
            "a number too large",
            task.replacen("radius_m: 2.0", "radius_m: 1e400", 1),
        ),
        ("NaN", task.replacen("radius_m: 2.0", "radius_m: .nan", 1)),
        (
            "a duplicate key",
            task.replacen("radius_m: 2.0", "radius_m: 2.0\n      radius_m: 3.0", 1),
        ),
        ("a tab", task.replacen("      radius_m", "\tradius_m", 1)),
    ] {
        variants.push((what.to_owned(), body.into_bytes(), Expect::Refused));
    }
    variants
}

/// A recovered bag opens as it is.
fn assert_recovered_bags_open(recovered: &[PathBuf]) {
    for out in recovered.iter().filter(|o| o.exists()) {
        let info = Command::new(exe())
            .args(["bag", "info", &s(out)])
            .env("RUST_LOG", "warn")
            .output()
            .expect("runs");
        assert!(
            info.status.success(),
            "{}: {}",
            out.display(),
            text(&info.stderr)
        );
    }
}

/// Nothing half-written anywhere: no temporary files next to the outputs.
fn assert_nothing_half_written(outs: &Path) {
    let stray: Vec<PathBuf> = walk(outs)
        .into_iter()
        .filter(|p| {
            let name = p
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            name.starts_with('.') || name.contains(".tmp") || name.ends_with('~')
        })
        .collect();
    assert!(stray.is_empty(), "half-written files: {stray:?}");
}

/// `yaml` without the line of the second-level `key` and the lines of its value.
fn without_key(yaml: &str, key: &str) -> Option<String> {
    let lines: Vec<&str> = yaml.lines().collect();
    let start = lines
        .iter()
        .position(|l| l.starts_with(&format!("  {key}:")))?;
    let end = lines[start + 1..]
        .iter()
        .position(|l| !(l.starts_with("   ") || l.starts_with("  -")))
        .map_or(lines.len(), |e| start + 1 + e);
    Some([&lines[..start], &lines[end..]].concat().join("\n") + "\n")
}

fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut all = Vec::new();
    for entry in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let path = entry.path();
        if path.is_dir() {
            all.extend(walk(&path));
        }
        all.push(path);
    }
    all
}
