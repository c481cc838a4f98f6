//! One ROS 2 node in its own DDS participant, with its spinner running.

use std::time::Duration;

use ros2_client::rosout::NodeLoggingHandle;
use ros2_client::{Context, ContextOptions, Node, NodeName, NodeOptions};

use crate::param_services::{self, NodeParameters, ParameterServices};
use crate::NodeError;

/// How long [`RosNode::shutdown`] waits for the spinner to end before abandoning it.
const SPINNER_STOP_TIMEOUT: Duration = Duration::from_secs(2);

/// A node on an explicit domain, with rosout on, its spinner running on the current tokio
/// runtime (rosout and graph queries such as publisher counts only work while it runs, so
/// it starts right after the node, as ros2-client's maintainers advise), and its parameter
/// services served by boxpush ([`crate::param_services`]: ros2-client's cannot describe a
/// parameter as read-only).
///
/// Drop or [`RosNode::shutdown`] it before the process exits, so DDS announces the
/// departure to the peers instead of letting their leases run out.
pub struct RosNode {
    // Field order is drop order: the node (and its entities) before the participant.
    node: Node,
    spinner: Option<tokio::task::JoinHandle<ros2_client::CreateResult<()>>>,
    parameter_services: Option<tokio::task::JoinHandle<()>>,
    context: Context,
    logger_name: String,
}

/// The logger name rcl gives a node's `/rosout` messages: the namespace without its leading
/// `/`, with `.` for each `/`, then the node's name: `/team` and `agent_0` give
/// `team.agent_0`, `/` and `box_world` give `box_world`. ros2-client 0.12.1's `rosout!`
/// sends the bare node name, which tools that filter by logger (rqt_console, `ros2 run
/// --log-level team.agent_0:=debug`) would not match.
pub fn logger_name(namespace: &str, name: &str) -> String {
    let mut logger: String = namespace
        .trim_matches('/')
        .split('/')
        .filter(|part| !part.is_empty())
        .flat_map(|part| [part, "."])
        .collect();
    logger.push_str(name);
    logger
}

/// Logs to `/rosout` under the node's rcl logger name ([`logger_name`]); use it with
/// [`ros_log!`](crate::ros_log). It can be sent across threads.
pub struct RosLogger {
    handle: NodeLoggingHandle,
    name: String,
}

impl RosLogger {
    /// The rosout writer.
    pub fn handle(&self) -> &NodeLoggingHandle {
        &self.handle
    }

    /// The logger name the messages carry.
    pub fn name(&self) -> &str {
        &self.name
    }
}

impl RosNode {
    /// Joins `domain_id` and creates the node `namespace/name` with `parameters` served over
    /// the rcl_interfaces services, and rosout on. Must be called inside a tokio runtime.
    pub fn start(
        domain_id: u16,
        namespace: &str,
        name: &str,
        parameters: NodeParameters,
    ) -> Result<Self, NodeError> {
        let context = Context::with_options(ContextOptions::new().domain_id(domain_id))
            .map_err(|err| NodeError::dds(format!("joining DDS domain {domain_id}"), err))?;
        let full_name = format!("{}/{name}", namespace.trim_end_matches('/'));
        let node_name = NodeName::new(namespace, name)
            .map_err(|err| NodeError::dds(format!("naming the node {full_name}"), err))?;
        let mut node = context
            .new_node(
                node_name,
                NodeOptions::new()
                    .enable_rosout(true)
                    .start_parameter_services(false),
            )
            .map_err(|err| NodeError::dds(format!("creating the node {full_name}"), err))?;
        let spinner = node
            .spinner()
            .map_err(|err| NodeError::dds("creating the node's spinner", err))?;
        let spinner = tokio::spawn(spinner.spin());
        let services = ParameterServices::create(
            &mut node,
            &context.get_parameter_events_topic(),
            parameters,
        )?;
        let parameter_services = tokio::spawn(param_services::serve(services));
        Ok(Self {
            node,
            spinner: Some(spinner),
            parameter_services: Some(parameter_services),
            context,
            logger_name: logger_name(namespace, name),
        })
    }

    /// A handle that logs to `/rosout` as rcl would name this node's logger.
    pub fn logger(&self) -> RosLogger {
        RosLogger {
            handle: self.node.logging_handle(),
            name: self.logger_name.clone(),
        }
    }

    /// The ros2-client node.
    pub fn node(&self) -> &Node {
        &self.node
    }

    /// The ros2-client node, for creating topics and entities.
    pub fn node_mut(&mut self) -> &mut Node {
        &mut self.node
    }

    /// The DDS domain joined.
    pub fn domain_id(&self) -> u16 {
        self.context.domain_id()
    }

    /// The node's fully qualified name, e.g. `/team/agent_3`.
    pub fn fully_qualified_name(&self) -> String {
        self.node.fully_qualified_name()
    }

    /// Stops the spinner (waiting at most 2 s), then leaves the domain.
    pub async fn shutdown(self) {
        let RosNode {
            node,
            spinner,
            parameter_services,
            context,
            logger_name: _,
        } = self;
        // The services' endpoints belong to the node: gone before it is.
        if let Some(services) = parameter_services {
            services.abort();
            let _ = services.await;
        }
        // Dropping the node is what stops its spinner (a second, explicit stop would find
        // the spinner gone and log an error).
        drop(node);
        if let Some(spinner) = spinner {
            let abort = spinner.abort_handle();
            match tokio::time::timeout(SPINNER_STOP_TIMEOUT, spinner).await {
                Ok(Ok(Ok(()))) => {}
                Ok(Ok(Err(err))) => tracing::warn!("the node's spinner failed: {err}"),
                Ok(Err(err)) => tracing::warn!("the node's spinner task failed: {err}"),
                Err(_) => {
                    tracing::warn!(
                        "the node's spinner did not stop within {SPINNER_STOP_TIMEOUT:?}; \
                         abandoning it"
                    );
                    abort.abort();
                }
            }
        }
        drop(context);
    }
}

/// Logs to rosout (and, through ros2-client, to this process's tracing output) under rcl's
/// logger name for the node; `$log` is a [`RosLogger`] from [`RosNode::logger`].
#[macro_export]
macro_rules! ros_log {
    ($log:expr, $level:ident, $($arg:tt)+) => {
        $crate::ros2_client::rosout::RosoutRaw::rosout_raw(
            $log.handle(),
            $crate::ros2_client::builtin_interfaces::Time::now(),
            $crate::ros2_client::ros2::LogLevel::$level,
            $log.name(),
            &::std::format!($($arg)+),
            ::std::file!(),
            "<unknown_func>",
            ::std::line!(),
        )
    };
}

#[cfg(test)]
mod tests {
    use super::logger_name;

    #[test]
    fn logger_names_are_rcls() {
        assert_eq!(logger_name("/team", "agent_0"), "team.agent_0");
        assert_eq!(logger_name("/", "box_world"), "box_world");
        assert_eq!(logger_name("/boxpush", "recorder"), "boxpush.recorder");
        assert_eq!(logger_name("/a/b/", "c"), "a.b.c");
        assert_eq!(logger_name("", "analyst"), "analyst");
    }
}
