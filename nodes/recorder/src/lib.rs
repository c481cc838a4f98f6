//! `boxpush_recorder`: writing, reading and recovering rosbag2 bags of boxpush's messages, in
//! the format ROS 2 Jazzy's `ros2 bag` writes (a bag directory with metadata.yaml version 9
//! and an MCAP file), so that recorded runs open in `ros2 bag`, Foxglove and Python rosbags
//! as well as in boxpush's own offline analysis.
//!
//! - [`BagWriter`] writes a bag directory, crash-aware: a provisional metadata.yaml marks a
//!   recording in progress, [`BagWriter::flush`] bounds what a crash loses, and
//!   [`BagWriter::finish`] writes the summary and the final metadata.yaml atomically.
//! - [`BagReader`] opens a bag directory (MCAP or sqlite3 storage, e.g. bags written by
//!   Python rosbags), a bare `.mcap` or `.db3` file, checks that it holds boxpush's topics
//!   and types ([`ProjectType`]), and iterates messages in log-time order, decoded into
//!   `boxpush_msgs` types ([`BoxpushMessage`]).
//! - [`recover()`] rewrites the readable part of a bag whose writer was killed and reports what
//!   was lost.
//! - [`node`] is the recorder node itself (`boxpush record`, `boxpush launch --record`): it
//!   subscribes to every boxpush topic and writes what arrives through [`BagWriter`],
//!   flushing every second and finishing the bag on SIGINT or SIGTERM. The topics
//!   (`node::recorded_topics`): `/box_world/state`, `/team/push_choice`,
//!   `/box_world/rotation`, `/analyst/entropy_report` and `/box_world/diagnostics`
//!   (boxpush_msgs types), then the visualization topics in standard ROS 2 Jazzy types:
//!   `/box_world/markers` (`visualization_msgs/msg/MarkerArray`, from the world's two
//!   writers), `/tf` (`tf2_msgs/msg/TFMessage`), `/analyst/action_maps` and
//!   `/analyst/effective_entropy` (`sensor_msgs/msg/Image`). Each topic's MCAP schema is its
//!   type's full `ros2msg` text with every nested type (as rosbag2 writes it), so Foxglove,
//!   rosbags and `ros2 bag` decode the bag without the packages installed; its RIHS01 hash
//!   is Jazzy's (tests: `tests/jazzy_msgs.rs`, `tests/visualization.rs`).
//!
//! The `node` module, built only with the `ros` feature, is the only part of the crate
//! that talks to DDS (bags are read and written without it), and it only
//! subscribes: nothing here ever publishes. The rest only moves bytes between files and
//! message values. The crate never interprets what it reads (the analyst does the
//! analysis; offline analysis passes over the visualization topics), and never panics on any
//! input file: damage of any kind is a [`BagError`] naming the file and, where it can, the
//! byte offset or topic.

#![deny(missing_docs)]

mod error;
mod mcap_format;
mod metadata;
#[cfg(feature = "ros")]
pub mod node;
mod project;
mod reader;
mod recover;
mod sqlite;
#[cfg(test)]
mod tests;
mod type_hash;
mod writer;

pub use error::{BagError, Result};
pub use metadata::{
    BagMetadata, MetadataTopic, QosDuration, QosProfile, INFINITE_DURATION, METADATA_FILE,
    METADATA_VERSION, RECORDING_MARKER_KEY, RECORDING_MARKER_VALUE, ROS_DISTRO,
};
pub use project::{BoxpushMessage, ProjectType};
pub use reader::{
    BagInfo, BagMessage, BagReader, Decoded, Messages, ReadOptions, SkippedTopic, StorageKind,
    TopicInfo,
};
pub use recover::{
    default_recovery_dir, recover, DamagedChunk, FileRecovery, LostMessages, RecoveryReport,
    TornTail, RECOVERED_FROM_KEY,
};
pub use type_hash::{rihs01_from_ros2msg_schema, type_hash};
pub use writer::{BagSummary, BagWriter, ChunkCompression, TopicSummary, WriterOptions};
