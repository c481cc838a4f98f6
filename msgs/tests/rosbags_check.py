#!/usr/bin/env python3
"""Check boxpush_msgs' CDR bytes and schema texts with rosbags, an independent implementation.

Usage: rosbags_check.py CASE_DIR

CASE_DIR holds manifest.json (written by msgs/tests/rosbags_interop.rs): a list of cases,
each {"name", "ros_type", "cdr", "json", "schema"} naming files in CASE_DIR. For each case
this script

  1. decodes the CDR bytes (encapsulation header included) with the types rosbags parsed
     from msgs/msg/*.msg and msgs/srv/*.srv, and compares every field with the JSON
     (field names in .msg order, types, and values: floats bit for bit);
  2. parses the first section of the embedded schema text, checks it is the interface
     file's text and defines the same type, then parses the whole schema text (with its
     dependencies) into an empty store, as rosbags' AnyReader does for an MCAP file, and
     decodes the bytes again with those types;
  3. re-encodes the decoded value with rosbags and writes it to <name>.rosbags.cdr, so the
     Rust side can decode rosbags' own bytes.

It prints "ok <name>" and "ok schema <name>" per case, and exits non-zero naming the type
and field on any mismatch, or when an interface file has no case.
"""

from __future__ import annotations

import json
import math
import struct
import sys
from pathlib import Path

try:
    from rosbags.interfaces import Nodetype
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    from rosbags.typesys.msg import normalize_msgtype
except ImportError as err:  # pragma: no cover - environment problem
    sys.exit(f"rosbags is not importable from {sys.executable} ({err}); run scripts/test")

PACKAGE = "boxpush_msgs"
DELIMITER = "=" * 80
INTERFACE_DIR = Path(__file__).resolve().parent.parent

errors: list[str] = []


def fail(where: str, what: str) -> None:
    errors.append(f"MISMATCH {where}: {what}")
    print(f"MISMATCH {where}: {what}", file=sys.stderr)


def split_srv(text: str) -> tuple[str, str]:
    """Request and response texts of a .srv file (split at its `---` line)."""
    lines = text.splitlines(keepends=True)
    for i, line in enumerate(lines):
        if line.rstrip() == "---":
            return "".join(lines[:i]), "".join(lines[i + 1 :])
    return text, ""


def interface_texts() -> dict[str, str]:
    """ROS type name -> definition text of every message in msg/ and srv/."""
    texts = {}
    for path in sorted((INTERFACE_DIR / "msg").glob("*.msg")):
        texts[f"{PACKAGE}/msg/{path.stem}"] = path.read_text()
    for path in sorted((INTERFACE_DIR / "srv").glob("*.srv")):
        request, response = split_srv(path.read_text())
        texts[f"{PACKAGE}/srv/{path.stem}_Request"] = request
        texts[f"{PACKAGE}/srv/{path.stem}_Response"] = response
    return texts


def parse(text: str, ros_type: str, where: str) -> dict:
    """rosbags' types for a definition text. rosbags files every type under a `msg/` path
    (`pkg/srv/Foo_Request` becomes `pkg/srv/msg/Foo_Request`), so a service part is put back
    under its ROS 2 name."""
    try:
        types = get_types_from_msg(text, ros_type)
    except Exception as err:  # rosbags raises its own error types
        fail(where, f"rosbags cannot parse the definition: {err}")
        return {}
    misfiled = normalize_msgtype(ros_type)
    if misfiled != ros_type and misfiled in types:
        types[ros_type] = types.pop(misfiled)
    return types


def bits(value: float) -> bytes:
    return struct.pack("<d", value)


def compare_base(where: str, typ: str, expected, actual) -> None:
    if typ == "bool":
        ok = isinstance(actual, bool) and isinstance(expected, bool) and actual == expected
    elif typ in ("float32", "float64"):
        ok = (
            isinstance(actual, float)
            and isinstance(expected, (int, float))
            and not isinstance(expected, bool)
            and (bits(actual) == bits(float(expected)) or (math.isnan(actual) and math.isnan(expected)))
        )
    elif typ == "string":
        ok = isinstance(actual, str) and actual == expected
    else:  # integer types
        ok = (
            isinstance(actual, int)
            and not isinstance(actual, bool)
            and isinstance(expected, int)
            and not isinstance(expected, bool)
            and actual == expected
        )
    if not ok:
        fail(where, f"{typ}: expected {expected!r}, decoded {actual!r} ({type(actual).__name__})")


