#!/usr/bin/env python3
"""Checks boxpush's CDR bytes and type hashes against real ROS 2 Jazzy, for
tests/jazzy_msgs.rs: the boxpush_msgs types that the Jazzy toolchain generated
from msgs/ (scripts/jazzy-env.sh builds them), serialized by rclpy 7.1.6.

Usage: jazzy_msgs.py DIR     (run with .venv-jazzy/bin/jazzy-python)

DIR/manifest.json lists cases {"name", "ros_type", "cdr", "json"}: a sample
value as JSON (field names as in the .msg file) and our CDR bytes of it. For
each case this builds the generated type from the JSON, and
- writes rclpy.serialization.serialize_message of it to DIR/<name>.rclpy.cdr
  (the Rust side compares the bytes and decodes them);
- lists the positions of the CDR alignment padding in those bytes, from the
  generated type's layout (rosidl SLOT_TYPES) and the CDR rules: Fast CDR
  leaves padding bytes unwritten (they hold whatever the buffer held) and
  rmw_fastrtps pads the end to a multiple of 4, so only the other bytes can be
  compared;
- decodes our bytes with deserialize_message and compares every field with the
  JSON, bit for bit (floats by their IEEE bytes, so -0.0 is not 0.0).
It also reads the RIHS01 hash of every type from the type description files
rosidl_generator_type_description installed (share/boxpush_msgs/*/*.json).

Writes DIR/report.json: {"cases": {name: {"padding": [byte positions], "problems": [...]}},
"hashes": {type name: "RIHS01_..."}, "rclpy": version}. Exits 0 when it could
check everything (mismatches are reported, for the Rust side to judge), 2 on
a set-up problem.
"""

import importlib
import json
import math
import os
import struct
import sys

try:
    import rclpy
    from rosidl_parser.definition import AbstractSequence, Array, BasicType, NamespacedType
    from rclpy.serialization import deserialize_message, serialize_message
    from ament_index_python.packages import get_package_share_directory
except ImportError as err:  # pragma: no cover - environment problem
    sys.exit(f"rclpy is not importable from {sys.executable} ({err}); run scripts/jazzy-env.sh")


def message_class(ros_type: str):
    """boxpush_msgs/msg/BoxState or boxpush_msgs/srv/ResetWorld_Request -> the class."""
    package, kind, name = ros_type.split("/")
    module = importlib.import_module(f"{package}.{kind}")
    if kind == "srv":
        service, part = name.rsplit("_", 1)
        return getattr(getattr(module, service), part)
    return getattr(module, name)


def nested_class(field_type: str):
    """The class of a nested message field type such as sequence<boxpush_msgs/EntropyRow>."""
    inner = field_type
    for prefix in ("sequence<", "array<"):
        if inner.startswith(prefix):
            inner = inner[len(prefix):].split(",")[0].rstrip(">")
    if "/" not in inner:
        return None
    package, name = inner.split("/")
    return getattr(importlib.import_module(f"{package}.msg"), name)


def build(cls, value: dict):
    msg = cls()
    fields = cls.get_fields_and_field_types()
    if set(fields) != set(value):
        raise ValueError(f"{cls.__name__}: JSON fields {sorted(value)} are not {sorted(fields)}")
    for field, field_type in fields.items():
        v = value[field]
        nested = nested_class(field_type)
        if nested is not None:
            v = [build(nested, x) for x in v] if isinstance(v, list) else build(nested, v)
        setattr(msg, field, v)
    return msg


def plain(msg):
    """The message as JSON-like values (numpy and array.array become lists)."""
    out = {}
    for field in msg.get_fields_and_field_types():
        v = getattr(msg, field)
        if hasattr(v, "get_fields_and_field_types"):
            v = plain(v)
        elif not isinstance(v, (bool, int, float, str)):
            v = [plain(x) if hasattr(x, "get_fields_and_field_types") else x.item()
                 if hasattr(x, "item") else x for x in v]
        out[field] = v
    return out


