//! `boxpush param get` and `boxpush param set`: read and change a running node's parameters
//! over the ROS 2 parameter services (`rcl_interfaces/srv/GetParameters` and
//! `SetParameters`, the ones `ros2 param` calls), for machines without a ROS 2 install.

use std::time::Duration;

use anyhow::{anyhow, Context as _};
use boxpush_node::ros2_client::rcl_interfaces::{
    GetParametersRequest, GetParametersResponse, SetParametersRequest, SetParametersResponse,
};
use boxpush_node::ros2_client::{
    qos::History, Message, Name, Parameter, ParameterValue, QosProfile, ServiceMapping,
    ServiceTypeName,
};
use boxpush_node::{parse_domain_id, RosNode};
use clap::{Args, Subcommand};

use super::args::resolve_domain;
use super::Failure;

/// How long to wait for the node's service to appear.
const CALL_TIMEOUT: Duration = Duration::from_secs(3);
/// How long one request waits for its answer, and how many are sent.
const ATTEMPT_TIMEOUT: Duration = Duration::from_secs(2);
const CALL_ATTEMPTS: u32 = 5;

/// Read or change a running node's parameters, as `ros2 param get/set` does.
#[derive(Debug, Subcommand)]
pub enum ParamCommand {
    /// Print a parameter's value, e.g. `boxpush param get /team/agent_3 epsilon`.
    Get(GetArgs),
    /// Set a parameter, e.g. `boxpush param set /team/agent_3 epsilon 0.2`. The node checks
    /// the value; a refusal is printed with its reason and exits 1.
    Set(SetArgs),
}

/// `param get`.
#[derive(Debug, Args)]
pub struct GetArgs {
    /// The node's fully qualified name, e.g. /box_world or /team/agent_3.
    node: String,
    /// The parameter, e.g. epsilon or push.unit_rotation_deg.
    name: String,
    /// The ROS 2 domain (0 to 232) [default: $ROS_DOMAIN_ID, else 0].
    #[arg(long, value_parser = parse_domain_id)]
    domain_id: Option<u16>,
}

/// `param set`.
#[derive(Debug, Args)]
pub struct SetArgs {
    /// The node's fully qualified name, e.g. /box_world or /team/agent_3.
    node: String,
    /// The parameter, e.g. epsilon or lockstep.choice_timeout_ms.
    name: String,
    /// The value, read as YAML like `ros2 param set` does: true, 3, 0.5, [1, 2], text.
    #[arg(allow_hyphen_values = true)]
    value: String,
    /// The ROS 2 domain (0 to 232) [default: $ROS_DOMAIN_ID, else 0].
    #[arg(long, value_parser = parse_domain_id)]
    domain_id: Option<u16>,
}

fn service_qos() -> QosProfile {
    QosProfile::publisher_default().history(History::KeepLast { depth: 1 })
}

async fn call<Req: Message + Clone + 'static, Resp: Message + 'static>(
    ros: &mut RosNode,
    node_name: &str,
    service: &str,
    type_name: &str,
    request: Req,
) -> anyhow::Result<Resp> {
    let name = Name::new(node_name, service)
        .map_err(|err| anyhow!("{node_name} is not a ROS 2 node name: {err}"))?;
    let full = format!("{node_name}/{service}");
    call_named(
        ros,
        &name,
        &full,
        ServiceTypeName::new("rcl_interfaces", type_name),
        request,
    )
    .await
}

/// Calls the service `service` (a full name, e.g. /box_world/reset) of type `type_name`.
async fn call_typed<Req: Message + Clone + 'static, Resp: Message + 'static>(
    ros: &mut RosNode,
    service: &str,
    type_name: ServiceTypeName,
    request: Req,
) -> anyhow::Result<Resp> {
    let name = Name::parse(service).map_err(|err| anyhow!("{service}: {err}"))?;
    call_named(ros, &name, service, type_name, request).await
}

async fn call_named<Req: Message + Clone + 'static, Resp: Message + 'static>(
    ros: &mut RosNode,
    name: &Name,
    full: &str,
    type_name: ServiceTypeName,
    request: Req,
) -> anyhow::Result<Resp> {
    let client = ros
        .node_mut()
        .create_client::<Req, Resp>(
            ServiceMapping::Enhanced,
            name,
            &type_name,
            service_qos(),
            service_qos(),
        )
        .map_err(|err| anyhow!("creating a client of {full}: {err}"))?;
    // ros2-client's match events can be missed under load, so the wait is bounded and the
    // requests below go out either way.
    let _appeared = tokio::time::timeout(CALL_TIMEOUT, client.wait_for_service(ros.node())).await;
    // The service is seen once its request reader is; its reply writer may not have matched
    // our reply reader yet, and a reply sent before that is lost. So ask again, a few times
    // (getting and setting a parameter are idempotent).
    let mut last_error = String::from("no answer");
    for _attempt in 0..CALL_ATTEMPTS {
        match tokio::time::timeout(ATTEMPT_TIMEOUT, client.async_call_service(request.clone()))
            .await
        {
            Ok(Ok(response)) => return Ok(response),
            Ok(Err(err)) => last_error = format!("{err:?}"),
            Err(_) => last_error = format!("no answer within {ATTEMPT_TIMEOUT:?}"),
        }
    }
    Err(anyhow!(
        "calling {full} failed {CALL_ATTEMPTS} times (the last: {last_error}): is \
         the node running on this ROS domain?"
    ))
}

