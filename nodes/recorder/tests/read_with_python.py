#!/usr/bin/env python3
"""Check boxpush_recorder's bags with independent readers, and write bags for it to read.

Usage:
  read_with_python.py read CASE_DIR    check the bag described by CASE_DIR/expected.json
  read_with_python.py write CASE_DIR   write bags of CASE_DIR/input.json's messages

expected.json (written by tests/python_readers.rs):
  {"bag_dir": ..., "mcap": ..., "messages": [{"topic", "type", "log_time_ns", "value"}],
   "qos_depth": {topic: depth}}
`read` checks that
  1. rosbags' AnyReader opens the bag directory and decodes every message (types registered
     only from the schemas embedded in the file) to the values written;
  2. AnyReader does the same with the bare .mcap file;
  3. rosbags' rosbag2 Reader sees metadata.yaml's counts, times, QoS and type hashes, and each
     type hash is what rosbags itself computes (hash_rihs01) from the interface files;
  4. mcap-ros2-support decodes every message too (DecoderFactory via make_reader, and
     read_ros2_messages);
  5. rosbags decodes every message with its own Jazzy typestore (Stores.ROS2_JAZZY: the
     standard types such as visualization_msgs/msg/MarkerArray, tf2_msgs/msg/TFMessage and
     sensor_msgs/msg/Image as rosbags defines them, not from the bag's schemas; boxpush_msgs
     from msgs/msg) to the values written, and its serialize_cdr gives the stored bytes back,
     byte for byte.
Hashes (3) and values are compared with that same store. Floats compare bit for bit,
float32 fields as float32.
`write` writes CASE_DIR/bag_mcap and CASE_DIR/bag_sqlite3 with rosbags' Writer (metadata
version 9), types from rosbags' Jazzy typestore and msgs/msg/*.msg (get_types_from_msg), the
messages in the order given.

Prints "ok <check>" per check and exits non-zero naming the message and field on a mismatch.
"""

from __future__ import annotations

import json
import math
import struct
import sys
from pathlib import Path

try:
    import numpy as np
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from mcap_ros2.reader import read_ros2_messages
    from rosbags.highlevel import AnyReader
    from rosbags.interfaces import Nodetype
    from rosbags.rosbag2 import Reader, StoragePlugin, Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
except ImportError as err:  # pragma: no cover - environment problem
    sys.exit(f"rosbags or mcap-ros2-support is not importable from {sys.executable} ({err}); run scripts/test")

MSG_DIR = Path(__file__).resolve().parents[3] / "msgs" / "msg"
DTYPES = {
    "bool": np.bool_,
    "int8": np.int8,
    "uint8": np.uint8,
    "int16": np.int16,
    "uint16": np.uint16,
    "int32": np.int32,
    "uint32": np.uint32,
    "int64": np.int64,
    "uint64": np.uint64,
    "float32": np.float32,
    "float64": np.float64,
}

errors: list[str] = []


def fail(where: str, what: str) -> None:
    errors.append(f"MISMATCH {where}: {what}")
    print(f"MISMATCH {where}: {what}", file=sys.stderr)


def project_store():
    """rosbags' ROS 2 Jazzy typestore (the standard types) with boxpush_msgs registered from
    the interface files."""
    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for path in sorted(MSG_DIR.glob("*.msg")):
        types.update(get_types_from_msg(path.read_text(), f"boxpush_msgs/msg/{path.stem}"))
    store.register(types)
    return store


class F32(float):
    """The value of a float32 field (a double holding it exactly), compared as float32."""


def plain(store, typename: str, msg):
    """A decoded message as JSON-like values, fields read by name (works for rosbags'
    dataclasses and mcap_ros2's dynamic objects alike)."""
    out = {}
    for name, desc in store.fielddefs[typename][1]:
        out[name] = plain_field(store, desc, getattr(msg, name))
    return out


def plain_field(store, desc, value):
    kind, args = desc
    if kind == Nodetype.BASE:
        value = value.item() if hasattr(value, "item") else value
        return F32(value) if args[0] == "float32" else value
    if kind == Nodetype.NAME:
        return plain(store, args, value)
    sub, _count = args
    items = value.tolist() if hasattr(value, "tolist") else list(value)
    return [plain_field(store, sub, x) for x in items]


