//! Loads and validates a boxpush task config: a ROS 2 parameter file
//! (`node_name: ros__parameters: ...`) holding every number of one task.
//!
//! The parameter structs themselves are the serde-only `boxpush_params` (which the world,
//! the learner and the analysis re-export); this crate reads the file, checks every value
//! (the start pose and the learning region against the world's geometry and the
//! analyst's region rules, hence its two library dependencies) and reports the first
//! problem with the file, the key and the reason. It never writes anything.

#![deny(missing_docs)]

mod validate;

use std::fmt;
use std::path::{Path, PathBuf};

use boxpush_params::agent::{DqnConfig, TrainerParams};
use boxpush_params::analyst::{ActionMapParams, EntropyParams};
use boxpush_params::world::WorldParams;
use serde::{Deserialize, Serialize};

/// One task, as read from `config/<task>.yaml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskConfig {
    /// The box-world node's section.
    pub box_world: NodeSection<WorldParams>,
    /// The agent nodes' section.
    pub agent: NodeSection<AgentParams>,
    /// The in-process trainer's section.
    pub trainer: NodeSection<TrainerParams>,
    /// The analyst node's section.
    pub analyst: NodeSection<AnalystParams>,
}

/// A node's entry in a ROS 2 parameter file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NodeSection<T> {
    /// The node's declared parameters.
    #[serde(rename = "ros__parameters")]
    pub ros_parameters: T,
}

/// The agent node's parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgentParams {
    /// Deep Q-learning hyperparameters.
    pub dqn: DqnConfig,
}

/// The analyst node's parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AnalystParams {
    /// Effective-entropy settings.
    pub entropy: EntropyParams,
    /// Action maps: the effective learning region and the threshold rule.
    pub action_map: ActionMapParams,
}

impl TaskConfig {
    /// The world's parameters.
    pub fn world(&self) -> &WorldParams {
        &self.box_world.ros_parameters
    }
    /// The agents' learning hyperparameters.
    pub fn dqn(&self) -> &DqnConfig {
        &self.agent.ros_parameters.dqn
    }
    /// The trainer's parameters.
    pub fn trainer(&self) -> &TrainerParams {
        &self.trainer.ros_parameters
    }
    /// The analyst's entropy settings.
    pub fn entropy(&self) -> &EntropyParams {
        &self.analyst.ros_parameters.entropy
    }
    /// The analyst's action-map settings (learning region, threshold rule).
    pub fn action_map(&self) -> &ActionMapParams {
        &self.analyst.ros_parameters.action_map
    }

    /// Reads and validates a task config file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|error| ConfigError {
            file: path.to_path_buf(),
            key: None,
            reason: format!("cannot read the file: {error}"),
        })?;
        Self::from_yaml(&text, path)
    }

    /// Parses and validates config text; `file` is only used in errors.
    pub fn from_yaml(text: &str, file: &Path) -> Result<Self, ConfigError> {
        world_sections_match_model(text).map_err(|(key, reason)| ConfigError {
            file: file.to_path_buf(),
            key: Some(key),
            reason,
        })?;
        let deserializer = serde_yaml_ng::Deserializer::from_str(text);
        let config: TaskConfig =
            serde_path_to_error::deserialize(deserializer).map_err(|error| {
                let key = error.path().to_string();
                let reason = plain_reason(&key, &error.into_inner().to_string());
                ConfigError {
                    file: file.to_path_buf(),
                    // serde_path_to_error writes "." for the document root.
                    key: (key != ".").then_some(key),
                    reason,
                }
            })?;
        validate::check(&config).map_err(|invalid| ConfigError {
            file: file.to_path_buf(),
            key: Some(invalid.key),
            reason: invalid.reason,
        })?;
        Ok(config)
    }

    /// The config as YAML, for saving next to a run's outputs.
    pub fn to_yaml(&self) -> String {
        // Serialising plain structs of numbers, strings and vectors cannot fail.
        serde_yaml_ng::to_string(self).unwrap_or_default()
    }
}

