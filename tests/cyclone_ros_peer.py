#!/usr/bin/env python3
"""A ROS 2 Jazzy peer without ROS: Eclipse Cyclone DDS (PyPI cyclonedds 11.0.1, the DDS
behind rmw_cyclonedds) watching a running boxpush node set, for tests/ros_interop.rs.

Usage: cyclone_ros_peer.py PLAN.json

PLAN.json:
  {"domain_id": 70,
   "episodes": 2,              # stop after the done state of this many episodes
   "expect_nodes": ["/box_world", "/team/agent_0", ...],
   "timeout_s": 60,            # give up (exit 4) after this long
   "out": "peer.json"}         # where the results go

What it does, as a ROS 2 node would:
- subscribes to `rt/box_world/state`, type `boxpush_msgs::msg::dds_::BoxState_` (the ROS 2
  mapping of boxpush_msgs/msg/BoxState), reliable, volatile, XCDR1 data representation
  (what rmw_cyclonedds uses), and decodes every sample;
- reads `ros_discovery_info`, type `rmw_dds_common::msg::dds_::ParticipantEntitiesInfo_`
  (rmw_dds_common's Jazzy messages: Gid is char[16]), reliable, transient-local, as the ROS 2
  graph cache does, and keeps every node name any participant announced, the way `ros2 node
  list` builds its list (fully qualified, hidden nodes starting with "_" left out).

Prints "ready" once its readers exist, then "states N" now and then, and at the end writes
OUT: {"states": [...], "nodes": [...sorted names...], "participants": {gid hex: [names]},
"checks": [problems found while decoding]}. Exits 0 when it saw the planned episodes end
and every expected node, 4 on timeout (OUT is written either way).
"""

import json
import math
import sys
import time
from dataclasses import dataclass

try:
    import cyclonedds.idl.types as types
    from cyclonedds.core import Policy, Qos
    from cyclonedds.domain import DomainParticipant
    from cyclonedds.idl import IdlStruct
    from cyclonedds.sub import DataReader
    from cyclonedds.topic import Topic
    from cyclonedds.util import duration
except ImportError as err:  # pragma: no cover - environment problem
    sys.exit(f"cyclonedds is not importable from {sys.executable} ({err}); run scripts/env.sh")

from boxpush_idl import BoxState


# rmw_dds_common/msg/Gid.msg (Iron and later): char[16] data. A ROS `char` is an IDL uint8.
@dataclass
class Gid(IdlStruct, typename="rmw_dds_common::msg::dds_::Gid_"):
    data: types.array[types.uint8, 16]


# rmw_dds_common/msg/NodeEntitiesInfo.msg
@dataclass
class NodeEntitiesInfo(IdlStruct, typename="rmw_dds_common::msg::dds_::NodeEntitiesInfo_"):
    node_namespace: types.bounded_str[256]
    node_name: types.bounded_str[256]
    reader_gid_seq: types.sequence[Gid]
    writer_gid_seq: types.sequence[Gid]


# rmw_dds_common/msg/ParticipantEntitiesInfo.msg
@dataclass
class ParticipantEntitiesInfo(
    IdlStruct, typename="rmw_dds_common::msg::dds_::ParticipantEntitiesInfo_"
):
    gid: Gid
    node_entities_info_seq: types.sequence[NodeEntitiesInfo]


def say(text: str) -> None:
    print(text, flush=True)


def fully_qualified(namespace: str, name: str) -> str:
    """The name `ros2 node list` prints for a node."""
    if namespace.endswith("/"):
        return namespace + name
    return f"{namespace}/{name}"


