# SPDX-License-Identifier: GPL-3.0-or-later
"""Registration: align scans with the native pipeline (NDT coarse, Trimmed ICP fine, or the
paper's comparisons) and report how far to trust the result.

The work is native (``verdant._native.register_clouds``); this module turns a flat options dict
(the CLI's flags, a scene file's ``[register]`` section) into the native option structs, reads
clouds into metres, and writes reports with the keys DESIGN.md fixes.
"""

from __future__ import annotations

import concurrent.futures
import math
import os
import threading
import time
from typing import Any, Callable, Collection, Iterator, Sequence

from . import ingest
from .errors import Cancelled, UsageError, VerdantError
from .native import _native
from .options import with_defaults

PointCloud = _native.PointCloud
Progress = Callable[[float], Any]

METHODS: tuple[str, ...] = tuple(_native.REGISTRATION_METHODS)
ICP_METRICS = ("point-to-plane", "point-to-point")


class NotConvergedError(VerdantError, RuntimeError):
    """A registration ran but did not meet its tolerances; ``report`` holds what it found."""

    def __init__(self, message: str, report: dict[str, Any]):
        super().__init__(message)
        self.report = report


def default_options() -> dict[str, Any]:
    """Registration options with their defaults, taken from the native structs (one source)."""
    o = _native.RegistrationOptions()
    return {
        "method": o.method,
        "voxel_size_m": o.voxel_size_m,  # 0: three times the target's point spacing
        "fine_voxel_size_m": o.fine_voxel_size_m,  # 0: half the coarse voxel
        "fine_on_full_source": o.fine_on_full_source,
        "fine_max_points": o.fine_max_points,  # 0: every point of the fine voxel grid
        "icp_metric": o.icp.metric.name.replace("_", "-"),
        "overlap": o.icp.overlap,
        "auto_overlap": o.icp.auto_overlap,
        "max_correspondence_m": o.icp.max_correspondence_m,
        "max_iterations": o.icp.convergence.max_iterations,
        "ndt_resolutions_m": list(o.ndt.resolutions_m),
        "ndt_max_iterations": o.ndt.convergence.max_iterations,
        "inlier_distance_m": o.inlier_distance_m,
        "min_fitness": o.min_fitness,
        "sacia_iterations": o.sacia.iterations,
        "seed": o.sacia.seed,
        "initial": None,  # a 4x4 absolute T_target_source guess, or None for the identity
        "global_search": o.global_search,  # ignore the guess and search every orientation
        # The fine stage stops when a step moves less than this many voxels (0: absolute
        # tolerances of the native IcpOptions).
        "tolerance_voxels": o.tolerance_voxels,
        # The same for NDT when ICP follows (0: NDT's own, far tighter, tolerances).
        "coarse_tolerance_voxels": o.coarse_tolerance_voxels,
    }


def _number(options: dict[str, Any], key: str, low: float, high: float = math.inf,
            low_open: bool = False) -> float:
    value = options[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise UsageError(f"{key} must be a number, got {value!r}")
    if value < low or value > high or (low_open and value == low):
        bound = f"{'above' if low_open else 'at least'} {low}" + (
            f" and at most {high}" if math.isfinite(high) else "")
        raise UsageError(f"{key} must be {bound}, got {value}")
    return float(value)


def _integer(options: dict[str, Any], key: str, low: int) -> int:
    value = options[key]
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise UsageError(f"{key} must be an integer of at least {low}, got {value!r}")
    return value


def matrix(value: Any, what: str = "initial") -> list[list[float]]:
    """A 4x4 matrix from nested lists or 16 numbers (row-major); UsageError otherwise."""
    flat: list[Any]
    if isinstance(value, (list, tuple)) and len(value) == 4 and all(
            isinstance(row, (list, tuple)) for row in value):
        flat = [v for row in value for v in row]
    elif isinstance(value, (list, tuple)):
        flat = list(value)
    else:
        try:
            flat = [v for row in value.tolist() for v in row]  # numpy arrays
        except AttributeError as error:
            raise UsageError(f"{what} must be a 4x4 matrix (16 numbers, row-major)") from error
    if len(flat) != 16 or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            for v in flat):
        raise UsageError(f"{what} must be a 4x4 matrix of 16 finite numbers (row-major)")
    return [[float(v) for v in flat[r * 4:(r + 1) * 4]] for r in range(4)]


def check_options(options: dict[str, Any] | None) -> dict[str, Any]:
    """The effective options: defaults updated by ``options``, every value checked."""
    effective = with_defaults(default_options(), options, "registration")
    if effective["method"] not in METHODS:
        raise UsageError(f"method '{effective['method']}' is not one of {', '.join(METHODS)}")
    if effective["icp_metric"] not in ICP_METRICS:
        raise UsageError(f"icp_metric '{effective['icp_metric']}' is not one of "
                         f"{', '.join(ICP_METRICS)}")
    _number(effective, "voxel_size_m", 0.0)
    _number(effective, "fine_voxel_size_m", 0.0)
    _number(effective, "overlap", 0.0, 1.0, low_open=True)
    _number(effective, "max_correspondence_m", 0.0)
    _number(effective, "inlier_distance_m", 0.0)
    _number(effective, "min_fitness", 0.0, 1.0)
    _number(effective, "tolerance_voxels", 0.0, 1.0)
    _number(effective, "coarse_tolerance_voxels", 0.0, 10.0)
    _integer(effective, "fine_max_points", 0)
    _integer(effective, "max_iterations", 1)
    _integer(effective, "ndt_max_iterations", 1)
    _integer(effective, "sacia_iterations", 1)
    _integer(effective, "seed", 0)
    for key in ("fine_on_full_source", "auto_overlap", "global_search"):
        if not isinstance(effective[key], bool):
            raise UsageError(f"{key} must be true or false, got {effective[key]!r}")
    levels = effective["ndt_resolutions_m"]
    if not isinstance(levels, (list, tuple)) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0
            for v in levels):
        raise UsageError("ndt_resolutions_m must be a list of positive lengths (coarse to fine), "
                         "or empty for the automatic levels")
    effective["ndt_resolutions_m"] = [float(v) for v in levels]
    if effective["initial"] is not None:
        effective["initial"] = matrix(effective["initial"])
    return effective


def native_options(effective: dict[str, Any]) -> Any:
    o = _native.RegistrationOptions()
    o.method = effective["method"]
    o.voxel_size_m = effective["voxel_size_m"]
    o.fine_voxel_size_m = effective["fine_voxel_size_m"]
    o.fine_on_full_source = effective["fine_on_full_source"]
    o.fine_max_points = effective["fine_max_points"]
    o.inlier_distance_m = effective["inlier_distance_m"]
    o.min_fitness = effective["min_fitness"]
    icp = o.icp
    icp.metric = getattr(_native.IcpMetric, effective["icp_metric"].replace("-", "_"))
    icp.overlap = effective["overlap"]
    icp.auto_overlap = effective["auto_overlap"]
    icp.max_correspondence_m = effective["max_correspondence_m"]
    convergence = icp.convergence
    convergence.max_iterations = effective["max_iterations"]
    icp.convergence = convergence
    o.icp = icp
    ndt = o.ndt
    ndt.resolutions_m = effective["ndt_resolutions_m"]
    ndt_convergence = ndt.convergence
    ndt_convergence.max_iterations = effective["ndt_max_iterations"]
    ndt.convergence = ndt_convergence
    o.ndt = ndt
    sacia = o.sacia
    sacia.iterations = effective["sacia_iterations"]
    sacia.seed = effective["seed"]
    o.sacia = sacia
    o.global_search = effective["global_search"]
    o.tolerance_voxels = effective["tolerance_voxels"]
    o.coarse_tolerance_voxels = effective["coarse_tolerance_voxels"]
    if effective["initial"] is not None:
        import numpy as np

        o.initial = np.array(effective["initial"], dtype=float)
    return o


