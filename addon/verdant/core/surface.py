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
from .errors import UsageError, VerdantError
from .native import _native
from .options import with_defaults

Progress = Callable[[float], Any]

# DESIGN.md's methods: Verdant's screened Poisson (the default), the 2.5-D terrain mesher, and
# the paper's comparisons through CGAL and PCL.
METHODS: tuple[str, ...] = ("screened-poisson", "terrain", "poisson", "gpt", "ball-pivoting")
_COMPARISONS = {"poisson": "poisson_cgal", "gpt": "greedy_projection_pcl",
                "ball-pivoting": "advancing_front_cgal"}
GROUND_MODES = ("auto", "classified", "filter", "all")
TRIM_MODES = ("auto", "none")
BOUNDARIES = ("neumann", "dirichlet")
MAX_DEPTH = 12


def default_options() -> dict[str, Any]:
    """Mesh options with their defaults, taken from the native structs (one source)."""
    terrain = _native.TerrainOptions()
    poisson = _native.ScreenedPoissonOptions()
    quality = _native.MeshQualityOptions()
    return {
        "method": "screened-poisson",
        "depth": poisson.depth,
        "trim": poisson.trim.name,
        "boundary": poisson.boundary.name,
        "samples_per_node": poisson.samples_per_node,
        "screening": poisson.screening,
        "resolution_m": terrain.resolution_m,  # 0: twice the ground points' median spacing
        "ground": terrain.ground.name,
        "max_gap_m": terrain.max_gap_m,  # 0: five cells; negative: fill every gap
        "smoothing": terrain.smoothing,
        "colour_neighbours": terrain.colour_neighbours,
        "quality_samples": quality.samples,
    }


def check_options(options: dict[str, Any] | None) -> dict[str, Any]:
    """The effective options: defaults updated by ``options``, every value checked."""
    effective = with_defaults(default_options(), options, "mesh")
    if effective["method"] not in METHODS:
        raise UsageError(f"mesh method '{effective['method']}' is not one of {', '.join(METHODS)}")
    for key, allowed in (("ground", GROUND_MODES), ("trim", TRIM_MODES), ("boundary", BOUNDARIES)):
        if effective[key] not in allowed:
            raise UsageError(f"{key} '{effective[key]}' is not one of {', '.join(allowed)}")
    depth = effective["depth"]
    if isinstance(depth, bool) or not isinstance(depth, int) or not 2 <= depth <= MAX_DEPTH:
        raise UsageError(f"depth must be an integer from 2 to {MAX_DEPTH}, got {depth!r}")
    spn = effective["samples_per_node"]
    if isinstance(spn, bool) or not isinstance(spn, (int, float)) or not math.isfinite(spn) or spn <= 0:
        raise UsageError(f"samples_per_node must be a number above 0, got {spn!r}")
    for key, low in (("resolution_m", 0.0), ("smoothing", 0.0), ("screening", 0.0)):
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


def screened_poisson(cloud: Any, options: dict[str, Any] | None = None,
                     progress: Progress | None = None) -> tuple[Any, dict[str, Any]]:
    """Verdant's screened Poisson surface of a cloud (normals estimated where it has none), and
    the solver's report."""
    effective = check_options(options)
    o = _native.ScreenedPoissonOptions()
    o.depth = effective["depth"]
    o.trim = getattr(_native.PoissonTrim, effective["trim"])
    o.boundary = getattr(_native.PoissonBoundary, effective["boundary"])
    o.samples_per_node = float(effective["samples_per_node"])
    o.screening = float(effective["screening"])
    o.colour_neighbours = effective["colour_neighbours"]
    return _native.screened_poisson(cloud, o, progress)


def quality(mesh: Any, cloud: Any, samples: int = 200000) -> dict[str, Any]:
    o = _native.MeshQualityOptions()
    o.samples = samples
    return _native.mesh_quality(mesh, cloud, o)


