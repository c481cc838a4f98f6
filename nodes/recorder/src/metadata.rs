//! `metadata.yaml`, the bag directory's table of contents, as Jazzy's rosbag2 writes it
//! (version 9), and the strict reading of it (versions 4 to 9).
//!
//! Jazzy's writer (rosbag2_storage/yaml.hpp, `convert<BagMetadata>::encode`) writes, under a
//! top-level `rosbag2_bagfile_information` key, exactly: version, storage_identifier,
//! duration {nanoseconds}, starting_time {nanoseconds_since_epoch}, message_count,
//! topics_with_message_count [{topic_metadata {name, type, serialization_format,
//! offered_qos_profiles, type_description_hash}, message_count}], compression_format,
//! compression_mode, relative_file_paths, files [{path, starting_time, duration,
//! message_count}], custom_data, ros_distro. In version 9 `offered_qos_profiles` is a YAML
//! sequence of profiles whose policies are strings (`keep_last`, `reliable`, ...); before, it
//! was one string holding YAML with integer policies.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Serialize;
use serde_yaml_ng::Value;

use crate::error::{BagError, Result};

/// The file name rosbag2 gives a bag directory's metadata.
pub const METADATA_FILE: &str = "metadata.yaml";
/// The metadata version this crate writes: Jazzy's.
pub const METADATA_VERSION: i64 = 9;
/// The oldest metadata version [`crate::BagReader`] reads (the first with `offered_qos_profiles`
/// as rosbag2 Humble wrote them).
pub const OLDEST_READ_VERSION: i64 = 4;
/// The `ros_distro` this crate writes.
pub const ROS_DISTRO: &str = "jazzy";
/// The custom_data key whose presence marks the provisional metadata.yaml written when a
/// recording starts: a bag directory that still has it was never finished.
pub const RECORDING_MARKER_KEY: &str = "boxpush.bag_state";
/// The value of [`RECORDING_MARKER_KEY`] in a provisional metadata.yaml.
pub const RECORDING_MARKER_VALUE: &str = "recording";
/// The Duration rmw uses for "infinite" (RMW_DURATION_INFINITE), as rosbag2 writes it.
pub const INFINITE_DURATION: QosDuration = QosDuration {
    sec: 9_223_372_036,
    nsec: 854_775_807,
};

/// One QoS profile a publisher offered, as rosbag2 v9 stores it (policies as the strings rmw's
/// `rmw_qos_*_policy_to_str` gives).
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct QosProfile {
    /// `keep_last`, `keep_all`, `system_default` or `unknown`.
    pub history: String,
    /// Queue depth for `keep_last`.
    pub depth: u64,
    /// `reliable`, `best_effort`, `system_default`, `best_available` or `unknown`.
    pub reliability: String,
    /// `volatile`, `transient_local`, `system_default`, `best_available` or `unknown`.
    pub durability: String,
    /// Deadline period.
    pub deadline: QosDuration,
    /// Message lifespan.
    pub lifespan: QosDuration,
    /// `automatic`, `manual_by_topic`, `system_default`, `best_available` or `unknown`.
    pub liveliness: String,
    /// Liveliness lease duration.
    pub liveliness_lease_duration: QosDuration,
    /// Whether the publisher skipped ROS namespace conventions (false for every ROS topic).
    pub avoid_ros_namespace_conventions: bool,
}

/// A QoS duration as rosbag2 writes it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct QosDuration {
    /// Whole seconds.
    pub sec: u64,
    /// Nanoseconds.
    pub nsec: u64,
}

impl QosProfile {
    /// A reliable, volatile keep-last profile of the given depth with rmw's defaults elsewhere
    /// (infinite deadline, lifespan and lease, automatic liveliness): what boxpush's topics
    /// offer (see `boxpush_msgs::topics`).
    pub fn reliable_keep_last(depth: u64) -> Self {
        Self {
            history: "keep_last".to_owned(),
            depth,
            reliability: "reliable".to_owned(),
            durability: "volatile".to_owned(),
            deadline: INFINITE_DURATION,
            lifespan: INFINITE_DURATION,
            liveliness: "automatic".to_owned(),
            liveliness_lease_duration: INFINITE_DURATION,
            avoid_ros_namespace_conventions: false,
        }
    }

