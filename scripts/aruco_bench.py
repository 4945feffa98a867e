#!/usr/bin/env python3
"""Compares our marker detector with OpenCV's ArucoDetector on the set `aruco-bench` wrote.

OpenCV runs single-threaded on the same PNG files, with default parameters and with sub-pixel corner
refinement (CORNER_REFINE_SUBPIX), poses by solvePnP(SOLVEPNP_IPPE_SQUARE); ours comes from
ours.jsonl (detection and pose timed in the Rust binary, in the same run of scripts/aruco-bench.sh).
Prints recall (overall and per category), false positives, corner error, pose error and time per
frame for each, as a Markdown table.

Usage: aruco_bench.py DIR
"""

import json
import sys
import time
from pathlib import Path

import cv2
import numpy as np


def load_jsonl(path):
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def opencv_runs(directory, truth, camera, refine):
    cv2.setNumThreads(1)
    params = cv2.aruco.DetectorParameters()
    if refine:
        params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    detector = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50), params)
    k = np.array([[camera["fx"], 0, camera["cx"]], [0, camera["fy"], camera["cy"]], [0, 0, 1]], dtype=np.float64)
    images = [cv2.imread(str(directory / t["file"]), cv2.IMREAD_GRAYSCALE) for t in truth]
    for image in images[:8]:
        detector.detectMarkers(image)
    results = []
    for t, image in zip(truth, images):
        sides = {m["id"]: m["side_m"] for m in t["markers"]}
        start = time.perf_counter()
        corners, ids, _ = detector.detectMarkers(image)
        markers = []
        for c, i in zip(corners, [] if ids is None else ids.flatten()):
            s = sides.get(int(i), 0.2) / 2
            obj = np.array([[-s, s, 0], [s, s, 0], [s, -s, 0], [-s, -s, 0]], dtype=np.float64)
            ok, rvec, tvec = cv2.solvePnP(obj, c.reshape(4, 2).astype(np.float64), k, None, flags=cv2.SOLVEPNP_IPPE_SQUARE)
            m = {"id": int(i), "corners": c.reshape(4, 2).tolist()}
            if ok:
                m["rvec"], m["tvec"] = rvec.flatten().tolist(), tvec.flatten().tolist()
            markers.append(m)
        ms = (time.perf_counter() - start) * 1e3
        results.append({"file": t["file"], "time_ms": ms, "markers": markers})
    return results


def rotation_error_deg(rvec_a, rvec_b):
    ra, _ = cv2.Rodrigues(np.array(rvec_a, dtype=np.float64))
    rb, _ = cv2.Rodrigues(np.array(rvec_b, dtype=np.float64))
    cos = (np.trace(ra.T @ rb) - 1) / 2
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


def score(truth, results):
    by_file = {r["file"]: r for r in results}
    found, total, false_pos = {}, {}, 0
    corner_err, trans_err, rot_err = [], [], []
    for t in truth:
        cat = t["category"]
        detections = list(by_file[t["file"]]["markers"])
        for m in t["markers"]:
            total[cat] = total.get(cat, 0) + 1
            tc = np.array(m["corners"])
            side_px = np.linalg.norm(tc[0] - tc[1])
            match = None
            for d in detections:
                if d["id"] == m["id"] and np.linalg.norm(np.mean(d["corners"], axis=0) - tc.mean(axis=0)) < 0.5 * side_px:
                    match = d
                    break
            if match is None:
                continue
            detections.remove(match)
            found[cat] = found.get(cat, 0) + 1
            corner_err.extend(np.linalg.norm(np.array(match["corners"]) - tc, axis=1).tolist())
            if "tvec" in match and np.all(np.isfinite(match["tvec"] + match["rvec"])):
                distance = np.linalg.norm(m["tvec"])
                trans_err.append(100 * np.linalg.norm(np.array(match["tvec"]) - m["tvec"]) / distance)
                rot_err.append(rotation_error_deg(match["rvec"], m["rvec"]))
        false_pos += len(detections)
    times = [r["time_ms"] for r in results]
    cat_of = {t["file"]: t["category"] for t in truth}
    time_per_cat = {}
    for r in results:
        time_per_cat.setdefault(cat_of[r["file"]], []).append(r["time_ms"])
    q = lambda v, p: float(np.percentile(v, p)) if v else float("nan")
    return {
        "recall": sum(found.values()) / max(1, sum(total.values())),
        "per_category": {c: found.get(c, 0) / total[c] for c in total},
        "false_positives": false_pos,
        "corner_median": q(corner_err, 50),
        "corner_p95": q(corner_err, 95),
        "trans_median": q(trans_err, 50),
        "trans_p95": q(trans_err, 95),
        "rot_median": q(rot_err, 50),
        "rot_p95": q(rot_err, 95),
        "time_mean": float(np.mean(times)),
        "time_median": q(times, 50),
        "markers": sum(total.values()),
        "time_per_category": {c: float(np.mean(v)) for c, v in time_per_cat.items()},
    }


def main():
    directory = Path(sys.argv[1] if len(sys.argv) > 1 else "out/aruco-bench")
    truth = load_jsonl(directory / "truth.jsonl")
    camera = json.loads((directory / "camera.json").read_text())
    runs = {
        "ours (edge fit)": load_jsonl(directory / "ours.jsonl"),
        f"OpenCV {cv2.__version__} default": opencv_runs(directory, truth, camera, refine=False),
        f"OpenCV {cv2.__version__} subpix": opencv_runs(directory, truth, camera, refine=True),
    }
    scores = {name: score(truth, r) for name, r in runs.items()}
    first = next(iter(scores.values()))
    print(f"{len(truth)} frames, {first['markers']} markers, 640x480, DICT_4X4_50, one thread\n")
    cats = list(first["per_category"])
    print("| detector | recall | " + " | ".join(cats) + " | false pos. | corner px median / p95 | translation % median / p95 | rotation deg median / p95 | ms per frame mean / median |")
    print("|---" * (len(cats) + 7) + "|")
    for name, s in scores.items():
        per = " | ".join(f"{100 * s['per_category'][c]:.0f}%" for c in cats)
        print(
            f"| {name} | {100 * s['recall']:.1f}% | {per} | {s['false_positives']} | "
            f"{s['corner_median']:.3f} / {s['corner_p95']:.3f} | {s['trans_median']:.2f} / {s['trans_p95']:.2f} | "
            f"{s['rot_median']:.2f} / {s['rot_p95']:.2f} | {s['time_mean']:.2f} / {s['time_median']:.2f} |"
        )
    print("\nmean ms per frame by category:")
    for name, s in scores.items():
        print(f"  {name}: " + ", ".join(f"{c} {v:.2f}" for c, v in s["time_per_category"].items()))
    (directory / "scores.json").write_text(json.dumps(scores, indent=1))


if __name__ == "__main__":
    main()
