"""`uav-drone detect` against OpenCV: markers OpenCV draws (generateImageMarker), warped onto a
canvas with known homographies, decode to the same ids as OpenCV's ArucoDetector finds, in every
dictionary family, with corners at the true (warped) corners and poses agreeing with solvePnP plus solvePnPRefineLM."""

import json
import os
import subprocess
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
DRONE = os.environ.get("UAV_DRONE", str(ROOT / "target/debug/uav-drone"))

FAMILIES = ["DICT_4X4_50", "DICT_5X5_100", "DICT_6X6_250", "DICT_7X7_1000", "DICT_ARUCO_ORIGINAL",
            "DICT_APRILTAG_16h5", "DICT_APRILTAG_36h11", "DICT_ARUCO_MIP_36h12"]
K = np.array([[500.0, 0, 319.5], [0, 500.0, 239.5], [0, 0, 1]])


def scene(name, rng):
    """A 640x480 canvas with six OpenCV-drawn markers under mild perspective, and their true corners."""
    dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name))
    canvas = np.full((480, 640), 128, np.uint8)
    ids = rng.choice(len(dictionary.bytesList), size=6, replace=False)
    truth = {}
    for k, marker_id in enumerate(ids):
        side = 72
        marker = cv2.aruco.generateImageMarker(dictionary, int(marker_id), side, borderBits=1)
        paper = cv2.copyMakeBorder(marker, 12, 12, 12, 12, cv2.BORDER_CONSTANT, value=255)
        s = paper.shape[0]
        cx, cy = 110 + (k % 3) * 210, 120 + (k // 3) * 240
        src = np.float32([[-0.5, -0.5], [s - 0.5, -0.5], [s - 0.5, s - 0.5], [-0.5, s - 0.5]])
        angle = rng.uniform(0, 2 * np.pi)
        base = np.array([[np.cos(angle + a), np.sin(angle + a)] for a in np.arange(4) * np.pi / 2 + np.pi / 4])
        dst = np.float32(base * s * 0.75 + [cx, cy] + rng.uniform(-6, 6, (4, 2)))
        h = cv2.getPerspectiveTransform(src, dst)
        warped = cv2.warpPerspective(paper, h, (640, 480), flags=cv2.INTER_LINEAR, borderValue=0)
        mask = cv2.warpPerspective(np.full_like(paper, 255), h, (640, 480), flags=cv2.INTER_LINEAR, borderValue=0)
        alpha = mask.astype(np.float32) / 255
        canvas = (canvas * (1 - alpha) + warped * alpha).round().astype(np.uint8)
        # The black square's corners as printed (TL, TR, BR, BL), through the homography.
        square = np.float32([[11.5, 11.5], [11.5 + side, 11.5], [11.5 + side, 11.5 + side], [11.5, 11.5 + side]])
        truth[int(marker_id)] = cv2.perspectiveTransform(square[None], h)[0]
    return canvas, truth


@pytest.mark.parametrize("name", FAMILIES)
def test_detect_matches_opencv_on_opencv_markers(name, tmp_path):
    rng = np.random.default_rng(zlib.crc32(name.encode()))
    canvas, truth = scene(name, rng)
    image = tmp_path / "scene.png"
    cv2.imwrite(str(image), canvas)
    camera = tmp_path / "camera.yaml"
    camera.write_text(
        "image_width: 640\nimage_height: 480\ncamera_matrix:\n  rows: 3\n  cols: 3\n"
        "  data: [500.0, 0.0, 319.5, 0.0, 500.0, 239.5, 0.0, 0.0, 1.0]\n"
        "distortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [0, 0, 0, 0, 0]\n"
    )
    out = subprocess.run(
        [DRONE, "detect", "--dictionary", name, "--camera", str(camera), "--marker-size", "0.2", str(image)],
        capture_output=True, text=True, timeout=60, check=True,
    )
    ours = {m["id"]: m for m in json.loads(out.stdout.splitlines()[0])["markers"]}

    detector = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name)), cv2.aruco.DetectorParameters())
    corners, ids, _ = detector.detectMarkers(canvas)
    theirs = {int(i): c.reshape(4, 2) for c, i in zip(corners, [] if ids is None else ids.flatten())}

    assert set(ours) == set(truth), f"ours {sorted(ours)} truth {sorted(truth)}"
    assert set(theirs) == set(truth), f"OpenCV {sorted(theirs)} truth {sorted(truth)}"
    for marker_id, want in truth.items():
        got = np.array(ours[marker_id]["corners"])
        err = np.linalg.norm(got - want, axis=1).max()
        assert err < 0.3, f"id {marker_id}: corners off by {err:.3f} px\n{got}\n{want}"
        # Our pose is OpenCV's from the same corners: IPPE, then Levenberg-Marquardt on the
        # reprojection error (the warps are not exactly a square seen by this camera, so the
        # closed-form solutions differ from the least-squares one by a little).
        s = 0.1
        obj = np.array([[-s, s, 0], [s, s, 0], [s, -s, 0], [-s, -s, 0]])
        ok, rvec, tvec = cv2.solvePnP(obj, got, K, None, flags=cv2.SOLVEPNP_IPPE_SQUARE)
        assert ok
        rvec, tvec = cv2.solvePnPRefineLM(obj, got, K, None, rvec, tvec)
        assert np.linalg.norm(np.array(ours[marker_id]["tvec"]) - tvec.flatten()) < 1e-3 * np.linalg.norm(tvec)
        r_ours, _ = cv2.Rodrigues(np.array(ours[marker_id]["rvec"]))
        r_cv, _ = cv2.Rodrigues(rvec)
        assert np.degrees(np.arccos(np.clip((np.trace(r_ours.T @ r_cv) - 1) / 2, -1, 1))) < 0.2
