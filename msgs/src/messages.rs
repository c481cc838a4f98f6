//! One serde struct per interface; fields in exactly the order of the .msg/.srv files.

use serde::{Deserialize, Serialize};

use crate::schema::{split_srv, RosMessage, RosService, SchemaDependency};

const BOX_STATE_MSG: &str = include_str!("../msg/BoxState.msg");
const PUSH_CHOICE_MSG: &str = include_str!("../msg/PushChoice.msg");
const ROTATION_EVENT_MSG: &str = include_str!("../msg/RotationEvent.msg");
const AGENT_DECISION_MSG: &str = include_str!("../msg/AgentDecision.msg");
const LOCKSTEP_STATUS_MSG: &str = include_str!("../msg/LockstepStatus.msg");
const ENTROPY_ROW_MSG: &str = include_str!("../msg/EntropyRow.msg");
const ENTROPY_REPORT_MSG: &str = include_str!("../msg/EntropyReport.msg");
const RESET_WORLD_SRV: &str = include_str!("../srv/ResetWorld.srv");

/// Length of [`BoxState::state`]: 8 obstacle sensors and the scaled heading.
pub const STATE_LEN: usize = 9;

/// `boxpush_msgs/msg/BoxState`: the world's state after a step (see `msg/BoxState.msg`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct BoxState {
    /// Episode number, as counted by box_world.
    pub episode: u32,
    /// Step within the episode (0 = the initial state, before any push).
    pub step: u32,
    /// `s1..s8`: obstacle sensed (1.0) or not (0.0) in each of the 8 segments around the box;
    /// `s9`: the heading scaled from 0..360 degrees to -1..1.
    pub state: [f64; STATE_LEN],
    /// Box centre x in the world frame, metres.
    pub x_m: f64,
    /// Box centre y in the world frame, metres.
    pub y_m: f64,
    /// Box heading, degrees in [0, 360), counter-clockwise from the world x axis.
    pub heading_deg: f64,
    /// Team reward of the step that led to this state.
    pub reward: f64,
    /// The episode has ended.
    pub done: bool,
    /// The episode ended with the box at the goal.
    pub success: bool,
}

/// `boxpush_msgs/msg/PushChoice`: one agent's pushing region for one step.
///
/// `region` is a `u8` with the .msg constants (`REGION_1..REGION_6`, 1-based as in the paper),
/// not a Rust enum: serde would encode an enum as a 4-byte integer.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct PushChoice {
    /// The agent that made the choice.
    pub agent_id: u32,
    /// Episode of the answered [`BoxState`].
    pub episode: u32,
    /// Step of the answered [`BoxState`].
    pub step: u32,
    /// The region pushed at, one of [`PushChoice::REGIONS`].
    pub region: u8,
}

impl PushChoice {
    /// Region 1 of the box's perimeter.
    pub const REGION_1: u8 = 1;
    /// Region 2 of the box's perimeter.
    pub const REGION_2: u8 = 2;
    /// Region 3 of the box's perimeter.
    pub const REGION_3: u8 = 3;
    /// Region 4 of the box's perimeter.
    pub const REGION_4: u8 = 4;
    /// Region 5 of the box's perimeter.
    pub const REGION_5: u8 = 5;
    /// Region 6 of the box's perimeter.
    pub const REGION_6: u8 = 6;
    /// Every valid region, in order.
    pub const REGIONS: [u8; 6] = [
        Self::REGION_1,
        Self::REGION_2,
        Self::REGION_3,
        Self::REGION_4,
        Self::REGION_5,
        Self::REGION_6,
    ];

    /// Whether `region` is one of the valid regions.
    pub fn region_is_valid(&self) -> bool {
        Self::REGIONS.contains(&self.region)
    }
}