/// A world section names exactly the sections its `model` reads: all of the
/// reconstruction's, or `authors`. A section of the other model would be
/// silently ignored, and a missing one silently defaulted, so both are
/// refused here, before the typed read fills in defaults.
fn world_sections_match_model(text: &str) -> Result<(), (String, String)> {
    use boxpush_params::world::{AUTHORS_SECTION, RECONSTRUCTION_SECTIONS};
    const W: &str = "box_world.ros__parameters";
    // Text that does not parse, or has no world section, is left to the
    // typed read, whose errors name the line and key.
    let Ok(root) = serde_yaml_ng::from_str::<serde_yaml_ng::Value>(text) else {
        return Ok(());
    };
    let Some(world) = root
        .get("box_world")
        .and_then(|n| n.get("ros__parameters"))
        .and_then(|p| p.as_mapping())
    else {
        return Ok(());
    };
    let model = match world.get("model").map(|m| m.as_str()) {
        None => "reconstruction",
        Some(Some(m)) => m,
        // Not a string: the typed read says what it must be.
        Some(None) => return Ok(()),
    };
    let has = |name: &str| world.contains_key(name);
    match model {
        "authors" => {
            if let Some(extra) = RECONSTRUCTION_SECTIONS.iter().find(|s| has(s)) {
                return Err((
                    format!("{W}.{extra}"),
                    format!(
                        "is a section of the reconstruction world, not read with model: authors \
                         (the authors' world takes all its numbers from `{AUTHORS_SECTION}`); remove it"
                    ),
                ));
            }
            if !has(AUTHORS_SECTION) {
                return Err((
                    format!("{W}.{AUTHORS_SECTION}"),
                    "missing: model: authors needs the authors' world's section".to_owned(),
                ));
            }
        }
        "reconstruction" => {
            if has(AUTHORS_SECTION) {
                return Err((
                    format!("{W}.{AUTHORS_SECTION}"),
                    "is read only with model: authors; set `model: authors` or remove it"
                        .to_owned(),
                ));
            }
            if let Some(missing) = RECONSTRUCTION_SECTIONS.iter().find(|s| !has(s)) {
                return Err((
                    format!("{W}.{missing}"),
                    "missing: the reconstruction world needs this section".to_owned(),
                ));
            }
        }
        // An unknown model: the typed read names the variants.
        _ => {}
    }
    Ok(())
}

/// The YAML parser's message without the key it repeats, and with negative
/// counts said plainly instead of as a type mismatch.
fn plain_reason(key: &str, message: &str) -> String {
    // serde_yaml_ng prefixes the path it was at, which is the key or, for an
    // unknown field, the key's parent.
    let message = match message.split_once(": ") {
        Some((path, rest)) if key.starts_with(path) && !path.contains(' ') => rest,
        _ => message,
    };
    if let Some(rest) = message.strip_prefix("invalid type: integer `-") {
        if let Some((digits, tail)) = rest.split_once('`') {
            if tail.starts_with(", expected u") {
                return format!("must not be negative, got -{digits}{}", location(tail));
            }
        }
    }
    message.to_owned()
}

/// The " at line L column C" part of a parser message, if any.
fn location(message: &str) -> &str {
    message.find(" at line ").map_or("", |at| &message[at..])
}

/// What is wrong with a config, and where.
#[derive(Debug, Clone, PartialEq)]
pub struct ConfigError {
    /// The config file.
    pub file: PathBuf,
    /// The dotted key, e.g. `box_world.ros_parameters.obstacle.radius_m`.
    pub key: Option<String>,
    /// What is wrong with it.
    pub reason: String,
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.key {
            Some(key) => write!(f, "{}: key `{key}`: {}", self.file.display(), self.reason),
            None => write!(f, "{}: {}", self.file.display(), self.reason),
        }
    }
}

impl std::error::Error for ConfigError {}

#[cfg(test)]
mod tests {
    use super::*;

    fn shipped(name: &str) -> TaskConfig {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(name);
        TaskConfig::load(&path).unwrap_or_else(|error| panic!("{error}"))
    }