def result_report(result: dict[str, Any]) -> dict[str, Any]:
    """The native result as JSON-ready values, with the keys of DESIGN.md."""
    T = result["T_target_source"]
    return {
        "T_target_source": [[float(v) for v in row] for row in T.tolist()],
        "converged": bool(result["converged"]),
        "stop_reason": result["stop_reason"],
        "no_overlap": bool(result["no_overlap"]),
        "fitness": float(result["fitness"]),
        "inlier_rmse_m": float(result["inlier_rmse_m"]),
        "rmse_xyz_m": [float(v) for v in result["rmse_xyz_m"]],
        "inlier_distance_m": float(result["inlier_distance_m"]),
        "mean_squared_distance_m2": float(result["mean_squared_distance_m2"]),
        "alignment_score": float(result["alignment_score"]),
        # The fine stage's trimmed share (k of Eq. 2, given or estimated); None without one.
        "overlap": round(float(result["overlap"]), 6) if result["overlap"] > 0 else None,
        "iterations": int(result["iterations"]),
        "degenerate": bool(result["degenerate"]),
        "weak_directions": list(result["weak_directions"]),
        "condition_number": float(result["condition_number"]),
        "stages": list(result["stages"]),
        "timings_ms": {k: round(float(v), 3) for k, v in result["timings_ms"].items()},
        # For pose graphs; not part of the JSON report.
        "_information": result["information"],
        "_pivot": result["information_pivot"],
    }


def register(source: PointCloud, target: Any, options: dict[str, Any] | None = None,
             progress: Progress | None = None) -> dict[str, Any]:
    """Register ``source`` onto ``target`` (clouds in metres; the target may be a
    :func:`prepare_target` made for these options). Returns the report; check ``converged``
    before using ``T_target_source``."""
    effective = check_options(options)
    return _report(_native.register_clouds(source, target, native_options(effective), progress),
                   effective)


def _report(result: Any, effective: dict[str, Any]) -> dict[str, Any]:
    """The report of a native result registered with the checked options ``effective``."""
    return dict(result_report(result), method=effective["method"], options=effective)


def prepare_target(cloud: PointCloud, options: dict[str, Any] | None = None) -> Any:
    """``cloud`` reduced and indexed once for several :func:`register` calls onto it with these
    options (their voxel sizes): the normals the first registration estimates serve the rest."""
    return _native.RegistrationTarget(cloud, native_options(check_options(options)))


def load(path: str | os.PathLike[str], units: str = "auto") -> tuple[PointCloud, dict[str, Any]]:
    """Read a cloud for registration, in metres where its units are known."""
    cloud, read_report = ingest.read_cloud(path)
    ingest.require_points(cloud, path, read_report)
    placed = ingest.place_in_metres(cloud, read_report, units)
    return cloud, {"path": os.fspath(path), "points": len(cloud), "units": placed["units"],
                   "warnings": read_report.get("warnings", []) + placed["warnings"]}


def _unit_warnings(inputs: Sequence[dict[str, Any]]) -> list[str]:
    known = {i["units"] for i in inputs if i["units"] != "unknown"}
    unknown = [i["path"] for i in inputs if i["units"] == "unknown"]
    if unknown and known:
        return [f"{', '.join(unknown)}: units unknown, taken to be those of the other clouds "
                f"({', '.join(sorted(known))}); give --units if they differ"]
    return []


def register_files(source_path: str | os.PathLike[str], target_path: str | os.PathLike[str],
                   options: dict[str, Any] | None = None, *, out: str | None = None,
                   merged: str | None = None, units: str = "auto",
                   progress: Progress | None = None) -> dict[str, Any]:
    """``bin/verdant register SOURCE TARGET``: read both, register, write the aligned source
    (``out``) and the union (``merged``) when the registration converged.

    Raises :class:`NotConvergedError` (with the report) when it did not: a transform that did
    not meet its tolerances is never written as a result.
    """
    effective = check_options(options)
    started = time.perf_counter()
    source, source_info = load(source_path, units)
    target, target_info = load(target_path, units)
    if source_info["units"] == "degree" or target_info["units"] == "degree":
        raise UsageError("a cloud is in geographic degrees; reproject it to metres first "
                         "(bin/verdant ingest --crs EPSG:<projected CRS>)")
    read_ms = (time.perf_counter() - started) * 1e3
    report = {k: v for k, v in register(source, target, effective, progress).items()
              if not k.startswith("_")}
    report["timings_ms"]["read"] = round(read_ms, 3)
    report["source"] = source_info
    report["target"] = target_info
    report["warnings"] = (source_info["warnings"] + target_info["warnings"]
                          + _unit_warnings([source_info, target_info]))
    report["warnings"] += pair_warnings(report, effective)
    if not report["converged"]:
        raise NotConvergedError(f"registration did not converge: {report['stop_reason']}", report)
    import numpy as np

    T = np.array(report["T_target_source"])
    if out or merged:
        _native.transform_cloud(source, T)
    written = {}
    if out:
        _native.write_ply(source, os.fspath(out), _ply_options(f"{os.fspath(source_path)} "
                                                             f"registered onto {os.fspath(target_path)}"))
        written["aligned"] = os.fspath(out)
    if merged:
        union, dropped = _native.merge_clouds([target, source])
        _native.write_ply(union, os.fspath(merged), _ply_options("merged by verdant register"))
        written["merged"] = os.fspath(merged)
        if dropped:
            report["warnings"].append(f"the merged cloud lacks {', '.join(dropped)}: not every "
                                      "input had them")
    report["outputs"] = written
    return report


def pair_warnings(report: dict[str, Any], effective: dict[str, Any]) -> list[str]:
    """What a pair's report (from :func:`register` with the options :func:`check_options` made)
    asks its user to check: a direction the data leave free, and a fixed trimmed share well above
    the share of the source that overlaps, so that pairs beyond the overlap were kept and can pull
    the pose off (a sequence registers such a pair again with the overlap estimated)."""
    warnings = []
    if report["degenerate"]:
        warnings.append("the alignment is ill-conditioned: the data leave "
                        + ", ".join(report["weak_directions"])
                        + " free (flat or featureless overlap)")
    k = report.get("overlap")
    if (effective["method"] == "ndt-trimmed-icp" and not effective["auto_overlap"]
            and k is not None and report["fitness"] < k - 0.05):
        warnings.append(
            f"only {report['fitness']:.0%} of the source lies within "
            f"{report['inlier_distance_m']:.3g} m of the target, yet the fine stage kept the "
            f"nearest {k:.0%} of its pairs: pairs beyond the overlap were among them and can pull "
            f"the pose off; register again with the overlap estimated (--auto-overlap, or "
            f"Estimate Overlap in Blender), or with it set to {report['fitness']:.2f}, and compare")
    return warnings


def _ply_options(comment: str) -> Any:
    options = _native.PlyWriteOptions()
    options.comment = comment
    return options


# --- Sequences -----------------------------------------------------------------------------

