#!/usr/bin/env python3
"""A hostile (or broken) foreign DDS participant on the team's topic, from Eclipse Cyclone DDS
(PyPI cyclonedds 11.0.1), for tests/faults.rs.

Usage: cyclone_hostile.py DOMAIN_ID TEAM_SIZE TOTAL OUT.json [SEED]

It follows the run: it reads /box_world/state (to know the step being collected) and
/team/push_choice (the real agents' choices), and for every state it sees it writes a batch of
bad samples on rt/team/push_choice, until TOTAL are written:

  unknown_agent   agent id TEAM_SIZE .. 2^32-1, valid region, the current step
  invalid_region  a team member's id, the current step, region 0 or 7..255
  late            a team member's id, valid region, an earlier (episode, step)
  future          a team member's id, valid region, an (episode, step) the run never reaches
  duplicate       an exact copy of a choice a real agent just sent
  garbage         samples that are not PushChoices, under its type name: a byte sequence of
                  random length 0..40 (XCDR1, and XCDR2, whose encapsulation 00 07 RustDDS
                  does not read) and 7 raw bytes; each from a participant of its own

None of these may be applied. Prints "matched; garbage forms matched [...]", "state seen",
"published N" and "acked"/"not acked"; writes OUT.json: {"sent": {kind: count}, "total": N,
"garbage_decodable": M, "garbage_forms": {form: count}, "garbage_unmatched": [forms]}, where
garbage_decodable counts the garbage samples our decoder would read as a PushChoice: an XCDR1
sequence of 9 or more bytes, whose length becomes the agent id (>= 9, so TEAM_SIZE must be at
most 9). Exits 0 when everything was written, 3 when nothing matched in time.
"""

import json
import random
import sys
import time
from dataclasses import dataclass

try:
    import cyclonedds.idl.types as types
    from cyclonedds.core import Policy, Qos
    from cyclonedds.domain import DomainParticipant
    from cyclonedds.idl import IdlStruct
    from cyclonedds.pub import DataWriter
    from cyclonedds.sub import DataReader
    from cyclonedds.topic import Topic
    from cyclonedds.util import duration
except ImportError as err:  # pragma: no cover - environment problem
    sys.exit(f"cyclonedds is not importable from {sys.executable} ({err}); run scripts/env.sh")

from boxpush_idl import BoxState, PushChoice

U32_MAX = 2**32 - 1


def say(text: str) -> None:
    print(text, flush=True)


@dataclass
class Bytes(IdlStruct, typename="boxpush_msgs::msg::dds_::PushChoice_"):
    """Garbage under the team's type name: a length and that many random bytes."""
    data: types.sequence[types.uint8]


@dataclass
class Raw7(IdlStruct, typename="boxpush_msgs::msg::dds_::PushChoice_"):
    """Garbage under the team's type name: 7 raw bytes, too short for a PushChoice."""
    data: types.array[types.uint8, 7]


def garbage_writers(domain: int, qos_for) -> list:
    """(name, writer, make(rng) -> (sample, decodable)) for each garbage form. One participant
    each: a participant holds one type per topic name."""
    forms = []

    def seq(rng):
        n = rng.randint(0, 40)
        # Our decoder reads the length as the agent id: 9 or more bytes decode, as an agent
        # id >= 9 (outside the team of this test); fewer are too short.
        return Bytes(data=[rng.getrandbits(8) for _ in range(n)]), n >= 9

    def raw(rng):
        return Raw7(data=[rng.getrandbits(8) for _ in range(7)]), False

    for name, struct, make, xcdr2 in (("cdr_bytes", Bytes, seq, False), ("xcdr2_bytes", Bytes, seq, True),
                                      ("raw_7_bytes", Raw7, raw, False)):
        participant = DomainParticipant(domain)
        qos = qos_for(xcdr2)
        topic = Topic(participant, "rt/team/push_choice", struct, qos=qos)
        forms.append((name, DataWriter(participant, topic, qos=qos), make, xcdr2, participant))
    return forms


