"""The geometric method on the two real scans in ../shared/samples/real: the rooms a user
sees them as. Generated scenes measure accuracy; these guard against a rule tuned on them
that breaks a real scan's room (a gap-fill rule once split the Aria walk's living room
in two: its walls' sparse points show them in short pieces)."""

import os
from pathlib import Path

import numpy as np
import pytest

from model_runtime import geometry
from model_runtime.pointcloud import read_cloud
from model_runtime.predict import predict_scan

SAMPLES = Path(os.environ.get("SCENESCRIPT_SAMPLES") or Path(__file__).parents[2].parent / "shared" / "samples" / "real")
PCL = SAMPLES / "pcl_room_scan1.pcd"
ARIA = SAMPLES / "aria_mps_sample_semidense_points.csv.gz"
pytestmark = pytest.mark.skipif(not PCL.exists() or not ARIA.exists(), reason=f"real samples not found in {SAMPLES}")


def _rooms(cloud) -> list:
    scene, _ = predict_scan(cloud, method="geometric")
    return geometry.find_rooms(scene.walls)


def _area(polygon: np.ndarray) -> float:
    x, y = polygon[:, 0], polygon[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, 1)) - np.dot(y, np.roll(x, 1))))


def test_the_aria_walk_is_one_living_room():
    # SOURCES.md's looser thresholds, as tools/real_scans.py reads it.
    rooms = _rooms(read_cloud(ARIA, max_inv_dist_std=0.005, max_dist_std=0.05))
    assert len(rooms) == 1
    assert 15.0 < _area(rooms[0].polygon) < 25.0  # 19.4 m², the shelves' notches left out


def test_the_lidar_scan_is_its_room_and_the_two_seen_through_its_openings():
    rooms = sorted(_rooms(read_cloud(PCL)), key=lambda room: -_area(room.polygon))
    assert len(rooms) == 3
    assert 9.0 < _area(rooms[0].polygon) < 12.0  # the scanned room, 2.3 × 4.6 m
    assert all(1.0 < _area(room.polygon) < 8.0 for room in rooms[1:])  # 5.5 and 1.7 m², partly seen