/// `boxpush_msgs/msg/RotationEvent`: what the team's pushes did to the box in one step.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct RotationEvent {
    /// Episode number.
    pub episode: u32,
    /// The step's index: the push answered the state with this step number.
    pub step: u32,
    /// Team rotation of the box this step, degrees, counter-clockwise positive (applied
    /// unless `collided`).
    pub rotation_deg: f64,
    /// Box centre x where the team pushed from (before the step), metres.
    pub box_x_m: f64,
    /// Box centre y before the step, metres.
    pub box_y_m: f64,
    /// Box heading before the step, degrees in [0, 360).
    pub heading_deg: f64,
    /// The move collided and was rejected.
    pub collided: bool,
    /// Number of agents in the team.
    pub team_size: u32,
    /// Number of agents whose choice arrived in time and pushed.
    pub pushing_agents: u32,
}

/// `boxpush_msgs/msg/AgentDecision`: one agent's Q-values and choice for one step, on its
/// debug topic.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct AgentDecision {
    /// The agent's id within the team.
    pub agent_id: u32,
    /// Episode of the state decided on.
    pub episode: u32,
    /// Step of the state decided on.
    pub step: u32,
    /// Q-values for regions 1..6.
    pub q_values: [f64; 6],
    /// The region chosen, 1..6.
    pub region: u8,
    /// Drawn at random (exploration) rather than the argmax.
    pub explored: bool,
    /// The exploration rate in force.
    pub epsilon: f64,
}

/// `boxpush_msgs/msg/LockstepStatus`: box_world's lockstep health (absent agents, dropped
/// choices), on `/box_world/diagnostics`.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct LockstepStatus {
    /// Episode the report was made at.
    pub episode: u32,
    /// The step just completed.
    pub step: u32,
    /// Number of agents in the team.
    pub team_size: u32,
    /// Agents whose choice for this step did not arrive before the timeout.
    pub absent_agents: Vec<u32>,
    /// Steps completed since box_world started.
    pub steps_total: u64,
    /// Agent-steps counted absent since box_world started.
    pub absent_total: u64,
    /// Choices dropped for answering an earlier step or episode.
    pub late_choices: u64,
    /// Choices dropped for answering a later step or episode.
    pub future_choices: u64,
    /// Second and later choices of one agent for one step, dropped.
    pub duplicate_choices: u64,
    /// Choices dropped for a region outside 1..6.
    pub invalid_region_choices: u64,
    /// Choices dropped for an agent id outside the team.
    pub unknown_agent_choices: u64,
}

/// `boxpush_msgs/msg/EntropyRow`: rotation entropies for one team size, in bits.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct EntropyRow {
    /// Number of agents.
    pub team_size: u32,
    /// Total entropy of the rotation distribution, bits.
    pub total_entropy_bits: f64,
    /// Effective entropy, computed exactly, bits.
    pub effective_entropy_bits: f64,
    /// Effective entropy estimated by Monte Carlo, bits.
    pub monte_carlo_effective_entropy_bits: f64,
    /// Standard error of the Monte Carlo estimate, bits.
    pub monte_carlo_standard_error_bits: f64,
}

/// `boxpush_msgs/msg/EntropyReport`: the analyst's entropy analysis over team sizes.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct EntropyReport {
    /// Rotation one agent's push gives the box, degrees.
    pub unit_rotation_deg: f64,
    /// Rotation threshold of the effective entropy, degrees.
    pub threshold_deg: f64,
    /// Predicted optimal team size.
    pub optimal_team_size: u32,
    /// Episodes that went into the report.
    pub episodes_analysed: u64,
    /// One row per team size, in increasing `team_size`.
    pub rows: Vec<EntropyRow>,
}

/// Request of `boxpush_msgs/srv/ResetWorld`.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct ResetWorldRequest {
    /// Seed for the world's random number generator.
    pub seed: u64,
}

/// Response of `boxpush_msgs/srv/ResetWorld`.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct ResetWorldResponse {
    /// The world was reset.
    pub accepted: bool,
    /// Number of the episode that starts with this reset.
    pub episode: u32,
}

/// `boxpush_msgs/srv/ResetWorld`: start a new episode from a seed (served on
/// [`crate::RESET_SERVICE`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ResetWorld;

impl RosService for ResetWorld {
    const NAME: &'static str = "ResetWorld";
    type Request = ResetWorldRequest;
    type Response = ResetWorldResponse;

    fn definition() -> &'static str {
        RESET_WORLD_SRV
    }
}

