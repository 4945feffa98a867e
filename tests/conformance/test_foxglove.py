"""Foxglove out of the box: the demo's recording carries the channels Foxglove's built-in panels read,
in their standard ROS 2 types, and every one decodes with the reference readers (`mcap`,
`mcap-ros2-support`) from the schema in the file: `/tf` and `/tf_static` (world, body, camera), the
thinned camera as `sensor_msgs/CompressedImage` with its `CameraInfo`, the inspection captures, the
plan as `nav_msgs/Path`, the plant and the targets as `visualization_msgs/MarkerArray`. The layout in
`config/foxglove/layout.json` names only topics the recording has."""

import json
from collections import Counter, defaultdict
from pathlib import Path

import cv2
import numpy as np
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

ROOT = Path(__file__).resolve().parents[2]

WANTED = {
    "/tf": "tf2_msgs/msg/TFMessage",
    "/tf_static": "tf2_msgs/msg/TFMessage",
    "/plant": "visualization_msgs/msg/MarkerArray",
    "/uav1/camera/image/compressed": "sensor_msgs/msg/CompressedImage",
    "/uav1/camera/camera_info": "sensor_msgs/msg/CameraInfo",
    "/uav1/capture/image/compressed": "sensor_msgs/msg/CompressedImage",
    "/uav1/path": "nav_msgs/msg/Path",
    "/uav1/targets": "visualization_msgs/msg/MarkerArray",
}


