//! A node's parameters, served by boxpush itself over the six rcl_interfaces services
//! (`list_parameters`, `get_parameters`, `get_parameter_types`, `describe_parameters`,
//! `set_parameters`, `set_parameters_atomically`), with `/parameter_events` on every change.
//!
//! Why not ros2-client's own servers: ros2-client 0.12.1 describes every parameter as
//! `read_only: false` (`ParameterDescriptor::from_value` in its src/parameters.rs) and has
//! no way to say otherwise, so `ros2 param describe` told users a parameter could be set
//! that every set refuses. Here a node names its read-only parameters, and describe says
//! so; a set of one is refused before the node's own validator sees it. The rules
//! otherwise stay ros2-client's: only declared parameters, no change of type, the node's
//! validator, then its set action, and `use_sim_time` on every node, which boxpush refuses
//! to turn on (see [`SIM_TIME_REFUSAL`]).

use std::collections::{BTreeMap, BTreeSet};
use std::sync::{Arc, Mutex};

use futures::StreamExt;
use ros2_client::parameters::raw;
use ros2_client::rcl_interfaces::{
    DescribeParametersRequest, DescribeParametersResponse, GetParameterTypesRequest,
    GetParameterTypesResponse, GetParametersRequest, GetParametersResponse, ListParametersRequest,
    ListParametersResponse, ListParametersResult, SetParametersAtomicallyResponse,
    SetParametersRequest, SetParametersResponse,
};
use ros2_client::{
    qos::History, Name, Node, ParameterValue, Publisher, QosProfile, Server, ServiceMapping,
    ServiceTypeName,
};

use crate::NodeError;

/// A node's check or action on a parameter set: `Err` says why it is refused.
pub type ParameterFunc = dyn Fn(&str, &ParameterValue) -> Result<(), String> + Send + Sync;

/// The parameter every ROS 2 node has.
pub const USE_SIM_TIME: &str = "use_sim_time";

/// Why `use_sim_time: true` is refused on every boxpush node.
pub const SIM_TIME_REFUSAL: &str = "use_sim_time cannot be turned on: boxpush runs on the \
     system clock only, because ros2-client 0.12.1 reads /clock as builtin_interfaces/msg/Time \
     while ROS 2 publishes rosgraph_msgs/msg/Clock there, so simulated time never arrives \
     (docs/jazzy.md)";

/// What a node declares: its parameters with their initial values, which of them are
/// read-only, and its own validator and set action (as ros2-client's `NodeOptions` take
/// them). The validator and set action are not run on the declared values.
#[derive(Default)]
pub struct NodeParameters {
    declared: Vec<(String, ParameterValue)>,
    read_only: BTreeSet<String>,
    validator: Option<Box<ParameterFunc>>,
    set_action: Option<Box<ParameterFunc>>,
}

impl NodeParameters {
    /// No parameters but `use_sim_time`.
    pub fn new() -> Self {
        Self::default()
    }

    /// Declares `name` with its initial `value` (a second declaration replaces the first).
    pub fn declare_parameter(mut self, name: &str, value: ParameterValue) -> Self {
        self.declared.retain(|(n, _)| n != name);
        self.declared.push((name.to_owned(), value));
        self
    }

    /// Marks `names` read-only: described so, and every set of them refused.
    pub fn read_only(mut self, names: &[&str]) -> Self {
        self.read_only.extend(names.iter().map(|n| (*n).to_owned()));
        self
    }

    /// The node's check of a new value; `Err` refuses the set with that reason.
    pub fn parameter_validator(mut self, validator: Box<ParameterFunc>) -> Self {
        self.validator = Some(validator);
        self
    }

    /// What the node does with a value its validator accepted; `Err` refuses it.
    pub fn parameter_set_action(mut self, action: Box<ParameterFunc>) -> Self {
        self.set_action = Some(action);
        self
    }
}

/// The parameters and their rules, shared by the service task.
struct Store {
    node: String,
    values: Mutex<BTreeMap<String, ParameterValue>>,
    read_only: BTreeSet<String>,
    validator: Option<Box<ParameterFunc>>,
    set_action: Option<Box<ParameterFunc>>,
}

fn type_code(value: &ParameterValue) -> u8 {
    ParameterValue::to_parameter_type_raw(value)
}

impl Store {
    fn new(node: String, parameters: NodeParameters) -> Self {
        let mut values: BTreeMap<String, ParameterValue> =
            parameters.declared.into_iter().collect();
        values
            .entry(USE_SIM_TIME.to_owned())
            .or_insert(ParameterValue::Boolean(false));
        Self {
            node,
            values: Mutex::new(values),
            read_only: parameters.read_only,
            validator: parameters.validator,
            set_action: parameters.set_action,
        }
    }

