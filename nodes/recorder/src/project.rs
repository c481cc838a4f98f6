//! The project's message types as a closed set: which type names are boxpush's, which topic
//! carries which type, and decoding a payload into the right Rust type.

use boxpush_msgs::{
    from_cdr, BoxState, EntropyReport, EntropyRow, LockstepStatus, MsgError, PushChoice,
    RosMessage, RotationEvent, DIAGNOSTICS_TOPIC, ENTROPY_REPORT_TOPIC, PUSH_CHOICE_TOPIC,
    ROTATION_TOPIC, STATE_TOPIC,
};

use crate::type_hash::type_hash;

/// One of boxpush_msgs' message types.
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
}

impl ProjectType {
    /// Every project message type.
    pub const ALL: [ProjectType; 6] = [
        ProjectType::BoxState,
        ProjectType::PushChoice,
        ProjectType::RotationEvent,
        ProjectType::EntropyRow,
        ProjectType::EntropyReport,
        ProjectType::LockstepStatus,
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
            _ => None,
        }
    }

    /// The project's topics, for messages.
    pub fn project_topics() -> [&'static str; 5] {
        [
            STATE_TOPIC,
            PUSH_CHOICE_TOPIC,
            ROTATION_TOPIC,
            ENTROPY_REPORT_TOPIC,
            DIAGNOSTICS_TOPIC,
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
        for topic in ProjectType::project_topics() {
            assert!(ProjectType::of_topic(topic).is_some());
        }
    }
}
