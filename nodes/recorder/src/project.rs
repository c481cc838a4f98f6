//! The project's message types as a closed set: which type names are boxpush's (its own
//! boxpush_msgs types, and the standard Jazzy types it publishes for RViz and Foxglove),
//! which topic carries which type, and decoding a payload into the right Rust type.

use boxpush_msgs::{
    from_cdr, BoxState, EntropyReport, EntropyRow, Image, LockstepStatus, MarkerArray, MsgError,
    PushChoice, RosMessage, RotationEvent, TFMessage, ACTION_MAP_IMAGE_TOPIC, DIAGNOSTICS_TOPIC,
    ENTROPY_IMAGE_TOPIC, ENTROPY_REPORT_TOPIC, MARKERS_TOPIC, PUSH_CHOICE_TOPIC, ROTATION_TOPIC,
    STATE_TOPIC, TF_TOPIC,
};

use crate::type_hash::type_hash;

/// One of the message types boxpush publishes: boxpush_msgs' own, and the standard ROS 2
/// types of its visualization topics (markers, `/tf`, the analyst's images).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum ProjectType {
    /// `boxpush_msgs/msg/BoxState`.
    BoxState,
    /// `boxpush_msgs/msg/PushChoice`.
    PushChoice,
    /// `boxpush_msgs/msg/RotationEvent`.
    RotationEvent,
    /// `boxpush_msgs/msg/EntropyRow`.
    EntropyRow,
    /// `boxpush_msgs/msg/EntropyReport`.
    EntropyReport,
    /// `boxpush_msgs/msg/LockstepStatus`.
    LockstepStatus,
    /// `visualization_msgs/msg/MarkerArray` (the world's markers).
    MarkerArray,
    /// `tf2_msgs/msg/TFMessage` (the world's `/tf`).
    TFMessage,
    /// `sensor_msgs/msg/Image` (the analyst's action maps and entropy plot).
    Image,
}

impl ProjectType {
    /// Every project message type.
    pub const ALL: [ProjectType; 9] = [
        ProjectType::BoxState,
        ProjectType::PushChoice,
        ProjectType::RotationEvent,
        ProjectType::EntropyRow,
        ProjectType::EntropyReport,
        ProjectType::LockstepStatus,
        ProjectType::MarkerArray,
        ProjectType::TFMessage,
        ProjectType::Image,
    ];

    /// The type with this ROS 2 name (`boxpush_msgs/msg/BoxState`), if it is one of ours.
    pub fn from_type_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|t| t.type_name() == name)
    }

    /// The ROS 2 type name.
    pub fn type_name(self) -> String {
        match self {
            ProjectType::BoxState => BoxState::ros_type_name(),
            ProjectType::PushChoice => PushChoice::ros_type_name(),
            ProjectType::RotationEvent => RotationEvent::ros_type_name(),
            ProjectType::EntropyRow => EntropyRow::ros_type_name(),
            ProjectType::EntropyReport => EntropyReport::ros_type_name(),
            ProjectType::LockstepStatus => LockstepStatus::ros_type_name(),
            ProjectType::MarkerArray => MarkerArray::ros_type_name(),
            ProjectType::TFMessage => TFMessage::ros_type_name(),
            ProjectType::Image => Image::ros_type_name(),
        }
    }

    /// This build's RIHS01 hash of the type.
    pub fn type_hash(self) -> String {
        match self {
            ProjectType::BoxState => type_hash::<BoxState>(),
            ProjectType::PushChoice => type_hash::<PushChoice>(),
            ProjectType::RotationEvent => type_hash::<RotationEvent>(),
            ProjectType::EntropyRow => type_hash::<EntropyRow>(),
            ProjectType::EntropyReport => type_hash::<EntropyReport>(),
            ProjectType::LockstepStatus => type_hash::<LockstepStatus>(),
            ProjectType::MarkerArray => type_hash::<MarkerArray>(),
            ProjectType::TFMessage => type_hash::<TFMessage>(),
            ProjectType::Image => type_hash::<Image>(),
        }
    }

    /// The type boxpush publishes on `topic`, if `topic` is one of the project's topics.
    pub fn of_topic(topic: &str) -> Option<Self> {
        match topic {
            STATE_TOPIC => Some(ProjectType::BoxState),
            PUSH_CHOICE_TOPIC => Some(ProjectType::PushChoice),
            ROTATION_TOPIC => Some(ProjectType::RotationEvent),
            ENTROPY_REPORT_TOPIC => Some(ProjectType::EntropyReport),
            DIAGNOSTICS_TOPIC => Some(ProjectType::LockstepStatus),
            MARKERS_TOPIC => Some(ProjectType::MarkerArray),
            TF_TOPIC => Some(ProjectType::TFMessage),
            ACTION_MAP_IMAGE_TOPIC | ENTROPY_IMAGE_TOPIC => Some(ProjectType::Image),
            _ => None,
        }
    }

    /// The project's topics, for messages.
    pub fn project_topics() -> [&'static str; 9] {
        [
            STATE_TOPIC,
            PUSH_CHOICE_TOPIC,
            ROTATION_TOPIC,
            ENTROPY_REPORT_TOPIC,
            DIAGNOSTICS_TOPIC,
            MARKERS_TOPIC,
            TF_TOPIC,
            ACTION_MAP_IMAGE_TOPIC,
            ENTROPY_IMAGE_TOPIC,
        ]
    }

    /// Decodes a CDR payload (with its encapsulation header) as this type.
    pub fn decode(self, cdr: &[u8]) -> Result<BoxpushMessage, MsgError> {
        Ok(match self {
            ProjectType::BoxState => BoxpushMessage::BoxState(from_cdr(cdr)?),
            ProjectType::PushChoice => BoxpushMessage::PushChoice(from_cdr(cdr)?),
            ProjectType::RotationEvent => BoxpushMessage::RotationEvent(from_cdr(cdr)?),
            ProjectType::EntropyRow => BoxpushMessage::EntropyRow(from_cdr(cdr)?),
            ProjectType::EntropyReport => BoxpushMessage::EntropyReport(from_cdr(cdr)?),
            ProjectType::LockstepStatus => BoxpushMessage::LockstepStatus(from_cdr(cdr)?),
            ProjectType::MarkerArray => BoxpushMessage::MarkerArray(from_cdr(cdr)?),
            ProjectType::TFMessage => BoxpushMessage::TFMessage(from_cdr(cdr)?),
            ProjectType::Image => BoxpushMessage::Image(from_cdr(cdr)?),
        })
    }
}

