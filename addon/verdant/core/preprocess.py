# SPDX-License-Identifier: GPL-3.0-or-later
"""Preparing a cloud for registration, meshing and site analysis, in the order that keeps the
most information: crop, outlier removal, voxel grid, normals, ground classification.

Every step is native (verdant._native); this module only chooses which run and collects their
reports. Defaults come from the native option structs.
"""

from __future__ import annotations

import math
from typing import Any

from .errors import UsageError
from .native import _native

ORIENTATIONS = ("auto", "sensor", "up", "propagate", "none")
OUTLIER_METHODS = ("none", "statistical", "radius")
NORMAL_MODES = ("keep", "estimate")
GROUND_MODES = ("file", "smrf")


def default_options() -> dict[str, Any]:
    normals = _native.NormalOptions()
    statistical = _native.StatisticalOutlierOptions()
    radius = _native.RadiusOutlierOptions()
    return {
        "crop_box": [],  # [xmin, ymin, zmin, xmax, ymax, zmax] in absolute coordinates
        "outliers": "none",
        "outlier_neighbours": statistical.k_neighbours,
        "outlier_std_ratio": statistical.std_ratio,
        "outlier_radius_m": radius.radius_m,
        "outlier_min_neighbours": radius.min_neighbours,
        "voxel_size_m": 0.0,  # 0 keeps every point
        "normals": "keep",
        "normal_neighbours": normals.k_neighbours,
        "normal_orientation": normals.orientation.name,
        "ground": "file",
    }


def check_options(options: dict[str, Any]) -> None:
    """Refuse bad values before any work starts."""
    def choice(key: str, allowed: tuple[str, ...]) -> None:
        if options[key] not in allowed:
            raise UsageError(f"{key} '{options[key]}' is not one of {', '.join(allowed)}")

    choice("outliers", OUTLIER_METHODS)
    choice("normals", NORMAL_MODES)
    choice("normal_orientation", ORIENTATIONS)
    choice("ground", GROUND_MODES)
    box = options["crop_box"]
    if box:
        if len(box) != 6 or not all(isinstance(v, (int, float)) and math.isfinite(v) for v in box):
            raise UsageError("crop_box needs six finite numbers: xmin, ymin, zmin, xmax, ymax, zmax")
        if any(box[i] > box[i + 3] for i in range(3)):
            raise UsageError("crop_box: each minimum must not exceed its maximum")
    voxel = options["voxel_size_m"]
    if not (isinstance(voxel, (int, float)) and math.isfinite(voxel) and voxel >= 0):
        raise UsageError(f"voxel_size_m must be 0 (off) or a positive length, got {voxel!r}")
    for key in ("outlier_neighbours", "normal_neighbours", "outlier_min_neighbours"):
        if not isinstance(options[key], int) or options[key] < 1:
            raise UsageError(f"{key} must be a positive integer, got {options[key]!r}")
    if options["normal_neighbours"] < 3:
        raise UsageError("normal_neighbours must be at least 3")


def run(cloud: Any, options: dict[str, Any], progress: Any = None) -> dict[str, Any]:
    """Apply the steps the options ask for, in place; returns one report per step run."""
    check_options(options)
    report: dict[str, Any] = {}
    if options["crop_box"]:
        box = options["crop_box"]
        result = _native.crop_box(cloud, tuple(box[:3]), tuple(box[3:]))
        _native.apply_mask(cloud, result.pop("keep"))
        report["crop"] = result
    if options["outliers"] == "statistical":
        o = _native.StatisticalOutlierOptions()
        o.k_neighbours = options["outlier_neighbours"]
        o.std_ratio = float(options["outlier_std_ratio"])
        result = _native.statistical_outliers(cloud, o)
        _native.apply_mask(cloud, result.pop("keep"))
        report["outliers"] = {"method": "statistical", **result}
    elif options["outliers"] == "radius":
        o = _native.RadiusOutlierOptions()
        o.radius_m = float(options["outlier_radius_m"])
        o.min_neighbours = options["outlier_min_neighbours"]
        result = _native.radius_outliers(cloud, o)
        _native.apply_mask(cloud, result.pop("keep"))
        report["outliers"] = {"method": "radius", **result}
    if options["voxel_size_m"] > 0:
        o = _native.VoxelGridOptions()
        o.voxel_size_m = float(options["voxel_size_m"])
        reduced, result = _native.voxel_grid(cloud, o, progress)
        report["voxel_grid"] = result
        cloud = reduced
    if options["normals"] == "estimate":
        o = _native.NormalOptions()
        o.k_neighbours = options["normal_neighbours"]
        o.orientation = getattr(_native.NormalOrientation, options["normal_orientation"])
        report["normals"] = _native.estimate_normals(cloud, o, progress)
    if options["ground"] == "smrf":
        result = _native.ground_filter(cloud, _native.GroundFilterOptions(), progress)
        ground = result.pop("ground")
        cloud.classification = ground * 1 + 1  # ASPRS: 2 ground, 1 unclassified
        result.pop("dem")
        report["ground"] = result
    return {"cloud": cloud, "steps": report}
