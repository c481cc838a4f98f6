#!/usr/bin/env python3
"""A real ROS 2 Jazzy peer: an rclpy 7.1.6 node on rmw_fastrtps_cpp (Fast DDS), with the
boxpush_msgs types the Jazzy toolchain generated from msgs/, beside real boxpush nodes, for
tests/jazzy_interop.rs. Run it with .venv-jazzy/bin/jazzy-python (scripts/jazzy-env.sh).

Usage: jazzy_ros_peer.py PLAN.json

PLAN.json has "mode", "domain_id", "timeout_s" and "out" (where the JSON results go), and:

mode "team", beside `boxpush launch --manual-agent K` (it stands in for agent K):
  "agent_id": K, "episodes": E, "expect_nodes": [fully qualified names],
  "param_nodes": [nodes whose parameters to list, get and describe],
  "param_sets": [[node, name, type, value], ...] (type: bool, int, double, string), set one
  by one before joining the team, each followed by a get.
  Before its PushChoice publisher exists (so the world, which waits for the whole team, has
  not started), it waits for the graph to show every expected node and does the parameter
  calls. Then it answers every state that is not the end of an episode with region
  1 + (3 * episode + step) % 6 for (episode, step), until it has seen E episodes end.
  Meanwhile it records: every state on a subscription with rclpy's default QoS; every
  choice on /team/push_choice; every rotation event; diagnostics; decisions of
  /team/agent_0; /rosout; and /box_world/markers (transient-local, as a viewer asks): the
  first scenery array whole, of each moving-parts array the box's pose and the agents'
  positions and colours, and of each trace its length and last point; the last image on
  /analyst/action_maps, and with "wait_images" it waits for one after the episodes.
mode "watch", beside a running launch: waits for the first image on /analyst/action_maps
  (counting the moving-parts marker arrays meanwhile).
mode "reset", beside a running team: optionally "param_nodes" and "probe_sets" as in
  "team" (listed, read, described and probed first), then waits for /box_world/reset,
  calls it with "reset_seed", and waits for the state (episode, 0) of the episode the
  reply names.
mode "publish": "messages": [{"topic", "kind", "value"}] with kind a boxpush_msgs message
  type; "expect_readers": {topic: n}; optional "pace_every": k and "pace_s": t (a pause
  of t seconds after each k messages) and "wait_reports": n. Waits for n subscriptions
  on each topic, publishes everything (reliable, keep-all), then waits until every reader
  acknowledged it, and with "wait_reports" until n entropy reports came, one after that;
  meanwhile it keeps the last image on /analyst/action_maps and /analyst/effective_entropy
  (size, encoding, step, data length, distinct colours, stamp), and with "wait_images"
  waits for the images of that last report.

Prints "ready" once its subscriptions exist. Exits 0 when it did all of it, 4 on timeout
(the results are written either way).
"""

import json
import struct
import sys
import time

try:
    import rclpy
    from rclpy.node import Node
    from rclpy.duration import Duration
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rcl_interfaces.msg import Log, Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import (DescribeParameters, GetParameters, ListParameters,
                                    SetParameters)
    from boxpush_msgs import msg as bmsg
    from boxpush_msgs.srv import ResetWorld
    from sensor_msgs.msg import Image
    from visualization_msgs.msg import MarkerArray
except ImportError as err:  # pragma: no cover - environment problem
    sys.exit(f"rclpy or boxpush_msgs is not importable from {sys.executable} ({err}); "
             "run scripts/jazzy-env.sh")


def say(text: str) -> None:
    print(text, flush=True)


def reliable(depth: int, transient: bool = False) -> QoSProfile:
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if transient else DurabilityPolicy.VOLATILE)


def plain(msg):
    """A message as JSON values (numpy arrays and array.array become lists)."""
    out = {}
    for field in msg.get_fields_and_field_types():
        v = getattr(msg, field)
        if hasattr(v, "get_fields_and_field_types"):
            v = plain(v)
        elif not isinstance(v, (bool, int, float, str)):
            v = [plain(x) if hasattr(x, "get_fields_and_field_types")
                 else (x.item() if hasattr(x, "item") else x) for x in v]
        out[field] = v
    return out


