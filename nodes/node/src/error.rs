//! The one error type of node set-up.

/// Why a node could not join DDS, create an entity or install its signal handlers.
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    /// `ROS_DOMAIN_ID` (or a given id) is not a domain id.
    #[error("ROS_DOMAIN_ID={value:?} is not a ROS domain id: {reason}")]
    InvalidDomainId {
        /// The value found.
        value: String,
        /// Why it is refused.
        reason: String,
    },
    /// DDS or ros2-client refused to create something.
    #[error("DDS: {action}: {source}")]
    Dds {
        /// What was being done, e.g. "creating the subscription to /box_world/state".
        action: String,
        /// ros2-client's error.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// Publishing failed for another reason than back-pressure.
    #[error("publishing on {topic}: {reason}")]
    Publish {
        /// The topic.
        topic: String,
        /// ros2-client's message.
        reason: String,
    },
    /// The SIGINT or SIGTERM handler could not be installed.
    #[error("installing the SIGINT and SIGTERM handlers: {0}")]
    Signals(#[source] std::io::Error),
}

impl NodeError {
    /// A [`NodeError::Dds`] for `action`.
    pub fn dds(
        action: impl Into<String>,
        source: impl std::error::Error + Send + Sync + 'static,
    ) -> Self {
        NodeError::Dds {
            action: action.into(),
            source: Box::new(source),
        }
    }

    /// True when the caller's input is at fault (a bad domain id) rather than the system.
    pub fn is_bad_input(&self) -> bool {
        matches!(self, NodeError::InvalidDomainId { .. })
    }
}