def default_sequence_options() -> dict[str, Any]:
    return {
        # Below this fitness the fixed overlap ratio is wrong for the pair: register again from
        # the same guess with the overlap estimated (FICP).
        "estimate_overlap_below": 0.9,
        # A sequential result is kept without a global search when it overlaps this much...
        "accept_fitness": 0.7,
        # ...and its inliers lie this close to the target's surface: its alignment_score over
        # its fitness, the mean of max(0, 1 - (r / voxel)^2) over the inliers' point-to-plane
        # residuals r (1 on the surface, 0.5 about 0.7 voxel off). The bunny's 090 scan onto
        # 045 at 2.5 mm voxels converged 5 degrees off at fitness 0.704 and closeness 0.40,
        # where the right poses of the bunny, TUM fr1_rpy and the demo's walk lie at 0.71-0.98.
        "accept_closeness": 0.5,
        # Loop closures: pairs two or more frames apart that overlap this much at the poses found
        # so far are registered from those poses, and kept when they converge with this much
        # overlap and agree with the poses.
        "loop_min_fitness": 0.7,
        "loop_max_rotation_deg": 3.0,
        # A loop starts at the poses so far, so it moves them by the chain's drift over its span;
        # one that moves them further has slid along a weakly constrained direction instead.
        # This many voxels for a loop two frames long, growing with the square root of its length
        # (each consecutive pair adds an independent error, so the drift grows as a random walk's):
        # see loop_translation_limit. The demo's 40-frame walk, whose span-2 loops slide 1-7
        # voxels along the lawn at fitness above 0.95 even from the true poses, kept those within
        # the 2 voxels once allowed to every loop: its graph at 5, 7, 8, 9, 10 and 12 cm voxels
        # 0.66, 1.28, 0.71, 2.30, 1.69 and 2.85 cm against its chain's 0.59, 1.04, 0.71, 1.13,
        # 1.11 and 1.22; at 0.75 0.45, 0.92, 0.50, 0.98, 0.90 and 1.21. TUM fr1_rpy's corrections
        # reach 0.66 voxel (every loop kept, as before) and the bunny's span-5 loop 0.47 of its
        # 1.19.
        "loop_max_translation_voxels": 0.75,
        # At most this many a frame, one a run of the earlier frames it overlaps (loop_partners).
        "loops_per_frame": 3,
        # A frame's shortest loop (onto the frame two back, in the run it goes on from) spans the
        # frame's link and the one before; it is registered only when none of the previous
        # short_loops_every - 1 frames registered theirs, or when the frame's own link is weak
        # (below accept_fitness or accept_closeness). At 2 every link is spanned once, the last
        # one left to the pose graph's chain when it is strong; at 1 every frame has its own and
        # each link is spanned twice, which TUM fr1_rpy's ATE did not reward (0.522 cm against
        # 0.472 at 2, at 24.7 against 22.9 ms a frame) nor the demo's 40-frame walk's (at 5-12
        # cm voxels 0.16 / 0.67 / 0.84 / 1.00 / 1.23 / 2.86 cm against 0.15 / 0.70 / 0.88 / 1.01
        # / 1.24 / 2.97, its chain alone 0.18 / 0.71 / 1.05 / 1.12 / 1.41 / 2.94).
        "short_loops_every": 2,
        # Of a frame's nearby earlier frames (their clouds' centres closer than half their sizes'
        # sum) the overlap is measured for at most this many, the nearest and the frame two back
        # (0: every one); the others are left out of the runs loop_partners forms, neither
        # overlapping nor gaps. Measuring every one grew with the square of the frames: a
        # 200-frame walk of the demo's path, each frame near nearly every other, measured 19,594
        # pairs (about 10 s of work, its chain 3.5 s).
        "overlaps_per_frame": 12,
        "loop_max_iterations": 25,
        "merged_voxel_size_m": 0.0,  # 0: the merged cloud keeps every point
        # A dense cloud's fine grid is made from every grid_thinning-th point when the thinned
        # grid still averages grid_min_points_per_cell points a cell (1: every point, always). A
        # Kinect frame puts 7-13 points in each 1 cm cell: from every fourth the cells'
        # centroids barely move and the gridding takes a quarter (TUM fr1_rpy 28.3-29.0 ->
        # 24.2-24.5 ms a frame, ATE 0.581 -> 0.522 cm, both with the retry below). The demo's
        # 40-frame walk, whose lawn leaves coarse voxels near failure, at 5 / 7 / 8 / 9 / 10 / 12
        # cm voxels 0.45 / 0.92 / 0.50 / 0.98 / 0.90 / 1.21 -> 0.16 / 0.67 / 0.84 / 1.00 / 1.23 /
        # 2.86 cm (at 12 cm frame 1, registered from the identity, lands 16 cm off at fitness
        # 1.0). From every second point TUM took 26.2-26.6 ms at 0.544 cm and the walk did better
        # at 8 and 12 cm, but the tests' 16-frame walk at 12 cm had its frame 1 22 cm off so. A
        # sparse cloud (a bunny scan at 2 mm) keeps every point.
        "grid_thinning": 4,
        "grid_min_points_per_cell": 2.0,
        # A sequential pair that lands this many voxels from its constant-velocity guess is
        # registered again by ICP alone from the guess, and the better-scoring pose is kept (0:
        # never). From the third frame on: the second has only the identity to start from. At 2
        # the demo's 40-frame walk at 5 cm voxels, thinned to 7,000 fine points a pair, had its
        # frame 10 land 2.0 voxels from the truth at fitness 0.999 and score 0.965 (0.973 there),
        # unlooked at (ATE 4.43 cm; 0.27 at 1.5). TUM fr1_rpy, the bunny's sequence, the walk at
        # 5-12 cm and a 200-frame walk print the same errors at 1.5 as at 2, in the same time; at
        # 1 TUM looks three times, 21.5 -> 23.4 ms a frame.
        "retry_beyond_voxels": 1.5,
    }


# Points of prepared sequence targets kept at once: about 45 bytes each (the points twice, by
# point and by axis, and their normals) and 70 more for each whose normal was estimated (its
# neighbour list), so at most about a gigabyte.
_TARGET_CACHE_POINTS = 10_000_000


def _np():
    import numpy as np

    return np


def _fine_grid(cloud: PointCloud, grid: Any, thinning: int, min_points_per_cell: float) -> Any:
    """The voxel grid of a sequence's cloud, made from every ``thinning``-th point when that
    grid still averages ``min_points_per_cell`` of them a cell (see default_sequence_options),
    else from every point. A cloud of fewer than a thousand points a step is gridded whole: too
    small for the thinning to save anything. One too sparse for it pays for the trial, a quarter
    of its gridding (the bunny sequence's 1.85 s unchanged within the run-to-run spread)."""
    if thinning > 1 and len(cloud) >= thinning * 1000:
        np = _np()
        every = np.ascontiguousarray(np.asarray(cloud.points)[::thinning])
        # A cloud's own normals go with its points (the target uses them); colours do not matter
        # to registration, and the merged cloud is made from the full clouds.
        normals = (np.ascontiguousarray(np.asarray(cloud.normals)[::thinning])
                   if cloud.has_normals else None)
        thinned = _native.PointCloud(every, normals=normals, origin=cloud.origin)
        made = _native.voxel_grid(thinned, grid)[0]
        if len(every) >= min_points_per_cell * len(made):
            return made
    return _native.voxel_grid(cloud, grid)[0]


def _angle_deg(T: Any) -> float:
    np = _np()
    return float(np.degrees(np.arccos(np.clip((np.trace(T[:3, :3]) - 1.0) / 2.0, -1.0, 1.0))))


