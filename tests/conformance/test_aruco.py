"""The dictionary data uav-autonomy embeds (drone/autonomy/data/aruco) is OpenCV's: regenerating it
from OpenCV gives the committed files byte for byte, and each marker's bits, read back, are
OpenCV's bits for that id."""

import importlib.util
from pathlib import Path

import cv2
import pytest

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "drone/autonomy/data/aruco"

spec = importlib.util.spec_from_file_location("gen_aruco", ROOT / "scripts/gen-aruco.py")
gen = importlib.util.module_from_spec(spec)
spec.loader.exec_module(gen)


@pytest.mark.parametrize("name", sorted(gen.FAMILIES))
def test_committed_dictionaries_are_opencvs(name):
    committed = (DATA / f"{name}.txt").read_text()
    regenerated = gen.render(name, gen.FAMILIES[name])
    # The header names the OpenCV version that wrote the file; the data must match whatever version runs.
    assert committed.splitlines()[1:] == regenerated.splitlines()[1:], f"{name} differs from OpenCV {cv2.__version__}"


def test_marker_bits_read_back_as_opencv_draws_them():
    d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    lines = [l for l in (DATA / "DICT_4X4_1000.txt").read_text().splitlines() if len(l) == 4]
    for marker_id in (0, 1, 17, 49):
        # OpenCV's own image of the marker: 6x6 cells (black border), one pixel per cell.
        image = cv2.aruco.generateImageMarker(d, marker_id, 6)
        value = int(lines[marker_id], 16)
        for r in range(4):
            for c in range(4):
                white = (value >> (15 - (r * 4 + c))) & 1 == 1
                assert (image[r + 1, c + 1] == 255) == white, f"id {marker_id} cell ({r}, {c})"