    #[test]
    fn shipped_configs_load_with_the_paper_unit_rotations() {
        use boxpush_params::world::WorldModel;
        let strong = shipped("strong.yaml");
        let weak = shipped("weak.yaml");
        assert_eq!(strong.world().model, WorldModel::Authors);
        assert_eq!(weak.world().model, WorldModel::Authors);
        assert_eq!(strong.world().unit_rotation_deg(), 5.0);
        assert_eq!(weak.world().unit_rotation_deg(), 2.5);
        assert_eq!(strong.trainer().team_size, 10);
        assert_eq!(weak.trainer().team_size, 20);
        assert_eq!(strong.entropy().paper_threshold_deg, 15.0);
        assert_eq!(weak.entropy().paper_threshold_deg, 10.0);
        // The authors' numbers, not only the file's: the defaults are theirs.
        assert_eq!(strong.world().authors, Default::default());
        // Both tasks take env/constant.py's distance coefficient; the weak
        // agents push half as far as well as turning half as much.
        for task in [&strong, &weak] {
            assert_eq!(task.world().authors.reward.distance_coefficient, 2.5);
        }
        assert_eq!(weak.world().authors.push.translation_px, 2.5);
        assert_eq!(strong.world().authors.push.translation_px, 5.0);
        // The copies kept from before still read old_code/constant.py's 1.
        let before = Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/results/distance_1");
        for name in ["strong.yaml", "weak.yaml"] {
            let old =
                TaskConfig::load(&before.join(name)).unwrap_or_else(|error| panic!("{error}"));
            assert_eq!(
                old.world().authors.reward.distance_coefficient,
                1.0,
                "{name}"
            );
            assert_eq!(old.world().authors.push.translation_px, 5.0, "{name}");
        }
        assert_eq!(strong.dqn().hidden_sizes, vec![16]);
        assert_eq!(strong.trainer().episodes, 8000);
        for name in ["reconstruction.yaml", "reconstruction_weak.yaml"] {
            let old = shipped(name);
            assert_eq!(old.world().model, WorldModel::Reconstruction, "{name}");
        }
        assert_eq!(
            shipped("reconstruction_weak.yaml")
                .world()
                .unit_rotation_deg(),
            2.5
        );
    }

    #[test]
    fn saved_config_reads_back_identical() {
        for name in ["strong.yaml", "weak.yaml", "reconstruction.yaml"] {
            let config = shipped(name);
            let again = TaskConfig::from_yaml(&config.to_yaml(), Path::new("saved.yaml"))
                .unwrap_or_else(|error| panic!("{name}: {error}"));
            assert_eq!(config, again, "{name}");
        }
    }

    #[test]
    fn the_experiment_configs_load_and_the_default_adam_is_left_unwritten() {
        use boxpush_params::agent::AdamForm;
        let results = Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/results");
        let mut seen = 0;
        for entry in std::fs::read_dir(&results).unwrap_or_else(|e| panic!("{e}")) {
            let path = entry.unwrap_or_else(|e| panic!("{e}")).path();
            if path.extension().is_some_and(|e| e == "yaml") {
                let config = TaskConfig::load(&path).unwrap_or_else(|error| panic!("{error}"));
                let again = TaskConfig::from_yaml(&config.to_yaml(), Path::new("saved.yaml"))
                    .unwrap_or_else(|error| panic!("{}: {error}", path.display()));
                assert_eq!(config, again, "{}", path.display());
                seen += 1;
            }
        }
        assert!(
            seen >= 4,
            "only {seen} experiment configs in {}",
            results.display()
        );
        let keras = TaskConfig::load(&results.join("strong_keras_adam_501.yaml"))
            .unwrap_or_else(|error| panic!("{error}"));
        assert_eq!(keras.dqn().adam, AdamForm::Keras);
        assert_eq!(keras.world().max_steps(), 501);
        assert!(keras.to_yaml().contains("adam: keras"));
        // A config that leaves Adam at its default writes what it wrote before the key.
        assert_eq!(shipped("strong.yaml").dqn().adam, AdamForm::Pytorch);
        assert!(!shipped("strong.yaml").to_yaml().contains("adam:"));
    }

    #[test]
    fn the_shipped_configs_use_the_authors_wall_points_and_the_older_ones_keep_theirs() {
        use boxpush_params::authors::WallPointRule;
        for name in ["strong.yaml", "weak.yaml"] {
            let config = shipped(name);
            assert_eq!(
                config.world().authors.wall_points,
                WallPointRule::Chained,
                "{name}"
            );
            assert!(config.to_yaml().contains("wall_points: chained"), "{name}");
        }
        // The per-wall era's copies and the experiments swept on that world
        // have no key, so they read (and write) the per-wall default.
        let results = Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/results");
        for path in [
            results.join("per_wall/strong.yaml"),
            results.join("per_wall/weak.yaml"),
            results.join("strong_keras_adam_501.yaml"),
        ] {
            let config = TaskConfig::load(&path).unwrap_or_else(|error| panic!("{error}"));
            assert_eq!(
                config.world().authors.wall_points,
                WallPointRule::PerWall,
                "{}",
                path.display()
            );
            assert!(
                !config.to_yaml().contains("wall_points"),
                "{}",
                path.display()
            );
        }
    }