    fn values(&self) -> std::sync::MutexGuard<'_, BTreeMap<String, ParameterValue>> {
        // A panic in a node's callback must not take the parameters down with it.
        self.values.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn get(&self, name: &str) -> Option<ParameterValue> {
        self.values().get(name).cloned()
    }

    /// Every rule but the set action.
    fn check(&self, name: &str, value: &ParameterValue) -> Result<(), String> {
        let Some(old) = self.get(name) else {
            return Err(format!("{name} is not a parameter of {}", self.node));
        };
        if self.read_only.contains(name) {
            return Err(format!(
                "{name} is read-only: restart {} to change it",
                self.node
            ));
        }
        if type_code(&old) != type_code(value) {
            return Err(format!(
                "{name} cannot change its type (it is {old:?}, not {value:?})"
            ));
        }
        if name == USE_SIM_TIME {
            return match value {
                ParameterValue::Boolean(false) => Ok(()),
                _ => Err(SIM_TIME_REFUSAL.to_owned()),
            };
        }
        match &self.validator {
            Some(validator) => validator(name, value),
            None => Ok(()),
        }
    }

    fn apply(&self, name: &str, value: ParameterValue) -> Result<(), String> {
        if name != USE_SIM_TIME {
            if let Some(action) = &self.set_action {
                action(name, &value)?;
            }
        }
        self.values().insert(name.to_owned(), value);
        Ok(())
    }

    fn set(&self, name: &str, value: ParameterValue) -> Result<(), String> {
        self.check(name, &value)?;
        self.apply(name, value)
    }

    /// All or nothing, as far as checks go: every value is checked before any is applied.
    fn set_atomically(&self, parameters: &[(String, ParameterValue)]) -> Result<(), String> {
        for (name, value) in parameters {
            self.check(name, value)?;
        }
        for (name, value) in parameters {
            self.apply(name, value.clone())?;
        }
        Ok(())
    }

    /// ListParameters with rclcpp's semantics: with no prefixes, the names with fewer than
    /// `depth` dots (0: all); else the names equal to a prefix or under `prefix.` within
    /// `depth` more levels; `prefixes` are the listed names' namespaces.
    fn list(&self, prefixes: &[String], depth: u64) -> ListParametersResult {
        let within = |s: &str| depth == 0 || (s.matches('.').count() as u64) < depth;
        let mut result = ListParametersResult {
            names: vec![],
            prefixes: vec![],
        };
        for name in self.values().keys() {
            let listed = (prefixes.is_empty() && within(name))
                || prefixes.iter().any(|prefix| {
                    name == prefix
                        || name
                            .strip_prefix(prefix.as_str())
                            .and_then(|rest| rest.strip_prefix('.'))
                            .is_some_and(|rest| within(&format!(".{rest}")))
                });
            if listed {
                result.names.push(name.clone());
                if let Some((namespace, _)) = name.rsplit_once('.') {
                    if !result.prefixes.iter().any(|p| p == namespace) {
                        result.prefixes.push(namespace.to_owned());
                    }
                }
            }
        }
        result
    }

    fn describe(&self, name: &str) -> raw::ParameterDescriptor {
        let value = self.get(name);
        raw::ParameterDescriptor {
            name: name.to_owned(),
            r#type: value.as_ref().map_or(0, type_code),
            description: String::new(),
            additional_constraints: if name == USE_SIM_TIME {
                "only false: boxpush runs on the system clock".to_owned()
            } else {
                String::new()
            },
            // An unknown name is described as rcl does: not settable.
            read_only: value.is_none() || self.read_only.contains(name),
            dynamic_typing: false,
            floating_point_range: vec![],
            integer_range: vec![],
        }
    }
}

fn result(outcome: Result<(), String>) -> raw::SetParametersResult {
    match outcome {
        Ok(()) => raw::SetParametersResult {
            successful: true,
            reason: String::new(),
        },
        Err(reason) => raw::SetParametersResult {
            successful: false,
            reason,
        },
    }
}

/// The six services and the event writer, created on the node, served by [`serve`].
pub(crate) struct ParameterServices {
    store: Arc<Store>,
    list: Server<ListParametersRequest, ListParametersResponse>,
    get: Server<GetParametersRequest, GetParametersResponse>,
    get_types: Server<GetParameterTypesRequest, GetParameterTypesResponse>,
    describe: Server<DescribeParametersRequest, DescribeParametersResponse>,
    set: Server<SetParametersRequest, SetParametersResponse>,
    set_atomically: Server<SetParametersRequest, SetParametersAtomicallyResponse>,
    events: Publisher<raw::ParameterEvent>,
}

