//! A bad config gets exit status 2 and one message naming the file, the key
//! and the reason, and no output is written.

use crate::util::{boxpush, strong_config_with, text};

fn assert_refused(from: &str, to: &str, key: &str, reason: &str) {
    let dir = tempfile::tempdir().expect("tempdir");
    let config = strong_config_with(dir.path(), from, to);
    let out_dir = dir.path().join("out");
    let output = boxpush(
        dir.path(),
        &[
            "entropy",
            "--config",
            config.to_str().expect("utf-8 path"),
            "--out-dir",
            out_dir.to_str().expect("utf-8 path"),
        ],
    );
    let stderr = text(&output.stderr);
    assert_eq!(output.status.code(), Some(2), "stderr: {stderr}");
    assert!(stderr.contains("bad.yaml"), "no file name in: {stderr}");
    assert!(stderr.contains(key), "no key `{key}` in: {stderr}");
    assert!(stderr.contains(reason), "no reason `{reason}` in: {stderr}");
    assert_eq!(
        stderr.matches(key).count(),
        1,
        "the key is repeated in: {stderr}"
    );
    assert_eq!(
        stderr.lines().filter(|line| line.contains("error")).count(),
        1,
        "not exactly one error line: {stderr}"
    );
    assert!(!out_dir.exists(), "output was written for a bad config");
    assert!(output.stdout.is_empty(), "stdout: {}", text(&output.stdout));
}

#[test]
fn unknown_key() {
    assert_refused(
        "      height_m: 10.0",
        "      height_m: 10.0\n      depth_m: 3.0",
        "box_world.ros__parameters.field.depth_m",
        "unknown field `depth_m`",
    );
}

#[test]
fn wrong_type() {
    assert_refused(
        "radius_m: 2.0",
        "radius_m: two",
        "box_world.ros__parameters.obstacle.radius_m",
        "invalid type",
    );
}

#[test]
fn negative_size() {
    assert_refused(
        "width_m: 1.0 ",
        "width_m: -1.0 ",
        "box_world.ros__parameters.box.width_m",
        "must be a positive number, got -1",
    );
}

#[test]
fn negative_team_size() {
    assert_refused(
        "max_team_size: 20",
        "max_team_size: -3",
        "analyst.ros__parameters.entropy.max_team_size",
        "must not be negative, got -3 at line",
    );
}

#[test]
fn obstacle_outside_the_field() {
    assert_refused(
        "centre_x_m: 12.0",
        "centre_x_m: 23.0",
        "box_world.ros__parameters.obstacle.centre_x_m",
        "outside the 24 x 10 field",
    );
}

#[test]
fn box_starting_inside_the_obstacle() {
    assert_refused(
        "start_x_m: 4.0 ",
        "start_x_m: 11.0 ",
        "box_world.ros__parameters.box.start_x_m",
        "obstacle",
    );
}

#[test]
fn missing_file() {
    let dir = tempfile::tempdir().expect("tempdir");
    let output = boxpush(dir.path(), &["entropy", "--config", "nope.yaml"]);
    let stderr = text(&output.stderr);
    assert_eq!(output.status.code(), Some(2), "stderr: {stderr}");
    assert!(
        stderr.contains("nope.yaml: cannot read the file"),
        "{stderr}"
    );
    assert!(!dir.path().join("runs").exists());
}

#[test]
fn learning_region_outside_the_field() {
    assert_refused(
        "rectangle_m: [8.0, 12.0, 0.0, 5.0]",
        "rectangle_m: [8.0, 30.0, 0.0, 5.0]",
        "analyst.ros__parameters.action_map.learning_region.lower_gap_approach.rectangle_m",
        "reaches outside the 24 x 10 m field",
    );
}

#[test]
fn degenerate_learning_region_polygon() {
    assert_refused(
        "rectangle_m: [8.0, 12.0, 5.0, 10.0]",
        "polygon_m: [8.0, 5.0, 10.0, 7.0, 12.0, 9.0]",
        "analyst.ros__parameters.action_map.learning_region.upper_gap_approach.polygon_m",
        "is degenerate: its corners enclose no area",
    );
}

#[test]
fn zero_count_limit() {
    assert_refused(
        "min_count_per_run: 0.25",
        "min_count_per_run: 0.0",
        "analyst.ros__parameters.action_map.min_count_per_run",
        "must be a positive number, got 0",
    );
}

#[test]
fn success_score_above_one() {
    assert_refused(
        "success_score: 0.8",
        "success_score: 1.5",
        "trainer.ros__parameters.success_score",
        "must be within [0, 1], got 1.5",
    );
}