def build(cls, value: dict):
    msg = cls()
    for field, field_type in cls.get_fields_and_field_types().items():
        v = value[field]
        if "boxpush_msgs/" in field_type:
            nested = getattr(bmsg, field_type.split("/")[1].rstrip(">"))
            v = [build(nested, x) for x in v] if isinstance(v, list) else build(nested, v)
        elif field_type.startswith(("double", "float")):
            # JSON writes 240.0 as 240; the generated setters insist on a float.
            v = [float(x) for x in v] if isinstance(v, list) else float(v)
        setattr(msg, field, v)
    return msg


def to_value(kind: str, value) -> ParameterValue:
    pv = ParameterValue()
    if kind == "bool":
        pv.type, pv.bool_value = ParameterType.PARAMETER_BOOL, bool(value)
    elif kind == "int":
        pv.type, pv.integer_value = ParameterType.PARAMETER_INTEGER, int(value)
    elif kind == "double":
        pv.type, pv.double_value = ParameterType.PARAMETER_DOUBLE, float(value)
    elif kind == "string":
        pv.type, pv.string_value = ParameterType.PARAMETER_STRING, str(value)
    else:
        raise ValueError(f"parameter type {kind}")
    return pv


def from_value(pv: ParameterValue):
    t = pv.type
    return {
        ParameterType.PARAMETER_NOT_SET: None,
        ParameterType.PARAMETER_BOOL: lambda: pv.bool_value,
        ParameterType.PARAMETER_INTEGER: lambda: pv.integer_value,
        ParameterType.PARAMETER_DOUBLE: lambda: pv.double_value,
        ParameterType.PARAMETER_STRING: lambda: pv.string_value,
        ParameterType.PARAMETER_BOOL_ARRAY: lambda: list(pv.bool_array_value),
        ParameterType.PARAMETER_INTEGER_ARRAY: lambda: list(pv.integer_array_value),
        ParameterType.PARAMETER_DOUBLE_ARRAY: lambda: list(pv.double_array_value),
        ParameterType.PARAMETER_STRING_ARRAY: lambda: list(pv.string_array_value),
    }.get(t, lambda: f"type {t}")() if t != ParameterType.PARAMETER_NOT_SET else None


def marker_summary(m) -> dict:
    return {"ns": m.ns, "id": m.id, "type": m.type, "action": m.action,
            "frame_id": m.header.frame_id,
            "position": [m.pose.position.x, m.pose.position.y, m.pose.position.z],
            "orientation": [m.pose.orientation.x, m.pose.orientation.y,
                            m.pose.orientation.z, m.pose.orientation.w],
            "scale": [m.scale.x, m.scale.y, m.scale.z],
            "color": [m.color.r, m.color.g, m.color.b, m.color.a],
            "points": len(m.points),
            "last_point": [m.points[-1].x, m.points[-1].y] if m.points else None,
            # Lists of a few points (the agents) whole.
            "point_list": [[p.x, p.y] for p in m.points] if len(m.points) <= 64 else None,
            "colors": [[c.r, c.g, c.b, c.a] for c in m.colors]}


def image_summary(i) -> dict:
    data = bytes(i.data)
    pixels = {data[k:k + 3] for k in range(0, min(len(data), 3 * 200_000), 3 * 97)}
    return {"width": i.width, "height": i.height, "encoding": i.encoding, "step": i.step,
            "is_bigendian": i.is_bigendian, "data_len": len(data),
            "frame_id": i.header.frame_id, "distinct_colours_sampled": len(pixels),
            "stamp": i.header.stamp.sec + 1e-9 * i.header.stamp.nanosec}