def compare_value(where: str, desc, expected, actual, store) -> None:
    kind, args = desc
    if kind == Nodetype.BASE:
        compare_base(where, args[0], expected, actual)
    elif kind == Nodetype.NAME:
        compare_message(where, args, expected, actual, store)
    elif kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
        subdesc, count = args
        items = actual.tolist() if hasattr(actual, "tolist") else list(actual)
        if not isinstance(expected, list):
            fail(where, f"expected {expected!r} in the JSON, not a list")
            return
        if kind == Nodetype.ARRAY and len(items) != count:
            fail(where, f"fixed array of {count} decoded with {len(items)} elements")
        if len(items) != len(expected):
            fail(where, f"expected {len(expected)} elements, decoded {len(items)}")
            return
        for i, (e, a) in enumerate(zip(expected, items)):
            compare_value(f"{where}[{i}]", subdesc, e, a, store)
    else:
        fail(where, f"unexpected field kind {desc!r}")


def compare_message(where: str, ros_type: str, expected, actual, store) -> None:
    if not isinstance(expected, dict):
        fail(where, f"expected {expected!r} in the JSON, not an object")
        return
    fields = store.fielddefs[ros_type][1]
    names = [name for name, _ in fields]
    if list(expected) != names:
        fail(where, f"JSON fields {list(expected)} are not the .msg fields {names} in order")
    for name, desc in fields:
        if name not in expected:
            continue
        compare_value(f"{where}.{name}", desc, expected[name], getattr(actual, name), store)


def main() -> int:
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    case_dir = Path(sys.argv[1])
    cases = json.loads((case_dir / "manifest.json").read_text())

    # 1. Every interface file parses, and the whole set registers in a Jazzy store.
    texts = interface_texts()
    store = get_typestore(Stores.ROS2_JAZZY)
    types: dict = {}
    for ros_type, text in texts.items():
        types.update(parse(text, ros_type, ros_type))
    try:
        store.register(types)
    except Exception as err:
        fail("register", f"rosbags refuses the types: {err}")
    if errors:
        return 1
    print(f"parsed {len(texts)} interface definitions: {', '.join(sorted(texts))}")

    covered = {case["ros_type"] for case in cases}
    for missing in sorted(set(texts) - covered):
        fail(missing, "no sample value was checked for this interface file")
    for unknown in sorted(covered - set(texts)):
        fail(unknown, "a sample names a type that no interface file defines")

    for case in cases:
        name, ros_type = case["name"], case["ros_type"]
        if ros_type not in texts:
            continue
        raw = (case_dir / case["cdr"]).read_bytes()
        expected = json.loads((case_dir / case["json"]).read_text())
        n_errors = len(errors)

        # 2. Decode the Rust bytes and compare every field.
        try:
            decoded = store.deserialize_cdr(raw, ros_type)
        except Exception as err:
            fail(name, f"rosbags cannot decode the {len(raw)} CDR bytes: {err}")
            continue
        print(f"decoded {name}: {decoded!r}")
        compare_message(name, ros_type, expected, decoded, store)

        # 3. rosbags' own encoding, for the Rust side to decode.
        (case_dir / f"{name}.rosbags.cdr").write_bytes(bytes(store.serialize_cdr(decoded, ros_type)))
        if len(errors) == n_errors:
            print(f"ok {name}")

        # 4. The schema text, as rosbag2 would store it in MCAP.
        n_errors = len(errors)
        schema = (case_dir / case["schema"]).read_text()
        sections = schema.split(f"\n{DELIMITER}\n")
        first = sections[0]
        if first != texts[ros_type]:
            fail(f"{name} schema", "first section is not the interface file's text")
        own = parse(first, ros_type, f"{name} schema")
        if ros_type in own and own[ros_type] != types[ros_type]:
            fail(f"{name} schema", f"first section defines {own[ros_type]!r}, not {types[ros_type]!r}")
        for section in sections[1:]:
            header, _, _ = section.partition("\n")
            if not header.startswith(f"MSG: {PACKAGE}/") or "/msg/" in header:
                fail(f"{name} schema", f"dependency header {header!r} is not 'MSG: {PACKAGE}/<Type>'")
        full = parse(schema, ros_type, f"{name} schema")
        schema_store = get_typestore(Stores.EMPTY)
        try:
            schema_store.register(full)
            again = schema_store.deserialize_cdr(raw, ros_type)
            compare_message(f"{name} (schema types)", ros_type, expected, again, schema_store)
            if schema_store.hash_rihs01(ros_type) != store.hash_rihs01(ros_type):
                fail(f"{name} schema", "its types hash differently from the interface files'")
        except Exception as err:
            fail(f"{name} schema", f"rosbags cannot use the schema's types: {err}")
        if len(errors) == n_errors:
            print(f"ok schema {name} ({store.hash_rihs01(ros_type)})")

    if errors:
        print(f"{len(errors)} mismatch(es)", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
