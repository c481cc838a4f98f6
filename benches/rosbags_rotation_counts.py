#!/usr/bin/env python3
"""The Python peer of `boxpush analyze` for scripts/bench-analyze: the rotation counts per
magnitude inside and outside the learning region, read with rosbags as a lab script would.

Usage: rosbags_rotation_counts.py BAG [--config config/strong.yaml] [--csv OUT.csv]

Opens BAG (a bag directory or a bare .mcap) with rosbags' AnyReader (types from the schemas
in the file), deserializes every /box_world/rotation (RotationEvent) and /box_world/state
(BoxState) message and counts by the rule of nodes/analyst/src/action_map.rs:

- magnitude = round(|rotation_deg| / push.unit_rotation_deg);
- one event per (episode, step): repeats are dropped;
- an episode counts once one of its states says done, and only if one says success
  (analyst.action_map.successful_episodes_only; all episodes when it is false);
- collided (rejected) moves are counted apart from applied ones; magnitude 0 is no row;
- inside = the box centre lies in analyst.action_map.learning_region (a union of closed
  rectangles and polygons, edges inside).

Prints the time and messages/s of the read-and-count loop and writes --csv in the layout
of analyze's action_map_counts.csv (magnitude_units,degrees,inside,outside,collided_inside,
collided_outside), so the two can be compared number for number.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

try:
    from rosbags.highlevel import AnyReader
    from ruamel.yaml import YAML
except ImportError as err:  # pragma: no cover - environment problem
    sys.exit(f"rosbags is not importable from {sys.executable} ({err}); source scripts/env.sh")

ROTATION_TOPIC = "/box_world/rotation"
STATE_TOPIC = "/box_world/state"
ROOT = Path(__file__).resolve().parents[1]


def load_config(path: Path):
    cfg = YAML(typ="safe").load(path.read_text())
    unit = float(cfg["box_world"]["ros__parameters"]["push"]["unit_rotation_deg"])
    action_map = cfg["analyst"]["ros__parameters"]["action_map"]
    shapes = []
    for shape in action_map["learning_region"].values():
        if "rectangle_m" in shape:
            x0, x1, y0, y1 = (float(v) for v in shape["rectangle_m"])
            shapes.append(("rect", (x0, x1, y0, y1)))
        else:
            flat = [float(v) for v in shape["polygon_m"]]
            shapes.append(("poly", list(zip(flat[0::2], flat[1::2]))))
    return unit, shapes, bool(action_map["successful_episodes_only"])


def polygon_contains(corners, x, y):
    inside = False
    j = len(corners) - 1
    for i in range(len(corners)):
        xi, yi = corners[i]
        xj, yj = corners[j]
        cross = (xj - xi) * (y - yi) - (yj - yi) * (x - xi)
        if cross == 0.0 and min(xi, xj) <= x <= max(xi, xj) and min(yi, yj) <= y <= max(yi, yj):
            return True
        if (yi > y) != (yj > y) and x < xi + (y - yi) * (xj - xi) / (yj - yi):
            inside = not inside
        j = i
    return inside


def in_region(shapes, x, y):
    for kind, s in shapes:
        if kind == "rect":
            if s[0] <= x <= s[1] and s[2] <= y <= s[3]:
                return True
        elif polygon_contains(s, x, y):
            return True
    return False


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("bag", type=Path)
    parser.add_argument("--config", type=Path, default=ROOT / "config" / "strong.yaml")
    parser.add_argument("--csv", type=Path)
    args = parser.parse_args()
    unit, shapes, successful_only = load_config(args.config)

    started = time.perf_counter()
    messages = 0
    events = []  # (episode, magnitude, inside, collided)
    seen = set()
    ended = {}  # episode -> success
    with AnyReader([args.bag]) as reader:
        conns = [c for c in reader.connections if c.topic in (ROTATION_TOPIC, STATE_TOPIC)]
        for conn, _timestamp, raw in reader.messages(connections=conns):
            messages += 1
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic == ROTATION_TOPIC:
                key = (msg.episode, msg.step)
                if key in seen:
                    continue
                seen.add(key)
                magnitude = round(abs(msg.rotation_deg) / unit)
                inside = in_region(shapes, msg.box_x_m, msg.box_y_m)
                events.append((msg.episode, magnitude, inside, msg.collided))
            elif msg.done:
                ended[msg.episode] = ended.get(msg.episode, False) or msg.success

    counted = [e for e in events if not successful_only or ended.get(e[0], False)]
    largest = max((e[1] for e in counted), default=0)
    rows = [[0, 0, 0, 0] for _ in range(largest)]  # inside, outside, collided in, collided out
    for _episode, magnitude, inside, collided in counted:
        if magnitude == 0:
            continue
        rows[magnitude - 1][(2 if collided else 0) + (0 if inside else 1)] += 1
    elapsed = time.perf_counter() - started

    print(f"rosbags: {messages} messages read and counted in {elapsed:.2f} s, "
          f"{messages / elapsed:.0f} messages/s")
    print(f"counted: {len(counted)} events of {len(events)}; "
          f"{sum(1 for s in ended.values() if s)} of {len(ended)} ended episodes successful")
    lines = ["magnitude_units,degrees,inside,outside,collided_inside,collided_outside"]
    for m, (a, b, c, d) in enumerate(rows, start=1):
        degrees = m * unit
        lines.append(f"{m},{degrees:g},{a},{b},{c},{d}")
    if args.csv:
        args.csv.write_text("\n".join(lines) + "\n")
    else:
        print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
