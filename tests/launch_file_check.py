#!/usr/bin/env python3
"""Exercises launch_scripts/boxpush.launch.py without ROS, for tests/launch_scripts.rs.

Usage: launch_file_check.py LAUNCH_FILE ARGS.json OUT.json

Puts minimal stand-ins for the `launch` package's classes in sys.modules (recording what
they are built with; the signatures are those of ROS 2 Jazzy's launch), imports the launch
file, builds its description, runs its OpaqueFunction with ARGS.json as the launch
configurations, and checks the event handlers: the world exiting 0 shuts the launch down,
any other exit raises (launch then exits 1), exits after shutdown are ignored. Also checks
that bad arguments are refused. Writes OUT.json: {"arguments": [...declared names...],
"nodes": [{"name", "cmd", "env", "output"}...]}. Exits 1 with a message on any failure.
"""

import importlib.util
import json
import sys
import types


class Recorded:
    def __init__(self, *args, **kwargs):
        self.args = args
        self.kwargs = kwargs


class LaunchDescription(Recorded):
    pass


class DeclareLaunchArgument(Recorded):
    pass


class OpaqueFunction(Recorded):
    pass


class ExecuteProcess(Recorded):
    pass


class RegisterEventHandler(Recorded):
    pass


class Shutdown(Recorded):
    pass


class OnProcessExit(Recorded):
    pass


class OnShutdown(Recorded):
    pass


def install_stand_ins():
    launch = types.ModuleType("launch")
    launch.LaunchDescription = LaunchDescription
    actions = types.ModuleType("launch.actions")
    for cls in (DeclareLaunchArgument, OpaqueFunction, ExecuteProcess, RegisterEventHandler,
                Shutdown):
        setattr(actions, cls.__name__, cls)
    handlers = types.ModuleType("launch.event_handlers")
    handlers.OnProcessExit = OnProcessExit
    handlers.OnShutdown = OnShutdown
    launch.actions = actions
    launch.event_handlers = handlers
    sys.modules.update({"launch": launch, "launch.actions": actions,
                        "launch.event_handlers": handlers})


class Context:
    def __init__(self, configurations):
        self.launch_configurations = configurations


class ExitEvent:
    def __init__(self, returncode):
        self.returncode = returncode


def fail(message):
    sys.exit(f"launch_file_check: {message}")


def main():
    if len(sys.argv) != 4:
        sys.exit(__doc__)
    install_stand_ins()
    spec = importlib.util.spec_from_file_location("boxpush_launch", sys.argv[1])
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    with open(sys.argv[2]) as f:
        values = json.load(f)

    description = module.generate_launch_description()
    if not isinstance(description, LaunchDescription):
        fail("generate_launch_description() did not return a LaunchDescription")
    entities = description.args[0]
    declared = [e.args[0] for e in entities if isinstance(e, DeclareLaunchArgument)]
    for e in entities:
        if isinstance(e, DeclareLaunchArgument) and not isinstance(
            e.kwargs.get("default_value"), str
        ):
            fail(f"argument {e.args[0]} has no string default")
    opaque = [e for e in entities if isinstance(e, OpaqueFunction)]
    if len(opaque) != 1:
        fail(f"expected one OpaqueFunction, got {len(opaque)}")
    # launch gives an OpaqueFunction every declared argument, defaults filled in.
    configurations = {e.args[0]: e.kwargs["default_value"] for e in entities
                      if isinstance(e, DeclareLaunchArgument)}
    configurations.update(values)
    actions = opaque[0].kwargs["function"](Context(configurations))

    processes = [a for a in actions if isinstance(a, ExecuteProcess)]
    exits = {}
    shutdown_handlers = []
    for a in actions:
        if not isinstance(a, RegisterEventHandler):
            continue
        handler = a.args[0]
        if isinstance(handler, OnProcessExit):
            exits[handler.kwargs["target_action"].kwargs["name"]] = handler.kwargs["on_exit"]
        elif isinstance(handler, OnShutdown):
            shutdown_handlers.append(handler.kwargs["on_shutdown"])
    names = [p.kwargs["name"] for p in processes]
    if sorted(exits) != sorted(names):
        fail(f"exit handlers for {sorted(exits)}, processes {names}")

    # A crashed agent (or a world that fails) raises, so launch exits 1.
    for name in names:
        try:
            exits[name](ExitEvent(1), None)
        except RuntimeError as err:
            if name not in str(err):
                fail(f"the error for {name} does not name it: {err}")
        else:
            fail(f"{name} exiting with 1 did not fail the launch")
        # That started the shutdown; later exits are the stop itself. Rebuild for the next.
        if exits[name](ExitEvent(-2), None) is not None:
            fail(f"an exit after shutdown started was not ignored ({name})")
        actions = opaque[0].kwargs["function"](Context(configurations))
        exits = {a.args[0].kwargs["target_action"].kwargs["name"]: a.args[0].kwargs["on_exit"]
                 for a in actions if isinstance(a, RegisterEventHandler)
                 and isinstance(a.args[0], OnProcessExit)}
    # The world finishing shuts the launch down cleanly.
    result = exits["world"](ExitEvent(0), None)
    if not (isinstance(result, list) and len(result) == 1 and isinstance(result[0], Shutdown)):
        fail(f"the world exiting 0 gave {result!r}, not a Shutdown")
    # So does Ctrl-C: after OnShutdown, an agent's exit is ignored.
    actions = opaque[0].kwargs["function"](Context(configurations))
    for a in actions:
        if isinstance(a, RegisterEventHandler) and isinstance(a.args[0], OnShutdown):
            a.args[0].kwargs["on_shutdown"](None, None)
    for a in actions:
        if isinstance(a, RegisterEventHandler) and isinstance(a.args[0], OnProcessExit):
            if a.args[0].kwargs["on_exit"](ExitEvent(-2), None) is not None:
                fail("an exit after Ctrl-C was not ignored")

    # Bad arguments are refused before anything starts.
    bad = [
        {"mode": "greedy", "weights": ""},
        {"team": "0"},
        {"team": "three"},
        {"domain_id": "233"},
        {"record": "maybe"},
        {"mode": "explore"},
    ]
    for change in bad:
        trial = dict(configurations)
        trial.update(change)
        try:
            module.node_commands(trial)
        except ValueError:
            continue
        fail(f"{change} was accepted")

    with open(sys.argv[3], "w") as f:
        json.dump({"arguments": declared,
                   "nodes": [{"name": p.kwargs["name"], "cmd": p.kwargs["cmd"],
                              "env": p.kwargs.get("additional_env", {}),
                              "output": p.kwargs.get("output")} for p in processes]}, f)


if __name__ == "__main__":
    main()
