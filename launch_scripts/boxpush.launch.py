"""The boxpush node set for `ros2 launch` on a ROS 2 Jazzy machine.

    ros2 launch launch_scripts/boxpush.launch.py weights:=runs/train/strong__team10__seed2 \
        team:=10 episodes:=10 seed:=0 domain_id:=7

The nodes are the `boxpush` executable's subcommands (a cargo binary, not a colcon package,
so each is an ExecuteProcess rather than a launch_ros Node): `boxpush record` (record:=true),
`boxpush analyst` (unless analyst:=false), one `boxpush agent --id I` per team member and
`boxpush world`, on one ROS domain. Each agent writes OUT/logs/agent_<i>.node.log, the world
its step log to OUT/steps.csv, the recorder its bag to OUT/bag. When the world has run its
episodes, launch shuts down (SIGINT to the rest); a node that exits with an error or dies
from a signal shuts the launch down and makes `ros2 launch` exit non-zero (1). Ctrl-C stops
every node (launch sends SIGINT, then SIGTERM after sigterm_timeout).

Launch arguments: config, team, weights, episodes, seed, domain_id, mode, record, analyst,
out, boxpush (the executable; default $BOXPUSH, else `boxpush` on PATH). `ros2 launch ...
--show-args` lists them.

The command lines come from node_commands(), plain Python with no ROS import, so they can
be checked without ROS (tests/launch_scripts.rs runs them).
"""

import os
import time

ARGUMENTS = {
    # name: (default, description)
    "config": ("", "task config (ROS 2 parameter file); default WEIGHTS/config.yaml"),
    "team": ("", "agents in the team; default the config's trainer.team_size"),
    "weights": ("", "a `boxpush train` run folder with agent_<i>.safetensors"),
    "episodes": ("10", "episodes the world runs; 0 runs until Ctrl-C"),
    "seed": ("0", "seed of the world's initial regions and the agents' streams"),
    "domain_id": (os.environ.get("ROS_DOMAIN_ID", "0") or "0", "the ROS 2 domain (0-232)"),
    "mode": ("greedy", "greedy (needs weights) or train"),
    "record": ("false", "record every topic into OUT/bag"),
    "analyst": ("true", "start the analyst node"),
    "out": ("", "output folder; default runs/launch/<config stem>__<unix seconds>"),
    "boxpush": (os.environ.get("BOXPUSH", "boxpush"), "the boxpush executable"),
}


def _flag(value, name):
    text = str(value).strip().lower()
    if text in ("true", "1", "yes", "on"):
        return True
    if text in ("false", "0", "no", "off"):
        return False
    raise ValueError(f"{name} must be true or false, got {value!r}")


def _uint(value, name, low=0, high=None):
    try:
        number = int(str(value).strip())
    except ValueError:
        raise ValueError(f"{name} must be an integer, got {value!r}") from None
    if number < low or (high is not None and number > high):
        bound = f"from {low} to {high}" if high is not None else f"at least {low}"
        raise ValueError(f"{name} must be {bound}, got {number}")
    return number


def _team_size_of(config):
    """The config's trainer.team_size (the first `team_size:` key), as boxpush reads it."""
    with open(config) as f:
        for line in f:
            key, _, value = line.partition(":")
            if key.strip() == "team_size":
                return _uint(value.split("#")[0], f"team_size in {config}", low=1)
    raise ValueError(f"{config} has no team_size; pass team:=N")