def check_state(s: BoxState, problems: list) -> None:
    """What a ROS 2 subscriber can check of a state by itself."""
    where = f"state ({s.episode}, {s.step})"
    if len(s.state) != 9:
        problems.append(f"{where}: {len(s.state)} elements")
    for i, v in enumerate(s.state[:8]):
        if v not in (0.0, 1.0):
            problems.append(f"{where}: s{i + 1} = {v}, not 0 or 1")
    if not -1.0 <= s.state[8] <= 1.0:
        problems.append(f"{where}: s9 = {s.state[8]} outside [-1, 1]")
    for field in ("x_m", "y_m", "heading_deg", "reward"):
        if not math.isfinite(getattr(s, field)):
            problems.append(f"{where}: {field} is not finite")
    if not 0.0 <= s.heading_deg < 360.0:
        problems.append(f"{where}: heading {s.heading_deg} outside [0, 360)")
    # s9 is the heading scaled from 0..360 to -1..1.
    if abs(s.state[8] - (s.heading_deg / 180.0 - 1.0)) > 1e-9:
        problems.append(f"{where}: s9 {s.state[8]} does not match heading {s.heading_deg}")
    if s.success and not s.done:
        problems.append(f"{where}: success without done")


def main() -> int:
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    with open(sys.argv[1]) as f:
        plan = json.load(f)
    participant = DomainParticipant(int(plan["domain_id"]))

    state_qos = Qos(
        Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100)),
        Policy.Durability.Volatile,
        Policy.History.KeepAll,
        Policy.DataRepresentation(use_cdrv0_representation=True),
    )
    state_topic = Topic(participant, "rt/box_world/state", BoxState, qos=state_qos)
    state_reader = DataReader(participant, state_topic, qos=state_qos)

    # rmw_dds_common's graph cache reads ros_discovery_info reliable and transient-local
    # (ros2-client offers reliable, transient-local, keep-last 1); keep every sample here,
    # since one keyless topic carries every participant's announcements.
    graph_qos = Qos(
        Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100)),
        Policy.Durability.TransientLocal,
        Policy.History.KeepAll,
        Policy.DataRepresentation(use_cdrv0_representation=True),
    )
    graph_topic = Topic(participant, "ros_discovery_info", ParticipantEntitiesInfo, qos=graph_qos)
    graph_reader = DataReader(participant, graph_topic, qos=graph_qos)
    say("ready")

    episodes = int(plan["episodes"])
    expected = set(plan["expect_nodes"])
    deadline = time.monotonic() + float(plan.get("timeout_s", 60))
    states = []
    problems = []
    nodes = set()
    participants = {}
    done_episodes = 0
    status = 4
    while time.monotonic() < deadline:
        got = False
        for s in state_reader.take(N=1000):
            if not isinstance(s, BoxState):
                continue  # an invalid-data sample (e.g. a writer going away)
            got = True
            check_state(s, problems)
            states.append(
                {
                    "episode": s.episode,
                    "step": s.step,
                    "state": list(s.state),
                    "x_m": s.x_m,
                    "y_m": s.y_m,
                    "heading_deg": s.heading_deg,
                    "reward": s.reward,
                    "done": s.done,
                    "success": s.success,
                }
            )
            if s.done:
                done_episodes += 1
            if len(states) % 200 == 0:
                say(f"states {len(states)}")
        for info in graph_reader.take(N=100):
            if not isinstance(info, ParticipantEntitiesInfo):
                continue
            got = True
            names = [
                fully_qualified(n.node_namespace, n.node_name)
                for n in info.node_entities_info_seq
            ]
            participants[bytes(info.gid.data).hex()] = names
            for name in names:
                if not name.rsplit("/", 1)[-1].startswith("_"):
                    nodes.add(name)
        if done_episodes >= episodes and expected <= nodes:
            status = 0
            break
        if not got:
            time.sleep(0.005)
    say(f"states {len(states)}; done episodes {done_episodes}; nodes {sorted(nodes)}")
    with open(plan["out"], "w") as f:
        json.dump(
            {
                "states": states,
                "nodes": sorted(nodes),
                "participants": participants,
                "checks": problems,
            },
            f,
        )
    if status != 0:
        say(f"timed out: missing nodes {sorted(expected - nodes)}")
    return status


if __name__ == "__main__":
    sys.exit(main())
