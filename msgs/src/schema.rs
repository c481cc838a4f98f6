//! Type names and ros2msg schema texts.

use serde::de::DeserializeOwned;
use serde::Serialize;

/// The ROS 2 package that defines every interface in this crate.
pub const PACKAGE_NAME: &str = "boxpush_msgs";

/// The line rosbag2 puts before each dependency in a `ros2msg` schema: exactly 80 `=`.
pub const SCHEMA_DELIMITER: &str =
    "================================================================================";

/// A message type that another type's schema text must carry along (a nested field's type).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SchemaDependency {
    /// The name rosbag2 writes after `MSG: `: the type as the field spells it, qualified with
    /// the package, e.g. `boxpush_msgs/EntropyRow`.
    pub name: &'static str,
    /// That type's .msg text.
    pub definition: &'static str,
}

/// A ROS 2 message type: a serde struct whose fields follow its .msg file in order, so that
/// serialising it as CDR gives the bytes a ROS 2 node sends.
pub trait RosMessage: Serialize + DeserializeOwned {
    /// The ROS 2 package that defines the type.
    const PACKAGE: &'static str = PACKAGE_NAME;
    /// The interface kind in the type's full name: `msg`, or `srv` for a service's
    /// request and response.
    const INTERFACE: &'static str = "msg";
    /// The type's name, e.g. `BoxState` or `ResetWorld_Request`.
    const NAME: &'static str;

    /// The type's own definition text: the .msg file (or the request or response part of the
    /// .srv file), comments included, exactly as in the interface file.
    fn definition() -> &'static str;

    /// Every message type this one nests, transitively, in the order rosbag2 lists them
    /// (depth first, each level sorted by name, each type once). Empty for flat types.
    fn dependencies() -> &'static [SchemaDependency] {
        &[]
    }

    /// The complete `ros2msg` schema text as rosbag2's MCAP writer stores it in the schema
    /// record named [`RosMessage::ros_type_name`]: the definition, then for each dependency a
    /// newline, a line of exactly 80 `=`, a line `MSG: <pkg>/<Type>` and that type's text.
    fn schema_text() -> String {
        let mut text = String::from(Self::definition());
        for dependency in Self::dependencies() {
            text.push('\n');
            text.push_str(SCHEMA_DELIMITER);
            text.push('\n');
            text.push_str("MSG: ");
            text.push_str(dependency.name);
            text.push('\n');
            text.push_str(dependency.definition);
        }
        text
    }

    /// The ROS 2 type name, e.g. `boxpush_msgs/msg/BoxState` (MCAP schema name, bag metadata).
    fn ros_type_name() -> String {
        format!("{}/{}/{}", Self::PACKAGE, Self::INTERFACE, Self::NAME)
    }

    /// The DDS type name ROS 2 registers, e.g. `boxpush_msgs::msg::dds_::BoxState_`.
    fn dds_type_name() -> String {
        format!(
            "{}::{}::dds_::{}_",
            Self::PACKAGE,
            Self::INTERFACE,
            Self::NAME
        )
    }
}

/// A ROS 2 service type: its request and response messages and its .srv text.
pub trait RosService {
    /// The ROS 2 package that defines the service.
    const PACKAGE: &'static str = PACKAGE_NAME;
    /// The service's name, e.g. `ResetWorld`.
    const NAME: &'static str;
    /// The request message (`<Name>_Request`).
    type Request: RosMessage;
    /// The response message (`<Name>_Response`).
    type Response: RosMessage;

    /// The whole .srv text, request and response parts and the `---` line between them.
    fn definition() -> &'static str;

    /// The ROS 2 service type name, e.g. `boxpush_msgs/srv/ResetWorld`.
    fn ros_type_name() -> String {
        format!("{}/srv/{}", Self::PACKAGE, Self::NAME)
    }
}

/// Splits a .srv text at its `---` line into the request and response texts (each keeps its
/// lines' newlines; the `---` line belongs to neither). A text without a `---` line is all
/// request.
pub(crate) fn split_srv(text: &'static str) -> (&'static str, &'static str) {
    let mut offset = 0;
    for line in text.split_inclusive('\n') {
        if line.trim_end() == "---" {
            return (&text[..offset], &text[offset + line.len()..]);
        }
        offset += line.len();
    }
    (text, "")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn delimiter_is_80_equals_signs() {
        assert_eq!(SCHEMA_DELIMITER.len(), 80);
        assert!(SCHEMA_DELIMITER.chars().all(|c| c == '='));
    }

    #[test]
    fn split_srv_separates_request_and_response() {
        let (request, response) = split_srv("# c\nuint64 seed\n---\nbool ok\n");
        assert_eq!(request, "# c\nuint64 seed\n");
        assert_eq!(response, "bool ok\n");
        assert_eq!(split_srv("uint8 a\n--- \n"), ("uint8 a\n", ""));
        assert_eq!(split_srv("uint8 a\n"), ("uint8 a\n", ""));
        // A comment that merely contains dashes is not the separator.
        assert_eq!(split_srv("# ---x\n---\n"), ("# ---x\n", ""));
    }
}