class Peer:
    def __init__(self, plan: dict):
        self.plan = plan
        self.deadline = time.monotonic() + float(plan.get("timeout_s", 60))
        self.node = Node("jazzy_peer")
        self.results = {"problems": []}
        self.clients = {}

    def spin_until(self, done, what: str) -> bool:
        while not done():
            if time.monotonic() > self.deadline:
                self.results["problems"].append(f"timed out waiting for {what}")
                return False
            rclpy.spin_once(self.node, timeout_sec=0.01)
        return True

    def call(self, srv_type, name: str, request):
        """Calls a service, asking again after 3 s without a reply: a server may see the
        request before it has matched our reply reader, and a reply sent then is lost
        (volatile), as with any rmw."""
        # One client per service for the whole run, as a ROS 2 tool keeps it: each new
        # client is new DDS endpoints that the server must discover first.
        client = self.clients.get(name)
        if client is None:
            client = self.clients[name] = self.node.create_client(srv_type, name)
        if not self.spin_until(lambda: client.service_is_ready(), f"service {name}"):
            return None
        # Each call gets at most 30 s, so that one service that never answers does not use
        # up the others' time.
        give_up = min(self.deadline, time.monotonic() + 30.0)
        while time.monotonic() < give_up:
            future = client.call_async(request)
            end = min(give_up, time.monotonic() + 3.0)
            while not future.done() and time.monotonic() < end:
                rclpy.spin_once(self.node, timeout_sec=0.01)
            if future.done():
                return future.result()
            client.remove_pending_request(future)
            self.results.setdefault("retried", []).append(name)
        self.results["problems"].append(f"timed out waiting for a reply from {name}")
        return None

    def write(self) -> None:
        with open(self.plan["out"], "w") as f:
            json.dump(self.results, f, indent=1)

    # -- the graph and the parameters ------------------------------------------------
    def graph(self) -> None:
        """The graph, once it lists every expected node. rclpy's graph comes from the
        ros_discovery_info sample each participant publishes when its nodes change; an
        rclpy node that is already up when a boxpush node starts can miss that sample for
        good (docs/jazzy.md), so the test starts this one after the node set."""
        expected = set(self.plan["expect_nodes"])

        def names():
            return {ns.rstrip("/") + "/" + n for n, ns in
                    self.node.get_node_names_and_namespaces()}
        self.spin_until(lambda: expected <= names(), f"the nodes {sorted(expected)}")
        # Topics show up after their nodes; give discovery a moment to settle.
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            rclpy.spin_once(self.node, timeout_sec=0.05)
        self.read_graph(self.node)

    def read_graph(self, node: Node) -> None:
        self.results["nodes"] = sorted(
            [ns, n] for n, ns in node.get_node_names_and_namespaces())
        self.results["topics"] = {t: sorted(types) for t, types in
                                  node.get_topic_names_and_types()}
        endpoints = {}
        for topic in self.results["topics"]:
            for kind, infos in (("publishers", node.get_publishers_info_by_topic(topic)),
                                ("subscriptions", node.get_subscriptions_info_by_topic(topic))):
                for info in infos:
                    endpoints.setdefault(topic, {}).setdefault(kind, []).append({
                        "node": info.node_namespace.rstrip("/") + "/" + info.node_name,
                        "type": info.topic_type,
                        "type_hash": str(info.topic_type_hash),
                    })
        self.results["endpoints"] = endpoints

    def parameters(self) -> None:
        found = {}
        for node in self.plan.get("param_nodes", []):
            listed = self.call(ListParameters, f"{node}/list_parameters", ListParameters.Request())
            if listed is None:
                continue
            names = sorted(listed.result.names)
            got = self.call(GetParameters, f"{node}/get_parameters",
                            GetParameters.Request(names=names))
            described = self.call(DescribeParameters, f"{node}/describe_parameters",
                                  DescribeParameters.Request(names=names))
            found[node] = {
                "names": names,
                "values": dict(zip(names, [from_value(v) for v in got.values])) if got else None,
                "read_only": {d.name: d.read_only for d in described.descriptors}
                if described else None,
                "types": {d.name: d.type for d in described.descriptors} if described else None,
            }
        self.results["parameters"] = found
        if self.plan.get("probe_sets"):
            self.probe(found)
        sets = []
        for node, name, kind, value in self.plan.get("param_sets", []):
            request = SetParameters.Request(parameters=[
                Parameter(name=name, value=to_value(kind, value))])
            reply = self.call(SetParameters, f"{node}/set_parameters", request)
            after = self.call(GetParameters, f"{node}/get_parameters",
                              GetParameters.Request(names=[name]))
            sets.append({
                "node": node, "name": name, "value": value,
                "successful": reply.results[0].successful if reply else None,
                "reason": reply.results[0].reason if reply else None,
                "after": from_value(after.values[0]) if after else None,
            })
        self.results["sets"] = sets

    def set_one(self, node: str, name: str, kind: str, value):
        request = SetParameters.Request(parameters=[
            Parameter(name=name, value=to_value(kind, value))])
        reply = self.call(SetParameters, f"{node}/set_parameters", request)
        return reply.results[0] if reply else None

    def probe(self, found: dict) -> None:
        """Sets every scalar parameter to another value of its type, and back if that was
        accepted, so that what is refused, and why, can be held against read_only."""
        probes = []
        for node, p in found.items():
            for name, value in (p["values"] or {}).items():
                if isinstance(value, bool):
                    kind, other = "bool", not value
                elif isinstance(value, int):
                    kind, other = "int", value + 1
                elif isinstance(value, float):
                    kind, other = "double", value + 0.5
                elif isinstance(value, str):
                    kind, other = "string", value + "x"
                else:
                    continue
                result = self.set_one(node, name, kind, other)
                probe = {"node": node, "name": name, "value": other,
                         "successful": result.successful if result else None,
                         "reason": result.reason if result else None}
                if result is not None and result.successful:
                    back = self.set_one(node, name, kind, value)
                    probe["restored"] = bool(back and back.successful)
                probes.append(probe)
        self.results["probes"] = probes

    # -- the modes -------------------------------------------------------------------
    def team(self) -> int:
        k = int(self.plan["agent_id"])
        episodes = int(self.plan["episodes"])
        r = self.results
        r.update(states=[], choices=[], rotations=[], diagnostics=[], decisions=[],
                 rosout=[], sent=[], scenery=None, moving=[], traces=[])
        seen_done = [0]

        def on_state(s):
            state = plain(s)
            # The pose's exact bits too: JSON readers need not round decimals correctly.
            for field in ("x_m", "y_m", "heading_deg"):
                state[field + "_bits"] = struct.unpack("<Q", struct.pack("<d", state[field]))[0]
            r["states"].append(state)
            if s.done:
                seen_done[0] += 1

        def on_state_as_agent(s):
            if s.done:
                return
            c = bmsg.PushChoice(agent_id=k, episode=s.episode, step=s.step,
                                region=1 + (3 * s.episode + s.step) % 6)
            self.choices.publish(c)
            r["sent"].append(plain(c))

        # As a user writes it: a depth of 10 and otherwise rclpy's default QoS (reliable,
        # volatile, keep last).
        self.node.create_subscription(bmsg.BoxState, "/box_world/state", on_state, 10)
        self.node.create_subscription(bmsg.PushChoice, "/team/push_choice",
                                      lambda m: r["choices"].append(plain(m)), reliable(1000))
        self.node.create_subscription(bmsg.RotationEvent, "/box_world/rotation",
                                      lambda m: r["rotations"].append(plain(m)), reliable(1000))
        self.node.create_subscription(bmsg.LockstepStatus, "/box_world/diagnostics",
                                      lambda m: r["diagnostics"].append(plain(m)), reliable(100))
        self.node.create_subscription(bmsg.AgentDecision, "/team/agent_0/decision",
                                      lambda m: r["decisions"].append(plain(m)), reliable(1000))
        def on_markers(m):
            namespaces = {x.ns for x in m.markers}
            if "walls" in namespaces:
                if r["scenery"] is None:
                    r["scenery"] = [marker_summary(x) for x in m.markers]
            elif namespaces == {"trace"}:
                r["traces"].append(marker_summary(m.markers[0]))
            else:
                r["moving"].append([marker_summary(x) for x in m.markers])

        images = r.setdefault("images", {})
        self.node.create_subscription(
            Image, "/analyst/action_maps",
            lambda i: images.__setitem__("/analyst/action_maps", image_summary(i)),
            reliable(1, transient=True))
        # As a viewer subscribes to latched markers: the scenery was sent before we came.
        self.node.create_subscription(MarkerArray, "/box_world/markers", on_markers,
                                      reliable(10, transient=True))
        # Transient-local, as rcl's rosout publishers are: the nodes' start-up lines came
        # before this node.
        self.node.create_subscription(
            Log, "/rosout",
            lambda m: r["rosout"].append({"name": m.name, "msg": m.msg, "level": m.level}),
            reliable(1000, transient=True))
        say("ready")
        self.graph()
        self.parameters()
        # The agent's own state reader first, then its choice publisher, as boxpush's agents
        # do (docs/lockstep.md): once the world sees the publisher it counts on the reader.
        self.node.create_subscription(bmsg.BoxState, "/box_world/state", on_state_as_agent,
                                      reliable(100))
        self.choices = self.node.create_publisher(bmsg.PushChoice, "/team/push_choice",
                                                  reliable(64))
        say("joined")
        ok = self.spin_until(lambda: seen_done[0] >= episodes, f"{episodes} episodes")
        if ok and self.plan.get("wait_images"):
            # The analyst draws its action maps after each batch (seconds in a debug build).
            ok = self.spin_until(lambda: "/analyst/action_maps" in images,
                                 "an action-map image")
        # The last rotation event and log lines may still be on their way.
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            rclpy.spin_once(self.node, timeout_sec=0.05)
        return 0 if ok and not r["problems"] else 4

    def watch(self) -> int:
        """Beside a running launch: the first action-map image, and the markers until then."""
        images, r = {}, self.results
        r.update(images=images, moving_arrays=0)

        def on_markers(m):
            if "box" in {x.ns for x in m.markers}:
                r["moving_arrays"] += 1
        self.node.create_subscription(
            Image, "/analyst/action_maps",
            lambda i: images.__setitem__("/analyst/action_maps", image_summary(i)),
            reliable(1, transient=True))
        self.node.create_subscription(MarkerArray, "/box_world/markers", on_markers,
                                      reliable(10, transient=True))
        say("ready")
        ok = self.spin_until(lambda: "/analyst/action_maps" in images, "an action-map image")
        return 0 if ok else 4

    def reset(self) -> int:
        states = []
        self.node.create_subscription(bmsg.BoxState, "/box_world/state",
                                      lambda s: states.append((s.episode, s.step)), reliable(100))
        say("ready")
        if self.plan.get("param_nodes"):
            self.parameters()
        seed = int(self.plan["reset_seed"])
        reply = self.call(ResetWorld, "/box_world/reset", ResetWorld.Request(seed=seed))
        if reply is None:
            return 4
        self.results["reply"] = {"accepted": reply.accepted, "episode": reply.episode}
        self.results["states_before"] = len(states)
        ok = self.spin_until(lambda: (reply.episode, 0) in states,
                             f"state ({reply.episode}, 0)")
        self.results["first_state_of_the_episode_seen"] = ok
        return 0 if ok else 4

    def publish(self) -> int:
        messages = self.plan["messages"]
        publishers = {}
        for m in messages:
            if m["topic"] not in publishers:
                # keep-all: nothing is overwritten before every reader has it.
                qos = QoSProfile(history=HistoryPolicy.KEEP_ALL,
                                 reliability=ReliabilityPolicy.RELIABLE,
                                 durability=DurabilityPolicy.VOLATILE)
                publishers[m["topic"]] = self.node.create_publisher(
                    getattr(bmsg, m["kind"]), m["topic"], qos)
        say("ready")
        for topic, n in self.plan.get("expect_readers", {}).items():
            if not self.spin_until(lambda: publishers[topic].get_subscription_count() >= n,
                                   f"{n} readers of {topic}"):
                return 4
        # Matching is mutual: let the readers' side see our writers too.
        end = time.monotonic() + 0.5
        while time.monotonic() < end:
            rclpy.spin_once(self.node, timeout_sec=0.05)
        reports = []
        images = self.results.setdefault("images", {})
        for topic in ("/analyst/action_maps", "/analyst/effective_entropy"):
            self.node.create_subscription(
                Image, topic, lambda i, t=topic: images.__setitem__(t, image_summary(i)),
                reliable(1, transient=True))
        if self.plan.get("wait_reports"):
            self.node.create_subscription(bmsg.EntropyReport, "/analyst/entropy_report",
                                          lambda m: reports.append(time.monotonic()),
                                          reliable(10, transient=True))
        pace_every = int(self.plan.get("pace_every", 0))
        for i, m in enumerate(messages):
            if pace_every and i and i % pace_every == 0:
                # Reliable keep-last readers (the analyst keeps 100 states) drop the oldest
                # unread samples when a writer outruns them: go at a pace a reader can
                # keep, as the world's lockstep does. (Waiting for acknowledgements
                # instead costs a heartbeat period, seconds, each time.)
                end = time.monotonic() + float(self.plan.get("pace_s", 0.02))
                while time.monotonic() < end:
                    rclpy.spin_once(self.node, timeout_sec=0.005)
            msg = build(getattr(bmsg, m["kind"]), m["value"])
            while True:
                try:
                    publishers[m["topic"]].publish(msg)
                    break
                except Exception as err:  # noqa: BLE001 - rclpy's RCLError lives in its C module
                    if type(err).__name__ != "RCLError":
                        raise
                    # Fast DDS refuses a keep-all sample while its history is full of
                    # unacknowledged ones (a busy reader): wait for the readers, then retry.
                    if time.monotonic() > self.deadline:
                        self.results["problems"].append("publishing timed out")
                        return 4
                    rclpy.spin_once(self.node, timeout_sec=0.01)
        self.results["published"] = len(messages)
        say(f"published {len(messages)}")
        left = max(1.0, self.deadline - time.monotonic())
        acked = all(p.wait_for_all_acked(Duration(seconds=left))
                    for p in publishers.values())
        self.results["acked"] = acked
        say("acked" if acked else "not acked")
        wanted = int(self.plan.get("wait_reports", 0))
        if wanted:
            # The analyst is idle again once a report has come after everything was acked.
            acked_at = time.monotonic()
            if not self.spin_until(
                    lambda: len(reports) >= wanted and reports[-1] > acked_at,
                    f"{wanted} entropy reports, one after the acks"):
                return 4
            self.results["reports"] = len(reports)
            say(f"reports {len(reports)}")
            if self.plan.get("wait_images"):
                # The images of that last report: drawn after it is sent, stamped when
                # the drawing began (the wall clock), so not before the report arrived
                # by more than the trip.
                after = time.time() - (time.monotonic() - reports[-1]) - 1.0
                if not self.spin_until(
                        lambda: all(images.get(t, {}).get("stamp", 0) >= after for t in
                                    ("/analyst/action_maps", "/analyst/effective_entropy")),
                        "the last report's images"):
                    return 4
        return 0 if acked else 4


def main() -> int:
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    with open(sys.argv[1]) as f:
        plan = json.load(f)
    rclpy.init(domain_id=int(plan["domain_id"]))
    peer = Peer(plan)
    status = 4
    try:
        status = {"team": peer.team, "reset": peer.reset, "publish": peer.publish,
                  "watch": peer.watch}[plan["mode"]]()
    finally:
        peer.write()
        say(f"done ({status}); problems: {peer.results['problems']}")
        peer.node.destroy_node()
        rclpy.try_shutdown()
    return status


if __name__ == "__main__":
    sys.exit(main())
