"""Point clouds: readers per format, writers, preprocessing and the canonical frame.

    from model_runtime.pointcloud import read_cloud, preprocess
    cloud = read_cloud("scan.ply")            # PointCloud: xyz, colors, confidence, warnings
    prepared = preprocess(cloud)              # voxels in the canonical frame + to_scan
"""

from .cloud import CloudReadError, PointCloud
from .frame import Frame, apply, canonical_frame, estimate_frame, invert_rigid
from .preprocess import Prepared, preprocess, statistical_inliers, voxelize
from .readers import SUPPORTED_EXTENSIONS, cloud_extension, read_cloud
from .writers import write_pcd, write_ply, write_semidense_csv, write_xyz

__all__ = [
    "CloudReadError", "PointCloud", "SUPPORTED_EXTENSIONS", "cloud_extension", "read_cloud",
    "Frame", "apply", "canonical_frame", "estimate_frame", "invert_rigid",
    "Prepared", "preprocess", "statistical_inliers", "voxelize",
    "write_pcd", "write_ply", "write_semidense_csv", "write_xyz",
]
