//! `boxpush_msgs`: the messages the boxpush nodes exchange (Ji & Jin 2024 box-pushing study),
//! as plain serde types that match the ROS 2 interface files in `msg/` and `srv/` field for
//! field, with their names, ros2msg schema texts (as rosbag2 stores them in MCAP) and their CDR
//! encoding, plus every topic and service name the nodes use. The interface files are embedded
//! with `include_str!`, so the Rust side and the files a colcon workspace builds cannot drift.
//!
//! This crate must stay a leaf: it must not talk to DDS or ROS 2, read or write files, spawn
//! threads or pull in heavy dependencies (no ros2-client, no tch), and its decoding must never
//! panic on any input bytes. Node crates own transport, QoS objects and recording.
//!
//! ```
//! use boxpush_msgs::{from_cdr, to_cdr, PushChoice, RosMessage};
//!
//! let choice = PushChoice { agent_id: 2, episode: 7, step: 3, region: PushChoice::REGION_6 };
//! let bytes = to_cdr(&choice).unwrap();
//! assert_eq!(&bytes[..4], &[0x00, 0x01, 0x00, 0x00]); // CDR little-endian header
//! assert_eq!(from_cdr::<PushChoice>(&bytes).unwrap(), choice);
//! assert_eq!(PushChoice::ros_type_name(), "boxpush_msgs/msg/PushChoice");
//! assert_eq!(PushChoice::dds_type_name(), "boxpush_msgs::msg::dds_::PushChoice_");
//! ```
#![deny(missing_docs)]

mod cdr;
mod messages;
mod ros_std;
mod schema;
mod topics;

pub use cdr::{from_cdr, to_cdr, MsgError, CDR_BE_HEADER, CDR_LE_HEADER};
pub use messages::{
    AgentDecision, BoxState, EntropyReport, EntropyRow, LockstepStatus, PushChoice, ResetWorld,
    ResetWorldRequest, ResetWorldResponse, RotationEvent, STATE_LEN,
};
pub use ros_std::{
    ColorRGBA, CompressedImage, Duration, Header, Image, Marker, MarkerArray, MeshFile, Point,
    Pose, Quaternion, TFMessage, Time, Transform, TransformStamped, UVCoordinate, Vector3,
};
pub use schema::{RosMessage, RosService, SchemaDependency, PACKAGE_NAME, SCHEMA_DELIMITER};
pub use topics::{
    agent_decision_topic, agent_namespace, agent_node_name, ACTION_MAP_IMAGE_TOPIC, BOX_FRAME,
    DIAGNOSTICS_TOPIC, ENTROPY_IMAGE_TOPIC, ENTROPY_REPORT_TOPIC, MARKERS_TOPIC, PUSH_CHOICE_TOPIC,
    RESET_SERVICE, ROTATION_TOPIC, STATE_TOPIC, TEAM_NAMESPACE, TF_TOPIC, WORLD_FRAME,
};