def same(where: str, expected, actual) -> None:
    """Compares values exactly: floats bit for bit, bools as bools, ints as ints."""
    if isinstance(expected, dict):
        # The JSON's key order is serde_json's (sorted); msgs/tests checks field order.
        if not isinstance(actual, dict) or sorted(expected) != sorted(actual):
            fail(where, f"fields {sorted(actual) if isinstance(actual, dict) else actual!r}, expected {sorted(expected)}")
            return
        for key in expected:
            same(f"{where}.{key}", expected[key], actual[key])
    elif isinstance(expected, list):
        if not isinstance(actual, list) or len(actual) != len(expected):
            fail(where, f"{actual!r}, expected {expected!r}")
            return
        for i, (e, a) in enumerate(zip(expected, actual)):
            same(f"{where}[{i}]", e, a)
    elif isinstance(expected, bool):
        if not isinstance(actual, bool) or actual != expected:
            fail(where, f"{actual!r}, expected {expected!r}")
    elif isinstance(actual, F32):
        # The JSON holds the float32's shortest text; both round to the same float32.
        if not isinstance(expected, (int, float)) or isinstance(expected, bool) or \
                struct.pack("<f", float(actual)) != struct.pack("<f", float(expected)):
            fail(where, f"float32 {actual!r}, expected {expected!r}")
    elif isinstance(expected, float) or isinstance(actual, float):
        ok = isinstance(actual, (int, float)) and not isinstance(actual, bool)
        if ok:
            a, e = float(actual), float(expected)
            ok = struct.pack("<d", a) == struct.pack("<d", e) or (math.isnan(a) and math.isnan(e))
        if not ok:
            fail(where, f"{actual!r}, expected {expected!r}")
    elif isinstance(expected, int):
        if not isinstance(actual, int) or isinstance(actual, bool) or actual != expected:
            fail(where, f"{actual!r}, expected {expected!r}")
    elif actual != expected:
        fail(where, f"{actual!r}, expected {expected!r}")


def canonical(items):
    """(time, topic, value) sorted by time then topic then value, for readers whose order of
    equal timestamps is their own."""
    return sorted(items, key=lambda x: (x[0], x[1], json.dumps(x[2], sort_keys=True)))


def compare_all(label: str, expected, got) -> None:
    times = [t for t, _, _ in got]
    if times != sorted(times):
        fail(label, "messages are not in log-time order")
    if len(got) != len(expected):
        fail(label, f"{len(got)} messages, expected {len(expected)}")
        return
    for i, (e, g) in enumerate(zip(canonical(expected), canonical(got))):
        if e[0] != g[0] or e[1] != g[1]:
            fail(f"{label} message {i}", f"at {g[0]} on {g[1]}, expected at {e[0]} on {e[1]}")
            continue
        same(f"{label} message {i} ({e[1]} at {e[0]})", e[2], g[2])


