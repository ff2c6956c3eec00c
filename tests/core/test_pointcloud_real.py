"""The two real scans in ../shared/samples/real (see SOURCES.md there): counts, extents, frames."""

import math
import os
from pathlib import Path

import numpy as np
import pytest

from model_runtime.pointcloud import preprocess, read_cloud

SAMPLES = Path(os.environ.get("SCENESCRIPT_SAMPLES") or Path(__file__).parents[2].parent / "shared" / "samples" / "real")
PCL = SAMPLES / "pcl_room_scan1.pcd"
ARIA = SAMPLES / "aria_mps_sample_semidense_points.csv.gz"
pytestmark = pytest.mark.skipif(not PCL.exists() or not ARIA.exists(), reason=f"real samples not found in {SAMPLES}")


def test_pcl_binary_compressed_room_scan():
    cloud = read_cloud(PCL)
    assert len(cloud) == 112_586 and cloud.colors is None and cloud.warnings == []
    lo, hi = cloud.xyz.min(axis=0), cloud.xyz.max(axis=0)
    assert 28 < hi[0] - lo[0] < 30 and 13.5 < hi[1] - lo[1] < 15  # far returns through the doorway
    assert -1.40 < lo[2] < -1.30 and 1.6 < hi[2] < 1.8  # floor ≈ −1.35, ceiling ≈ +1.65
    prepared = preprocess(cloud)
    assert prepared.frame.up == "z" and -1.36 < prepared.frame.floor < -1.25
    room = prepared.cloud.xyz
    assert np.mean(np.abs(room[:, 2]) < 0.03) > 0.1  # a tenth of the points lie on the levelled floor


def test_aria_semidense_with_far_outliers():
    raw = read_cloud(ARIA, max_inv_dist_std=np.inf, max_dist_std=np.inf)
    assert len(raw) == 99_472 and np.ptp(raw.xyz, axis=0).max() > 1000  # kilometres of outliers
    loose = read_cloud(ARIA, max_inv_dist_std=0.005, max_dist_std=0.05)
    assert abs(len(loose) - 51_196) <= 10  # SOURCES.md counts with strict '<'; we keep '<='
    assert np.ptp(loose.xyz, axis=0).max() < 16
    strict = read_cloud(ARIA)  # SceneScript's thresholds: 0.001 and 0.01
    assert 0 < len(strict) < len(loose) and strict.confidence.min() >= 0.5
    prepared = preprocess(loose)
    assert prepared.frame.up == "z" and -1.6 < prepared.frame.floor < -1.4
    assert 30 < abs(math.degrees(prepared.frame.yaw)) < 45  # long walls at about 45° to the axes


def test_command_line_reader_options_reach_the_aria_reader():
    import argparse

    from model_runtime.pointcloud.readers import add_reader_arguments, reader_flags, reader_options

    parser = argparse.ArgumentParser()
    add_reader_arguments(parser)
    default = parser.parse_args([])
    loose = parser.parse_args(["--max-inv-dist-std", "0.005", "--max-dist-std", "0.05"])
    assert len(read_cloud(ARIA, **reader_options(default))) == 15_400  # SceneScript's thresholds
    assert len(read_cloud(ARIA, **reader_options(loose))) == 51_201  # SOURCES.md's looser ones (with <=)
    assert parser.parse_args(reader_flags(loose)) == loose  # what --jobs hands to its child processes
