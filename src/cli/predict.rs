//! `boxpush predict`: the paper's method as one command, in phases, each a `boxpush`
//! command run as a child process: train the large team on K seeds (`train`), keep the
//! seeds whose greedy score meets `trainer.success_score` (their `greedy_score.json`), run
//! each kept team greedily through the ROS 2 node set while recording (`launch --record`),
//! and analyse all the bags together (`analyze`, with the bootstrap), then write
//! `report.md` beside the analysis's files.

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{anyhow, Context as _};
use boxpush_analyst::write_bytes_atomically;
use clap::Args;
use serde_json::Value;

use super::nodes::resolve_domain;
use super::train::GREEDY_SCORE_JSON;
use super::{load_config, resolve_config, Failure};
use boxpush_node::parse_domain_id;

/// Predict the optimal team size from one large team's runs (paper, Sec. 4).
///
/// Phases (each shows its progress): 1 train `trainer.team_size` agents on `--seeds`
/// seeds; 2 keep the seeds whose greedy score is at least `trainer.success_score`; 3 run
/// each kept team greedily through the ROS 2 node set (`boxpush launch --record`) for
/// `--episodes` episodes; 4 analyse all the recorded bags together: action maps, the
/// threshold from the data, effective entropy per team size, the argmax, and a bootstrap
/// of both. Writes OUT/report/ (report.md, report.json, bootstrap.json, the maps and
/// tables), OUT/train/ and OUT/runs/.
#[derive(Debug, Args)]
pub struct PredictArgs {
    /// Task config [default: config/strong.yaml].
    #[arg(long)]
    config: Option<PathBuf>,
    /// Seeds trained (0..K) [default: the config's trainer.seeds].
    #[arg(long)]
    seeds: Option<u32>,
    /// Greedy episodes each kept team runs through the node set.
    #[arg(long, default_value_t = 20)]
    episodes: u64,
    /// The ROS 2 domain of the node-set runs [default: $ROS_DOMAIN_ID, else 0].
    #[arg(long, value_parser = parse_domain_id)]
    domain_id: Option<u16>,
    /// Output folder [default: runs/predict/<config stem>].
    #[arg(long)]
    out: Option<PathBuf>,
}

fn step(title: &str) {
    eprintln!("predict: {title}");
}

fn run_child(what: &str, args: &[String]) -> Result<(), Failure> {
    let exe = std::env::current_exe().context("finding the boxpush executable")?;
    let status = Command::new(exe)
        .args(args)
        .status()
        .with_context(|| format!("starting {what}"))?;
    if !status.success() {
        return Err(Failure::from(anyhow!("{what} failed ({status})")));
    }
    Ok(())
}

fn read_json(path: &Path) -> Result<Value, Failure> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_slice(&bytes)
        .with_context(|| format!("{} is not JSON", path.display()))
        .map_err(Failure::from)
}

