"""`uav-ground view --save` against the Rerun SDK and CLI of the same version (0.36.3): the simulator
and a drone's fc node as real processes, the viewer saving an .rrd of the drone on the floor; the
file passes `rerun rrd verify`, and `rerun rrd print` finds the world, the drone's pose and trail,
its camera image and the position plots in it."""

import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
GROUND = os.environ.get("UAV_GROUND", str(ROOT / "target/debug/uav-ground"))
SIM = os.environ.get("UAV_SIM", str(ROOT / "target/debug/uav-sim"))
DRONE = os.environ.get("UAV_DRONE", str(ROOT / "target/debug/uav-drone"))
WORLD = str(ROOT / "config/worlds/arena_5x5.json")


def free_port(kind=socket.SOCK_STREAM):
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def rerun_cli():
    """The `rerun` entry point of the venv this test runs in."""
    beside = Path(sys.executable).with_name("rerun")
    return str(beside) if beside.exists() else shutil.which("rerun")


def test_a_saved_view_verifies_and_loads(tmp_path):
    out = tmp_path / "view.rrd"
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    mavlink = free_port(socket.SOCK_DGRAM)
    view = subprocess.Popen([GROUND, "--insecure", "--listen", endpoint, "view", "--save", str(out), "--world", WORLD,
                             "--duration-s", "12", "--image-rate-hz", "2"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    time.sleep(0.5)
    sim = subprocess.Popen([SIM, "--insecure", "--connect", endpoint, "--world", WORLD, "--rgb-rate", "2",
                            "--mavlink-port", str(mavlink), "--no-gcs-link"],
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    drone = subprocess.Popen([DRONE, "--insecure", "--connect", endpoint, "run", "--sim-time", "--id", "1",
                              "--fc-url", f"udpin://127.0.0.1:{mavlink}", "--world", WORLD, "--nodes", "fc"],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        assert view.wait(timeout=60) == 0, view.stdout.read()
    finally:
        for p in (drone, sim):
            p.send_signal(signal.SIGTERM)
            p.wait(timeout=15)
    assert out.stat().st_size > 0
    verified = subprocess.run([rerun_cli(), "rrd", "verify", str(out)], capture_output=True, text=True)
    assert verified.returncode == 0, verified.stdout + verified.stderr
    # Every chunk as the CLI reads it: one line per chunk names its entity.
    printed = subprocess.run([rerun_cli(), "rrd", "print", str(out)], capture_output=True, text=True)
    assert printed.returncode == 0, printed.stderr
    for wanted in ["/world/boxes", "/world/exploration_points", "/world/1/body", "/world/1/trail",
                   "/camera/1/image", "/plots/1/z/"]:
        assert wanted in printed.stdout, f"{wanted} not in:\n{printed.stdout[:3000]}"