fn run_async<T>(
    domain_id: u16,
    work: impl AsyncFnOnce(&mut RosNode) -> anyhow::Result<T>,
) -> Result<T, Failure> {
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("starting the async runtime")?;
    runtime.block_on(async {
        let name = format!("param_client_{}", std::process::id());
        let mut ros = RosNode::start(domain_id, "/boxpush", &name, Default::default())
            .map_err(anyhow::Error::from)?;
        let result = work(&mut ros).await;
        ros.shutdown().await;
        result.map_err(Failure::from)
    })
}

pub fn run(command: ParamCommand) -> Result<(), Failure> {
    match command {
        ParamCommand::Get(args) => {
            let domain = resolve_domain(args.domain_id)?;
            let node = args.node.clone();
            let response: GetParametersResponse = run_async(domain, async |ros| {
                call(
                    ros,
                    &node,
                    "get_parameters",
                    "GetParameters",
                    GetParametersRequest {
                        names: vec![args.name.clone()],
                    },
                )
                .await
            })?;
            match response.values.into_iter().next().map(ParameterValue::from) {
                Some(ParameterValue::NotSet) | None => Err(Failure::from(anyhow!(
                    "{} has no parameter {}",
                    args.node,
                    args.name
                ))),
                Some(value) => {
                    println!("{}", show(&value));
                    Ok(())
                }
            }
        }
        ParamCommand::Set(args) => {
            let value = boxpush_node::params::parse_value(&args.value)
                .map_err(|reason| Failure::bad_input(anyhow!("{:?}: {reason}", args.value)))?;
            let domain = resolve_domain(args.domain_id)?;
            let node = args.node.clone();
            let request = SetParametersRequest {
                parameter: vec![Parameter {
                    name: args.name.clone(),
                    value,
                }
                .into()],
            };
            let response: SetParametersResponse = run_async(domain, async |ros| {
                call(ros, &node, "set_parameters", "SetParameters", request).await
            })?;
            match response.results.into_iter().next() {
                Some(result) if result.successful => {
                    println!("Set parameter successful");
                    Ok(())
                }
                Some(result) => Err(Failure::from(anyhow!(
                    "{} refused {} = {}: {}",
                    args.node,
                    args.name,
                    args.value,
                    result.reason
                ))),
                None => Err(Failure::from(anyhow!("{} sent an empty answer", args.node))),
            }
        }
    }
}

/// A value as `ros2 param get` prints it.
fn show(value: &ParameterValue) -> String {
    match value {
        ParameterValue::Boolean(b) => format!("Boolean value is: {b}"),
        ParameterValue::Integer(i) => format!("Integer value is: {i}"),
        ParameterValue::Double(d) => format!("Double value is: {d:?}"),
        ParameterValue::String(s) => format!("String value is: {s}"),
        other => format!("{other:?}"),
    }
}

/// `reset`.
#[derive(Debug, Args)]
pub struct ResetArgs {
    /// Seed of the world's new random stream (the same seed gives the same initial regions
    /// as `boxpush eval --seed`).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// The ROS 2 domain (0 to 232) [default: $ROS_DOMAIN_ID, else 0].
    #[arg(long, value_parser = parse_domain_id)]
    domain_id: Option<u16>,
}

// ros2-client's services need its `Message` trait; these carry boxpush_msgs' types as they
// are on the wire.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
#[serde(transparent)]
struct ResetRequest(boxpush_msgs::ResetWorldRequest);
impl Message for ResetRequest {}
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
#[serde(transparent)]
struct ResetResponse(boxpush_msgs::ResetWorldResponse);
impl Message for ResetResponse {}

/// Calls /box_world/reset: the world is rebuilt from `--seed` and a new episode starts.
pub fn run_reset(args: ResetArgs) -> Result<(), Failure> {
    let domain = resolve_domain(args.domain_id)?;
    let request = ResetRequest(boxpush_msgs::ResetWorldRequest { seed: args.seed });
    let ResetResponse(response) = run_async(domain, async |ros| {
        call_typed(
            ros,
            boxpush_msgs::RESET_SERVICE,
            ServiceTypeName::new(boxpush_msgs::PACKAGE_NAME, "ResetWorld"),
            request,
        )
        .await
    })?;
    if !response.accepted {
        return Err(Failure::from(anyhow!("/box_world refused the reset")));
    }
    println!(
        "reset with seed {}: episode {} started",
        args.seed, response.episode
    );
    Ok(())
}