def height_error(mesh: Any, reference: Any) -> dict[str, Any]:
    """The mesh's vertical error against reference points of the true surface: the mesh height
    under each point minus the point's height (points the mesh does not cover are counted, not
    scored)."""
    import numpy as np

    xyz = np.asarray(reference.points, dtype=np.float64) + np.asarray(reference.origin)
    under = np.asarray(_native.sample_heights(mesh, np.ascontiguousarray(xyz[:, :2])))
    covered = np.isfinite(under)
    if not covered.any():
        raise UsageError("the reference points lie nowhere under the mesh: is it of the same site "
                         "and in the same coordinates?")
    error = under[covered] - xyz[covered, 2]
    return {"points": int(len(xyz)), "covered": int(covered.sum()),
            "mean_error_m": float(error.mean()), "mean_abs_error_m": float(np.abs(error).mean()),
            "rmse_m": float(np.sqrt((error ** 2).mean())), "max_abs_error_m": float(np.abs(error).max()),
            "p95_abs_error_m": float(np.percentile(np.abs(error), 95))}


def mesh_file(path: str | os.PathLike[str], out: str | os.PathLike[str] | None,
              options: dict[str, Any] | None = None, *, units: str = "auto",
              progress: Progress | None = None,
              reference: str | os.PathLike[str] | None = None) -> dict[str, Any]:
    """``bin/verdant mesh CLOUD --out MESH``: read, mesh, measure, write. Returns the report;
    with ``reference`` (a cloud of the true surface, in metres) also the vertical error."""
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
    if effective["method"] == "terrain":
        mesh, mesher, ground = terrain(cloud, effective, progress)
    elif effective["method"] == "screened-poisson":
        mesh, mesher = screened_poisson(cloud, effective, progress)
        if mesh.triangle_count == 0:
            raise VerdantError(f"screened Poisson kept no triangles of {os.fspath(path)}: "
                               "the surface lies nowhere near the points (try --trim none to see it)")
        ground = cloud
    else:
        mesh, mesher = getattr(_native, _COMPARISONS[effective["method"]])(cloud)
        if mesh.triangle_count == 0:
            raise VerdantError(f"{mesher['method']} made no triangles from {os.fspath(path)}")
        if cloud.has_colors:
            _native.colour_from_cloud(mesh, cloud, effective["colour_neighbours"])
        else:
            _native.colour_from_cloud(mesh, cloud, effective["colour_neighbours"], colours=False)
        ground = cloud
    mesh_ms = (time.perf_counter() - started) * 1e3 - read_ms
    # A terrain stands for the ground, not the trees and roofs above it: measured against the
    # points it was made of (every point, for the other methods).
    measured = quality(mesh, ground, effective["quality_samples"])
    quality_ms = (time.perf_counter() - started) * 1e3 - read_ms - mesh_ms
    warnings = list(read_report.get("warnings", [])) + list(placed["warnings"])
    if mesher.get("normals_estimated") and not mesher.get("normals_reoriented"):
        warnings.append("the cloud had no normals: PCA normals (16 neighbours, propagated) were "
                        "estimated first; give oriented normals for a better surface")
    if effective["method"] == "terrain" and not mesher["solver_converged"]:
        warnings.append(f"the height solver stopped after {mesher['solver_iterations']} iterations "
                        "without converging: heights in large filled gaps may be rough")
    if mesher.get("normals_reoriented"):
        warnings.append("the cloud's normals pointed against their neighbours' (more than a fifth "
                        "of neighbouring pairs): propagated PCA normals were used instead")
    if mesher.get("inward_normals_flipped"):
        warnings.append("the cloud's normals all point inward: the surface was turned to face out")
    if effective["method"] == "screened-poisson" and not mesher["solver_converged"]:
        stuck = [d for d in mesher["depths"] if not d["converged"]]
        warnings.append("the Poisson solver did not converge at depth " +
                        ", ".join(f"{d['depth']} (residual {d['relative_residual']:.1e} after "
                                  f"{d['iterations']} iterations)" for d in stuck) +
                        ": the surface may be rough there")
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
        ("terrain" if effective["method"] == "terrain" else "mesher"): mesher,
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
    if reference is not None:
        truth, truth_report = ingest.read_cloud(reference)
        ingest.require_points(truth, reference, truth_report)
        report["reference"] = {"file": os.fspath(reference), **height_error(mesh, truth)}
    report["timings_ms"]["total"] = round((time.perf_counter() - started) * 1e3, 3)
    return report


_PLY_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
              "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4",
              "uint32": "u4", "float": "f4", "float32": "f4", "double": "f8", "float64": "f8"}