    /// The same profile with transient-local durability (late joiners get the last sample).
    pub fn transient_local(mut self) -> Self {
        self.durability = "transient_local".to_owned();
        self
    }
}

/// The YAML text of a list of profiles, as rosbag2_storage_mcap stores it in a channel's
/// `offered_qos_profiles` metadata (`serialize_rclcpp_qos_vector`, version 9): `[]` when empty.
pub(crate) fn qos_profiles_yaml(profiles: &[QosProfile]) -> String {
    if profiles.is_empty() {
        return "[]".to_owned();
    }
    serde_yaml_ng::to_string(profiles)
        .map(|text| text.trim_end().to_owned())
        .unwrap_or_else(|_| "[]".to_owned())
}

/// What metadata.yaml says about one topic.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub(crate) struct TopicMetadataV9 {
    pub name: String,
    #[serde(rename = "type")]
    pub type_name: String,
    pub serialization_format: String,
    pub offered_qos_profiles: Value,
    pub type_description_hash: String,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub(crate) struct TopicWithCount {
    pub topic_metadata: TopicMetadataV9,
    pub message_count: u64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub(crate) struct Nanoseconds {
    pub nanoseconds: u64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub(crate) struct SinceEpoch {
    pub nanoseconds_since_epoch: u64,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub(crate) struct FileInformation {
    pub path: String,
    pub starting_time: SinceEpoch,
    pub duration: Nanoseconds,
    pub message_count: u64,
}

/// The whole of metadata.yaml's `rosbag2_bagfile_information`, fields in Jazzy's order.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub(crate) struct BagMetadataV9 {
    pub version: i64,
    pub storage_identifier: String,
    pub duration: Nanoseconds,
    pub starting_time: SinceEpoch,
    pub message_count: u64,
    pub topics_with_message_count: Vec<TopicWithCount>,
    pub compression_format: String,
    pub compression_mode: String,
    pub relative_file_paths: Vec<String>,
    pub files: Vec<FileInformation>,
    pub custom_data: BTreeMap<String, String>,
    pub ros_distro: String,
}

#[derive(Serialize)]
struct MetadataFile<'a> {
    rosbag2_bagfile_information: &'a BagMetadataV9,
}

impl BagMetadataV9 {
    /// The text of metadata.yaml.
    pub fn to_file_text(&self) -> Result<String, serde_yaml_ng::Error> {
        serde_yaml_ng::to_string(&MetadataFile {
            rosbag2_bagfile_information: self,
        })
    }

    /// The YAML rosbag2_storage_mcap stores in the MCAP file's `rosbag2` metadata record
    /// (`serialized_metadata`): the same mapping without the top-level key.
    pub fn to_serialized_metadata(&self) -> Result<String, serde_yaml_ng::Error> {
        serde_yaml_ng::to_string(self)
    }
}

/// Writes `text` to `dir/metadata.yaml` atomically (`boxpush_files`), so a reader (or a
/// crash) sees either the old or the new file, never half of one.
pub(crate) fn write_metadata_atomically(dir: &Path, text: &str) -> Result<()> {
    let path = dir.join(METADATA_FILE);
    boxpush_files::write_bytes(&path, text.as_bytes()).map_err(|err| {
        let source = match err {
            boxpush_files::AtomicWriteError::Io { source, .. }
            | boxpush_files::AtomicWriteError::Write { source, .. } => source,
            no_name @ boxpush_files::AtomicWriteError::NoFileName { .. } => {
                std::io::Error::other(no_name.to_string())
            }
        };
        BagError::io(&path, "writing", source)
    })
}

/// One topic as metadata.yaml lists it.
#[derive(Debug, Clone, PartialEq)]
pub struct MetadataTopic {
    /// Topic name.
    pub name: String,
    /// ROS 2 type name, e.g. `boxpush_msgs/msg/BoxState`.
    pub type_name: String,
    /// Serialization format (`cdr`).
    pub serialization_format: String,
    /// RIHS01 type hash; empty when the recorder did not know it (or before version 7).
    pub type_description_hash: String,
    /// Messages on the topic.
    pub message_count: u64,
}

/// metadata.yaml as read: what [`crate::BagReader`] needs of it, validated.
#[derive(Debug, Clone, PartialEq)]
pub struct BagMetadata {
    /// The metadata file read.
    pub path: PathBuf,
    /// Metadata version (4..=9).
    pub version: i64,
    /// Storage plugin: `mcap` or `sqlite3`.
    pub storage_identifier: String,
    /// Duration, last log time minus first, in nanoseconds.
    pub duration_ns: u64,
    /// First log time, nanoseconds since the epoch.
    pub starting_time_ns: u64,
    /// Total messages.
    pub message_count: u64,
    /// The topics with their counts, in file order.
    pub topics: Vec<MetadataTopic>,
    /// `compression_format` (empty for none).
    pub compression_format: String,
    /// `compression_mode` (empty for none).
    pub compression_mode: String,
    /// The storage files, relative to the bag directory.
    pub relative_file_paths: Vec<String>,
    /// `custom_data` (empty when absent or null).
    pub custom_data: BTreeMap<String, String>,
    /// `ros_distro` (empty before version 8).
    pub ros_distro: String,
}

impl BagMetadata {
    /// Reads and validates `dir/metadata.yaml`.
    pub fn read(dir: &Path) -> Result<Self> {
        let path = dir.join(METADATA_FILE);
        let bytes = std::fs::read(&path).map_err(|err| BagError::io(&path, "reading", err))?;
        let text = std::str::from_utf8(&bytes)
            .map_err(|err| BagError::metadata(&path, format!("not UTF-8 text: {err}")))?;
        Self::parse(&path, text)
    }

    /// Parses and validates the text of a metadata.yaml found at `path`: every key the version
    /// requires must be present with the right type.
    pub fn parse(path: &Path, text: &str) -> Result<Self> {
        let root: Value = serde_yaml_ng::from_str(text)
            .map_err(|err| BagError::metadata(path, format!("not YAML: {err}")))?;
        let m = Keys {
            path,
            value: &root,
            at: String::new(),
        }
        .key("rosbag2_bagfile_information")?;
        let version = m.key("version")?.int()?;
        if !(OLDEST_READ_VERSION..=METADATA_VERSION).contains(&version) {
            return Err(BagError::UnsupportedVersion {
                path: path.to_path_buf(),
                version,
                min: OLDEST_READ_VERSION,
                max: METADATA_VERSION,
            });
        }
        let storage_identifier = m.key("storage_identifier")?.string()?;
        let duration_ns = m.key("duration")?.key("nanoseconds")?.uint()?;
        let starting_time_ns = m
            .key("starting_time")?
            .key("nanoseconds_since_epoch")?
            .uint()?;
        let message_count = m.key("message_count")?.uint()?;
        let mut topics = Vec::new();
        for entry in m.key("topics_with_message_count")?.seq()? {
            let t = entry.key("topic_metadata")?;
            let qos = t.key("offered_qos_profiles")?;
            // v9 stores a sequence; v4..v8 a string holding YAML.
            if version >= 9 {
                qos.seq()?;
            } else {
                qos.string()?;
            }
            topics.push(MetadataTopic {
                name: t.key("name")?.string()?,
                type_name: t.key("type")?.string()?,
                serialization_format: t.key("serialization_format")?.string()?,
                type_description_hash: if version >= 7 {
                    t.key("type_description_hash")?.string()?
                } else {
                    String::new()
                },
                message_count: entry.key("message_count")?.uint()?,
            });
        }
        let compression_format = m.key("compression_format")?.string()?;
        let compression_mode = m.key("compression_mode")?.string()?;
        let mut relative_file_paths = Vec::new();
        for file in m.key("relative_file_paths")?.seq()? {
            relative_file_paths.push(file.string()?);
        }
        for file in m.key("files")?.seq()? {
            file.key("path")?.string()?;
            file.key("starting_time")?
                .key("nanoseconds_since_epoch")?
                .uint()?;
            file.key("duration")?.key("nanoseconds")?.uint()?;
            file.key("message_count")?.uint()?;
        }
        let mut custom_data = BTreeMap::new();
        if version >= 6 {
            let custom = m.key("custom_data")?;
            // Jazzy writes an empty map as `~`.
            if !custom.value.is_null() {
                let Value::Mapping(map) = custom.value else {
                    return Err(custom.wrong("a mapping of strings"));
                };
                for (key, value) in map {
                    let (Value::String(key), Value::String(value)) = (key, value) else {
                        return Err(custom.wrong("a mapping of strings"));
                    };
                    custom_data.insert(key.clone(), value.clone());
                }
            }
        }
        let ros_distro = if version >= 8 {
            m.key("ros_distro")?.string()?
        } else {
            String::new()
        };
        Ok(Self {
            path: path.to_path_buf(),
            version,
            storage_identifier,
            duration_ns,
            starting_time_ns,
            message_count,
            topics,
            compression_format,
            compression_mode,
            relative_file_paths,
            custom_data,
            ros_distro,
        })
    }

    /// True for the provisional metadata.yaml of a recording that never finished.
    pub fn is_provisional(&self) -> bool {
        self.custom_data
            .get(RECORDING_MARKER_KEY)
            .map(String::as_str)
            == Some(RECORDING_MARKER_VALUE)
    }
}

/// A position in the parsed YAML, for errors that name the key path.
struct Keys<'a> {
    path: &'a Path,
    value: &'a Value,
    at: String,
}

