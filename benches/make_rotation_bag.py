#!/usr/bin/env python3
"""Write a synthetic recorded run for the `boxpush analyze` benchmark (scripts/bench-analyze).

Usage: make_rotation_bag.py OUT_DIR [--messages N] [--seed S] [--steps K]

Writes the rosbag2 bag directory OUT_DIR (metadata.yaml version 9, MCAP storage) with Python
rosbags' Writer, types registered from msgs/msg/*.msg, in the order the box world publishes
them: per episode the initial /box_world/state (step 0), then per step s = 0..K-1 one
/box_world/rotation (RotationEvent, step s) and the /box_world/state after it (step s+1; the
last one says done, and success for a successful episode). Episodes are added until the bag
holds at least N messages (default 1,000,000; K = 150 steps gives 301 messages an episode).

The values are plausible for config/strong.yaml: rotations are multiples of 5 deg in -50..50,
box centres lie in the 24 x 10 m field and move from the start (4, 5) towards the finish line
x = 21 (successful episodes) or wander short of it (failed ones); about 5% of the moves collide
(15% near the disc). In the learning region (x 8-12 m) successful teams turn by at most 3 units
(15 deg), so analyze's threshold comes out at 15 deg; failed episodes turn by anything
anywhere, so a reader that forgot to keep successful episodes only would count differently.
Deterministic for a given seed.
"""

from __future__ import annotations

import argparse
import math
import random
import sys
from pathlib import Path

try:
    import numpy as np
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
except ImportError as err:  # pragma: no cover - environment problem
    sys.exit(f"rosbags is not importable from {sys.executable} ({err}); source scripts/env.sh")

MSG_DIR = Path(__file__).resolve().parents[1] / "msgs" / "msg"
ROTATION = "boxpush_msgs/msg/RotationEvent"
STATE = "boxpush_msgs/msg/BoxState"
UNIT_DEG = 5.0
TEAM = 10
STEP_NS = 10_000_000  # 100 steps a second
T0 = 1_700_000_000_000_000_000

# Weights of magnitudes 0, 1, 2, ... units.
INSIDE_OK = [40, 30, 20, 10]  # successful teams in the learning region: at most 3 units
ANYWHERE = [30, 20, 14, 10, 8, 6, 4, 3, 2, 2, 1]  # up to 10 units (50 deg)


def project_store():
    store = get_typestore(Stores.EMPTY)
    types = {}
    for path in sorted(MSG_DIR.glob("*.msg")):
        types.update(get_types_from_msg(path.read_text(), f"boxpush_msgs/msg/{path.stem}"))
    store.register(types)
    return store


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path)
    parser.add_argument("--messages", type=int, default=1_000_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--steps", type=int, default=150)
    args = parser.parse_args()
    if args.out.exists():
        sys.exit(f"{args.out} exists")

    store = project_store()
    Rotation = store.types[ROTATION]
    State = store.types[STATE]
    serialize = store.serialize_cdr
    rng = random.Random(args.seed)
    steps = args.steps
    per_episode = 2 * steps + 1
    episodes = -(-args.messages // per_episode)

    written = 0
    with Writer(args.out, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        rot_conn = writer.add_connection("/box_world/rotation", ROTATION, typestore=store)
        state_conn = writer.add_connection("/box_world/state", STATE, typestore=store)

        def state(ep, step, x, y, heading, reward, done, success, t):
            obs = np.zeros(9, dtype=np.float64)
            if abs(x - 12.0) < 3.5:
                obs[1 if y > 5.0 else 5] = 1.0
            obs[8] = heading / 180.0 - 1.0
            msg = State(episode=ep, step=step, state=obs, x_m=x, y_m=y, heading_deg=heading,
                        reward=reward, done=done, success=success)
            writer.write(state_conn, t, bytes(serialize(msg, STATE)))

        t = T0
        for ep in range(episodes):
            success = rng.random() < 0.7
            x, y, heading = 4.0, 5.0, 0.0
            lane = rng.choice((2.5, 7.5))  # the gap the team heads for
            # Where the box ends: past the finish line, or stuck somewhere short of it.
            x_end = rng.uniform(21.0, 21.8) if success else rng.uniform(5.0, 16.0)
            state(ep, 0, x, y, heading, 0.0, False, False, t)
            written += 1
            for step in range(steps):
                t += STEP_NS
                inside = 8.0 <= x <= 12.0
                weights = INSIDE_OK if (success and inside) else ANYWHERE
                units = rng.choices(range(len(weights)), weights)[0]
                rotation = units * UNIT_DEG * rng.choice((-1.0, 1.0))
                near_disc = math.hypot(x - 12.0, y - 5.0) < 4.5
                collided = rng.random() < (0.15 if near_disc else 0.05)
                ev = Rotation(episode=ep, step=step, rotation_deg=rotation, box_x_m=x, box_y_m=y,
                              heading_deg=heading, collided=collided, team_size=TEAM,
                              pushing_agents=TEAM)
                writer.write(rot_conn, t, bytes(serialize(ev, ROTATION)))
                if not collided:
                    heading = (heading + rotation) % 360.0
                    # Towards x_end along the chosen lane, with some jitter; in the field.
                    x += (x_end - x) / (steps - step) + rng.uniform(-0.05, 0.05)
                    y += 0.1 * (lane - y) + rng.uniform(-0.05, 0.05)
                    x = min(max(x, 0.6), 23.4)
                    y = min(max(y, 0.6), 9.4)
                last = step == steps - 1
                t += 1000  # the state follows its rotation event by a microsecond
                state(ep, step + 1, x, y, heading, -0.01, last, last and success, t)
                written += 2
    print(f"wrote {args.out}: {written} messages, {episodes} episodes of {steps} steps")
    return 0


if __name__ == "__main__":
    sys.exit(main())
