#!/usr/bin/env python3
"""Watch one agent's debug topic from Eclipse Cyclone DDS (PyPI cyclonedds 11.0.1), as a
lab's ROS 2 tool would: subscribe to rt/team/agent_<id>/decision (type
boxpush_msgs::msg::dds_::AgentDecision_, reliable, XCDR1) and write every decision received
as one JSON line, for tests/launch_cli.rs.

Usage: cyclone_watch_decisions.py DOMAIN_ID AGENT_ID OUT.jsonl SECONDS

Prints "subscribed" once the reader exists, then reads until SECONDS have passed or, once
something arrived, nothing more came for 2 s; prints "received N".
"""

import json
import sys
import time

try:
    from cyclonedds.core import Policy, Qos
    from cyclonedds.domain import DomainParticipant
    from cyclonedds.sub import DataReader
    from cyclonedds.topic import Topic
    from cyclonedds.util import duration
except ImportError as err:  # pragma: no cover - environment problem
    sys.exit(f"cyclonedds is not importable from {sys.executable} ({err}); run scripts/env.sh")

from boxpush_idl import AgentDecision


def main() -> int:
    if len(sys.argv) != 5:
        sys.exit(__doc__)
    domain, agent, out, seconds = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3], float(sys.argv[4])
    participant = DomainParticipant(domain)
    qos = Qos(
        Policy.Reliability.Reliable(max_blocking_time=duration(seconds=1)),
        Policy.Durability.Volatile,
        Policy.History.KeepLast(1000),
        Policy.DataRepresentation(use_cdrv0_representation=True),
    )
    topic = Topic(participant, f"rt/team/agent_{agent}/decision", AgentDecision, qos=qos)
    reader = DataReader(participant, topic, qos=qos)
    print("subscribed", flush=True)
    received = 0
    end = time.monotonic() + seconds
    last = None
    with open(out, "w") as f:
        while time.monotonic() < end and (last is None or time.monotonic() - last < 2.0):
            for sample in reader.take(N=1000):
                # The writer leaving shows up as an invalid sample (no data).
                if not isinstance(sample, AgentDecision):
                    continue
                last = time.monotonic()
                f.write(json.dumps({
                    "agent_id": sample.agent_id, "episode": sample.episode, "step": sample.step,
                    "q_values": list(sample.q_values), "region": sample.region,
                    "explored": sample.explored, "epsilon": sample.epsilon,
                }) + "\n")
                received += 1
            time.sleep(0.01)
    print(f"received {received}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
