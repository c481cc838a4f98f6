//! Every topic and service name the boxpush nodes use, in one place.
//!
//! Names are ROS 2 names (DDS adds the `rt/` prefix for topics). The QoS each doc comment
//! states is the intent every publisher and subscriber of that topic must agree on; the node
//! crates build the actual QoS objects from it.

/// [`crate::BoxState`], published by box_world after every step (and on reset); read by every
/// agent and the analyst. QoS: reliable, volatile, keep-last with a depth of at least the
/// steps a slow subscriber may lag behind (the lockstep waits for replies, so 10 is ample);
/// every state must arrive, none is worth keeping for late joiners.
pub const STATE_TOPIC: &str = "/box_world/state";

/// [`crate::PushChoice`], published by each agent in reply to a state; read by box_world,
/// which steps the world once it holds one choice per agent for that step. QoS: reliable,
/// volatile, keep-last with a depth of at least the team size (all agents answer the same
/// step at once).
pub const PUSH_CHOICE_TOPIC: &str = "/team/push_choice";

/// [`crate::RotationEvent`], published by box_world once per step; read by the analyst, whose
/// entropy estimate needs every event. QoS: reliable, volatile, keep-last with a deep queue
/// (e.g. 1000) so a busy analyst loses nothing.
pub const ROTATION_TOPIC: &str = "/box_world/rotation";

/// [`crate::EntropyReport`], published by the analyst whenever its analysis is updated; read by
/// tools and the recorder. QoS: reliable, transient-local, keep-last 1, so a subscriber that
/// joins late still gets the latest report.
pub const ENTROPY_REPORT_TOPIC: &str = "/analyst/entropy_report";

/// [`crate::LockstepStatus`], published by box_world after every step in which an agent was
/// absent or a choice was dropped, and at the end of every episode. QoS: reliable, volatile,
/// keep-last 10.
pub const DIAGNOSTICS_TOPIC: &str = "/box_world/diagnostics";

/// [`crate::MarkerArray`], published by box_world for RViz and Foxglove (unless its
/// `publish_markers` parameter is false), in frame [`WORLD_FRAME`], metres, by three
/// writers: the scenery (walls, obstacle, finish line, goal, learning region) once, the
/// moving parts (the box, the agents at their regions) after every state, and the box's
/// trace every 10 steps and at the end of an episode. QoS: reliable, transient-local,
/// keep-last 1 each, so a late joiner gets the scenery and the latest of the others.
pub const MARKERS_TOPIC: &str = "/box_world/markers";

/// [`crate::TFMessage`], published by box_world with the markers: [`WORLD_FRAME`] →
/// [`BOX_FRAME`] after every step. QoS: as ROS 2's tf2 broadcasters (reliable, volatile,
/// keep-last 100).
pub const TF_TOPIC: &str = "/tf";

/// The fixed frame of the markers and of `/tf`'s parent: the field, x along the corridor, y
/// across it, z up, metres: the world's own coordinates, as in [`crate::BoxState`] (the
/// authors' pixels times `metres_per_px`).
pub const WORLD_FRAME: &str = "world";

/// The box's frame: origin at its centre, x along its heading.
pub const BOX_FRAME: &str = "box";

/// [`crate::Image`] (rgb8), published by the analyst at every report (unless its
/// `publish_images` parameter is false): its action maps, one panel per rotation magnitude
/// side by side, as in its `action_map_*.png` files. QoS: reliable, transient-local,
/// keep-last 1.
pub const ACTION_MAP_IMAGE_TOPIC: &str = "/analyst/action_maps";

/// [`crate::Image`] (rgb8), published by the analyst at every report with the action maps:
/// effective entropy against team size, as in its `effective_entropy.png`. QoS: as
/// [`ACTION_MAP_IMAGE_TOPIC`].
pub const ENTROPY_IMAGE_TOPIC: &str = "/analyst/effective_entropy";

/// The namespace of the agent nodes: agent `i` is the node `/team/agent_<i>`.
pub const TEAM_NAMESPACE: &str = "/team";

/// The node name (within [`TEAM_NAMESPACE`]) of agent `id`, e.g. `agent_3`.
pub fn agent_node_name(id: u32) -> String {
    format!("agent_{id}")
}

/// The fully qualified name of agent `id`'s node, which is also the namespace of its own
/// topics, e.g. `/team/agent_3`.
pub fn agent_namespace(id: u32) -> String {
    format!("{TEAM_NAMESPACE}/{}", agent_node_name(id))
}

/// [`crate::AgentDecision`], agent `id`'s debug topic, e.g. `/team/agent_3/decision`:
/// published only while the agent's `publish_decisions` parameter is true. QoS: reliable,
/// volatile, keep-last 100.
pub fn agent_decision_topic(id: u32) -> String {
    format!("{}/decision", agent_namespace(id))
}

/// The [`crate::ResetWorld`] service, served by box_world: start a new episode from a seed.
/// QoS: the ROS 2 services default (reliable, volatile, keep-last 10).
pub const RESET_SERVICE: &str = "/box_world/reset";

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_absolute_ros_names() {
        for name in [
            STATE_TOPIC,
            PUSH_CHOICE_TOPIC,
            ROTATION_TOPIC,
            ENTROPY_REPORT_TOPIC,
            RESET_SERVICE,
            DIAGNOSTICS_TOPIC,
            MARKERS_TOPIC,
            TF_TOPIC,
            ACTION_MAP_IMAGE_TOPIC,
            ENTROPY_IMAGE_TOPIC,
            TEAM_NAMESPACE,
            &agent_namespace(3),
            &agent_decision_topic(12),
        ] {
            assert!(name.starts_with('/'), "{name}");
            assert!(!name.ends_with('/'), "{name}");
            assert!(
                name[1..].split('/').all(|token| !token.is_empty()
                    && !token.starts_with(|c: char| c.is_ascii_digit())
                    && token
                        .chars()
                        .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_')),
                "{name}"
            );
        }
    }
}
