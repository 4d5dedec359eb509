# SPDX-License-Identifier: GPL-3.0-or-later
"""Ingest: read a scan into Verdant's cloud type and write it as a PLY that keeps its origin."""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any, Callable

from . import preprocess
from .errors import EmptyInputError, UsageError
from .native import _native

PointCloud = _native.PointCloud

# Length of one unit in metres. "unknown" leaves coordinates as they are and says so; "auto"
# takes the units from the file's CRS (LAS) and is "unknown" for files that carry none.
UNITS_TO_METRES: dict[str, float | None] = {
    "auto": None,
    "m": 1.0,
    "ft": 0.3048,
    "us-ft": 1200.0 / 3937.0,  # US survey foot
    "unknown": None,
}

Progress = Callable[[float], Any]


def default_options() -> dict[str, Any]:
    """Ingest options with their defaults, taken from the native option structs (one source)."""
    read = _native.ReadOptions()
    write = _native.PlyWriteOptions()
    return {
        "format": read.format,
        "columns": read.columns,
        "drop_non_finite": read.drop_non_finite,
        "units": "auto",
        "crs": "",
        "source_crs": "",
        **preprocess.default_options(),
        "encoding": write.encoding,
    }


def _check_units(units: str) -> None:
    if units not in UNITS_TO_METRES:
        raise UsageError(f"unknown units '{units}'; use one of {', '.join(UNITS_TO_METRES)}")


def read_cloud(
    path: str | os.PathLike[str],
    *,
    format: str = "auto",
    columns: str = "",
    drop_non_finite: bool | None = None,
    progress: Progress | None = None,
) -> tuple[PointCloud, dict[str, Any]]:
    """Read a PLY, PCD, LAS or text (XYZ/CSV) file. Returns the cloud and the reader's report.

    ``columns`` names the columns of a text file (see ``ReadOptions.columns``).

    Raises ``FormatError`` (a ``ValueError``) for malformed content and ``IoError`` (an
    ``OSError``) when the file cannot be read; both name the file.
    """
    options = _native.ReadOptions()
    options.format = format
    options.columns = columns
    if drop_non_finite is not None:
        options.drop_non_finite = drop_non_finite
    if progress is not None:
        options.progress = progress
    return _native.read_cloud(os.fspath(path), options)


def place_in_metres(
    cloud: PointCloud,
    read_report: dict[str, Any],
    units: str = "auto",
    crs: str = "",
    source_crs: str = "",
) -> dict[str, Any]:
    """Bring a cloud into metres (and into ``crs`` when one is given), in place.

    ``units`` names the input's units, or "auto" to take them from the file's CRS. Returns what
    was done: the units now (``m``, ``degree`` or ``unknown``), the source units, the CRS the
    cloud is in now, and warnings.
    """
    _check_units(units)
    warnings: list[str] = []
    file_crs = read_report.get("crs") or {}
    source = source_crs or file_crs.get("definition") or ""
    described = _native.describe_crs(source_crs) if source_crs else file_crs

    horizontal: float | None
    vertical: float | None
    if units != "auto":
        horizontal = vertical = UNITS_TO_METRES[units]
        source_units = units
    elif described and described.get("horizontal_to_metres", 0) > 0:
        horizontal = described["horizontal_to_metres"]
        source_units = described["horizontal_unit"]
        vertical = described.get("vertical_to_metres") or None
        if vertical is None:
            vertical = horizontal
            warnings.append(f"the CRS gives no vertical unit; heights taken to be in "
                            f"{source_units} like the horizontal coordinates")
    elif described and described.get("geographic"):
        horizontal, vertical, source_units = None, None, "degree"
    else:
        horizontal = vertical = None
        source_units = "unknown"

    if crs:
        if not source:
            raise UsageError("cannot reproject: the input has no CRS; say what it is in with "
                             "--source-crs (e.g. EPSG:2994)")
        result = _native.reproject(cloud, source, crs)
        # PROJ converts heights only between CRSs that both have a vertical axis; otherwise the
        # heights are still in the source's vertical unit.
        target = _native.describe_crs(crs)
        if target.get("vertical_to_metres", 0) == 0 and vertical not in (None, 1.0):
            _native.scale_coordinates(cloud, (1.0, 1.0, vertical))
        now = "degree" if target.get("geographic") else (
            "m" if result["target_to_metres"] == 1.0 else result["target_unit"])
        return {"units": now, "source_units": source_units, "warnings": warnings,
                "crs": {"definition": crs, "name": target.get("name"), "epsg": target.get("epsg")}}

    if horizontal is not None:
        if (horizontal, vertical) != (1.0, 1.0):
            _native.scale_coordinates(cloud, (horizontal, horizontal, vertical))
        now = "m"
    else:
        now = "degree" if source_units == "degree" else "unknown"
        if now == "degree":
            warnings.append("coordinates are geographic (degrees); reproject them with "
                            "--crs EPSG:<a projected CRS in metres> to measure in metres")
    crs_info = None
    if source:
        crs_info = {"definition": source, "name": (described or {}).get("name"),
                    "epsg": (described or {}).get("epsg")}
        if horizontal not in (None, 1.0):
            # The CRS's own axes are in feet; scaled coordinates are its geometry in metres.
            crs_info["scaled_from"] = source_units
            warnings.append(f"coordinates converted from {source_units} to metres: they keep "
                            f"the geometry of {crs_info['name'] or 'the CRS'} but not its units; "
                            "reproject with --crs EPSG:<metric CRS> for coordinates in a CRS")
    return {"units": now, "source_units": source_units, "warnings": warnings, "crs": crs_info}