def compare(where: str, want, got, problems: list) -> None:
    if isinstance(want, dict):
        for k in want:
            compare(f"{where}.{k}", want[k], got.get(k), problems)
    elif isinstance(want, list):
        if not isinstance(got, list) or len(want) != len(got):
            problems.append(f"{where}: {got!r} is not {want!r}")
            return
        for i, (w, g) in enumerate(zip(want, got)):
            compare(f"{where}[{i}]", w, g, problems)
    elif isinstance(want, bool) or isinstance(got, bool):
        if want is not got:
            problems.append(f"{where}: {got!r} is not {want!r}")
    elif isinstance(want, float) or isinstance(got, float):
        if not isinstance(got, (int, float)) or math.isnan(float(got)) or \
                struct.pack("<d", float(want)) != struct.pack("<d", float(got)):
            problems.append(f"{where}: {got!r} is not {want!r}")
    elif want != got:
        problems.append(f"{where}: {got!r} is not {want!r}")


# Sizes (and so CDR alignments) of the IDL basic types.
SIZES = {"boolean": 1, "octet": 1, "char": 1, "uint8": 1, "int8": 1, "uint16": 2, "int16": 2,
         "uint32": 4, "int32": 4, "float": 4, "uint64": 8, "int64": 8, "double": 8}
HEADER = 4  # the encapsulation header; CDR aligns relative to the byte after it


def padding(msg) -> list:
    """Byte positions (counting the header) of the alignment padding in msg's XCDR1 bytes."""
    pad = []

    def align(pos: int, n: int) -> int:
        while pos % n:
            pad.append(HEADER + pos)
            pos += 1
        return pos

    def field(slot, value, pos: int) -> int:
        if isinstance(slot, BasicType):
            n = SIZES[slot.typename]
            return align(pos, n) + n
        if isinstance(slot, NamespacedType):
            return struct_(value, pos)
        if isinstance(slot, AbstractSequence):
            pos = align(pos, 4) + 4
        elif not isinstance(slot, Array):
            raise ValueError(f"no layout for {slot!r}")
        for x in value:
            pos = field(slot.value_type, x, pos)
        return pos

    def struct_(m, pos: int) -> int:
        for name, slot in zip(m.get_fields_and_field_types(), m.SLOT_TYPES):
            pos = field(slot, getattr(m, name), pos)
        return pos

    end = struct_(msg, 0)
    align(end, 4)
    return pad


def hashes() -> dict:
    share = get_package_share_directory("boxpush_msgs")
    found = {}
    for kind in ("msg", "srv"):
        folder = os.path.join(share, kind)
        for name in sorted(os.listdir(folder)):
            if not name.endswith(".json"):
                continue
            with open(os.path.join(folder, name)) as f:
                description = json.load(f)
            for entry in description["type_hashes"]:
                found[entry["type_name"]] = entry["hash_string"]
    return found


def main() -> int:
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    folder = sys.argv[1]
    with open(os.path.join(folder, "manifest.json")) as f:
        manifest = json.load(f)
    report = {"cases": {}, "hashes": hashes(), "rclpy": None}
    try:
        from importlib.metadata import version
        report["rclpy"] = version("ros-rclpy")
    except Exception:  # noqa: BLE001 - the version is only informative
        pass
    for case in manifest:
        cls = message_class(case["ros_type"])
        with open(os.path.join(folder, case["json"])) as f:
            value = json.load(f)
        with open(os.path.join(folder, case["cdr"]), "rb") as f:
            ours = f.read()
        msg = build(cls, value)
        theirs = serialize_message(msg)
        with open(os.path.join(folder, f"{case['name']}.rclpy.cdr"), "wb") as f:
            f.write(theirs)
        problems = []
        compare(case["name"], value, plain(deserialize_message(ours, cls)), problems)
        pad = padding(msg)
        report["cases"][case["name"]] = {"padding": pad, "problems": problems}
        differ = [i for i in range(max(len(ours), len(theirs)))
                  if i >= len(ours) or i >= len(theirs) or ours[i] != theirs[i]]
        print(f"{case['name']}: {len(ours)} bytes ours, {len(theirs)} rclpy's, differing at "
              f"{differ} (padding {pad}); {len(problems)} decoding problems", flush=True)
    with open(os.path.join(folder, "report.json"), "w") as f:
        json.dump(report, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
