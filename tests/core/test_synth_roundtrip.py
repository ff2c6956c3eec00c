"""A written training scene reads back as the points that were generated, row for row,
to the 6 decimals the dataset's files hold; and the same seed writes the same file."""

import gzip

import numpy as np

from model_runtime.pointcloud import read_cloud
from model_runtime.pointcloud.text import read_table
from model_runtime.synth import generate_scene, write_scene

REAL_HEADER = b"uid,graph_uid,px_world,py_world,pz_world,inv_dist_std,dist_std"  # as in the real ASE/MPS files


def test_written_scene_reads_back_with_the_same_points(tmp_path):
    for seed, options in ((11, {}), (12, {"difficulty": "hard", "randomize_frame": True})):
        s = generate_scene(seed, **options)
        path = write_scene(s, tmp_path / str(seed)) / "semidense_points.csv.gz"
        text = gzip.decompress(path.read_bytes())
        assert text.startswith(REAL_HEADER + b"\n")
        first = text.split(b"\n", 2)[1].split(b",")
        assert first[0] == b"0" and [len(p) for p in first[1].split(b"-")] == [8, 4, 4, 4, 12]
        names, rows, notes = read_table(path, text)
        assert notes == [] and len(rows) == len(s.xyz)
        np.testing.assert_array_equal(rows[:, names.index("uid")], np.arange(len(s.xyz)))
        # 6 decimals: half a micrometre, plus the float32 rounding of the generated values
        for column, values in (("px_world", s.xyz[:, 0]), ("py_world", s.xyz[:, 1]), ("pz_world", s.xyz[:, 2]),
                               ("inv_dist_std", s.inv_dist_std), ("dist_std", s.dist_std)):
            values = values.astype(np.float64)
            np.testing.assert_array_less(np.abs(rows[:, names.index(column)] - values),
                                         5e-7 * (1 + 1e-9) + 1e-7 * np.abs(values))
        kept = read_cloud(path)  # the reader's default thresholds keep exactly the good points
        np.testing.assert_allclose(kept.xyz, s.xyz[s.good], atol=5e-7 + 1e-7 * np.abs(s.xyz).max())


def test_same_seed_same_file(tmp_path):
    a = write_scene(generate_scene(5), tmp_path / "a") / "semidense_points.csv.gz"
    b = write_scene(generate_scene(5), tmp_path / "b") / "semidense_points.csv.gz"
    assert a.read_bytes() == b.read_bytes()  # no time stamp or file name in the gzip header