def summary(cloud: PointCloud, units: str) -> dict[str, Any]:
    """The fields DESIGN.md fixes for ``ingest --json``, plus the origin."""
    low, high = cloud.bounds()
    return {
        "points": len(cloud),
        "bounds": {"min": [float(v) for v in low], "max": [float(v) for v in high]},
        "has_color": cloud.has_colors,
        "has_normals": cloud.has_normals,
        "units": units,
        "origin": [float(v) for v in cloud.origin],
    }


def require_points(cloud: PointCloud, path: str | os.PathLike[str], report: dict[str, Any]) -> None:
    if len(cloud) > 0:
        return
    dropped = report.get("dropped_non_finite", 0)
    if dropped:
        raise EmptyInputError(
            f"{os.fspath(path)}: no finite points: all {dropped} points have NaN or infinite "
            "coordinates; check the export or the depth scale"
        )
    raise EmptyInputError(f"{os.fspath(path)}: the file holds no points")


def ingest_file(
    input_path: str | os.PathLike[str],
    output_path: str | os.PathLike[str],
    options: dict[str, Any] | None = None,
    progress: Progress | None = None,
) -> dict[str, Any]:
    """Read one cloud, convert it to metres when its units are known, write it as PLY.

    ``options`` holds any of the keys of :func:`default_options`. Returns the report that
    ``bin/verdant ingest --json`` writes.
    """
    effective = default_options()
    unknown = set(options or {}) - set(effective)
    if unknown:
        raise UsageError(f"unknown ingest option(s): {', '.join(sorted(unknown))}")
    effective.update(options or {})
    _check_units(effective["units"])
    preprocess.check_options(effective)

    started = time.perf_counter()
    cloud, read_report = read_cloud(
        input_path,
        format=effective["format"],
        columns=effective["columns"],
        drop_non_finite=effective["drop_non_finite"],
        progress=progress,
    )
    read_done = time.perf_counter()
    require_points(cloud, input_path, read_report)
    placed = place_in_metres(cloud, read_report, effective["units"], effective["crs"],
                             effective["source_crs"])
    units = placed["units"]
    points_read = len(cloud)
    prepared = preprocess.run(cloud, effective, progress)
    cloud = prepared["cloud"]
    if len(cloud) == 0:
        raise EmptyInputError(
            f"{os.fspath(input_path)}: no points left after preprocessing: the crop box or the "
            f"outlier filter removed all {points_read}; check them against the cloud's bounds")
    prepared_done = time.perf_counter()

    write_options = _native.PlyWriteOptions()
    write_options.encoding = effective["encoding"]
    write_options.comment = f"source {Path(input_path).name}"
    _native.write_ply(cloud, os.fspath(output_path), write_options)
    finished = time.perf_counter()

    report = summary(cloud, units)
    report.update(
        {
            "input": os.fspath(input_path),
            "output": os.fspath(output_path),
            "source_units": placed["source_units"],
            "crs": placed["crs"],
            "warnings": read_report.get("warnings", []) + placed["warnings"],
            "read": read_report,
            "preprocess": prepared["steps"],
            "options": effective,
            "timings_ms": {
                "read": round((read_done - started) * 1e3, 3),
                "preprocess": round((prepared_done - read_done) * 1e3, 3),
                "write": round((finished - prepared_done) * 1e3, 3),
                "total": round((finished - started) * 1e3, 3),
            },
        }
    )
    return report


def default_sequence_options() -> dict[str, Any]:
    """Options of an RGB-D sequence on top of :func:`default_options` (native defaults)."""
    rgbd = _native.RgbdOptions()
    return {
        "intrinsics": "",  # a file or a preset name; empty: the folder's own file
        "min_depth_m": rgbd.min_depth_m,
        "max_depth_m": rgbd.max_depth_m,
        "edge_jump_ratio": rgbd.edge_jump_ratio,
        "stride": rgbd.stride,
        "drop_uncoloured": rgbd.drop_uncoloured,
    }