pub fn run(args: PredictArgs) -> Result<(), Failure> {
    let config_path = resolve_config(args.config);
    let config = load_config(&config_path)?;
    let seeds = args.seeds.unwrap_or(config.trainer().seeds);
    if seeds == 0 || args.episodes == 0 {
        return Err(Failure::bad_input(anyhow!(
            "--seeds and --episodes must be at least 1"
        )));
    }
    let domain_id = resolve_domain(args.domain_id)?;
    let stem = config_path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "config".into());
    let out = args
        .out
        .unwrap_or_else(|| PathBuf::from("runs").join("predict").join(&stem));
    let team = config.trainer().team_size;
    let config_arg = config_path.display().to_string();

    step(&format!(
        "1/4 training a team of {team} on seeds 0..{seeds} ({} episodes each)",
        config.trainer().episodes
    ));
    let train_dir = out.join("train");
    run_child(
        "boxpush train",
        &[
            "train".into(),
            "--config".into(),
            config_arg.clone(),
            "--seeds".into(),
            format!("0..{seeds}"),
            "--out-dir".into(),
            train_dir.display().to_string(),
            "--overwrite".into(),
        ],
    )?;

    step(&format!(
        "2/4 keeping the seeds with a greedy score of at least {:.0} % (trainer.success_score)",
        100.0 * config.trainer().success_score
    ));
    let mut kept = Vec::new();
    for seed in 0..u64::from(seeds) {
        let dir = train_dir.join(format!("{stem}__team{team}__seed{seed}"));
        let score = read_json(&dir.join(GREEDY_SCORE_JSON))?;
        let trained = score["trained"].as_bool().unwrap_or(false);
        eprintln!(
            "predict:   seed {seed}: greedy score {:.0} %{}",
            100.0 * score["score"].as_f64().unwrap_or(0.0),
            if trained { ", kept" } else { "" }
        );
        if trained {
            kept.push((seed, dir));
        }
    }
    if kept.is_empty() {
        return Err(Failure::from(anyhow!(
            "no seed reached trainer.success_score; train longer or more seeds (see {})",
            train_dir.display()
        )));
    }

    step(&format!(
        "3/4 running {} kept teams through the ROS 2 node set, {} episodes each, recorded",
        kept.len(),
        args.episodes
    ));
    let mut bags = Vec::new();
    for (seed, dir) in &kept {
        let run_dir = out.join("runs").join(format!("seed{seed}"));
        if run_dir.exists() {
            std::fs::remove_dir_all(&run_dir)
                .with_context(|| format!("removing the earlier {}", run_dir.display()))?;
        }
        run_child(
            &format!("boxpush launch (seed {seed})"),
            &[
                "launch".into(),
                "--weights".into(),
                dir.display().to_string(),
                "--episodes".into(),
                args.episodes.to_string(),
                "--seed".into(),
                seed.to_string(),
                "--record".into(),
                "--no-analyst".into(),
                "--domain-id".into(),
                domain_id.to_string(),
                "--out".into(),
                run_dir.display().to_string(),
            ],
        )?;
        bags.push(run_dir.join("bag").display().to_string());
    }

    step("4/4 analysing the recorded runs together");
    let report_dir = out.join("report");
    let mut analyze = vec!["analyze".to_owned()];
    analyze.extend(bags.iter().cloned());
    analyze.extend([
        "--config".into(),
        config_arg,
        "--out-dir".into(),
        report_dir.display().to_string(),
    ]);
    run_child("boxpush analyze", &analyze)?;

    let report = read_json(&report_dir.join("report.json"))?;
    let stability = read_json(&report_dir.join("bootstrap.json"))?;
    let markdown = report_markdown(&stem, &kept, seeds, args.episodes, &report, &stability);
    let path = report_dir.join("report.md");
    write_bytes_atomically(&path, markdown.as_bytes())
        .with_context(|| format!("writing {}", path.display()))?;
    println!(
        "predict: optimal team size {} (threshold {} deg); report in {}",
        report["optimal_team_size"],
        report["threshold_deg"],
        path.display()
    );
    Ok(())
}

fn report_markdown(
    stem: &str,
    kept: &[(u64, PathBuf)],
    seeds: u32,
    episodes: u64,
    report: &Value,
    stability: &Value,
) -> String {
    let mut md = String::new();
    let kept_list: Vec<String> = kept.iter().map(|(s, _)| s.to_string()).collect();
    md.push_str(&format!("# Predicted optimal team size: {stem}\n\n"));
    md.push_str(&format!(
        "- **Predicted optimal team size: {}** (the argmax of effective entropy; the \
         paper reports 5 for strong agents and 8-9 for weak ones).\n",
        report["optimal_team_size"]
    ));
    md.push_str(&format!(
        "- Rotation threshold from the data: **{} deg** ({} units).\n",
        report["threshold_deg"], report["threshold_units"]
    ));
    md.push_str(&format!(
        "- Data: seeds {} of 0..{seeds} met `trainer.success_score`; each ran {episodes} \
         greedy episodes through the ROS 2 node set; {} episodes analysed.\n\n",
        kept_list.join(", "),
        report["episodes_analysed"]
    ));
    md.push_str("## How stable\n\n");
    md.push_str(&format!(
        "Bootstrap over the episodes ({} resamples): thresholds (units: count) {}; optimal \
         team sizes (agents: count) {}; {} resamples gave no threshold.\n\n",
        stability["resamples"],
        stability["threshold_units"],
        stability["optimal_team_size"],
        stability["without_threshold"]
    ));
    md.push_str("## Counts per rotation magnitude\n\n");
    md.push_str("| units | inside the learning region | outside |\n|---|---|---|\n");
    if let Some(rows) = report["counts"]["rows"].as_array() {
        for row in rows {
            md.push_str(&format!(
                "| {} | {} | {} |\n",
                row["magnitude_units"], row["inside"], row["outside"]
            ));
        }
    }
    md.push_str(
        "\nThe action maps are the `action_map_NNu.png` files beside this report; \
                 the entropy table is `entropy.csv`, every number in `report.json`.\n",
    );
    md
}