impl<'a> Keys<'a> {
    fn key(&self, key: &str) -> Result<Keys<'a>> {
        let at = if self.at.is_empty() {
            key.to_owned()
        } else {
            format!("{}.{key}", self.at)
        };
        match self.value.get(key) {
            Some(value) => Ok(Keys {
                path: self.path,
                value,
                at,
            }),
            None => Err(BagError::metadata(self.path, format!("missing key {at}"))),
        }
    }

    fn seq(&self) -> Result<Vec<Keys<'a>>> {
        match self.value {
            Value::Sequence(items) => Ok(items
                .iter()
                .enumerate()
                .map(|(i, value)| Keys {
                    path: self.path,
                    value,
                    at: format!("{}[{i}]", self.at),
                })
                .collect()),
            _ => Err(self.wrong("a sequence")),
        }
    }

    fn string(&self) -> Result<String> {
        match self.value {
            Value::String(s) => Ok(s.clone()),
            // yaml-cpp writes an empty string as `""`, but a hand-edited file may say `~`.
            Value::Null => Ok(String::new()),
            _ => Err(self.wrong("a string")),
        }
    }

    fn int(&self) -> Result<i64> {
        self.value.as_i64().ok_or_else(|| self.wrong("an integer"))
    }

    fn uint(&self) -> Result<u64> {
        self.value
            .as_u64()
            .ok_or_else(|| self.wrong("a non-negative integer"))
    }

    fn wrong(&self, expected: &str) -> BagError {
        BagError::metadata(
            self.path,
            format!(
                "{} must be {expected}, not {}",
                self.at,
                serde_yaml_ng::to_string(self.value)
                    .map(|s| s.trim_end().to_owned())
                    .unwrap_or_default()
            ),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> BagMetadataV9 {
        BagMetadataV9 {
            version: 9,
            storage_identifier: "mcap".to_owned(),
            duration: Nanoseconds { nanoseconds: 5 },
            starting_time: SinceEpoch {
                nanoseconds_since_epoch: 10,
            },
            message_count: 2,
            topics_with_message_count: vec![TopicWithCount {
                topic_metadata: TopicMetadataV9 {
                    name: "/box_world/state".to_owned(),
                    type_name: "boxpush_msgs/msg/BoxState".to_owned(),
                    serialization_format: "cdr".to_owned(),
                    offered_qos_profiles: serde_yaml_ng::to_value(vec![
                        QosProfile::reliable_keep_last(10),
                    ])
                    .unwrap(),
                    type_description_hash: "RIHS01_00".to_owned(),
                },
                message_count: 2,
            }],
            compression_format: String::new(),
            compression_mode: String::new(),
            relative_file_paths: vec!["run_0.mcap".to_owned()],
            files: vec![FileInformation {
                path: "run_0.mcap".to_owned(),
                starting_time: SinceEpoch {
                    nanoseconds_since_epoch: 10,
                },
                duration: Nanoseconds { nanoseconds: 5 },
                message_count: 2,
            }],
            custom_data: BTreeMap::new(),
            ros_distro: ROS_DISTRO.to_owned(),
        }
    }

    #[test]
    fn written_text_parses_back() {
        let text = sample().to_file_text().unwrap();
        let parsed = BagMetadata::parse(Path::new("m.yaml"), &text).unwrap();
        assert_eq!(parsed.version, 9);
        assert_eq!(parsed.storage_identifier, "mcap");
        assert_eq!(parsed.duration_ns, 5);
        assert_eq!(parsed.starting_time_ns, 10);
        assert_eq!(parsed.topics[0].name, "/box_world/state");
        assert_eq!(parsed.topics[0].type_description_hash, "RIHS01_00");
        assert_eq!(parsed.relative_file_paths, ["run_0.mcap"]);
        assert_eq!(parsed.ros_distro, "jazzy");
        assert!(!parsed.is_provisional());
        // v9 policies are strings.
        assert!(text.contains("history: keep_last"), "{text}");
        assert!(text.contains("reliability: reliable"), "{text}");
    }

    #[test]
    fn missing_keys_and_bad_versions_are_named() {
        let text = sample().to_file_text().unwrap();
        for key in ["ros_distro", "compression_mode", "type_description_hash"] {
            let cut: String = text
                .lines()
                .filter(|line| !line.trim_start().starts_with(&format!("{key}:")))
                .map(|line| format!("{line}\n"))
                .collect();
            let err = BagMetadata::parse(Path::new("bag/metadata.yaml"), &cut).unwrap_err();
            let message = err.to_string();
            assert!(message.contains("bag/metadata.yaml"), "{message}");
            assert!(message.contains("missing key"), "{message}");
            assert!(message.contains(key), "{message}");
        }
        let err = BagMetadata::parse(
            Path::new("m.yaml"),
            &text.replace("version: 9", "version: 10"),
        )
        .unwrap_err();
        assert!(
            matches!(err, BagError::UnsupportedVersion { version: 10, .. }),
            "{err}"
        );
        let err = BagMetadata::parse(
            Path::new("m.yaml"),
            &text.replace("message_count: 2\n  topics", "message_count: -2\n  topics"),
        )
        .unwrap_err();
        assert!(
            err.to_string()
                .contains("message_count must be a non-negative integer"),
            "{err}"
        );
        let err = BagMetadata::parse(Path::new("m.yaml"), "just text").unwrap_err();
        assert!(
            err.to_string()
                .contains("missing key rosbag2_bagfile_information"),
            "{err}"
        );
        let err = BagMetadata::parse(Path::new("m.yaml"), "a: [").unwrap_err();
        assert!(err.to_string().contains("not YAML"), "{err}");
    }

    #[test]
    fn jazzy_null_custom_data_reads_as_empty() {
        let text = sample()
            .to_file_text()
            .unwrap()
            .replace("custom_data: {}", "custom_data: ~");
        assert!(text.contains("custom_data: ~"));
        let parsed = BagMetadata::parse(Path::new("m.yaml"), &text).unwrap();
        assert!(parsed.custom_data.is_empty());
    }

    #[test]
    fn qos_text_matches_rosbag2_storage_mcap() {
        assert_eq!(qos_profiles_yaml(&[]), "[]");
        let text = qos_profiles_yaml(&[QosProfile::reliable_keep_last(7).transient_local()]);
        assert!(
            text.starts_with("- history: keep_last\n  depth: 7\n"),
            "{text}"
        );
        assert!(text.contains("durability: transient_local"), "{text}");
        assert!(
            text.contains("sec: 9223372036\n    nsec: 854775807"),
            "{text}"
        );
    }
}
