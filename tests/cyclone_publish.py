#!/usr/bin/env python3
"""Publish boxpush messages from Eclipse Cyclone DDS (PyPI cyclonedds 11.0.1): a real ROS 2
peer's DDS stack, not ours, for the `boxpush record` tests (tests/record_cli.rs).

Usage: cyclone_publish.py PLAN.json

PLAN.json:
  {"domain_id": 61,
   "match_timeout_s": 20,        # wait this long for a reader on every topic used
   "interval_s": 0.0,            # sleep between messages
   "ack_timeout_s": 20,          # then wait this long for every reader to acknowledge
   "messages": [{"topic": "/box_world/state", "kind": "BoxState", "value": {...}}, ...]}
kind is the message type (BoxState, PushChoice, RotationEvent), or "Truncated": a struct of
one uint32 sent under the topic's real type name, which no reader can decode as that type.

The structs (tests/boxpush_idl.py) mirror msgs/msg/*.msg with explicit widths; DDS type
names are ROS 2's (boxpush_msgs::msg::dds_::BoxState_), topic names ROS 2's with the rt/
prefix. QoS: reliable,
volatile, keep-all (nothing is overwritten before it is acknowledged), XCDR1 data
representation, as ROS 2's rmw_cyclonedds uses.

Prints "matched", "published N" every 100 messages and at the end, then "acked" or "not
acked". Exits 0 when it published everything, 3 when no reader matched in time.
"""

import json
import sys
import time
from dataclasses import dataclass

try:
    import cyclonedds.idl.types as types
    from cyclonedds.core import Policy, Qos
    from cyclonedds.domain import DomainParticipant
    from cyclonedds.idl import IdlStruct
    from cyclonedds.pub import DataWriter
    from cyclonedds.topic import Topic
    from cyclonedds.util import duration
except ImportError as err:  # pragma: no cover - environment problem
    sys.exit(f"cyclonedds is not importable from {sys.executable} ({err}); run scripts/env.sh")

from boxpush_idl import BoxState, PushChoice, RotationEvent


KINDS = {"BoxState": BoxState, "PushChoice": PushChoice, "RotationEvent": RotationEvent}


DDS_TYPE_NAMES = {
    "/box_world/state": "boxpush_msgs::msg::dds_::BoxState_",
    "/team/push_choice": "boxpush_msgs::msg::dds_::PushChoice_",
    "/box_world/rotation": "boxpush_msgs::msg::dds_::RotationEvent_",
}


def truncated_type(topic: str):
    """A one-field struct registered under the DDS type name of `topic`'s real type."""
    name = DDS_TYPE_NAMES[topic]

    @dataclass
    class Truncated(IdlStruct, typename=name):
        episode: types.uint32

    return Truncated


def say(text: str) -> None:
    print(text, flush=True)


def main() -> int:
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    with open(sys.argv[1]) as f:
        plan = json.load(f)
    participant = DomainParticipant(int(plan["domain_id"]))
    qos = Qos(
        Policy.Reliability.Reliable(max_blocking_time=duration(seconds=1)),
        Policy.Durability.Volatile,
        Policy.History.KeepAll,
        Policy.DataRepresentation(use_cdrv0_representation=True),
    )
    writers = {}  # (topic, kind) -> (writer, struct)
    for m in plan["messages"]:
        key = (m["topic"], m["kind"])
        if key in writers:
            continue
        struct = truncated_type(m["topic"]) if m["kind"] == "Truncated" else KINDS[m["kind"]]
        # A plan must not send "Truncated" and the real kind on the same topic: one
        # participant cannot hold one topic name with two types.
        topic = Topic(participant, "rt" + m["topic"], struct, qos=qos)
        writers[key] = (DataWriter(participant, topic, qos=qos), struct)

    deadline = time.monotonic() + float(plan.get("match_timeout_s", 20))
    for (topic, kind), (writer, _) in writers.items():
        while writer.get_publication_matched_status().current_count < 1:
            if time.monotonic() > deadline:
                say(f"no reader matched {topic} ({kind})")
                return 3
            time.sleep(0.02)
    say("matched")

    interval = float(plan.get("interval_s", 0.0))
    count = 0
    for m in plan["messages"]:
        writer, struct = writers[(m["topic"], m["kind"])]
        value = m["value"]
        if m["kind"] == "Truncated":
            sample = struct(episode=int(value["episode"]))
        else:
            sample = struct(**value)
        writer.write(sample)
        count += 1
        if count % 100 == 0:
            say(f"published {count}")
        if interval > 0:
            time.sleep(interval)
    say(f"published {count}")

    timeout = duration(seconds=float(plan.get("ack_timeout_s", 20)))
    acked = all(writer.wait_for_acks(timeout) for writer, _ in writers.values())
    say("acked" if acked else "not acked")
    return 0


if __name__ == "__main__":
    sys.exit(main())