def main() -> int:
    if len(sys.argv) not in (5, 6):
        sys.exit(__doc__)
    domain, team, total, out = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
    rng = random.Random(int(sys.argv[5]) if len(sys.argv) == 6 else 8)
    participant = DomainParticipant(domain)

    def qos_for(xcdr2: bool) -> Qos:
        return Qos(
            Policy.Reliability.Reliable(max_blocking_time=duration(seconds=2)),
            Policy.Durability.Volatile,
            Policy.History.KeepAll,
            Policy.DataRepresentation(use_xcdrv2_representation=True)
            if xcdr2 else Policy.DataRepresentation(use_cdrv0_representation=True),
            # Our own writes must not come back to our reader as "real" choices.
            Policy.IgnoreLocal.Process,
        )

    qos = qos_for(False)
    read_qos = Qos(
        Policy.Reliability.Reliable(max_blocking_time=duration(seconds=1)),
        Policy.Durability.Volatile,
        Policy.History.KeepLast(1000),
        Policy.DataRepresentation(use_cdrv0_representation=True),
        Policy.IgnoreLocal.Process,
    )
    choice_topic = Topic(participant, "rt/team/push_choice", PushChoice, qos=qos)
    state_topic = Topic(participant, "rt/box_world/state", BoxState, qos=read_qos)
    writer = DataWriter(participant, choice_topic, qos=qos)
    states = DataReader(participant, state_topic, qos=read_qos)
    choices = DataReader(participant, choice_topic, qos=read_qos)

    garbage = garbage_writers(domain, qos_for)

    deadline = time.monotonic() + 30
    while writer.get_publication_matched_status().current_count < 1:
        if time.monotonic() > deadline:
            say("no reader matched rt/team/push_choice")
            return 3
        time.sleep(0.02)
    # The garbage writers: those the world's reader matched (an XCDR2-only writer may not be).
    time.sleep(1.0)
    matched = [g for g in garbage if g[1].get_publication_matched_status().current_count >= 1]
    unmatched = [g[0] for g in garbage if g not in matched]
    say(f"matched; garbage forms matched {[g[0] for g in matched]}, unmatched {unmatched}")
    if not matched:
        return 3

    sent = {k: 0 for k in ("unknown_agent", "invalid_region", "late", "future", "duplicate", "garbage")}
    garbage_decodable = 0
    garbage_forms = {}
    count = 0
    current = None  # (episode, step) of the newest state
    announced = False
    idle_since = time.monotonic()

    def write(kind: str, sample: PushChoice) -> None:
        nonlocal count
        writer.write(sample)
        sent[kind] += 1
        count += 1

    while count < total:
        fresh = [s for s in states.take(N=1000) if isinstance(s, BoxState)]
        echoes = [c for c in choices.take(N=1000) if isinstance(c, PushChoice)]
        if not fresh and not echoes:
            if time.monotonic() - idle_since > 30:
                say(f"the run went quiet after {count}")
                break
            time.sleep(0.001)
            continue
        idle_since = time.monotonic()
        for c in echoes:  # replays of what the team just said
            if count < total:
                write("duplicate", PushChoice(agent_id=c.agent_id, episode=c.episode, step=c.step, region=c.region))
        for s in fresh:
            if s.done:
                continue
            current = (s.episode, s.step)
            if not announced:
                say("state seen")
                announced = True
            e, k = current
            member = rng.randrange(team)
            batch = [
                ("unknown_agent", PushChoice(agent_id=rng.choice([team, team + 1, 1000, U32_MAX]),
                                             episode=e, step=k, region=rng.randint(1, 6))),
                ("invalid_region", PushChoice(agent_id=member, episode=e, step=k,
                                              region=rng.choice([0, 7, 8, 100, 255]))),
                # Steps the run never reaches (episodes are at most a few hundred steps, the
                # run a few dozen episodes). A choice for the very next step, sent a moment
                # early, may arrive once that step is collected: then it is indistinguishable
                # from the agent's own (a spoof; see docs/security.md), not a future choice.
                ("future", PushChoice(agent_id=member, episode=e, step=k + rng.randint(1000, 10**6),
                                      region=rng.randint(1, 6))
                 if rng.random() < 0.5 else
                 PushChoice(agent_id=member, episode=e + rng.randint(1000, 10**6),
                            step=rng.randint(0, 3), region=rng.randint(1, 6))),
            ]
            if k > 0 or e > 0:
                late = (e, k - rng.randint(1, k)) if k > 0 else (e - 1, rng.randint(0, 149))
                batch.append(("late", PushChoice(agent_id=member, episode=late[0], step=late[1],
                                                 region=rng.randint(1, 6))))
            for kind, sample in batch:
                if count < total:
                    write(kind, sample)
            for _ in range(2):
                if count < total:
                    name, gwriter, make, _, _ = rng.choice(matched)
                    sample, decodable = make(rng)
                    gwriter.write(sample)
                    sent["garbage"] += 1
                    garbage_forms[name] = garbage_forms.get(name, 0) + 1
                    garbage_decodable += int(decodable)
                    count += 1
        if count % 1000 < 8:
            say(f"published {count}")
    say(f"published {count}")
    acked = all(w.wait_for_acks(duration(seconds=20)) for w in [writer] + [g[1] for g in matched])
    say("acked" if acked else "not acked")
    with open(out, "w") as f:
        json.dump({"sent": sent, "total": count, "garbage_decodable": garbage_decodable,
                   "garbage_forms": garbage_forms, "garbage_unmatched": unmatched}, f)
    return 0 if count == total else 5


if __name__ == "__main__":
    sys.exit(main())