def read(case_dir: Path) -> int:
    case = json.loads((case_dir / "expected.json").read_text())
    expected = [(m["log_time_ns"], m["topic"], m["value"]) for m in case["messages"]]
    types = {m["topic"]: m["type"] for m in case["messages"]}
    ours = project_store()

    # 1, 2: AnyReader on the directory and on the bare file.
    for label, path in (("AnyReader directory", case["bag_dir"]), ("AnyReader mcap file", case["mcap"])):
        n = len(errors)
        try:
            with AnyReader([Path(path)]) as reader:
                got = []
                for conn, timestamp, raw in reader.messages():
                    msg = reader.deserialize(raw, conn.msgtype)
                    got.append((timestamp, conn.topic, plain(reader.typestore, conn.msgtype, msg)))
                    if conn.msgtype != types.get(conn.topic):
                        fail(label, f"{conn.topic} has type {conn.msgtype}")
        except Exception as err:  # rosbags raises its own error types
            fail(label, f"cannot read {path}: {err!r}")
            continue
        compare_all(label, expected, got)
        if len(errors) == n:
            print(f"ok {label} ({len(got)} messages)")

    # 3: metadata as rosbags' rosbag2 Reader sees it.
    n = len(errors)
    with Reader(Path(case["bag_dir"])) as reader:
        if reader.message_count != len(expected):
            fail("Reader", f"message_count {reader.message_count}")
        start = min(t for t, _, _ in expected)
        end = max(t for t, _, _ in expected)
        # rosbags reports end and duration one nanosecond past the last message.
        if (reader.start_time, reader.end_time, reader.duration) != (start, end + 1, end - start + 1):
            fail("Reader", f"times {reader.start_time}, {reader.end_time}, {reader.duration}")
        if reader.ros_distro != "jazzy":
            fail("Reader", f"ros_distro {reader.ros_distro!r}")
        for conn in reader.connections:
            count = sum(1 for _, topic, _ in expected if topic == conn.topic)
            if conn.msgcount != count:
                fail("Reader", f"{conn.topic}: msgcount {conn.msgcount}, expected {count}")
            want = ours.hash_rihs01(conn.msgtype)
            if conn.digest != want:
                fail("Reader", f"{conn.topic}: type_description_hash {conn.digest}, rosbags computes {want}")
            depth = case["qos_depth"].get(conn.topic)
            qos = conn.ext.offered_qos_profiles
            if depth is None:
                if qos:
                    fail("Reader", f"{conn.topic}: expected no QoS profiles, got {qos!r}")
            elif len(qos) != 1 or qos[0].depth != depth or qos[0].history.name != "KEEP_LAST" \
                    or qos[0].reliability.name != "RELIABLE":
                fail("Reader", f"{conn.topic}: QoS {qos!r}, expected keep_last {depth} reliable")
    if len(errors) == n:
        print("ok Reader metadata and type hashes")

    # 5: rosbags' own Jazzy types, not the bag's schemas; and its encoding of them.
    label = "rosbags Jazzy typestore"
    n = len(errors)
    got = []
    with Reader(Path(case["bag_dir"])) as reader:
        for conn, timestamp, raw in reader.messages():
            try:
                msg = ours.deserialize_cdr(raw, conn.msgtype)
                again = bytes(ours.serialize_cdr(msg, conn.msgtype))
            except Exception as err:
                fail(label, f"{conn.topic} at {timestamp}: {conn.msgtype} does not decode: {err!r}")
                continue
            if again != bytes(raw):
                fail(label, f"{conn.topic} at {timestamp}: serialize_cdr gives other bytes "
                            f"({len(again)}, stored {len(raw)})")
            got.append((timestamp, conn.topic, plain(ours, conn.msgtype, msg)))
    compare_all(label, expected, got)
    if len(errors) == n:
        print(f"ok {label} ({len(got)} messages)")

    # 4: mcap-ros2-support.
    for label in ("mcap_ros2 DecoderFactory", "mcap_ros2 read_ros2_messages"):
        n = len(errors)
        got = []
        try:
            if label.endswith("DecoderFactory"):
                with open(case["mcap"], "rb") as f:
                    reader = make_reader(f, decoder_factories=[DecoderFactory()])
                    if reader.get_header().profile != "ros2":
                        fail(label, f"profile {reader.get_header().profile!r}")
                    for schema, channel, message, ros_msg in reader.iter_decoded_messages(log_time_order=True):
                        got.append((message.log_time, channel.topic, plain(ours, schema.name, ros_msg)))
            else:
                for m in read_ros2_messages(case["mcap"]):
                    got.append((m.log_time_ns, m.channel.topic, plain(ours, m.schema.name, m.ros_msg)))
        except Exception as err:
            fail(label, f"cannot read {case['mcap']}: {err!r}")
            continue
        compare_all(label, expected, got)
        if len(errors) == n:
            print(f"ok {label} ({len(got)} messages)")
    return report()


def build(store, typename: str, value):
    cls = store.types[typename]
    return cls(**{name: build_field(store, desc, value[name]) for name, desc in store.fielddefs[typename][1]})


def build_field(store, desc, value):
    kind, args = desc
    if kind == Nodetype.BASE:
        typ = args[0]
        if typ == "bool":
            return bool(value)
        if typ.startswith("float"):
            return float(value)
        if typ in ("string", "wstring"):
            return str(value)
        return int(value)
    if kind == Nodetype.NAME:
        return build(store, args, value)
    sub, _count = args
    if sub[0] == Nodetype.BASE and sub[1][0] in DTYPES:
        return np.array(value, dtype=DTYPES[sub[1][0]])
    return [build_field(store, sub, x) for x in value]


def write(case_dir: Path) -> int:
    case = json.loads((case_dir / "input.json").read_text())
    store = project_store()
    for plugin in (StoragePlugin.MCAP, StoragePlugin.SQLITE3):
        out = case_dir / f"bag_{plugin.name.lower()}"
        connections = {}
        with Writer(out, version=9, storage_plugin=plugin) as writer:
            for m in case["messages"]:
                key = (m["topic"], m["type"])
                if key not in connections:
                    connections[key] = writer.add_connection(m["topic"], m["type"], typestore=store)
                msg = build(store, m["type"], m["value"])
                writer.write(connections[key], m["log_time_ns"], bytes(store.serialize_cdr(msg, m["type"])))
        print(f"ok wrote {out} ({len(case['messages'])} messages)")
    return report()


def report() -> int:
    if errors:
        print(f"{len(errors)} mismatch(es)", file=sys.stderr)
        return 1
    return 0


def main() -> int:
    if len(sys.argv) != 3 or sys.argv[1] not in ("read", "write"):
        sys.exit(__doc__)
    case_dir = Path(sys.argv[2])
    return read(case_dir) if sys.argv[1] == "read" else write(case_dir)


if __name__ == "__main__":
    sys.exit(main())
