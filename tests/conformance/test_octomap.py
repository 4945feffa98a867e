"""Our occupancy map against OctoMap itself (Debian's liboctomap, through tests/octomap/octomap_ref.cpp):
`uav-drone map build` turns PCD scans into a .bt file that OctoMap's own reader opens, and every voxel
known to either map is classified alike on at least 99.9% of voxels (the issue's bar; we measure
100% on the plant scans)."""

import math
import os
import random
import struct
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DRONE = os.environ.get("UAV_DRONE", str(ROOT / "target/debug/uav-drone"))
OCTOMAP_REF = os.environ.get("OCTOMAP_REF")

# A 6 x 4 x 3 m room with a 0.6 m square pillar at (2, 1); scans from a few poses inside it.
ROOM = (6.0, 4.0, 3.0)
PILLAR = (1.7, 0.7, 2.3, 1.3)  # x0, y0, x1, y1


def ray_hit(o, d):
    """Distance from o along unit d to the room's walls or the pillar."""
    best = math.inf
    for a in range(3):
        if d[a] != 0:
            for plane in (0.0, ROOM[a]):
                t = (plane - o[a]) / d[a]
                if t > 1e-9:
                    best = min(best, t)
    # The pillar, floor to ceiling: a 2D slab test.
    t0, t1 = -math.inf, math.inf
    for a, (lo, hi) in enumerate(((PILLAR[0], PILLAR[2]), (PILLAR[1], PILLAR[3]))):
        if d[a] == 0:
            if not lo <= o[a] <= hi:
                t0, t1 = math.inf, -math.inf
            continue
        ta, tb = (lo - o[a]) / d[a], (hi - o[a]) / d[a]
        t0, t1 = max(t0, min(ta, tb)), min(t1, max(ta, tb))
    if t0 <= t1 and t0 > 1e-9:
        best = min(best, t0)
    return best


def quat_rotate(q, v):
    w, x, y, z = q
    # v' = q v q*, expanded.
    tx, ty, tz = 2 * (y * v[2] - z * v[1]), 2 * (z * v[0] - x * v[2]), 2 * (x * v[1] - y * v[0])
    return (v[0] + w * tx + y * tz - z * ty, v[1] + w * ty + z * tx - x * tz, v[2] + w * tz + x * ty - y * tx)


def write_scan(path, origin, yaw, rng, n=4000):
    """A binary PCD: points in the sensor frame (rotated by yaw about z), VIEWPOINT the pose."""
    q = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
    q_inv = (q[0], -q[1], -q[2], -q[3])
    points = []
    for _ in range(n):
        d = (rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-0.6, 0.6))
        norm = math.sqrt(sum(c * c for c in d))
        d = tuple(c / norm for c in d)
        t = ray_hit(origin, d) + rng.gauss(0, 0.01)
        world = tuple(d[a] * t for a in range(3))  # relative to the origin
        points.append(quat_rotate(q_inv, world))
    header = (
        "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\n"
        f"COUNT 1 1 1\nWIDTH {n}\nHEIGHT 1\nVIEWPOINT {origin[0]} {origin[1]} {origin[2]} {q[0]} {q[1]} {q[2]} {q[3]}\n"
        f"POINTS {n}\nDATA binary\n"
    )
    with open(path, "wb") as f:
        f.write(header.encode())
        for p in points:
            f.write(struct.pack("<fff", *p))


def key_values(text):
    return dict(line.split("=", 1) for line in text.splitlines() if "=" in line)


@pytest.mark.skipif(not OCTOMAP_REF, reason="OCTOMAP_REF unset: run through scripts/conformance.sh")
@pytest.mark.parametrize("res,max_range", [(0.1, 4.0), (0.05, -1.0)])
def test_octomap_reads_our_map_and_labels_it_alike(tmp_path, res, max_range):
    rng = random.Random(7)
    scans = []
    for i, (origin, yaw) in enumerate([((1.0, 2.0, 1.2), 0.3), ((4.5, 1.0, 1.5), 2.0), ((3.0, 3.2, 0.8), -1.2), ((5.2, 3.1, 2.1), 3.5)]):
        path = tmp_path / f"scan{i}.pcd"
        write_scan(path, origin, yaw, rng)
        scans.append(str(path))
    ours = tmp_path / "ours.bt"
    built = subprocess.run(
        [DRONE, "map", "build", "--resolution", str(res), "--max-range", str(max_range), "--out", str(ours), *scans],
        capture_output=True, text=True, timeout=120,
    )
    assert built.returncode == 0, built.stderr
    assert f"resolution: {res} m" in built.stdout
    info = subprocess.run([DRONE, "map", "info", str(ours)], capture_output=True, text=True, timeout=60)
    assert info.returncode == 0 and "occupied" in info.stdout, info.stderr
    ref = subprocess.run(
        [OCTOMAP_REF, "--res", str(res), "--max-range", str(max_range), "--lookups", "1000", "--ours", str(ours), *scans],
        capture_output=True, text=True, timeout=300,
    )
    assert ref.returncode == 0, ref.stderr
    kv = key_values(ref.stdout)
    assert kv["ours_read_by_octomap"] == "1"
    assert int(kv["voxels_known_to_either"]) > 5000, kv
    assert float(kv["agreement"]) >= 0.999, kv


def test_a_bad_scan_is_a_clear_error(tmp_path):
    bad = tmp_path / "bad.pcd"
    bad.write_text("FIELDS x y\nSIZE 4 4\nTYPE F F\nPOINTS 1\nDATA ascii\n1 2\n")
    out = subprocess.run([DRONE, "map", "build", "--out", str(tmp_path / "m.bt"), str(bad)], capture_output=True, text=True, timeout=60)
    assert out.returncode != 0
    assert "bad.pcd" in out.stderr and "no field z" in out.stderr, out.stderr
