//! One ROS 2 node in its own DDS participant, with its spinner running.

use std::time::Duration;

use ros2_client::{Context, ContextOptions, Node, NodeName, NodeOptions};

use crate::NodeError;

/// How long [`RosNode::shutdown`] waits for the spinner to end before abandoning it.
const SPINNER_STOP_TIMEOUT: Duration = Duration::from_secs(2);

/// A node on an explicit domain, with rosout and parameter services on, and its spinner
/// running on the current tokio runtime (parameter services, rosout and graph queries such
/// as publisher counts only work while it runs, so it starts right after the node, as
/// ros2-client's maintainers advise).
///
/// Drop or [`RosNode::shutdown`] it before the process exits, so DDS announces the
/// departure to the peers instead of letting their leases run out.
pub struct RosNode {
    // Field order is drop order: the node (and its entities) before the participant.
    node: Node,
    spinner: Option<tokio::task::JoinHandle<ros2_client::CreateResult<()>>>,
    context: Context,
}

impl RosNode {
    /// Joins `domain_id` and creates the node `namespace/name` with `options` (rosout and
    /// parameter services are switched on here). Must be called inside a tokio runtime.
    pub fn start(
        domain_id: u16,
        namespace: &str,
        name: &str,
        options: NodeOptions,
    ) -> Result<Self, NodeError> {
        let context = Context::with_options(ContextOptions::new().domain_id(domain_id))
            .map_err(|err| NodeError::dds(format!("joining DDS domain {domain_id}"), err))?;
        let full_name = format!("{}/{name}", namespace.trim_end_matches('/'));
        let node_name = NodeName::new(namespace, name)
            .map_err(|err| NodeError::dds(format!("naming the node {full_name}"), err))?;
        let mut node = context
            .new_node(
                node_name,
                options.enable_rosout(true).start_parameter_services(true),
            )
            .map_err(|err| NodeError::dds(format!("creating the node {full_name}"), err))?;
        let spinner = node
            .spinner()
            .map_err(|err| NodeError::dds("creating the node's spinner", err))?;
        let spinner = tokio::spawn(spinner.spin());
        Ok(Self {
            node,
            spinner: Some(spinner),
            context,
        })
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
            context,
        } = self;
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

/// Logs to rosout (and, through ros2-client, to this process's tracing output); `$log` is
/// the node's `logging_handle()`.
#[macro_export]
macro_rules! ros_log {
    ($node:expr, $level:ident, $($arg:tt)+) => {
        $crate::ros2_client::rosout!(
            $node,
            $crate::ros2_client::ros2::LogLevel::$level,
            $($arg)+
        )
    };
}
