# SPDX-License-Identifier: GPL-3.0-or-later
"""Surface: turn a registered cloud into the coloured mesh that Blender plants on, and say how
good it is (``bin/verdant mesh``).

The work is native (``verdant._native.terrain_mesh``, ``mesh_quality``, ``write_mesh``); this
module checks a flat options dict (the CLI's flags, a scene file's ``[mesh]`` section), reads
the cloud in metres and writes the mesh and its report.
"""

from __future__ import annotations

import math
import os
import time
from typing import Any, Callable

from . import ingest
from .errors import UsageError
from .native import _native

Progress = Callable[[float], Any]

# The methods this build has; DESIGN.md's screened Poisson and its comparisons join as they land.
METHODS: tuple[str, ...] = ("terrain",)
GROUND_MODES = ("auto", "classified", "filter", "all")


def default_options() -> dict[str, Any]:
    """Mesh options with their defaults, taken from the native structs (one source)."""
    terrain = _native.TerrainOptions()
    quality = _native.MeshQualityOptions()
    return {
        "method": "terrain",
        "resolution_m": terrain.resolution_m,  # 0: twice the ground points' median spacing
        "ground": terrain.ground.name,
        "max_gap_m": terrain.max_gap_m,  # 0: five cells; negative: fill every gap
        "smoothing": terrain.smoothing,
        "colour_neighbours": terrain.colour_neighbours,
        "quality_samples": quality.samples,
    }


def check_options(options: dict[str, Any] | None) -> dict[str, Any]:
    """The effective options: defaults updated by ``options``, every value checked."""
    effective = default_options()
    unknown = set(options or {}) - set(effective)
    if unknown:
        raise UsageError(f"unknown mesh option(s): {', '.join(sorted(unknown))}; "
                         f"known: {', '.join(sorted(effective))}")
    effective.update(options or {})
    if effective["method"] not in METHODS:
        raise UsageError(f"mesh method '{effective['method']}' is not one of {', '.join(METHODS)}")
    if effective["ground"] not in GROUND_MODES:
        raise UsageError(f"ground '{effective['ground']}' is not one of {', '.join(GROUND_MODES)}")
    for key, low in (("resolution_m", 0.0), ("smoothing", 0.0)):
        value = effective[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                or value < low:
            raise UsageError(f"{key} must be a number of at least {low}, got {value!r}")
    gap = effective["max_gap_m"]
    if isinstance(gap, bool) or not isinstance(gap, (int, float)) or not math.isfinite(gap):
        raise UsageError(f"max_gap_m must be a number (negative: fill every gap), got {gap!r}")
    for key in ("colour_neighbours", "quality_samples"):
        value = effective[key]
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise UsageError(f"{key} must be an integer of at least 1, got {value!r}")
    return effective


def terrain(cloud: Any, options: dict[str, Any] | None = None,
            progress: Progress | None = None) -> tuple[Any, dict[str, Any], Any]:
    """The terrain mesh of a cloud in metres, the mesher's report and the ground points it was
    made of."""
    effective = check_options(options)
    o = _native.TerrainOptions()
    o.resolution_m = float(effective["resolution_m"])
    o.ground = getattr(_native.TerrainGround, effective["ground"])
    o.max_gap_m = float(effective["max_gap_m"])
    o.smoothing = float(effective["smoothing"])
    o.colour_neighbours = effective["colour_neighbours"]
    return _native.terrain_mesh(cloud, o, progress)


def quality(mesh: Any, cloud: Any, samples: int = 200000) -> dict[str, Any]:
    o = _native.MeshQualityOptions()
    o.samples = samples
    return _native.mesh_quality(mesh, cloud, o)


def mesh_file(path: str | os.PathLike[str], out: str | os.PathLike[str] | None,
              options: dict[str, Any] | None = None, *, units: str = "auto",
              progress: Progress | None = None) -> dict[str, Any]:
    """``bin/verdant mesh CLOUD --out MESH``: read, mesh, measure, write. Returns the report."""
    effective = check_options(options)
    if out is not None and os.path.splitext(os.fspath(out))[1].lower() not in (".ply", ".obj"):
        raise UsageError(f"--out {os.fspath(out)}: give a .ply or .obj file name")
    started = time.perf_counter()
    cloud, read_report = ingest.read_cloud(path)
    ingest.require_points(cloud, path, read_report)
    placed = ingest.place_in_metres(cloud, read_report, units)
    if placed["units"] == "degree":
        raise UsageError(f"{os.fspath(path)} is in geographic degrees; reproject it to metres first "
                         "(bin/verdant ingest --crs EPSG:<projected CRS>)")
    read_ms = (time.perf_counter() - started) * 1e3
    mesh, mesher, ground = terrain(cloud, effective, progress)
    mesh_ms = (time.perf_counter() - started) * 1e3 - read_ms
    # A terrain stands for the ground, not the trees and roofs above it: measured against the
    # points it was made of.
    measured = quality(mesh, ground, effective["quality_samples"])
    quality_ms = (time.perf_counter() - started) * 1e3 - read_ms - mesh_ms
    warnings = list(read_report.get("warnings", [])) + list(placed["warnings"])
    if not mesher["solver_converged"]:
        warnings.append(f"the height solver stopped after {mesher['solver_iterations']} iterations "
                        "without converging: heights in large filled gaps may be rough")
    if placed["units"] == "unknown":
        warnings.append("the cloud's units are unknown: distances are in its own units (give --units)")
    report: dict[str, Any] = {
        "input": os.fspath(path),
        "method": effective["method"],
        "units": placed["units"],
        "origin": list(mesh.origin),
        "vertices": mesh.vertex_count,
        "triangles": mesh.triangle_count,
        "has_color": mesh.colors is not None,
        "terrain": mesher,
        "quality": measured,
        "options": effective,
        "warnings": warnings,
        "timings_ms": {"read": round(read_ms, 3), "mesh": round(mesh_ms, 3),
                       "quality": round(quality_ms, 3)},
    }
    if out is not None:
        write_started = time.perf_counter()
        _native.write_mesh(mesh, os.fspath(out), "auto",
                           f"{effective['method']} mesh of {os.path.basename(os.fspath(path))}")
        report["timings_ms"]["write"] = round((time.perf_counter() - write_started) * 1e3, 3)
        report["outputs"] = {"mesh": os.fspath(out)}
    report["timings_ms"]["total"] = round((time.perf_counter() - started) * 1e3, 3)
    return report