impl ParameterServices {
    /// Creates the services under the node's fully qualified name, as rcl names them.
    pub(crate) fn create(
        node: &mut Node,
        events_topic: &ros2_client::dds::rustdds::Topic,
        parameters: NodeParameters,
    ) -> Result<Self, NodeError> {
        let fqn = node.fully_qualified_name();
        // Reliable, as ros2-client's own parameter services, but keeping 10 requests and
        // replies rather than 1, as the world's reset service does.
        let qos = QosProfile::publisher_default().history(History::KeepLast { depth: 10 });
        macro_rules! server {
            ($service:literal, $ty:literal) => {{
                let name = Name::new(&fqn, $service).map_err(|err| {
                    NodeError::dds(format!("naming the service {fqn}/{}", $service), err)
                })?;
                node.create_server(
                    ServiceMapping::Enhanced,
                    &name,
                    &ServiceTypeName::new("rcl_interfaces", $ty),
                    qos.clone(),
                    qos.clone(),
                )
                .map_err(|err| NodeError::dds(format!("creating the service {name:?}"), err))?
            }};
        }
        Ok(Self {
            list: server!("list_parameters", "ListParameters"),
            get: server!("get_parameters", "GetParameters"),
            get_types: server!("get_parameter_types", "GetParameterTypes"),
            describe: server!("describe_parameters", "DescribeParameters"),
            set: server!("set_parameters", "SetParameters"),
            set_atomically: server!("set_parameters_atomically", "SetParametersAtomically"),
            events: node
                .create_publisher(events_topic, None)
                .map_err(|err| NodeError::dds("creating the parameter event writer", err))?,
            store: Arc::new(Store::new(fqn, parameters)),
        })
    }
}

fn event(node: &str, changed: Vec<(String, ParameterValue)>) -> raw::ParameterEvent {
    raw::ParameterEvent {
        stamp: ros2_client::builtin_interfaces::Time::now(),
        node: node.to_owned(),
        new_parameters: vec![],
        changed_parameters: changed
            .into_iter()
            .map(|(name, value)| raw::Parameter {
                name,
                value: value.into(),
            })
            .collect(),
        deleted_parameters: vec![],
    }
}