impl RosMessage for BoxState {
    const NAME: &'static str = "BoxState";
    fn definition() -> &'static str {
        BOX_STATE_MSG
    }
}

impl RosMessage for PushChoice {
    const NAME: &'static str = "PushChoice";
    fn definition() -> &'static str {
        PUSH_CHOICE_MSG
    }
}

impl RosMessage for RotationEvent {
    const NAME: &'static str = "RotationEvent";
    fn definition() -> &'static str {
        ROTATION_EVENT_MSG
    }
}

impl RosMessage for AgentDecision {
    const NAME: &'static str = "AgentDecision";
    fn definition() -> &'static str {
        AGENT_DECISION_MSG
    }
}

impl RosMessage for LockstepStatus {
    const NAME: &'static str = "LockstepStatus";
    fn definition() -> &'static str {
        LOCKSTEP_STATUS_MSG
    }
}

impl RosMessage for EntropyRow {
    const NAME: &'static str = "EntropyRow";
    fn definition() -> &'static str {
        ENTROPY_ROW_MSG
    }
}

impl RosMessage for EntropyReport {
    const NAME: &'static str = "EntropyReport";
    fn definition() -> &'static str {
        ENTROPY_REPORT_MSG
    }
    fn dependencies() -> &'static [SchemaDependency] {
        // `EntropyRow[] rows` names a type of this package without the package, so rosbag2
        // qualifies it as `boxpush_msgs/EntropyRow`.
        const DEPENDENCIES: &[SchemaDependency] = &[SchemaDependency {
            name: "boxpush_msgs/EntropyRow",
            definition: ENTROPY_ROW_MSG,
        }];
        DEPENDENCIES
    }
}

impl RosMessage for ResetWorldRequest {
    const INTERFACE: &'static str = "srv";
    const NAME: &'static str = "ResetWorld_Request";
    fn definition() -> &'static str {
        split_srv(RESET_WORLD_SRV).0
    }
}

impl RosMessage for ResetWorldResponse {
    const INTERFACE: &'static str = "srv";
    const NAME: &'static str = "ResetWorld_Response";
    fn definition() -> &'static str {
        split_srv(RESET_WORLD_SRV).1
    }
}

/// Checks that tie the Rust types to the interface files without any outside tool.
#[cfg(test)]
#[allow(clippy::unwrap_used)] // tests may unwrap
mod tests {
    use super::*;
    use crate::{to_cdr, SCHEMA_DELIMITER};
    use serde::de::{Deserializer, IgnoredAny, MapAccess, Visitor};

    type Pairs = Vec<(String, String)>;

    /// `(type, name)` of each field and `(name, value)` of each constant of a .msg text.
    fn parse_msg(text: &str) -> (Pairs, Pairs) {
        let mut fields = Vec::new();
        let mut constants = Vec::new();
        for line in text.lines() {
            let line = line.split('#').next().unwrap_or("").trim();
            if line.is_empty() {
                continue;
            }
            let (typ, rest) = line.split_once(char::is_whitespace).unwrap();
            if let Some((name, value)) = rest.split_once('=') {
                assert_eq!(typ, "uint8", "constant type in {line:?}");
                constants.push((name.trim().to_string(), value.trim().to_string()));
            } else {
                let name = rest.trim();
                assert!(
                    !name.contains(char::is_whitespace),
                    "default value in {line:?}"
                );
                fields.push((typ.to_string(), name.to_string()));
            }
        }
        (fields, constants)
    }

