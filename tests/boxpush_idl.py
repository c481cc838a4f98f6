"""boxpush_msgs as Eclipse Cyclone DDS (PyPI cyclonedds 11.0.1) IDL structs, shared by the
test peers (cyclone_publish.py, cyclone_ros_peer.py, cyclone_watch_decisions.py).

The structs mirror msgs/msg/*.msg field for field with explicit widths; the DDS type
names are ROS 2's (boxpush_msgs::msg::dds_::BoxState_), as rmw_cyclonedds names them.
"""

import sys
from dataclasses import dataclass

try:
    import cyclonedds.idl.types as types
    from cyclonedds.idl import IdlStruct
except ImportError as err:  # pragma: no cover - environment problem
    sys.exit(f"cyclonedds is not importable from {sys.executable} ({err}); run scripts/env.sh")


@dataclass
class BoxState(IdlStruct, typename="boxpush_msgs::msg::dds_::BoxState_"):
    episode: types.uint32
    step: types.uint32
    state: types.array[types.float64, 9]
    x_m: types.float64
    y_m: types.float64
    heading_deg: types.float64
    reward: types.float64
    done: bool
    success: bool


@dataclass
class PushChoice(IdlStruct, typename="boxpush_msgs::msg::dds_::PushChoice_"):
    agent_id: types.uint32
    episode: types.uint32
    step: types.uint32
    region: types.uint8


@dataclass
class RotationEvent(IdlStruct, typename="boxpush_msgs::msg::dds_::RotationEvent_"):
    episode: types.uint32
    step: types.uint32
    rotation_deg: types.float64
    box_x_m: types.float64
    box_y_m: types.float64
    heading_deg: types.float64
    collided: bool
    team_size: types.uint32
    pushing_agents: types.uint32


@dataclass
class AgentDecision(IdlStruct, typename="boxpush_msgs::msg::dds_::AgentDecision_"):
    agent_id: types.uint32
    episode: types.uint32
    step: types.uint32
    q_values: types.array[types.float64, 6]
    region: types.uint8
    explored: bool
    epsilon: types.float64