    fn shipped_text(name: &str) -> String {
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join(name))
            .unwrap_or_else(|error| panic!("{name}: {error}"))
    }

    #[test]
    fn a_section_of_the_other_world_is_refused_by_name() {
        // An authors config with a reconstruction section left in.
        let text = shipped_text("strong.yaml").replacen(
            "    lockstep:",
            "    obstacle: {centre_x_m: 1.0, centre_y_m: 1.0, radius_m: 1.0}\n    lockstep:",
            1,
        );
        let error = TaskConfig::from_yaml(&text, Path::new("x.yaml")).expect_err("refused");
        assert_eq!(
            error.key.as_deref(),
            Some("box_world.ros__parameters.obstacle")
        );
        assert!(
            error.reason.contains("not read with model: authors"),
            "{error}"
        );
        // The authors' section without its model.
        let text = shipped_text("strong.yaml").replacen("    model: authors", "", 1);
        let error = TaskConfig::from_yaml(&text, Path::new("x.yaml")).expect_err("refused");
        assert_eq!(
            error.key.as_deref(),
            Some("box_world.ros__parameters.authors")
        );
        // The reconstruction with a section missing is not silently defaulted.
        let text =
            shipped_text("reconstruction.yaml").replacen("    sensing:\n      range_m: 1.0", "", 1);
        assert!(
            !text.contains("range_m"),
            "the edit must remove the section"
        );
        let error = TaskConfig::from_yaml(&text, Path::new("x.yaml")).expect_err("refused");
        assert_eq!(
            error.key.as_deref(),
            Some("box_world.ros__parameters.sensing")
        );
    }

    #[test]
    fn a_bad_authors_number_names_its_key() {
        let text = shipped_text("strong.yaml").replacen("depth_px: 60.0", "depth_px: -60.0", 1);
        let error = TaskConfig::from_yaml(&text, Path::new("x.yaml")).expect_err("refused");
        assert_eq!(
            error.key.as_deref(),
            Some("box_world.ros__parameters.authors.box.depth_px")
        );
        let text = shipped_text("strong.yaml").replacen(
            "start_heading_deg: 0.0",
            "start_heading_deg: 7.0",
            1,
        );
        let error = TaskConfig::from_yaml(&text, Path::new("x.yaml")).expect_err("refused");
        assert_eq!(
            error.key.as_deref(),
            Some("box_world.ros__parameters.authors.box.start_heading_deg")
        );
        // A start whose front face lies on the obstacle collides before
        // anyone pushes (a checkpoint 10 px from its centre).
        let text =
            shipped_text("strong.yaml").replacen("start_x_px: 120.0", "start_x_px: 250.0", 1);
        let error = TaskConfig::from_yaml(&text, Path::new("x.yaml")).expect_err("refused");
        assert_eq!(
            error.key.as_deref(),
            Some("box_world.ros__parameters.authors.box")
        );
        assert!(error.reason.contains("touches"), "{error}");
    }

    #[test]
    fn a_wall_chain_without_a_wall_names_its_key() {
        let text = shipped_text("strong.yaml").replacen(
            "      wall_point_spacing_px: 10.0",
            "      wall_chain: [room_top, room_bottom]\n      wall_point_spacing_px: 10.0",
            1,
        );
        let error = TaskConfig::from_yaml(&text, Path::new("x.yaml")).expect_err("refused");
        assert_eq!(
            error.key.as_deref(),
            Some("box_world.ros__parameters.authors.wall_chain")
        );
        assert!(error.reason.contains("is missing"), "{error}");
    }

    #[test]
    fn a_missing_section_is_named() {
        let error = TaskConfig::from_yaml("box_world: {}\n", Path::new("x.yaml"))
            .expect_err("an empty section must be refused");
        assert_eq!(error.key.as_deref(), Some("box_world"));
        assert!(error.reason.contains("ros__parameters"), "{error}");
    }

    #[test]
    fn heading_off_the_unit_grid_is_refused() {
        let text = shipped_text("reconstruction.yaml");
        let bad = text.replacen("start_heading_deg: 0.0", "start_heading_deg: 7.0", 1);
        let error =
            TaskConfig::from_yaml(&bad, Path::new("x.yaml")).expect_err("7 deg is off grid");
        assert_eq!(
            error.key.as_deref(),
            Some("box_world.ros__parameters.box.start_heading_deg")
        );
        assert!(
            error
                .reason
                .contains("multiple of push.unit_rotation_deg (5)"),
            "{error}"
        );
    }

    #[test]
    fn is_multiple_tolerates_decimal_rounding_only() {
        assert!(validate::is_multiple(7.5, 2.5));
        assert!(validate::is_multiple(0.3, 0.1));
        assert!(!validate::is_multiple(12.0, 5.0));
    }
}