    /// The top-level keys of a JSON object, in the order they appear.
    fn json_keys(json: &str) -> Vec<String> {
        struct Keys;
        impl<'de> Visitor<'de> for Keys {
            type Value = Vec<String>;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a JSON object")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Vec<String>, A::Error> {
                let mut keys = Vec::new();
                while let Some((key, IgnoredAny)) = map.next_entry::<String, IgnoredAny>()? {
                    keys.push(key);
                }
                Ok(keys)
            }
        }
        let mut de = serde_json::Deserializer::from_str(json);
        de.deserialize_map(Keys).unwrap()
    }

    /// `(alignment, size)` of a primitive .msg type.
    fn primitive(typ: &str) -> Option<(usize, usize)> {
        Some(match typ {
            "bool" | "byte" | "char" | "int8" | "uint8" => (1, 1),
            "int16" | "uint16" => (2, 2),
            "int32" | "uint32" | "float32" => (4, 4),
            "int64" | "uint64" | "float64" => (8, 8),
            _ => return None,
        })
    }

    /// CDR body length of a default value (zeros, empty sequences) computed from the .msg.
    fn default_cdr_len(text: &str) -> usize {
        let mut offset = 0_usize;
        for (typ, _) in parse_msg(text).0 {
            let (base, count) = match typ.split_once('[') {
                Some((_, "]")) => {
                    // A sequence: empty, so only its uint32 count.
                    offset = offset.next_multiple_of(4) + 4;
                    continue;
                }
                Some((base, n)) => (base, n.trim_end_matches(']').parse::<usize>().unwrap()),
                None => (typ.as_str(), 1),
            };
            let (align, size) = primitive(base).unwrap_or_else(|| panic!("nested {typ}"));
            offset = offset.next_multiple_of(align) + size * count;
        }
        offset
    }

    fn check<T: RosMessage + Default>(msg_file: &str) {
        assert_eq!(T::definition(), msg_file);
        let (fields, _) = parse_msg(msg_file);
        let names: Vec<String> = fields.iter().map(|(_, name)| name.clone()).collect();
        let json = serde_json::to_string(&T::default()).unwrap();
        assert_eq!(json_keys(&json), names, "{} field order", T::NAME);
        assert!(
            fields.iter().all(|(typ, _)| !typ.starts_with("float32")),
            "{}: use float64",
            T::NAME
        );
        let bytes = to_cdr(&T::default()).unwrap();
        assert_eq!(
            bytes.len() - 4,
            default_cdr_len(msg_file),
            "{} field widths",
            T::NAME
        );
        // Every nested type is listed as a schema dependency, and nothing else.
        let nested: Vec<String> = fields
            .iter()
            .map(|(typ, _)| typ.split('[').next().unwrap_or("").to_string())
            .filter(|base| primitive(base).is_none())
            .map(|base| format!("{}/{base}", T::PACKAGE))
            .collect();
        let listed: Vec<String> = T::dependencies()
            .iter()
            .map(|d| d.name.to_string())
            .collect();
        assert_eq!(nested, listed, "{} dependencies", T::NAME);
    }

    #[test]
    fn structs_follow_their_interface_files() {
        let msg_dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("msg");
        let read = |name: &str| std::fs::read_to_string(msg_dir.join(name)).unwrap();
        check::<BoxState>(&read("BoxState.msg"));
        check::<PushChoice>(&read("PushChoice.msg"));
        check::<RotationEvent>(&read("RotationEvent.msg"));
        check::<AgentDecision>(&read("AgentDecision.msg"));
        check::<LockstepStatus>(&read("LockstepStatus.msg"));
        check::<EntropyRow>(&read("EntropyRow.msg"));
        check::<EntropyReport>(&read("EntropyReport.msg"));
        let srv = std::fs::read_to_string(
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("srv/ResetWorld.srv"),
        )
        .unwrap();
        assert_eq!(ResetWorld::definition(), srv);
        check::<ResetWorldRequest>(split_srv(RESET_WORLD_SRV).0);
        check::<ResetWorldResponse>(split_srv(RESET_WORLD_SRV).1);
        assert_eq!(
            format!(
                "{}---\n{}",
                ResetWorldRequest::definition(),
                ResetWorldResponse::definition()
            ),
            srv
        );
    }

    #[test]
    fn region_constants_match_the_msg_file() {
        let (_, constants) = parse_msg(PUSH_CHOICE_MSG);
        let expected: Vec<(String, String)> = PushChoice::REGIONS
            .iter()
            .map(|r| (format!("REGION_{r}"), r.to_string()))
            .collect();
        assert_eq!(constants, expected);
        assert_eq!(PushChoice::REGIONS, [1, 2, 3, 4, 5, 6]);
        let mut choice = PushChoice::default();
        assert!(!choice.region_is_valid());
        choice.region = PushChoice::REGION_6;
        assert!(choice.region_is_valid());
        choice.region = 7;
        assert!(!choice.region_is_valid());
    }

    #[test]
    fn box_state_has_nine_state_entries() {
        let (fields, _) = parse_msg(BOX_STATE_MSG);
        assert!(fields.contains(&(format!("float64[{STATE_LEN}]"), "state".to_string())));
    }

    #[test]
    fn type_names() {
        assert_eq!(BoxState::ros_type_name(), "boxpush_msgs/msg/BoxState");
        assert_eq!(
            BoxState::dds_type_name(),
            "boxpush_msgs::msg::dds_::BoxState_"
        );
        assert_eq!(
            EntropyReport::dds_type_name(),
            "boxpush_msgs::msg::dds_::EntropyReport_"
        );
        assert_eq!(
            ResetWorldRequest::ros_type_name(),
            "boxpush_msgs/srv/ResetWorld_Request"
        );
        assert_eq!(
            ResetWorldResponse::dds_type_name(),
            "boxpush_msgs::srv::dds_::ResetWorld_Response_"
        );
        assert_eq!(ResetWorld::ros_type_name(), "boxpush_msgs/srv/ResetWorld");
    }

    #[test]
    fn flat_schemas_are_the_msg_text() {
        assert_eq!(BoxState::schema_text(), BOX_STATE_MSG);
        assert_eq!(PushChoice::schema_text(), PUSH_CHOICE_MSG);
        assert_eq!(RotationEvent::schema_text(), ROTATION_EVENT_MSG);
        assert_eq!(AgentDecision::schema_text(), AGENT_DECISION_MSG);
        assert_eq!(LockstepStatus::schema_text(), LOCKSTEP_STATUS_MSG);
        assert_eq!(EntropyRow::schema_text(), ENTROPY_ROW_MSG);
    }

    #[test]
    fn nested_schema_appends_the_dependency_as_rosbag2_does() {
        let expected = format!(
            "{ENTROPY_REPORT_MSG}\n{}\nMSG: boxpush_msgs/EntropyRow\n{ENTROPY_ROW_MSG}",
            "=".repeat(80)
        );
        assert_eq!(EntropyReport::schema_text(), expected);
        let sections = EntropyReport::schema_text()
            .split(&format!("\n{SCHEMA_DELIMITER}\n"))
            .count();
        assert_eq!(sections, 2);
    }
}