def node_commands(values):
    """The nodes to start, as (name, argv, env) in start order, from launch-argument values
    (strings, as `ros2 launch` gives them; missing ones take their defaults)."""
    v = {name: str(default) for name, (default, _) in ARGUMENTS.items()}
    v.update({k: str(val) for k, val in values.items()})
    unknown = set(values) - set(ARGUMENTS)
    if unknown:
        raise ValueError(f"unknown launch arguments: {sorted(unknown)}")
    mode = v["mode"]
    if mode not in ("greedy", "train"):
        raise ValueError(f"mode must be greedy or train, got {mode!r}")
    weights = v["weights"]
    if mode == "greedy" and not weights:
        raise ValueError("greedy mode needs weights:=DIR (a `boxpush train` run folder)")
    config = v["config"] or (
        os.path.join(weights, "config.yaml") if weights else "config/strong.yaml"
    )
    team = _uint(v["team"], "team", low=1) if v["team"] else _team_size_of(config)
    episodes = _uint(v["episodes"], "episodes")
    seed = _uint(v["seed"], "seed")
    domain = _uint(v["domain_id"], "domain_id", high=232)
    if mode == "greedy":
        for i in range(team):
            path = os.path.join(weights, f"agent_{i}.safetensors")
            if not os.path.exists(path):
                raise ValueError(f"{path} is missing: weights must hold one file per agent")
    out = v["out"] or os.path.join(
        "runs", "launch", f"{os.path.splitext(os.path.basename(config))[0]}__{int(time.time())}"
    )
    logs = os.path.join(out, "logs")
    exe = v["boxpush"]
    env = {"ROS_DOMAIN_ID": str(domain)}
    common = ["--config", config, "--team", str(team), "--domain-id", str(domain)]
    nodes = []
    if _flag(v["record"], "record"):
        nodes.append(
            ("recorder", [exe, "record", "--out", os.path.join(out, "bag"),
                          "--domain-id", str(domain)], env)
        )
    if _flag(v["analyst"], "analyst"):
        nodes.append(
            ("analyst", [exe, "analyst", *common, "--out-dir", os.path.join(out, "analyst")], env)
        )
    for i in range(team):
        argv = [exe, "agent", "--id", str(i), *common, "--mode", mode, "--seed", str(seed),
                "--log-file", os.path.join(logs, f"agent_{i}.node.log")]
        if weights:
            argv += ["--weights", weights]
        nodes.append((f"agent_{i}", argv, env))
    nodes.append(
        ("world", [exe, "world", *common, "--episodes", str(episodes), "--seed", str(seed),
                   "--step-log", os.path.join(out, "steps.csv")], env)
    )
    return nodes, logs


def _launch_setup(context, *args, **kwargs):
    from launch.actions import ExecuteProcess, RegisterEventHandler, Shutdown
    from launch.event_handlers import OnProcessExit, OnShutdown

    values = {name: context.launch_configurations.get(name, default)
              for name, (default, _) in ARGUMENTS.items()}
    nodes, logs = node_commands(values)
    os.makedirs(logs, exist_ok=True)
    shutting_down = []  # set once launch shuts down: exits after that are the stop itself

    def on_exit(name):
        def handle(event, _context):
            if shutting_down:
                return None
            if name == "world" and event.returncode == 0:
                shutting_down.append(True)
                return [Shutdown(reason="box_world ran its episodes")]
            shutting_down.append(True)
            # An exception in an event handler makes launch shut down and exit with 1.
            raise RuntimeError(
                f"{name} stopped unexpectedly (return code {event.returncode}); "
                f"see its log (and {logs})"
            )
        return handle

    def on_shutdown(_event, _context):
        shutting_down.append(True)

    actions = [RegisterEventHandler(OnShutdown(on_shutdown=on_shutdown))]
    for name, argv, env in nodes:
        process = ExecuteProcess(
            cmd=argv,
            name=name,
            additional_env=env,
            # The world prints its summary; agents write their own log files.
            output="screen" if name == "world" else "log",
            sigterm_timeout="10",
        )
        actions.append(process)
        actions.append(
            RegisterEventHandler(OnProcessExit(target_action=process, on_exit=on_exit(name)))
        )
    return actions


def generate_launch_description():
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument, OpaqueFunction

    declared = [
        DeclareLaunchArgument(name, default_value=default, description=description)
        for name, (default, description) in ARGUMENTS.items()
    ]
    return LaunchDescription([*declared, OpaqueFunction(function=_launch_setup)])