/// A decoded message of one of the project's types.
#[derive(Debug, Clone, PartialEq)]
pub enum BoxpushMessage {
    /// A world state.
    BoxState(BoxState),
    /// An agent's push choice.
    PushChoice(PushChoice),
    /// A team rotation.
    RotationEvent(RotationEvent),
    /// One row of entropies.
    EntropyRow(EntropyRow),
    /// The analyst's report.
    EntropyReport(EntropyReport),
    /// box_world's lockstep diagnostics.
    LockstepStatus(LockstepStatus),
    /// box_world's markers (scenery or moving parts).
    MarkerArray(MarkerArray),
    /// box_world's transform of the box frame.
    TFMessage(TFMessage),
    /// One of the analyst's images.
    Image(Image),
}

impl BoxpushMessage {
    /// Which type the message is.
    pub fn project_type(&self) -> ProjectType {
        match self {
            BoxpushMessage::BoxState(_) => ProjectType::BoxState,
            BoxpushMessage::PushChoice(_) => ProjectType::PushChoice,
            BoxpushMessage::RotationEvent(_) => ProjectType::RotationEvent,
            BoxpushMessage::EntropyRow(_) => ProjectType::EntropyRow,
            BoxpushMessage::EntropyReport(_) => ProjectType::EntropyReport,
            BoxpushMessage::LockstepStatus(_) => ProjectType::LockstepStatus,
            BoxpushMessage::MarkerArray(_) => ProjectType::MarkerArray,
            BoxpushMessage::TFMessage(_) => ProjectType::TFMessage,
            BoxpushMessage::Image(_) => ProjectType::Image,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_topics_map_to_types() {
        for t in ProjectType::ALL {
            assert_eq!(ProjectType::from_type_name(&t.type_name()), Some(t));
        }
        assert_eq!(ProjectType::from_type_name("std_msgs/msg/String"), None);
        assert_eq!(
            ProjectType::of_topic(STATE_TOPIC),
            Some(ProjectType::BoxState)
        );
        assert_eq!(ProjectType::of_topic("/chatter"), None);
        assert_eq!(
            ProjectType::of_topic(MARKERS_TOPIC),
            Some(ProjectType::MarkerArray)
        );
        assert_eq!(
            ProjectType::of_topic(TF_TOPIC),
            Some(ProjectType::TFMessage)
        );
        for topic in [ACTION_MAP_IMAGE_TOPIC, ENTROPY_IMAGE_TOPIC] {
            assert_eq!(ProjectType::of_topic(topic), Some(ProjectType::Image));
        }
        assert_eq!(
            ProjectType::from_type_name("visualization_msgs/msg/MarkerArray"),
            Some(ProjectType::MarkerArray)
        );
        // A nested standard type is not a topic's type.
        assert_eq!(
            ProjectType::from_type_name("visualization_msgs/msg/Marker"),
            None
        );
        for topic in ProjectType::project_topics() {
            assert!(ProjectType::of_topic(topic).is_some());
        }
    }
}