def register_sequence(clouds: Sequence[PointCloud], names: Sequence[str],
                      options: dict[str, Any] | None = None,
                      sequence_options: dict[str, Any] | None = None,
                      log: Callable[[str], Any] | None = None) -> dict[str, Any]:
    """Register N clouds into the first one's frame with no initial guesses.

    Each cloud is registered onto the one before it, from a constant-velocity guess; when that
    leaves little overlap a global search over every orientation runs instead. Pairs further
    apart that overlap by ``loop_min_fitness`` at the poses found so far are registered too
    (loop closures, one a run of overlapping frames: :func:`loop_partners`), and a pose graph
    over all kept pairs, weighted by their information matrices, gives the final poses. Returns
    ``poses`` (one 4x4 ``T_world_frame`` per cloud), ``pairs`` (every registration tried, kept
    or not; a loop's with its ``predicted_overlap``), ``loops`` (how many pairs were near,
    measured, overlapping, registered and kept) and ``pose_graph``.
    Raises :class:`NotConvergedError` when a cloud cannot be joined to the ones before it.
    """
    np = _np()
    say = log or (lambda _message: None)
    if len(clouds) < 2:
        raise UsageError("a sequence needs at least two clouds")
    if len(names) != len(clouds):
        raise UsageError("one name per cloud")
    effective = check_options(options)
    seq = with_defaults(default_sequence_options(), sequence_options, "sequence")
    _integer(seq, "loops_per_frame", 0)
    _integer(seq, "short_loops_every", 1)
    _integer(seq, "overlaps_per_frame", 0)
    _integer(seq, "loop_max_iterations", 1)
    _integer(seq, "grid_thinning", 1)
    for key in ("estimate_overlap_below", "accept_fitness", "accept_closeness", "loop_min_fitness"):
        _number(seq, key, 0.0, 1.0)
    for key in ("loop_max_rotation_deg", "loop_max_translation_voxels", "merged_voxel_size_m",
                "grid_min_points_per_cell", "retry_beyond_voxels"):
        _number(seq, key, 0.0)
    started = time.perf_counter()
    # One voxel size for every pair (from the first cloud unless given), and every cloud reduced
    # once to the fine stage's grid: each cloud is a source once and a target several times.
    voxel = effective["voxel_size_m"] or 3.0 * _native.point_spacing(clouds[0])
    fine = effective["fine_voxel_size_m"] or 0.5 * voxel
    grid = _native.VoxelGridOptions()
    grid.voxel_size_m = fine
    full_clouds = clouds
    n = len(full_clouds)
    # Each grid is made when first wanted (by the chain, or ahead of it by the loops' worker
    # below while it has nothing chained to look at), with its centroid and size.
    grids: list[Any] = [None] * n
    centroids: list[Any] = [None] * n
    sizes = [0.0] * n
    grid_gates = [threading.Lock() for _ in range(n)]

    def cloud_of(k: int) -> Any:
        if grids[k] is None:
            with grid_gates[k]:
                if grids[k] is None:
                    try:
                        made = _fine_grid(full_clouds[k], grid, seq["grid_thinning"],
                                          seq["grid_min_points_per_cell"])
                    except ValueError as error:
                        raise type(error)(f"{names[k]}: {error}") from None
                    centroids[k], sizes[k] = _centroid(made), _diagonal(made)
                    grids[k] = made
        return grids[k]

    # Neighbours overlap by about the fixed ratio; pairs further apart by anything, so the
    # loop closures and global searches estimate it (FICP).
    base = dict(effective, initial=None, global_search=False, voxel_size_m=voxel,
                fine_voxel_size_m=fine)
    poses = [np.eye(4)]
    pairs: list[dict[str, Any]] = []
    edges = []

    # Each frame is the target of its successor and of loop closures: its index and normals are
    # made once and kept for the loops (on TUM fr1_rpy a fifth of the loops' time went to
    # estimating again the normals of targets made afresh), the least recently used dropped
    # beyond a budget of points so that a long sequence does not hold them all.
    prepared: dict[int, Any] = {}
    prepared_lock = threading.Lock()  # guards `prepared` and `making`, never held while making
    making: dict[int, threading.Lock] = {}  # one gate a frame, so a target is made once

    def target_of(k: int) -> Any:
        # The chain and the loop closures' worker both ask; one asking for a target the other
        # is making waits for it, and neither waits while the other makes a different one.
        with prepared_lock:
            if k in prepared:
                prepared[k] = prepared.pop(k)  # now the most recently used
                return prepared[k]
            gate = making.setdefault(k, threading.Lock())
        with gate:
            with prepared_lock:
                if k in prepared:
                    return prepared[k]
            o = native_options(base)
            # The frames are on the fine grid already (above); gridding them again on a lattice
            # shifted by their own bounds merged neighbours and thinned every target (TUM
            # consecutive pairs: ATE 0.81 -> 0.72 cm without it).
            o.reduce_target = False
            made = _native.RegistrationTarget(cloud_of(k), o)
            with prepared_lock:
                while prepared and (sum(len(t) for t in prepared.values()) + len(made)
                                    > _TARGET_CACHE_POINTS):
                    del prepared[next(iter(prepared))]
                prepared[k] = made
                del making[k]
            return made

    def attempt(source: int, target: int, guess: Any, global_search: bool, kind: str,
                **override: Any) -> dict[str, Any]:
        opts = dict(base, initial=guess.tolist(), global_search=global_search,
                    auto_overlap=base["auto_overlap"] or kind != "sequential", **override)
        return record(register(cloud_of(source), target_of(target), opts), source, target, kind,
                      global_search)

    def record(report: dict[str, Any], source: int, target: int, kind: str,
               global_search: bool) -> dict[str, Any]:
        report.update({"source": source, "target": target, "kind": kind,
                       "global_search": global_search})
        pairs.append(report)
        return report

    def loop_options(guess: Any) -> dict[str, Any]:
        # A loop starts at the poses found so far: one that needs many steps is drifting toward
        # a wrong match, and would be rejected anyway.
        return dict(base, initial=guess.tolist(), global_search=False, auto_overlap=True,
                    max_iterations=min(base["max_iterations"], seq["loop_max_iterations"]))

    def register_loops(batch: list[tuple[int, int]]) -> None:
        # (target, source) pairs, registered as loop closures on every core at once (or on this
        # thread alone, in the worker below); recorded afterwards, in the pairs' order.
        options = [loop_options(predicted[pair]) for pair in batch]
        results = _native.register_batch([cloud_of(i) for _, i in batch],
                                         [target_of(j) for j, _ in batch],
                                         [native_options(o) for o in options])
        loop_results.update(zip(batch, zip(results, options)))

    def within_budget(pending: list[tuple[int, int]]) -> Iterator[list[tuple[int, int]]]:
        # (target, source) pairs in target order, in runs whose targets are held at once within
        # the budget of prepared points.
        chunk: list[tuple[int, int]] = []
        held: set[int] = set()
        for j, i in pending:
            if chunk and j not in held and (sum(len(cloud_of(k)) for k in held) + len(cloud_of(j))
                                            > _TARGET_CACHE_POINTS):
                yield chunk
                chunk, held = [], set()
            held.add(j)
            chunk.append((j, i))
        if chunk:
            yield chunk

    def keep_edge(report: dict[str, Any]) -> None:
        report["kept"] = True
        edges.append(_native.PoseGraphEdge(report["target"], report["source"],
                                           np.array(report["T_target_source"]),
                                           np.array(report["_information"]),
                                           np.array(report["_pivot"])))

    # Loop closures: pairs two or more frames apart that overlap at the poses found so far. The
    # overlap is measured there first (1,000 nearest-neighbour searches against a registration's
    # tens of thousands), and only pairs that would pass loop_min_fitness are registered: a pair
    # that overlaps less seldom converges to a pose that agrees, and when it does its edge pulls
    # the graph off (measured with every nearby pair registered and kept from 0.3, 0.5, 0.6 and
    # 0.7 overlap: TUM fr1_rpy ATE 0.72, 0.73, 0.68 and 0.65 cm; the bunny's worst pose 0.42,
    # 0.42, 0.39 and 0.39 deg). A frame's loops depend on nothing but its pose and those before
    # it, so they can be looked for as soon as it is chained.
    inlier = base["inlier_distance_m"] or 3.0 * voxel
    predicted: dict[tuple[int, int], Any] = {}
    overlaps: dict[tuple[int, int], float] = {}
    nearby: list[tuple[int, int]] = []  # the pairs whose overlap was measured
    nearby_count = [0] * n  # a frame's nearby earlier frames, measured or not
    unmeasured: dict[int, set[int]] = {}  # frame -> nearby earlier frames left unmeasured
    candidates: list[tuple[int, int]] = []
    loop_results: dict[tuple[int, int], Any] = {}
    wanted = seq["loops_per_frame"] > 0

    centres: dict[int, Any] = {}  # a chained frame's cloud centre in the first frame

    def centre(k: int) -> Any:
        if k not in centres:
            cloud_of(k)  # for its centroid
            centres[k] = poses[k][:3, :3] @ centroids[k] + poses[k][:3, 3]
        return centres[k]

    def nearby_of(i: int) -> list[tuple[int, int]]:
        # The pairs to measure: the nearby frames nearest first, the frame two back always. The
        # distances to every earlier frame at once: a long sequence asks for thousands a frame.
        here = centre(i)
        distances = np.linalg.norm(np.array([centre(j) for j in range(i - 1)]).reshape(-1, 3)
                                   - here, axis=1)
        reach = 0.5 * (sizes[i] + np.asarray(sizes[:i - 1], dtype=float))
        near = sorted((float(distances[j]), j) for j in np.flatnonzero(distances < reach).tolist())
        nearby_count[i] = len(near)
        cap = seq["overlaps_per_frame"] or len(near)
        every = {j for _, j in near}
        measured = {j for _, j in near[:cap]} | ({i - 2} & every)
        unmeasured[i] = every - measured
        pairs = [(j, i) for j in sorted(measured)]
        for pair in pairs:
            predicted[pair] = np.linalg.inv(poses[pair[0]]) @ poses[i]
        return pairs

    links: dict[int, dict[str, Any]] = {}  # frame -> its kept sequential pair
    short: dict[int, bool] = {}  # frame -> it registered its loop onto the frame two back

    def choose_loops(i: int) -> list[tuple[int, int]]:
        # Called once a frame, in frame order (by the worker, then for the frames it left),
        # and deciding on the choices before it, never on a result: the same loops whoever
        # looks for them, whenever.
        found = {j: overlaps[(j, i)] for j in range(i - 1) if (j, i) in overlaps}
        picks = loop_partners(i, found, seq["loop_min_fitness"], seq["loops_per_frame"],
                              unmeasured.get(i, set()))
        if i - 2 in picks:
            link = links[i]
            weak = (link["fitness"] < seq["accept_fitness"]
                    or _closeness(link) < seq["accept_closeness"])
            spanned = any(short.get(i - m, False) for m in range(1, seq["short_loops_every"]))
            if spanned and not weak:
                picks.remove(i - 2)
        short[i] = i - 2 in picks
        return [(j, i) for j in picks]

    # While the chain runs, a worker looks for the chained frames' loops on a core of its own,
    # and while it works the chain's parallel work keeps to the chain's thread (both cores
    # otherwise): a consecutive pair on both cores was only 1.58x faster than on one, and the
    # loops had waited for the whole chain (TUM fr1_rpy with loops 35.8-36.3 -> 34.6-35.0 ms a
    # frame, the demo's 40-frame walk 1.77 -> 1.64 s; running every chain pair on one core gained
    # nothing). What the worker has not reached when the chain ends runs on both cores. Each
    # result is the same to the bit on one core or two, a target serves one registration at a
    # time (the native side holds it) and the loops are recorded in their order afterwards, so
    # nothing depends on how the work was shared.
    share = wanted and (os.cpu_count() or 1) >= 2 and n > 3
    queue: list[int] = []  # chained frames whose loops no one has looked for yet
    ready = threading.Condition()
    chain_done = False
    failure: list[BaseException] = []

    def worker() -> None:
        try:
            while True:
                with ready:
                    while not queue and not chain_done and None not in grids:
                        ready.wait()
                    if chain_done:
                        return
                    i = queue.pop(0) if queue else None
                # While it works, the chain's parallel work stays on the chain's thread.
                _native.keep_work_on_this_thread(True)
                if i is None:
                    # Nothing chained to look at yet: grid the next frame the chain will want.
                    ahead = next((k for k, g in enumerate(grids) if g is None), None)
                    if ahead is not None:
                        cloud_of(ahead)
                    _native.keep_work_on_this_thread(False)
                    continue
                # First what the chain's pair after this one will want (the frame it registers
                # now is that pair's source): made here, it is off the chain's path (the target:
                # TUM fr1_rpy 30.0 -> 29.4 ms a frame).
                upcoming = len(poses)
                if upcoming <= n - 2:
                    cloud_of(upcoming + 1)
                    target_of(upcoming)
                near = nearby_of(i)
                for pair in near:
                    overlaps[pair] = _native.overlap_at(cloud_of(i), target_of(pair[0]),
                                                        predicted[pair], inlier, 1000)
                nearby.extend(near)
                chosen = choose_loops(i)
                if chosen:
                    register_loops(chosen)
                candidates.extend(chosen)
                _native.keep_work_on_this_thread(False)
        except BaseException as error:  # re-raised on the calling thread
            failure.append(error)
        finally:
            _native.keep_work_on_this_thread(False)

    def chain() -> None:
        for i in range(1, n):
            if failure:
                return  # the worker's error (a frame it gridded ahead) is raised below
            velocity = np.linalg.inv(poses[i - 2]) @ poses[i - 1] if i >= 2 else np.eye(4)
            guess = velocity  # frame i in frame i-1, moving as the last step did
            # Where the last step's motion leaves less overlap than the fixed ratio assumes, the
            # overlap is estimated (FICP) from the start: the attempt at the fixed ratio would
            # only be followed by that one (TUM fr1_rpy's frame 11, 0.894 of it at its guess and
            # 0.899 registered, then 0.884 and the better score estimated: TUM 22.2-22.5 -> 21.4-
            # 21.6 ms a frame, the bunny's sequence, four of its five pairs so, 1.87 -> 1.59 s, the
            # same poses). The second frame has only the identity, where the overlap measures the
            # guess, not the pair (TUM's frame 1: 0.39 there, 0.97 registered).
            low = (i >= 2 and not base["auto_overlap"] and _native.overlap_at(
                cloud_of(i), target_of(i - 1), guess, inlier, 1000) < seq["estimate_overlap_below"])
            best = attempt(i, i - 1, guess, False,
                           "sequential, estimated overlap" if low else "sequential")
            tried = [best]
            # Less overlap than the fixed ratio assumes: estimate it (FICP) from the same guess,
            # then search every orientation. Poses of one pair compare by their MSAC score.
            for retry in ("sequential, estimated overlap", "sequential, global search"):
                enough = (seq["estimate_overlap_below"] if retry.endswith("estimated overlap")
                          else seq["accept_fitness"])
                if best["converged"] and best["fitness"] >= enough and (
                        _closeness(best) >= seq["accept_closeness"]):
                    continue
                if retry.endswith("estimated overlap") and (base["auto_overlap"] or low):
                    continue
                found = attempt(i, i - 1, guess if "overlap" in retry else np.eye(4),
                                retry.endswith("global search"), retry)
                tried.append(found)
                if (found["converged"], found["alignment_score"]) > (best["converged"], best["alignment_score"]):
                    best = found
            # An attempt that ran out of iterations (FICP's estimate of the overlap can crawl)
            # with the source lying closer to the surface than every converged attempt's goes
            # on where it stopped, by ICP alone: the bunny's 180 scan onto 090 at 1.5 mm voxels
            # was capped 3.7 deg off at score 0.31, and the global search's converged pose, 129
            # deg off at 0.15, had been kept (resumed: 0.58 deg at 0.35).
            capped = max((r for r in tried if not r["converged"]
                          and r["stop_reason"].startswith("iteration cap")),
                         key=lambda r: r["alignment_score"], default=None)
            if capped is not None and (not best["converged"]
                                       or capped["alignment_score"] > best["alignment_score"]):
                found = attempt(i, i - 1, np.array(capped["T_target_source"]), False,
                                "sequential, resumed", method="icp")
                if found["converged"] and (not best["converged"] or found["alignment_score"]
                                           > best["alignment_score"]):
                    best = found
            c = np.append(centroids[i], 1.0)

            def apart(a: Any, b: Any) -> float:
                # How far two poses of frame i put its cloud's centroid.
                return float(np.linalg.norm((np.array(a) - np.array(b)) @ c))

            def off_guess(r: dict[str, Any]) -> float:
                return apart(r["T_target_source"], guess)

            beyond = seq["retry_beyond_voxels"]
            if (beyond > 0 and i >= 2 and not best["degenerate"] and not best["global_search"]
                    and base["method"] != "icp" and off_guess(best) > beyond * voxel):
                # NDT's coarse levels carried the source far from where the last step's motion
                # puts it: ICP alone from that guess too, and the better score is kept. The demo's
                # walk, its frames gridded from every second point at 12 cm voxels, had frame 38
                # land 4.4 voxels from the guess and 52 cm off at score 0.81; from the guess ICP
                # converged 1 cm from it at 0.94. Which basin the guess lies in, a quarter of the
                # points tell, and only where that is another basin (more than a voxel from the
                # first pose) does every point refine the pose there: TUM fr1_rpy's frame 2 lands
                # 2.9 voxels from its guess, and from the guess ICP lands on the same pose, which
                # it had taken 19-21 ms to find with every point and takes 6-7 to confirm so.
                fine = base["fine_max_points"] or len(cloud_of(i))
                look = attempt(i, i - 1, guess, False,
                               "sequential, far from the guess: a look from the guess",
                               method="icp", fine_max_points=max(500, fine // 4))
                if look["converged"] and apart(look["T_target_source"],
                                               best["T_target_source"]) > voxel:
                    found = attempt(i, i - 1, np.array(look["T_target_source"]), False,
                                    "sequential, far from the guess: ICP from the guess",
                                    method="icp")
                    if found["converged"] and found["alignment_score"] > best["alignment_score"]:
                        best = found
            if best["degenerate"] and not best["global_search"] and base["method"] != "icp":
                # The data leave a direction free (a lawn, a wall): along it NDT's coarse levels drift
                # from the guess with nothing to pull them back, and the scores of poses that differ
                # there differ by noise. ICP alone from the guess stays near it; of the converged
                # poses that overlap as well to within a point of fitness, the one whose source
                # centroid lies nearest where the guess puts it is kept (the prior decides where the
                # data cannot; Zhang, Kaess & Singh 2016 keep the prior along such directions too).
                found = attempt(i, i - 1, guess, False, "sequential, degenerate: ICP from the guess",
                                method="icp")
                tried = [r for r in (best, found) if r["converged"]]
                if tried:
                    top = max(r["fitness"] for r in tried)
                    best = min((r for r in tried if r["fitness"] >= top - 0.01), key=off_guess)
            if not best["converged"]:
                raise NotConvergedError(
                    f"{names[i]} could not be registered onto {names[i - 1]}: {best['stop_reason']}; "
                    "the clouds may not overlap (reorder them so that neighbours overlap)",
                    {"poses": [p.tolist() for p in poses], "pairs": _public(pairs)})
            keep_edge(best)
            links[i] = best
            poses.append(poses[i - 1] @ np.array(best["T_target_source"]))
            say(f"  {names[i]} onto {names[i - 1]}: fitness {best['fitness']:.3f}, "
                f"RMSE {best['inlier_rmse_m'] * 1e3:.2f} mm{' (global search)' if best['global_search'] else ''}")
            if share:
                with ready:
                    queue.append(i)
                    ready.notify()

    helper = threading.Thread(target=worker, name="verdant-loops", daemon=True) if share else None
    left = list(range(2, n))  # the frames whose loops are looked for once the chain is done
    if helper is not None:
        helper.start()
    try:
        chain()
    finally:
        if helper is not None:
            with ready:
                chain_done = True
                left = list(queue)
                ready.notify_all()
            helper.join()
    if failure:
        raise failure[0]

    rest = [pair for i in left for pair in nearby_of(i)]
    nearby.extend(rest)
    # Each measure is too small to share out, so a thread a core measures pairs side by side
    # (the native call lets go of the interpreter). With no loops wanted none is measured (33 of
    # the 384 ms of TUM fr1_rpy's consecutive pairs, under cProfile).
    with concurrent.futures.ThreadPoolExecutor(max(1, os.cpu_count() or 1)) as pool:
        for chunk in within_budget(sorted(rest) if wanted else []):
            gate = [(cloud_of(i), target_of(j), predicted[(j, i)]) for j, i in chunk]
            measured = pool.map(lambda g: _native.overlap_at(*g, inlier, 1000), gate)
            overlaps.update(zip(chunk, measured))
    rest_candidates = sorted(pair for i in left for pair in choose_loops(i)) if wanted else []
    # These depend on nothing but the poses so far: they run as batches, a pair on each core
    # (their serial parts left the second core idle a third of the time), each batch's targets
    # within the budget of kept points.
    for batch in within_budget(rest_candidates):
        register_loops(batch)
    candidates.extend(rest_candidates)
    candidates.sort()
    nearby.sort()
    reports = [record(_report(*loop_results[(j, i)]), i, j, "loop closure", False)
               for j, i in candidates]
    for (j, i), report in zip(candidates, reports):
        report["predicted_overlap"] = overlaps[(j, i)]
        correction = np.linalg.inv(predicted[(j, i)]) @ np.array(report["T_target_source"])
        limit = loop_translation_limit(seq["loop_max_translation_voxels"] * voxel, i - j)
        moved, turned = float(np.linalg.norm(correction[:3, 3])), _angle_deg(correction)
        agrees = turned <= seq["loop_max_rotation_deg"] and moved <= limit
        if report["converged"] and report["fitness"] >= seq["loop_min_fitness"] and agrees:
            keep_edge(report)
            say(f"  loop {names[i]} onto {names[j]}: fitness {report['fitness']:.3f}, correction "
                f"{turned:.2f} deg, {moved * 1e3:.1f} mm")
        else:
            report["kept"] = False
            report["rejected_because"] = (
                "did not converge" if not report["converged"] else
                f"fitness {report['fitness']:.3f} below {seq['loop_min_fitness']}"
                if report["fitness"] < seq["loop_min_fitness"] else
                f"disagrees with the sequential poses: it moves them {moved:.4g} m and "
                f"{turned:.2f} deg, where {limit:.4g} m and "
                f"{seq['loop_max_rotation_deg']:g} deg are allowed over {i - j} frames")
            say(f"  loop {names[i]} onto {names[j]} left out: {report['rejected_because']}")

    graph_options = _native.PoseGraphOptions()
    graph = _native.optimize_pose_graph([p for p in poses], edges, graph_options)
    final = [np.array(p) for p in graph["poses"]]
    say(f"  pose graph: {len(edges)} edges, cost {graph['initial_cost']:.3g} -> "
        f"{graph['final_cost']:.3g} ({graph['stop_reason']})")
    warnings = []
    if not graph["converged"]:
        warnings.append(f"the pose graph did not converge ({graph['stop_reason']}): the poses "
                        "are its last iterate")
    warnings += _unconfirmed_links(pairs, names, seq["accept_fitness"], seq["accept_closeness"])
    warnings += _free_directions(pairs, names)
    return {
        "voxel_size_m": voxel,
        "warnings": warnings,
        "poses": [p.tolist() for p in final],
        "sequential_poses": [p.tolist() for p in poses],
        "names": list(names),
        "pairs": _public(pairs),
        "loops": {"nearby_pairs": sum(nearby_count), "measured_pairs": len(nearby),
                  "overlapping_pairs": sum(v >= seq["loop_min_fitness"] for v in overlaps.values()),
                  "registered": len(candidates),
                  "kept": sum(1 for p in pairs if p["kind"] == "loop closure" and p.get("kept"))},
        "pose_graph": {"edges": len(edges), "converged": graph["converged"],
                       "stop_reason": graph["stop_reason"], "iterations": graph["iterations"],
                       "initial_cost": graph["initial_cost"], "final_cost": graph["final_cost"],
                       "edge_sigmas": list(graph["edge_sigmas"])},
        "options": effective,
        "sequence_options": seq,
        "timings_ms": {"total": round((time.perf_counter() - started) * 1e3, 3)},
    }


def loop_translation_limit(per_two_frames_m: float, span: int) -> float:
    """How far a loop closure `span` frames long may move the chain's poses: `per_two_frames_m`
    for the shortest loop, two frames, and in proportion to the square root of the span beyond,
    as the drift of a chain of independent errors grows."""
    return per_two_frames_m * math.sqrt(span / 2.0)


def _closeness(report: dict[str, Any]) -> float:
    """How close to the target's surface a result's inliers lie on average (0 to 1)."""
    return report["alignment_score"] / report["fitness"] if report["fitness"] > 0 else 0.0


def loop_partners(frame: int, overlaps: dict[int, float], min_overlap: float,
                  most: int, unknown: Collection[int] = ()) -> list[int]:
    """The earlier frames a frame's loop closures go to, ascending.

    ``overlaps`` holds the predicted overlap of ``frame`` with earlier frames (those missing do not
    overlap; those in ``unknown`` were not measured, and are passed over). The frames before
    ``frame - 1`` that overlap by ``min_overlap`` fall in runs, newest first: the run that goes on
    from ``frame - 1`` (the frames the camera has just left) and, past frames that do not overlap,
    runs it comes back to. One loop a run, at most ``most``: in the first, its newest frame (the
    shortest span, the likeliest to hold); in a run come back to, the frame that overlaps most.
    Every nearby overlapping frame had been a candidate before (up to three: the earliest, a middle
    and the second-last), and scored against the ground truth the long spans were the bad loops: on
    the demo's 40-frame walk the kept loops spanning 5, 7 and 8 frames were on average 2.9, 4.3 and
    16.9 cm off at fitness 0.71-0.89, those spanning 2 and 3 frames 0.13 and 0.05 cm; TUM fr1_rpy's
    ATE 0.667 -> 0.605 cm from 10 loops instead of 18 (at 1.5, 2.5 and 3 cm voxels 0.625, 0.656,
    0.748 -> 0.543, 0.580, 0.588); the bunny's worst poses 0.384 and 0.249 -> 0.396 and 0.281 deg.
    """
    runs: list[list[int]] = []
    gap = True
    for j in range(frame - 2, -1, -1):
        if j in unknown:
            continue
        if overlaps.get(j, 0.0) < min_overlap:
            gap = True
            continue
        if gap:
            runs.append([])
            gap = False
        runs[-1].append(j)
    picks = [run[0] if k == 0 and run[0] == frame - 2 else max(run, key=lambda j: (overlaps[j], j))
             for k, run in enumerate(runs)]
    return sorted(picks[:most])


def _unconfirmed_links(pairs: list[dict[str, Any]], names: Sequence[str],
                       accept_fitness: float, accept_closeness: float) -> list[str]:
    """Warnings for consecutive links kept below accept_fitness or accept_closeness that no
    kept loop spans.

    Such a pose rests on one registration of little overlap, or one whose inliers lie off the
    surface, which every retry may have got wrong the same way (the bunny's 090 and 180 scans
    share under half their surface: an NDT level's sampling moved bun180 25 degrees off at
    fitness 0.46 in a trial, with nothing in the sequence to contradict it), so the user should
    hear of it rather than find it later.
    """
    spans = [(p["target"], p["source"]) for p in pairs
             if p["kind"] == "loop closure" and p.get("kept")]
    out = []
    for p in pairs:
        if not (p["kind"].startswith("sequential") and p.get("kept")):
            continue
        target, source = p["target"], p["source"]
        if any(j <= target and i >= source for j, i in spans):
            continue
        weak = []
        if p["fitness"] < accept_fitness:
            weak.append(f"at fitness {p['fitness']:.3f} (below accept_fitness {accept_fitness})")
        if _closeness(p) < accept_closeness:
            weak.append(f"with its inliers off the surface (closeness {_closeness(p):.2f}, "
                        f"below accept_closeness {accept_closeness})")
        if weak:
            out.append(f"{names[source]} rests on its registration onto {names[target]} alone, "
                       f"{' and '.join(weak)}, and no loop closure spans it: check that pose, or "
                       "add a scan that overlaps both")
    return out


def _free_directions(pairs: list[dict[str, Any]], names: Sequence[str]) -> list[str]:
    """Warnings for consecutive links kept although their data leave a direction free.

    Such a pair is flagged ``degenerate`` (a lawn, a wall: its normal equations nearly singular).
    Where it can, the sequence keeps the pose nearest the constant-velocity guess among those
    that fit as well, so along that direction the pose is the guess's: right when the motion is
    steady, off when it is not, and nothing else in the report would say so (the demo's walk ends
    on its lawn, frames 38 and 39; thinned to 5,000 fine points at 5 cm voxels, its frame 39
    kept a pose 2.6 voxels off at fitness 0.982).
    """
    out = []
    for p in pairs:
        if p["kind"].startswith("sequential") and p.get("kept") and p["degenerate"]:
            free = ", ".join(p["weak_directions"]) or "a direction"
            out.append(f"{names[p['source']]} onto {names[p['target']]}: the data leave {free} "
                       f"(in {names[p['target']]}'s frame) free, so along it the pose is not fixed "
                       "by them: check it, or add a scan with more relief in view")
    return out


def _public(pairs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [{k: v for k, v in p.items() if not k.startswith("_") and k != "options"} for p in pairs]


def _centroid(cloud: PointCloud) -> Any:
    np = _np()
    return np.asarray(cloud.points, dtype=float).mean(axis=0) + np.asarray(cloud.origin)


def _diagonal(cloud: PointCloud) -> float:
    np = _np()
    low, high = cloud.bounds()
    return float(np.linalg.norm(np.asarray(high) - np.asarray(low)))


def absolute_trajectory_error(estimated: Sequence[Any], truth: Sequence[Any]) -> dict[str, Any]:
    """ATE (Sturm et al. 2012): RMSE of the camera positions after the rigid motion that best
    aligns the estimated trajectory to the true one (Horn 1987, via Umeyama's SVD), with the
    rotation error of each frame's relative pose to the first."""
    np = _np()
    if len(estimated) != len(truth) or len(truth) < 2:
        raise UsageError("the ATE needs matching trajectories of at least two poses")
    P = np.array([np.asarray(T)[:3, 3] for T in estimated])
    Q = np.array([np.asarray(T)[:3, 3] for T in truth])
    mp, mq = P.mean(axis=0), Q.mean(axis=0)
    U, _, Vt = np.linalg.svd((Q - mq).T @ (P - mp))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    Rm = U @ D @ Vt
    residuals = (P - mp) @ Rm.T + mq - Q
    errors = np.linalg.norm(residuals, axis=1)
    t0, e0 = np.asarray(truth[0]), np.asarray(estimated[0])
    rotation = [_angle_deg(np.linalg.inv(np.linalg.inv(t0) @ np.asarray(t)) @ (np.linalg.inv(e0) @ np.asarray(e)))
                for t, e in zip(truth, estimated)]
    return {"ate_rmse_m": float(np.sqrt(np.mean(errors ** 2))), "ate_max_m": float(errors.max()),
            "position_errors_m": [float(v) for v in errors],
            "rotation_errors_deg": [float(v) for v in rotation]}


def load_sequence(inputs: Sequence[str | os.PathLike[str]], units: str = "auto",
                  log: Callable[[str], Any] | None = None, step: int = 1,
                  progress: Callable[[float], Any] | None = None,
                  ) -> tuple[list[PointCloud], list[str], list[Any | None]]:
    """Clouds, names and ground-truth poses (None where unknown) of a sequence: N cloud files,
    a folder written by ``ingest --out-dir`` (frames.json), an RGB-D frame folder or an Azure
    Kinect / Orbbec Femto recording; of the frames of the last two, every ``step``-th.
    ``progress`` (fraction read) may return False to stop (Cancelled)."""
    import json
    from pathlib import Path

    from . import rgbd

    np = _np()
    if step < 1:
        raise UsageError(f"frame step {step}: use every frame (1) or every n-th (n > 1)")

    def report(fraction: float) -> None:
        if progress is not None and progress(fraction) is False:
            raise Cancelled("cancelled by the caller")

    if len(inputs) == 1 and rgbd.is_recording(inputs[0]):
        reader, calibration, _ = rgbd.open_recording(inputs[0])
        clouds, names = [], []
        for info, cloud, _report in rgbd.recording_clouds(reader, calibration,
                                                          _native.RgbdOptions(), report, step):
            clouds.append(cloud)
            names.append(f"{Path(inputs[0]).name} frame {info['index']}")
        if log:
            log(f"{inputs[0]}: {len(clouds)} captures of the recording")
        return clouds, names, [None] * len(clouds)
    if len(inputs) == 1 and Path(inputs[0]).is_dir():
        folder = Path(inputs[0])
        index_file = folder / "frames.json"
        if index_file.is_file():
            try:
                index = json.loads(index_file.read_text())
                frames = index["frames"]
            except (ValueError, KeyError, TypeError) as error:
                raise UsageError(f"{index_file}: not a frames.json written by ingest ({error})") from error
            clouds, names, truth = [], [], []
            for frame in frames:
                cloud, _ = load(folder / frame["file"], units)
                clouds.append(cloud)
                names.append(frame["file"])
                gt = frame.get("T_world_frame_ground_truth")
                truth.append(np.array(gt) if gt is not None else None)
            return clouds, names, truth
        sequence = rgbd.find_sequence(folder)
        sequence.frames = sequence.frames[::step]
        calibration, _ = rgbd.calibration_for(sequence)
        options = _native.RgbdOptions()
        clouds, names, truth = [], [], []
        for frame, cloud, _report in rgbd.frames_to_clouds(sequence, calibration, options,
                                                           report):
            clouds.append(cloud)
            names.append(frame.depth.name)
            truth.append(frame.T_world_frame)
        if log:
            log(f"{folder}: {len(clouds)} RGB-D frames ({sequence.kind})")
        return clouds, names, truth
    clouds, names = [], []
    for path in inputs:
        if Path(path).is_dir():
            raise UsageError(f"{path} is a folder: give either one frame folder or cloud files")
        cloud, _ = load(path, units)
        clouds.append(cloud)
        names.append(os.fspath(path))
    return clouds, names, [None] * len(clouds)


def merge_posed(clouds: Sequence[PointCloud], poses: Sequence[Any], voxel_size_m: float = 0.0
                ) -> tuple[PointCloud, list[str]]:
    """The clouds moved (in place) by their poses into one cloud, reduced to one point per voxel
    when ``voxel_size_m`` > 0; also the attributes dropped because not every cloud had them."""
    np = _np()
    for cloud, pose in zip(clouds, poses):
        _native.transform_cloud(cloud, np.array(pose))
    merged, dropped = _native.merge_clouds(list(clouds))
    if voxel_size_m > 0:
        grid = _native.VoxelGridOptions()
        grid.voxel_size_m = voxel_size_m
        merged, _ = _native.voxel_grid(merged, grid)
    return merged, dropped


def register_sequence_files(inputs: Sequence[str | os.PathLike[str]], out: str | None = None,
                            options: dict[str, Any] | None = None,
                            sequence_options: dict[str, Any] | None = None, units: str = "auto",
                            log: Callable[[str], Any] | None = None) -> dict[str, Any]:
    """``bin/verdant register --sequence``: register, write the merged cloud, report the poses
    (and the trajectory error when the input carries ground truth)."""
    started = time.perf_counter()
    clouds, names, truth = load_sequence(inputs, units, log)
    if len(clouds) < 2:
        raise UsageError(f"a sequence needs at least two clouds; {len(clouds)} found")
    read_ms = (time.perf_counter() - started) * 1e3
    report = register_sequence(clouds, names, options, sequence_options, log)
    report["timings_ms"]["read"] = round(read_ms, 3)
    if all(t is not None for t in truth):
        report["ground_truth"] = absolute_trajectory_error(report["poses"], truth)
    if out:
        merged, dropped = merge_posed(clouds, report["poses"],
                                      report["sequence_options"]["merged_voxel_size_m"])
        write = _native.PlyWriteOptions()
        write.comment = f"{len(clouds)} clouds merged by verdant register --sequence"
        _native.write_ply(merged, os.fspath(out), write)
        report["outputs"] = {"merged": os.fspath(out), "points": len(merged)}
        if dropped:
            report["warnings"].append(
                f"the merged cloud lacks {', '.join(dropped)}: not every input had them")
    report["timings_ms"]["total_with_io"] = round((time.perf_counter() - started) * 1e3, 3)
    return report
