//! The boxpush topics as ros2-client publishers and subscriptions, with the QoS of each
//! topic's intent (see `boxpush_msgs::topics`): every topic is reliable and volatile, with a
//! keep-last depth deep enough that a subscriber a few steps behind loses nothing; the entropy
//! report, the markers and the analyst's images are transient-local, so late joiners get the
//! latest one.

use std::time::Duration;

use boxpush_msgs::{
    RosMessage, ACTION_MAP_IMAGE_TOPIC, ENTROPY_IMAGE_TOPIC, ENTROPY_REPORT_TOPIC, MARKERS_TOPIC,
    PUSH_CHOICE_TOPIC, ROTATION_TOPIC,
};
use ros2_client::ros2::WriteError;
use ros2_client::{
    qos::{Durability, History, Liveliness, Reliability, WhenFull},
    MessageTypeName, Name, Node, Publisher, QosProfile, Subscription,
};
use serde::{de::DeserializeOwned, Serialize};

use crate::NodeError;

/// History depth for `topic`, from its intent: the team's choices arrive together (at
/// most 20 agents in any config, so 64 leaves room), rotation events must all reach the
/// analyst (1000), the latched topics keep only the latest, the rest 100.
pub fn depth(topic: &str) -> usize {
    match topic {
        PUSH_CHOICE_TOPIC => 64,
        ROTATION_TOPIC => 1000,
        _ if latched(topic) => 1,
        _ => 100,
    }
}

/// The topics whose latest sample a late joiner gets (transient-local): the entropy report,
/// the markers and the analyst's images.
pub fn latched(topic: &str) -> bool {
    matches!(
        topic,
        ENTROPY_REPORT_TOPIC | MARKERS_TOPIC | ACTION_MAP_IMAGE_TOPIC | ENTROPY_IMAGE_TOPIC
    )
}

/// The QoS of every boxpush publisher and subscription on `topic`.
pub fn qos(topic: &str) -> QosProfile {
    QosProfile {
        reliability: Reliability::Reliable {
            when_full: WhenFull::DEFAULT,
        },
        durability: if latched(topic) {
            Durability::TransientLocal
        } else {
            Durability::Volatile
        },
        history: History::KeepLast {
            depth: depth(topic),
        },
        deadline: None,
        lifespan: None,
        liveliness: Liveliness::Automatic,
        liveliness_lease: None,
    }
}

fn dds_topic<T: RosMessage>(
    node: &mut Node,
    topic: &str,
) -> Result<ros2_client::dds::rustdds::Topic, NodeError> {
    let name =
        Name::parse(topic).map_err(|err| NodeError::dds(format!("naming topic {topic}"), err))?;
    node.create_topic(
        &name,
        MessageTypeName::new(T::PACKAGE, T::NAME),
        &qos(topic),
    )
    .map_err(|err| NodeError::dds(format!("creating topic {topic}"), err))
}

/// A publisher of `T` on `topic` with the topic's QoS.
pub fn publisher<T: RosMessage + Serialize>(
    node: &mut Node,
    topic: &str,
) -> Result<Publisher<T>, NodeError> {
    let dds = dds_topic::<T>(node, topic)?;
    node.create_publisher::<T>(&dds, Some(qos(topic)))
        .map_err(|err| NodeError::dds(format!("creating the publisher on {topic}"), err))
}

/// A subscription to `T` on `topic` with the topic's QoS.
pub fn subscription<T: RosMessage + DeserializeOwned + 'static>(
    node: &mut Node,
    topic: &str,
) -> Result<Subscription<T>, NodeError> {
    let dds = dds_topic::<T>(node, topic)?;
    node.create_subscription::<T>(&dds, Some(qos(topic)))
        .map_err(|err| NodeError::dds(format!("creating the subscription to {topic}"), err))
}

/// A subscription to `T` on `topic` with the topic's QoS but a reader history of `depth`:
/// for a reader that must lose nothing while its node is busy (the analyst), where the
/// topic's own depth only has to cover a lockstep.
pub fn deep_subscription<T: RosMessage + DeserializeOwned + 'static>(
    node: &mut Node,
    topic: &str,
    depth: usize,
) -> Result<Subscription<T>, NodeError> {
    let dds = dds_topic::<T>(node, topic)?;
    let reader_qos = qos(topic).history(History::KeepLast { depth });
    node.create_subscription::<T>(&dds, Some(reader_qos))
        .map_err(|err| NodeError::dds(format!("creating the subscription to {topic}"), err))
}

/// How long [`publish`] keeps retrying a sample DDS will not take (no reader acknowledging,
/// or a full send window) before giving up on it.
pub const PUBLISH_PATIENCE: Duration = Duration::from_secs(2);

/// Publishes `message` on `publisher` (named `topic` for the error), retrying while DDS
/// reports back-pressure, for at most [`PUBLISH_PATIENCE`]. Returns false when the sample
/// was given up on (reported by the caller as it sees fit), an error for any other failure.
pub async fn publish<T: Serialize>(
    publisher: &Publisher<T>,
    topic: &str,
    message: T,
) -> Result<bool, NodeError> {
    let deadline = tokio::time::Instant::now() + PUBLISH_PATIENCE;
    let mut message = message;
    loop {
        match publisher.publish(message) {
            Ok(()) => return Ok(true),
            Err(WriteError::WouldBlock { data }) => {
                if tokio::time::Instant::now() >= deadline {
                    return Ok(false);
                }
                message = data;
                tokio::time::sleep(Duration::from_millis(1)).await;
            }
            Err(err) => {
                return Err(NodeError::Publish {
                    topic: topic.to_owned(),
                    reason: err.to_string(),
                })
            }
        }
    }
}