def ingest_sequence(
    folder: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    options: dict[str, Any] | None = None,
    overrides: dict[str, float] | None = None,
    progress: Progress | None = None,
    log: Callable[[str], Any] | None = None,
) -> dict[str, Any]:
    """Turn every frame of an RGB-D folder, or every capture of an Azure Kinect / Orbbec Femto
    recording (.mkv), into ``out_dir/frame_NNNN.ply`` and write ``out_dir/frames.json``
    (timestamps, ground-truth poses, per-frame reports)."""
    from . import rgbd
    from .files import write_json

    effective = {**default_options(), **default_sequence_options()}
    unknown = set(options or {}) - set(effective)
    if unknown:
        raise UsageError(f"unknown ingest option(s): {', '.join(sorted(unknown))}")
    effective.update(options or {})
    preprocess.check_options(effective)
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise UsageError(f"{out}: exists and is not a folder; give --out-dir a folder")
    rgbd_options = _native.RgbdOptions()
    for key in ("min_depth_m", "max_depth_m", "edge_jump_ratio", "stride", "drop_uncoloured"):
        setattr(rgbd_options, key, effective[key])
    if rgbd.is_recording(folder):
        reader, calibration, calibration_source = rgbd.open_recording(
            folder, effective["intrinsics"], overrides)
        sequence = rgbd.Sequence(folder=Path(folder), kind="mkv", frames=[])
        tracks = {"depth": reader.depth_track, "color": reader.color_track}
        # A capture at a time, decoded as the file is read: a long recording never sits in memory.
        captures = ((info["index"], f"{Path(folder).name} DEPTH frame {info['index']}",
                     f"{Path(folder).name} COLOR at {info['color_timestamp_us']} us"
                     if info["color_timestamp_us"] is not None else None,
                     info["timestamp_us"] / 1e6, None, cloud, report)
                    for info, cloud, report in rgbd.recording_clouds(reader, calibration,
                                                                     rgbd_options, progress))
        total = None
    else:
        sequence = rgbd.find_sequence(folder)
        calibration, calibration_source = rgbd.calibration_for(sequence, effective["intrinsics"],
                                                               overrides)
        tracks = None
        captures = ((frame.index, str(frame.depth), str(frame.color) if frame.color else None,
                     frame.timestamp, frame.T_world_frame, cloud, report)
                    for frame, cloud, report in rgbd.frames_to_clouds(sequence, calibration,
                                                                      rgbd_options, progress))
        total = len(sequence.frames)
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    frames = []
    for index, depth, color, timestamp, pose, cloud, report in captures:
        if len(cloud) == 0:
            raise EmptyInputError(f"{depth}: no valid depth in the frame's range "
                                  f"({effective['min_depth_m']} to {effective['max_depth_m']} m); "
                                  "check the depth unit of the intrinsics")
        prepared = preprocess.run(cloud, effective)
        cloud = prepared["cloud"]
        name = f"frame_{index:04d}.ply"
        write_options = _native.PlyWriteOptions()
        write_options.encoding = effective["encoding"]
        write_options.comment = f"RGB-D frame {index} of {sequence.folder.name}"
        _native.write_ply(cloud, str(out / name), write_options)
        frames.append({
            "index": index,
            "file": name,
            "depth": depth,
            "color": color,
            "timestamp": timestamp,
            "points": len(cloud),
            "T_world_frame_ground_truth": pose.tolist() if pose is not None else None,
            "frame": report,
            "preprocess": prepared["steps"],
        })
        if log:
            of = f"/{total}" if total else ""
            log(f"  frame {index + 1}{of}: {len(cloud)} points -> {name}")
    if not frames:
        raise EmptyInputError(f"{folder}: the recording holds no depth frame")
    index = {
        "folder": str(sequence.folder),
        "kind": sequence.kind,
        **({"tracks": tracks} if tracks else {}),
        "frames": frames,
        "calibration": {
            "source": calibration_source or calibration.source,
            "fx": calibration.depth.fx, "fy": calibration.depth.fy,
            "cx": calibration.depth.cx, "cy": calibration.depth.cy,
            "depth_unit_m": calibration.depth_unit_m,
        },
        "frames_listed": sequence.listed,
        "notes": sequence.notes,
        "units": "m",
        "options": effective,
        "timings_ms": {"total": round((time.perf_counter() - started) * 1e3, 3)},
    }
    write_json(out / "frames.json", index)
    return index
