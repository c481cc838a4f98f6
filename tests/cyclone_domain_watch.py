#!/usr/bin/env python3
"""Watch one ROS domain from Eclipse Cyclone DDS (PyPI cyclonedds 11.0.1) for a while and say
what it saw, for the domain-isolation test in tests/faults.rs.

Usage: cyclone_domain_watch.py DOMAIN_ID SECONDS OUT.json

Subscribes to the team's topics (rt/box_world/state, rt/team/push_choice,
rt/box_world/rotation, reliable, XCDR1, as rmw_cyclonedds would) and reads the DDS built-in
discovery topics (DCPSParticipant, DCPSPublication). Prints "subscribed", then after SECONDS
writes OUT.json: {"samples": {topic: count}, "participants": [GUIDs of other participants],
"publications": [topic names of other participants' writers]} and prints "done".
"""

import json
import sys
import time

try:
    from cyclonedds.builtin import BuiltinDataReader, BuiltinTopicDcpsParticipant, BuiltinTopicDcpsPublication
    from cyclonedds.core import Policy, Qos
    from cyclonedds.domain import DomainParticipant
    from cyclonedds.sub import DataReader
    from cyclonedds.topic import Topic
    from cyclonedds.util import duration
except ImportError as err:  # pragma: no cover - environment problem
    sys.exit(f"cyclonedds is not importable from {sys.executable} ({err}); run scripts/env.sh")

from boxpush_idl import BoxState, PushChoice, RotationEvent


def main() -> int:
    if len(sys.argv) != 4:
        sys.exit(__doc__)
    domain, seconds, out = int(sys.argv[1]), float(sys.argv[2]), sys.argv[3]
    participant = DomainParticipant(domain)
    qos = Qos(
        Policy.Reliability.Reliable(max_blocking_time=duration(seconds=1)),
        Policy.Durability.Volatile,
        Policy.History.KeepLast(1000),
        Policy.DataRepresentation(use_cdrv0_representation=True),
    )
    readers = {}
    for name, struct in (("/box_world/state", BoxState), ("/team/push_choice", PushChoice),
                         ("/box_world/rotation", RotationEvent)):
        topic = Topic(participant, "rt" + name, struct, qos=qos)
        readers[name] = DataReader(participant, topic, qos=qos)
    participants_reader = BuiltinDataReader(participant, BuiltinTopicDcpsParticipant)
    publications_reader = BuiltinDataReader(participant, BuiltinTopicDcpsPublication)
    print("subscribed", flush=True)
    own = str(participant.guid)
    samples = {name: 0 for name in readers}
    participants, publications = set(), set()
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        for name, reader in readers.items():
            samples[name] += sum(1 for s in reader.take(N=1000) if not isinstance(s, type(None))
                                 and hasattr(s, "episode"))
        # Disposals (a peer leaving) come as samples without data: skip them.
        for p in participants_reader.take(N=100):
            if getattr(p, "key", None) is not None and str(p.key) != own:
                participants.add(str(p.key))
        for p in publications_reader.take(N=100):
            topic = getattr(p, "topic_name", None)
            if topic is not None and str(p.participant_key) != own:
                publications.add(topic)
        time.sleep(0.02)
    with open(out, "w") as f:
        json.dump({"samples": samples, "participants": sorted(participants),
                   "publications": sorted(publications)}, f)
    print("done", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