/// Answers requests until the task is dropped (aborted by `RosNode::shutdown`). Replies are
/// written without waiting (`send_response`): ros2-client's async reply waits while the
/// reply writer has no matched reader, and one client that never matched would then stall
/// every later request to the node.
pub(crate) async fn serve(services: ParameterServices) {
    let s = &services;
    let store = &s.store;
    let mut list = Box::pin(s.list.receive_request_stream());
    let mut get = Box::pin(s.get.receive_request_stream());
    let mut get_types = Box::pin(s.get_types.receive_request_stream());
    let mut describe = Box::pin(s.describe.receive_request_stream());
    let mut set = Box::pin(s.set.receive_request_stream());
    let mut set_atomically = Box::pin(s.set_atomically.receive_request_stream());
    let publish = |changed: Vec<(String, ParameterValue)>| {
        if !changed.is_empty() {
            if let Err(err) = s.events.publish(event(&store.node, changed)) {
                tracing::warn!("publishing a parameter event: {err:?}");
            }
        }
    };
    // A request that does not decode is logged and dropped, as rcl does: the caller times
    // out instead of the node going down.
    loop {
        tokio::select! {
            Some(request) = list.next() => match request {
                Ok((id, req)) => {
                    let result = store.list(&req.prefixes, req.depth);
                    if let Err(err) =
                        s.list.send_response(id, ListParametersResponse { result })
                    {
                        tracing::warn!("answering list_parameters: {err:?}");
                    }
                }
                Err(err) => tracing::warn!("a list_parameters request: {err:?}"),
            },
            Some(request) = get.next() => match request {
                Ok((id, req)) => {
                    let values = req
                        .names
                        .iter()
                        .map(|n| store.get(n).unwrap_or(ParameterValue::NotSet).into())
                        .collect();
                    if let Err(err) =
                        s.get.send_response(id, GetParametersResponse { values })
                    {
                        tracing::warn!("answering get_parameters: {err:?}");
                    }
                }
                Err(err) => tracing::warn!("a get_parameters request: {err:?}"),
            },
            Some(request) = get_types.next() => match request {
                Ok((id, req)) => {
                    let values = req
                        .names
                        .iter()
                        .map(|n| store.get(n).as_ref().map_or(0, type_code))
                        .collect();
                    if let Err(err) = s
                        .get_types
                        .send_response(id, GetParameterTypesResponse { values })
                    {
                        tracing::warn!("answering get_parameter_types: {err:?}");
                    }
                }
                Err(err) => tracing::warn!("a get_parameter_types request: {err:?}"),
            },
            Some(request) = describe.next() => match request {
                Ok((id, req)) => {
                    let values = req.names.iter().map(|n| store.describe(n)).collect();
                    if let Err(err) = s
                        .describe
                        .send_response(id, DescribeParametersResponse { values })
                    {
                        tracing::warn!("answering describe_parameters: {err:?}");
                    }
                }
                Err(err) => tracing::warn!("a describe_parameters request: {err:?}"),
            },
            Some(request) = set.next() => match request {
                Ok((id, req)) => {
                    let mut changed = Vec::new();
                    let results = req
                        .parameter
                        .into_iter()
                        .map(|p| {
                            let value = ParameterValue::from(p.value);
                            let outcome = store.set(&p.name, value.clone());
                            if outcome.is_ok() {
                                changed.push((p.name, value));
                            }
                            result(outcome)
                        })
                        .collect();
                    publish(changed);
                    if let Err(err) =
                        s.set.send_response(id, SetParametersResponse { results })
                    {
                        tracing::warn!("answering set_parameters: {err:?}");
                    }
                }
                Err(err) => tracing::warn!("a set_parameters request: {err:?}"),
            },
            Some(request) = set_atomically.next() => match request {
                Ok((id, req)) => {
                    let parameters: Vec<(String, ParameterValue)> = req
                        .parameter
                        .into_iter()
                        .map(|p| (p.name, ParameterValue::from(p.value)))
                        .collect();
                    let outcome = store.set_atomically(&parameters);
                    if outcome.is_ok() {
                        publish(parameters);
                    }
                    let response = SetParametersAtomicallyResponse { result: result(outcome) };
                    if let Err(err) = s.set_atomically.send_response(id, response) {
                        tracing::warn!("answering set_parameters_atomically: {err:?}");
                    }
                }
                Err(err) => tracing::warn!("a set_parameters_atomically request: {err:?}"),
            },
            else => break,
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn store() -> Store {
        Store::new(
            "/team/agent_0".into(),
            NodeParameters::new()
                .declare_parameter("id", ParameterValue::Integer(0))
                .declare_parameter("epsilon", ParameterValue::Double(0.0))
                .declare_parameter("group.a", ParameterValue::Boolean(true))
                .read_only(&["id"])
                .parameter_validator(Box::new(|name, value| match (name, value) {
                    ("epsilon", ParameterValue::Double(v)) if *v > 1.0 => {
                        Err("epsilon above 1".into())
                    }
                    _ => Ok(()),
                })),
        )
    }

    #[test]
    fn read_only_is_described_and_refused_and_the_rest_is_settable() {
        let s = store();
        assert!(s.describe("id").read_only);
        assert!(!s.describe("epsilon").read_only);
        assert!(!s.describe(USE_SIM_TIME).read_only);
        assert!(s.describe("nothing").read_only);
        let err = s.set("id", ParameterValue::Integer(0)).unwrap_err();
        assert!(err.contains("read-only"), "{err}");
        assert!(s
            .set("epsilon", ParameterValue::Double(2.0))
            .unwrap_err()
            .contains("above 1"));
        assert!(s.set("epsilon", ParameterValue::Integer(1)).is_err());
        s.set("epsilon", ParameterValue::Double(0.5)).unwrap();
        assert_eq!(s.get("epsilon"), Some(ParameterValue::Double(0.5)));
        assert!(s.set("nothing", ParameterValue::Double(0.5)).is_err());
    }

    #[test]
    fn sim_time_is_refused_saying_why() {
        let s = store();
        assert_eq!(s.get(USE_SIM_TIME), Some(ParameterValue::Boolean(false)));
        let err = s
            .set(USE_SIM_TIME, ParameterValue::Boolean(true))
            .unwrap_err();
        assert!(err.contains("/clock"), "{err}");
        s.set(USE_SIM_TIME, ParameterValue::Boolean(false)).unwrap();
    }

    #[test]
    fn an_atomic_set_applies_nothing_when_one_is_refused() {
        let s = store();
        let err = s
            .set_atomically(&[
                ("epsilon".into(), ParameterValue::Double(0.5)),
                ("id".into(), ParameterValue::Integer(3)),
            ])
            .unwrap_err();
        assert!(err.contains("read-only"));
        assert_eq!(s.get("epsilon"), Some(ParameterValue::Double(0.0)));
    }

    #[test]
    fn lists_as_rclcpp_does() {
        let s = store();
        let all = s.list(&[], 0);
        assert_eq!(all.names, ["epsilon", "group.a", "id", "use_sim_time"]);
        assert_eq!(all.prefixes, ["group"]);
        assert_eq!(s.list(&[], 1).names, ["epsilon", "id", "use_sim_time"]);
        assert_eq!(s.list(&["group".into()], 0).names, ["group.a"]);
    }
}
