#!/usr/bin/env python3
"""Checks boxpush's CDR bytes and type hashes against real ROS 2 Jazzy, for
tests/jazzy_msgs.rs: the boxpush_msgs types that the Jazzy toolchain generated
from msgs/ (scripts/jazzy-env.sh builds them), and the standard types boxpush
publishes for RViz and Foxglove as the Jazzy wheels ship them (builtin_interfaces,
std_msgs, geometry_msgs, sensor_msgs, visualization_msgs), serialized by rclpy
7.1.6.

Usage: jazzy_msgs.py DIR     (run with .venv-jazzy/bin/jazzy-python)

DIR/manifest.json lists cases {"name", "ros_type", "cdr", "json"}: a sample
value as JSON (field names as in the .msg file) and our CDR bytes of it. For
each case this builds the generated type from the JSON, and
- writes rclpy.serialization.serialize_message of it to DIR/<name>.rclpy.cdr
  (the Rust side compares the bytes and decodes them);
- lists the positions of the CDR alignment padding in those bytes, from the
  generated type's layout (rosidl SLOT_TYPES) and the CDR rules: Fast CDR
  leaves padding bytes unwritten (they hold whatever the buffer held) and
  rmw_fastrtps pads the end of a fixed-size type (no string or sequence
  anywhere in it: its "plain" types, whose size it takes as the maximum
  serialized size, a multiple of 4) to a multiple of 4, so only the other
  bytes can be compared;
- decodes our bytes with deserialize_message and compares every field with the
  JSON, bit for bit (floats by their IEEE bytes, so -0.0 is not 0.0; float32
  fields as float32).
It also reads the RIHS01 hash of every type from the type description files
rosidl_generator_type_description installed (share/boxpush_msgs/*/*.json, and
share/<pkg>/msg/<Type>.json of each standard type in the manifest, which also
list the hashes of the types it nests), and each standard type's .msg file
without its comments and blank lines (what a ros2msg reader and the hash use).

Writes DIR/report.json: {"cases": {name: {"padding": [byte positions], "end_padded": bool,
"problems": [...]}},
"hashes": {type name: "RIHS01_..."}, "definitions": {type name: "text"},
"rclpy": version}. Exits 0 when it could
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
    from rosidl_parser.definition import (AbstractGenericString, AbstractSequence, Array,
                                          BasicType, NamespacedType)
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


def compare_msg(where: str, want: dict, msg, problems: list) -> None:
    """Compares a decoded message with the JSON it should be, field by field as its
    generated type lays it out (rosidl SLOT_TYPES)."""
    names = list(msg.get_fields_and_field_types())
    if set(names) != set(want):
        problems.append(f"{where}: fields {sorted(names)} are not {sorted(want)}")
        return
    for name, slot in zip(names, msg.SLOT_TYPES):
        compare_slot(f"{where}.{name}", slot, want[name], getattr(msg, name), problems)


def compare_slot(where: str, slot, want, got, problems: list) -> None:
    if isinstance(slot, NamespacedType):
        compare_msg(where, want, got, problems)
    elif isinstance(slot, (AbstractSequence, Array)):
        got = list(got)
        if not isinstance(want, list) or len(want) != len(got):
            problems.append(f"{where}: {got!r} is not {want!r}")
            return
        for i, (w, g) in enumerate(zip(want, got)):
            compare_slot(f"{where}[{i}]", slot.value_type, w, g, problems)
    elif isinstance(slot, BasicType) and slot.typename in ("float", "double"):
        # float32 by its 4 IEEE bytes (the JSON holds the shortest text of the float32),
        # float64 by its 8: -0.0 is not 0.0.
        code = "<f" if slot.typename == "float" else "<d"
        if isinstance(got, bool) or not isinstance(got, (int, float)) or \
                math.isnan(float(got)) or struct.pack(code, float(want)) != struct.pack(code, float(got)):
            problems.append(f"{where}: {got!r} is not {want!r}")
    elif isinstance(slot, BasicType) and slot.typename == "boolean":
        if want is not got:
            problems.append(f"{where}: {got!r} is not {want!r}")
    else:
        got = got.item() if hasattr(got, "item") else got
        if type(got) is not type(want) or got != want:
            problems.append(f"{where}: {got!r} is not {want!r}")


# Sizes (and so CDR alignments) of the IDL basic types.
SIZES = {"boolean": 1, "octet": 1, "char": 1, "uint8": 1, "int8": 1, "uint16": 2, "int16": 2,
         "uint32": 4, "int32": 4, "float": 4, "uint64": 8, "int64": 8, "double": 8}
HEADER = 4  # the encapsulation header; CDR aligns relative to the byte after it


def fixed_size(slot) -> bool:
    """Whether a type (a message, or a field's slot type) has no string or sequence in it."""
    if hasattr(slot, "SLOT_TYPES"):
        return all(fixed_size(s) for s in slot.SLOT_TYPES)
    if isinstance(slot, NamespacedType):
        module = importlib.import_module(".".join(slot.namespaces))
        return fixed_size(getattr(module, slot.name))
    if isinstance(slot, Array):
        return fixed_size(slot.value_type)
    return isinstance(slot, BasicType)


def padding(msg) -> list:
    """Byte positions (counting the header) of the alignment padding in msg's XCDR1 bytes,
    the end's included when rmw_fastrtps pads it (fixed-size types)."""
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
        if isinstance(slot, AbstractGenericString):
            # A 4-byte length (the NUL included), the UTF-8 bytes, then the NUL.
            return align(pos, 4) + 4 + len(value.encode("utf-8")) + 1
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
    if fixed_size(msg):
        align(end, 4)
    return pad


def type_hashes(path: str, found: dict) -> None:
    """Adds every hash a type description file lists (its type and those it nests)."""
    with open(path) as f:
        description = json.load(f)
    for entry in description["type_hashes"]:
        found[entry["type_name"]] = entry["hash_string"]


def hashes(standard_types: list) -> dict:
    share = get_package_share_directory("boxpush_msgs")
    found = {}
    for kind in ("msg", "srv"):
        folder = os.path.join(share, kind)
        for name in sorted(os.listdir(folder)):
            if name.endswith(".json"):
                type_hashes(os.path.join(folder, name), found)
    for ros_type in standard_types:
        package, kind, name = ros_type.split("/")
        type_hashes(os.path.join(get_package_share_directory(package), kind, f"{name}.json"), found)
    return found


def definition(ros_type: str) -> str:
    """The type's .msg file as the wheel installed it, without comments, trailing blanks
    and empty lines (none of these types has a '#' inside a string constant)."""
    package, kind, name = ros_type.split("/")
    with open(os.path.join(get_package_share_directory(package), kind, f"{name}.msg")) as f:
        lines = [line.split("#", 1)[0].rstrip() for line in f]
    return "".join(f"{line}\n" for line in lines if line.strip())


def main() -> int:
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    folder = sys.argv[1]
    with open(os.path.join(folder, "manifest.json")) as f:
        manifest = json.load(f)
    standard = sorted({case["ros_type"] for case in manifest
                       if not case["ros_type"].startswith("boxpush_msgs/")})
    report = {"cases": {}, "hashes": hashes(standard),
              "definitions": {t: definition(t) for t in standard}, "rclpy": None}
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
        compare_msg(case["name"], value, deserialize_message(ours, cls), problems)
        pad = padding(msg)
        report["cases"][case["name"]] = {"padding": pad, "end_padded": fixed_size(msg),
                                         "problems": problems}
        differ = [i for i in range(max(len(ours), len(theirs)))
                  if i >= len(ours) or i >= len(theirs) or ours[i] != theirs[i]]
        print(f"{case['name']}: {len(ours)} bytes ours, {len(theirs)} rclpy's, differing at "
              f"{differ} (padding {pad}); {len(problems)} decoding problems", flush=True)
    with open(os.path.join(folder, "report.json"), "w") as f:
        json.dump(report, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