def read_mesh(path: str | os.PathLike[str]) -> dict[str, Any]:
    """A triangle mesh written by :func:`mesh_file` (or any binary little-endian PLY of
    triangles): ``vertices`` (N, 3) float32 relative to ``origin`` (float64, from the
    ``obj_info verdant_origin`` line; zero without one), ``triangles`` (M, 3) uint32, ``colors``
    (N, 3) uint8 or None, ``confidence`` (N,) float32 or None.

    Raises ``FormatError`` (a ``ValueError``) naming the file and what is wrong.
    """
    import numpy as np

    from .errors import FormatError

    name = os.fspath(path)
    try:
        data = open(name, "rb").read()
    except OSError as error:
        raise FormatError(f"{name}: cannot read the mesh ({error.strerror})") from error
    end = data.find(b"end_header\n")
    if not data.startswith(b"ply\n") or end < 0:
        raise FormatError(f"{name}: not a PLY file (no 'ply' ... 'end_header' header)")
    header = data[:end].decode("latin-1").splitlines()
    body = memoryview(data)[end + len(b"end_header\n"):]
    origin = [0.0, 0.0, 0.0]
    elements: list[tuple[str, int, list[tuple[str, ...]]]] = []
    for line in header[1:]:
        words = line.split()
        if not words or words[0] == "comment":
            continue
        if words[0] == "format":
            if words[1:2] != ["binary_little_endian"]:
                raise FormatError(f"{name}: mesh reading needs binary_little_endian PLY, "
                                  f"not {' '.join(words[1:2])}")
        elif words[0] == "obj_info" and words[1:2] == ["verdant_origin"]:
            try:
                origin = [float(v) for v in words[2:5]]
            except ValueError as error:
                raise FormatError(f"{name}: bad verdant_origin line") from error
        elif words[0] == "element":
            elements.append((words[1], int(words[2]), []))
        elif words[0] == "property" and elements:
            elements[-1][2].append(tuple(words[1:]))
    vertices = triangles = colors = confidence = None
    offset = 0
    for element, count, properties in elements:
        if element == "face":
            if len(properties) != 1 or properties[0][0] != "list":
                raise FormatError(f"{name}: faces must be one list property")
            _, count_type, index_type, _ = properties[0]
            row = np.dtype([("n", _PLY_TYPES[count_type]), ("v", _PLY_TYPES[index_type], 3)])
            size = row.itemsize * count
            if offset + size > len(body):
                raise FormatError(f"{name}: the file ends inside the faces")
            faces = np.frombuffer(body, row, count, offset) if count else np.zeros(0, row)
            if count and not np.all(faces["n"] == 3):
                raise FormatError(f"{name}: only triangle meshes are read (a face has "
                                  f"{int(faces['n'][faces['n'] != 3][0])} vertices)")
            triangles = faces["v"].astype(np.uint32)
        else:
            if any(p[0] == "list" for p in properties):
                raise FormatError(f"{name}: element {element} has a list property")
            try:
                row = np.dtype([(p[1], _PLY_TYPES[p[0]]) for p in properties])
            except KeyError as error:
                raise FormatError(f"{name}: unknown PLY type {error}") from error
            size = row.itemsize * count
            if offset + size > len(body):
                raise FormatError(f"{name}: the file ends inside element {element}")
            table = np.frombuffer(body, row, count, offset)
            if element == "vertex":
                vertices = np.column_stack([table[k] for k in ("x", "y", "z")]).astype(np.float32)
                if all(k in row.names for k in ("red", "green", "blue")):
                    colors = np.column_stack([table[k] for k in ("red", "green", "blue")]).astype(np.uint8)
                if "confidence" in row.names:
                    confidence = table["confidence"].astype(np.float32)
        offset += size
        if offset > len(body):
            raise FormatError(f"{name}: the file ends inside element {element}")
    if vertices is None or triangles is None:
        raise FormatError(f"{name}: a mesh needs vertex and face elements")
    if len(triangles) and int(triangles.max()) >= len(vertices):
        raise FormatError(f"{name}: a face names vertex {int(triangles.max())} of {len(vertices)}")
    return {"origin": origin, "vertices": vertices, "triangles": triangles, "colors": colors,
            "confidence": confidence}