def read(recording):
    """Every message of the recording decoded: by topic, (schema name, log time, message)."""
    by_topic = defaultdict(list)
    with open(recording, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            by_topic[channel.topic].append((schema.name, message.log_time, decoded))
    return by_topic


def test_foxglove_channels_exist_and_decode(arena_demo):
    topics = read(arena_demo / "mission.mcap")
    for topic, schema in WANTED.items():
        assert topic in topics, f"{topic} missing from {sorted(topics)}"
        assert {s for s, _, _ in topics[topic]} == {schema}, topic

    # /tf: the world to the body, estimated and true; /tf_static: the body to both cameras.
    pairs = Counter((t.header.frame_id, t.child_frame_id) for _, _, m in topics["/tf"] for t in m.transforms)
    assert pairs[("world", "uav1/base_link")] > 100 and pairs[("world", "uav1/truth")] > 100, pairs
    static = {(t.header.frame_id, t.child_frame_id) for _, _, m in topics["/tf_static"] for t in m.transforms}
    assert static == {("uav1/base_link", "uav1/camera_color_optical"), ("uav1/base_link", "uav1/camera_depth_optical")}

    # The camera: JPEGs at about 1 Hz of simulated time, the calibration's size, in the camera frame.
    info = topics["/uav1/camera/camera_info"][-1][2]
    assert info.header.frame_id == "uav1/camera_color_optical" and info.k[0] > 0
    frames = [m for _, _, m in topics["/uav1/camera/image/compressed"]]
    stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in frames]
    span = stamps[-1] - stamps[0]
    assert span > 100 and abs(len(frames) - span) <= 2, (len(frames), span)
    for m in frames[:: max(1, len(frames) // 10)]:
        assert m.format == "jpeg" and m.header.frame_id == "uav1/camera_color_optical"
        image = cv2.imdecode(np.frombuffer(bytes(m.data), np.uint8), cv2.IMREAD_COLOR)
        assert image is not None and image.shape[:2] == (info.height, info.width)

    # Every capture is there as a JPEG (two spots, five views each).
    captures = topics["/uav1/capture/image/compressed"]
    assert len(captures) == len(topics["uav/1/capture"]) >= 10
    assert all(cv2.imdecode(np.frombuffer(bytes(m.data), np.uint8), cv2.IMREAD_COLOR) is not None
               for _, _, m in captures)

    # Plans in the world frame; the plant as drawn from the world file, again through the flight.
    paths = [m for _, _, m in topics["/uav1/path"]]
    assert paths and all(m.header.frame_id == "world" and len(m.poses) >= 2 for m in paths)
    world = json.loads((ROOT / "config/worlds/arena_5x5.json").read_text())
    plant = topics["/plant"]
    assert len(plant) >= 10, "written every 10 s of the flight"
    markers = plant[-1][2].markers
    assert sum(1 for m in markers if m.type == 1) == len(world["boxes"])  # CUBE
    spheres = [m for m in markers if m.ns == "exploration_points"][0]
    assert len(spheres.points) == len(world["exploration_points"])
    targets = {m.ns for _, _, msg in topics["/uav1/targets"] for m in msg.markers}
    assert len(targets) == 2, targets


def test_the_layout_names_topics_the_recording_has(arena_demo):
    layout = json.loads((ROOT / "config/foxglove/layout.json").read_text())
    topics = set(read(arena_demo / "mission.mcap"))
    named = set()
    panels = layout["configById"]
    for pid, config in panels.items():
        named |= set(config.get("topics", {}))
        mode = config.get("imageMode", {})
        named |= {mode[k] for k in ("imageTopic", "calibrationTopic") if k in mode}
        # A plot path is `<topic>.<field>...`: the topic runs to the first dot.
        named |= {p["value"].split(".", 1)[0] for p in config.get("paths", [])}
    assert named and not (named - topics), sorted(named - topics)

    # Every panel the layout tree places is configured, and every configured panel is placed.
    def leaves(node):
        return [node] if isinstance(node, str) else leaves(node["first"]) + leaves(node["second"])
    assert sorted(leaves(layout["layout"])) == sorted(panels)
    assert {pid.split("!")[0] for pid in panels} == {"3D", "Image", "Plot"}


def test_live_channels_reach_a_foxglove_websocket_client(tmp_path):
    """`uav-ground foxglove` as Foxglove's app meets it: the WebSocket protocol (subprotocol
    foxglove.sdk.v1) advertises each channel with its ros2msg schema; a subscription gets binary
    message frames whose payloads decode with mcap-ros2-support. Here the simulator alone feeds it
    (truth pose, camera), so the derived /tf, camera and plant channels are checked live."""
    import asyncio
    import os
    import socket
    import subprocess
    import time

    import websockets
    from mcap.records import Schema

    def free_port():
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            return s.getsockname()[1]

    ground = os.environ.get("UAV_GROUND", str(ROOT / "target/debug/uav-ground"))
    sim_bin = os.environ.get("UAV_SIM", str(ROOT / "target/debug/uav-sim"))
    endpoint, ws_port = f"tcp/127.0.0.1:{free_port()}", free_port()
    world = str(ROOT / "config/worlds/arena_5x5.json")
    server = subprocess.Popen([ground, "--insecure", "--listen", endpoint, "foxglove", "--port", str(ws_port), "--world", world,
                               "--duration-s", "60"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    sim = subprocess.Popen([sim_bin, "--insecure", "--connect", endpoint, "--world", world, "--rgb-rate", "5",
                            "--mavlink-port", str(free_port()), "--no-gcs-link"],
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wanted = {"/tf": "tf2_msgs/msg/TFMessage", "/plant": "visualization_msgs/msg/MarkerArray",
              "/uav1/camera/image/compressed": "sensor_msgs/msg/CompressedImage",
              "uav/1/sensor/rgb/info": "sensor_msgs/msg/CameraInfo"}

    async def client():
        factory, channels, got = DecoderFactory(), {}, {}
        deadline = time.monotonic() + 40
        while True:  # the server takes a moment to listen
            try:
                ws = await websockets.connect(f"ws://127.0.0.1:{ws_port}", subprotocols=["foxglove.sdk.v1"],
                                              max_size=None)
                break
            except OSError:
                assert time.monotonic() < deadline, "the server never listened"
                await asyncio.sleep(0.2)
        async with ws:
            assert ws.subprotocol == "foxglove.sdk.v1"
            subscribed = {}
            while set(got) != set(wanted) and time.monotonic() < deadline:
                try:
                    frame = await asyncio.wait_for(ws.recv(), timeout=max(0.1, deadline - time.monotonic()))
                except asyncio.TimeoutError:
                    break
                if isinstance(frame, str):
                    msg = json.loads(frame)
                    if msg.get("op") == "advertise":
                        for c in msg["channels"]:
                            channels[c["id"]] = c
                            if c["topic"] in wanted and c["topic"] not in subscribed.values():
                                sub = len(subscribed) + 1
                                subscribed[sub] = c["topic"]
                                await ws.send(json.dumps({"op": "subscribe",
                                                          "subscriptions": [{"id": sub, "channelId": c["id"]}]}))
                    continue
                assert frame[0] == 0x01, f"opcode {frame[0]}"
                sub = int.from_bytes(frame[1:5], "little")
                topic = subscribed[sub]
                c = next(c for c in channels.values() if c["topic"] == topic)
                assert (c["encoding"], c["schemaEncoding"], c["schemaName"]) == ("cdr", "ros2msg", wanted[topic])
                schema = Schema(id=c["id"], name=c["schemaName"], encoding="ros2msg", data=c["schema"].encode())
                got[topic] = factory.decoder_for("cdr", schema)(frame[13:])
        return got

    try:
        got = asyncio.run(client())
    finally:
        for p in (sim, server):
            p.terminate()
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
    assert set(got) == set(wanted), (sorted(got), server.stdout.read()[-2000:])
    assert got["/tf"].transforms[0].child_frame_id == "uav1/truth"
    image = cv2.imdecode(np.frombuffer(bytes(got["/uav1/camera/image/compressed"].data), np.uint8), cv2.IMREAD_COLOR)
    assert image.shape[:2] == (got["uav/1/sensor/rgb/info"].height, got["uav/1/sensor/rgb/info"].width)
    boxes = [m for m in got["/plant"].markers if m.ns == "boxes"]
    assert [m.text for m in boxes] == [b["name"] for b in json.loads(Path(world).read_text())["boxes"]]
