"""The secure default attacked by an independent Zenoh (eclipse-zenoh, the Python API of the same
Zenoh version) while the arena demo flies at 10x over mutual TLS: the attack that froze the
mission before (garbage on the command, autopilot, setpoint, VIO and depth keys, a wildcard query
once a second, a ground liveliness token) from a fleet member that is not the operator (an
observer certificate signed by the fleet's authority), and a ground station of another fleet
(same name, another authority). The observer reads the drone and is answered on the services a
member may ask; its commands reach nothing. The other fleet hears nothing. The mission flies
through it all."""

import json
import os
import subprocess
import threading
import time
from pathlib import Path

import zenoh

from conftest import ROOT

GARBAGE = b"\x00\x01\x00\x00not a message at all" + bytes(range(64))
ATTACK_S = 25.0


def ground():
    return os.environ.get("UAV_GROUND", str(ROOT / "target/debug/uav-ground"))


def keys(keys_dir, *args):
    run = subprocess.run([ground(), "--keys-dir", str(keys_dir), "keys", *args], capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stdout + run.stderr


def session(endpoint, keys_dir, name):
    """A Zenoh peer that connects to `endpoint` only, proving it is `name` with the certificate in
    `keys_dir` (signed by that folder's authority)."""
    tls = {
        "root_ca_certificate": str(keys_dir / "ca.crt"),
        "connect_certificate": str(keys_dir / f"{name}.crt"),
        "connect_private_key": str(keys_dir / f"{name}.key"),
        "listen_certificate": str(keys_dir / f"{name}.crt"),
        "listen_private_key": str(keys_dir / f"{name}.key"),
        "enable_mtls": True,
        "verify_name_on_connect": False,
    }
    config = {
        "mode": "peer",
        "connect": {"endpoints": [endpoint]},
        "listen": {"endpoints": []},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": True}},
        "transport": {"link": {"tls": tls}},
    }
    return zenoh.open(zenoh.Config.from_json5(json.dumps(config)))


def replies(s, selector, payload):
    """How many replies (answers and errors) a query on `selector` gets within a second."""
    return sum(1 for _ in s.get(selector, payload=payload, timeout=1.0))


def test_an_observer_and_another_fleet_attack_and_the_mission_flies(tmp_path):
    out = tmp_path / "demo"
    fleet = out / "keys"
    keys(fleet, "init", "--drones", "1")
    keys(fleet, "add", "observer")
    other = tmp_path / "other-fleet"
    keys(other, "init", "--drones", "1")
    log = open(tmp_path / "demo.log", "w")
    demo = subprocess.Popen(
        [ground(), "demo", "--world", str(ROOT / "config/worlds/arena_5x5.json"),
         "--mission", str(ROOT / "config/missions/arena.toml"),
         "--speed", "10", "--timeout-s", "150", "--headless", "--out", str(out)],
        stdout=log, stderr=subprocess.STDOUT)
    seen = {"observer": 0, "other": 0}
    answered = {"cmd": 0, "fc/cmd": 0, "snapshot": 0, "wildcard": 0}
    try:
        zenoh_file = out / "zenoh.json5"
        deadline = time.monotonic() + 60
        while not zenoh_file.exists() and demo.poll() is None and time.monotonic() < deadline:
            time.sleep(0.2)
        assert zenoh_file.exists(), (tmp_path / "demo.log").read_text()[-3000:]
        endpoint = next(
            line.split('"')[1] for line in zenoh_file.read_text().splitlines() if line.strip().startswith("connect:"))
        observer = session(endpoint, fleet, "observer")
        impostor = session(endpoint, other, "ground")
        lock = threading.Lock()

        def counter(who):
            def count(_sample):
                with lock:
                    seen[who] += 1
            return count

        # What comes from the network, not the attackers' own puts.
        remote = zenoh.Locality.REMOTE
        subs = [observer.declare_subscriber("uav/1/pose", counter("observer"), allowed_origin=remote),
                impostor.declare_subscriber("**", counter("other"), allowed_origin=remote)]
        tokens = [s.liveliness().declare_token("ground/evil/alive") for s in (observer, impostor)]
        started = time.monotonic()
        next_query = started
        while demo.poll() is None and time.monotonic() - started < ATTACK_S:
            for s in (observer, impostor):
                for key in ("uav/1/cmd", "uav/1/fc/cmd", "uav/1/fc/setpoint", "uav/1/vio/odom",
                            "uav/1/sensor/depth", "sim/clock"):
                    s.put(key, GARBAGE)
            if time.monotonic() >= next_query:
                next_query += 1.0
                answered["wildcard"] += replies(observer, "uav/**", GARBAGE)
                answered["cmd"] += replies(observer, "uav/1/cmd", GARBAGE)
                answered["fc/cmd"] += replies(observer, "uav/1/fc/cmd", GARBAGE)
                answered["snapshot"] += replies(observer, "uav/1/map/snapshot", GARBAGE)
            time.sleep(0.05)
        demo.wait(timeout=400)
        for t in tokens:
            t.undeclare()
        for s in subs:
            s.undeclare()
        observer.close()
        impostor.close()
    finally:
        if demo.poll() is None:
            demo.kill()
            demo.wait()
    text = (tmp_path / "demo.log").read_text()
    assert demo.returncode == 0, text[-4000:]
    result = json.loads((out / "mission.json").read_text())
    assert result["success"] and result["collisions"] == 0, text[-4000:]
    # A member reads the drone and is answered where a member may ask (a malformed snapshot request
    # gets its reason); its commands reach nothing; the other fleet hears nothing.
    assert seen["observer"] > 100, seen
    assert answered["snapshot"] > 0, answered
    assert answered["cmd"] == 0 and answered["fc/cmd"] == 0, answered
    assert seen["other"] == 0, seen
    print(f"attack: {seen}, replies {answered}; mission {result['mission_time_s']} s")