/// The colcon side lists the same interface files the crate embeds.
#[cfg(test)]
#[allow(clippy::unwrap_used)] // tests may unwrap
mod package_tests {
    use std::path::Path;

    #[test]
    fn cmake_lists_every_interface_file() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let cmake = std::fs::read_to_string(root.join("CMakeLists.txt")).unwrap();
        let mut listed: Vec<String> = cmake
            .split('"')
            .skip(1)
            .step_by(2)
            .filter(|s| s.starts_with("msg/") || s.starts_with("srv/"))
            .map(str::to_owned)
            .collect();
        listed.sort();
        let mut present = Vec::new();
        for (dir, ext) in [("msg", "msg"), ("srv", "srv")] {
            for entry in std::fs::read_dir(root.join(dir)).unwrap() {
                let name = entry.unwrap().file_name().into_string().unwrap();
                if name.ends_with(&format!(".{ext}")) {
                    present.push(format!("{dir}/{name}"));
                }
            }
        }
        present.sort();
        assert_eq!(listed, present);
        assert!(cmake.contains("find_package(rosidl_default_generators REQUIRED)"));
        assert!(cmake.contains("ament_export_dependencies(rosidl_default_runtime)"));
        let package = std::fs::read_to_string(root.join("package.xml")).unwrap();
        for needle in [
            "<package format=\"3\">",
            "<name>boxpush_msgs</name>",
            "<buildtool_depend>ament_cmake</buildtool_depend>",
            "<buildtool_depend>rosidl_default_generators</buildtool_depend>",
            "<exec_depend>rosidl_default_runtime</exec_depend>",
            "<member_of_group>rosidl_interface_packages</member_of_group>",
            "<build_type>ament_cmake</build_type>",
        ] {
            assert!(package.contains(needle), "package.xml lacks {needle}");
        }
    }
}
