"""Shared fixtures: a uav-sim process whose onboard MAVLink link sends to a free local port, and one
demo of the arena (its report and recording) for the tests that read them."""

import os
import socket
import subprocess
from contextlib import contextmanager
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def free_udp_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def free_tcp_port():
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextmanager
def uav_sim(port, profile="gps"):
    """Runs uav-sim in real time (as PX4 SITL) sending its onboard link to 127.0.0.1:port."""
    sim = subprocess.Popen(
        [
            os.environ.get("UAV_SIM", str(ROOT / "target/debug/uav-sim")),
            "--world", str(ROOT / "config/worlds/arena_5x5.json"),
            "--zenoh-config", str(ROOT / "config/zenoh/loopback.json5"), "--insecure",
            "--mavlink-port", str(port),
            "--no-gcs-link",
            "--profile", profile,
            # Real time, as PX4 SITL: pymavlink parses some 600 messages/s, about twice what the
            # onboard link streams, so faster simulations would outrun it.
            "--speed", "1",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    try:
        yield sim
    finally:
        sim.terminate()
        try:
            sim.wait(timeout=10)
        except subprocess.TimeoutExpired:
            sim.kill()


@pytest.fixture(scope="session")
def arena_demo(tmp_path_factory):
    """`uav-ground demo` on the arena, headless, at 10x: its output directory (report, recording)."""
    out = tmp_path_factory.mktemp("demo")
    ground = os.environ.get("UAV_GROUND", str(ROOT / "target/debug/uav-ground"))
    run = subprocess.run(
        [ground, "demo", "--world", str(ROOT / "config/worlds/arena_5x5.json"),
         "--mission", str(ROOT / "config/missions/arena.toml"),
         "--speed", "10", "--timeout-s", "150", "--headless", "--out", str(out)],
        capture_output=True, text=True, timeout=400)
    assert run.returncode == 0, run.stdout[-4000:] + run.stderr[-4000:]
    return out
