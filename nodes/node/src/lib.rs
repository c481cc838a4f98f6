//! `boxpush_node`: what every boxpush ROS 2 node shares, so that the world, the agents, the
//! analyst and the recorder join DDS, name their topics, declare their parameters, log and
//! stop the same way.
//!
//! - [`domain`]: the ROS domain id, read the way rcl reads `ROS_DOMAIN_ID` (ros2-client's
//!   `Context::new()` ignores it and always uses 0).
//! - [`RosNode`]: a context on an explicit domain, one node with rosout (under rcl's logger
//!   name) and parameter services, and its spinner, started and torn down in the order
//!   ros2-client needs.
//! - [`param_services`]: a node's parameters over the rcl_interfaces services, served here
//!   so that read-only parameters are described as such and `use_sim_time` is refused.
//! - [`topic`]: publishers and subscriptions of the boxpush messages with the QoS each topic's
//!   intent in `boxpush_msgs::topics` states, and a publish that waits out DDS back-pressure.
//! - [`params`]: a config section as declared ROS 2 parameters (`push.unit_rotation_deg`,
//!   as a ROS 2 parameter file names them), and back, so `ros2 param set` is checked by the
//!   same rules as the config file.
//! - [`signals`]: SIGINT and SIGTERM as a future, for a clean stop.
//!
//! What it must not do: hold any world, learning or analysis logic.

#![deny(missing_docs)]

pub mod domain;
mod error;
mod node;
pub mod param_services;
pub mod params;
pub mod signals;
pub mod topic;

pub use domain::{domain_id_from_env, parse_domain_id, MAX_DOMAIN_ID};
pub use error::NodeError;
pub use node::{logger_name, RosLogger, RosNode};
pub use param_services::NodeParameters;
pub use signals::{ShutdownSignal, ShutdownSignals};

/// Re-exported so node crates name one ros2-client.
pub use ros2_client;

/// The wall clock as a `builtin_interfaces/Time`, for the headers of the visualization
/// messages (boxpush runs no sim time: `use_sim_time: true` is refused).
pub fn stamp_now() -> boxpush_msgs::Time {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    boxpush_msgs::Time::from_nanos(u64::try_from(nanos).unwrap_or(u64::MAX))
}
