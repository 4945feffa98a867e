"""ROS 2 sees the drone with no bridge: `ros2-client` (Atostek's ROS 2 client library on its Zenoh
backend, an rmw_zenoh client written apart from ours; tests/ros2-peer) joins the simulator's Zenoh
network as a ROS 2 node, finds the drone's node and topics in its graph, reads poses, /tf and the
simulator's /clock with their attachments, and flies the mission with the drone's ROS 2 services
alone: start, hold, resume, land. No ground station runs."""

import json
import os
import subprocess
from pathlib import Path

from conftest import ROOT, free_tcp_port, free_udp_port

ZENOH = str(ROOT / "config/zenoh/loopback.json5")
WORLD = str(ROOT / "config/worlds/arena_5x5.json")
TRIGGER_HASH = "RIHS01_eeff2cd6fa5ad9d27cdf4dec64818317839b62f212a91e6b5304b634b2062c5f"


def binary(name, env):
    path = os.environ.get(env)
    assert path and Path(path).exists(), f"{env} must name the built {name} (scripts/conformance.sh builds it)"
    return path


def test_ros2_client_sees_the_drone_and_flies_it_by_service(tmp_path):
    peer = binary("uav-ros2-peer", "UAV_ROS2_PEER")
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    mavlink = free_udp_port()
    logs = [open(tmp_path / n, "w") for n in ("sim.log", "drone.log")]
    sim = subprocess.Popen(
        [os.environ.get("UAV_SIM", str(ROOT / "target/debug/uav-sim")), "--world", WORLD,
         "--zenoh-config", ZENOH, "--insecure", "--listen", endpoint, "--mavlink-port", str(mavlink),
         "--no-gcs-link", "--speed", "2", "--rgb-rate", "5"],
        stdout=logs[0], stderr=subprocess.STDOUT)
    drone = subprocess.Popen(
        [os.environ.get("UAV_DRONE", str(ROOT / "target/debug/uav-drone")), "--zenoh-config", ZENOH, "--insecure",
         "--connect", endpoint, "run", "--sim-time", "--id", "1",
         "--fc-url", f"udpin://127.0.0.1:{mavlink}", "--world", WORLD,
         "--nodes", "fc,health,mapping,planner,detection,mission"],
        stdout=logs[1], stderr=subprocess.STDOUT)
    try:
        run = subprocess.run(
            [peer, "--connect", endpoint, "--namespace", "/uav1", "--timeout-s", "150",
             "--call", "start,hold,resume,land"],
            capture_output=True, text=True, timeout=300)
    finally:
        for p in (drone, sim):
            p.terminate()
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
        for f in logs:
            f.close()
    tail = lambda n: (tmp_path / n).read_text()[-3000:]
    assert run.stdout, run.stderr[-3000:] + tail("drone.log")
    report = json.loads(run.stdout.strip().splitlines()[-1])
    print(json.dumps(report, indent=1))
    assert report["failures"] == [], json.dumps(report, indent=1) + run.stderr[-2000:] + tail("drone.log")
    assert "/uav1/drone" in report["nodes"] and "/uav_sim" in report["nodes"], report["nodes"]

    # The tokens, byte for byte in rmw_zenoh's layout (its design document's examples).
    tokens = [t.split("/") for t in report["tokens"]]
    node = [t for t in tokens if t[5] == "NN"]
    assert len(node) == 1 and node[0][0:2] == ["@ros2_lv", "0"] and node[0][3:] == ["0", "0", "NN", "%", "%uav1", "drone"], node
    zid = node[0][2]
    assert len(zid) >= 16 and all(c in "0123456789abcdef" for c in zid), zid
    pose = [t for t in tokens if t[5] == "MP" and t[9] == "%uav1%pose"]
    assert len(pose) == 1 and len(pose[0]) == 13, pose
    assert pose[0][2] == zid and pose[0][6:9] == ["%", "%uav1", "drone"]
    assert pose[0][10:] == ["geometry_msgs::msg::dds_::PoseStamped_",
                            "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8",
                            "2::,5:,:,:,,"], pose
    services = {t[9]: t for t in tokens if t[5] == "SS"}
    for name in ("start", "stop", "hold", "resume", "land", "abort"):
        t = services[f"%uav1%{name}"]
        assert t[10:] == ["std_srvs::srv::dds_::Trigger_", TRIGGER_HASH, "::,10:,:,:,,"], t
    entity_ids = sorted(int(t[4]) for t in tokens if t[5] != "NN")
    assert len(set(entity_ids)) == len(entity_ids), "every entity has its own id"

    # The samples: attachments that count up, GIDs from the tokens, the pose in the world frame.
    assert report["pose"]["gid_matches_token"] and report["pose"]["source_timestamps_fresh"]
    assert report["pose"]["last"]["frame_id"] == "world"
    assert report["tf"] == ["world", "uav1/base_link"]
    # The simulator's time, for use_sim_time: the stamps' clock.
    assert report["clock_s"] == sorted(report["clock_s"]) and report["clock_s"][0] > 0

    # The mission, by ROS 2 services alone.
    calls = report["calls"]
    assert all(calls[n]["success"] for n in ("start", "hold", "resume", "land")), calls
    assert calls["hold"]["message"] == "holding", calls
