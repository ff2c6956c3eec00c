"""LAS/LAZ (through laspy) and E57 (through pye57): read where the library is installed,
and otherwise one clear line saying what to install."""

from __future__ import annotations

import numpy as np

from .cloud import CloudReadError, PointCloud, make_cloud


def _need(path, module: str, install: str):
    try:
        return __import__(module)
    except ImportError:
        raise CloudReadError(path, f"reading this format needs the optional library {module}: {install}") from None


def read_las(path, **options) -> PointCloud:
    install = "pip install 'laspy[lazrs]'" if str(path).lower().endswith(".laz") else "pip install laspy"
    laspy = _need(path, "laspy", install)
    try:
        las = laspy.read(str(path))
    except Exception as error:  # laspy raises many types for a bad file
        raise CloudReadError(path, f"laspy cannot read it ({type(error).__name__}: {error})") from None
    xyz = np.stack([np.asarray(las.x), np.asarray(las.y), np.asarray(las.z)], axis=1)
    colors = None
    names = set(las.point_format.dimension_names)
    if {"red", "green", "blue"} <= names:
        colors = np.stack([np.asarray(las.red), np.asarray(las.green), np.asarray(las.blue)], axis=1)
        colors = colors.astype(np.float32) / (65535.0 if colors.max(initial=0) > 255 else 255.0)
    return make_cloud(path, xyz, colors, up="z")  # LAS's z is elevation, by the format's definition


def read_e57(path, **options) -> PointCloud:
    pye57 = _need(path, "pye57", "pip install pye57")
    try:
        e57 = pye57.E57(str(path))
        parts, colors = [], []
        for index in range(e57.scan_count):  # every scan, moved into the file's common frame
            scan = e57.read_scan(index, colors=True, ignore_missing_fields=True, transform=True)
            parts.append(np.stack([scan["cartesianX"], scan["cartesianY"], scan["cartesianZ"]], axis=1))
            if "colorRed" in scan:
                colors.append(np.stack([scan["colorRed"], scan["colorGreen"], scan["colorBlue"]], axis=1))
    except Exception as error:
        raise CloudReadError(path, f"pye57 cannot read it ({type(error).__name__}: {error})") from None
    if not parts:
        raise CloudReadError(path, "0 points: the E57 file holds no scans")
    rgb = np.concatenate(colors) if len(colors) == len(parts) else None
    return make_cloud(path, np.concatenate(parts), rgb)
