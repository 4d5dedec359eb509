# SPDX-License-Identifier: GPL-3.0-or-later
"""RGB-D sequences: finding the frames of a folder, pairing depth with colour, reading the poses
that come with them, and turning each frame into a cloud (the back-projection is native).

Folders that are read:

* TUM RGB-D (Sturm et al. 2012): ``rgb.txt`` and ``depth.txt`` list timestamped images, paired
  by nearest timestamp; ``groundtruth.txt`` gives camera-to-world poses.
* Numbered frame folders: ``depth/`` beside ``color/`` or ``rgb/`` with the same numbers (the
  Open3D and Redwood layout, with ``rgbd.match`` and a ``trajectory.log`` when present), or
  ``*_depth.*`` beside ``*_rgb.*`` / ``*_color.*`` files (PCL's grabber).

Intrinsics come from a file in the folder (``intrinsics.xml``, ``camera*.json``,
``calibration.json``, ``intrinsics.txt``, ``camera.txt``), an explicit file or preset, or flags.
"""

from __future__ import annotations

import bisect
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np

from .errors import FormatError, UsageError
from .native import _native

IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".tif", ".tiff"}
CALIBRATION_NAMES = ("intrinsics.xml", "calibration.json", "intrinsics.json", "intrinsics.txt",
                     "camera.txt")
# TUM's associate.py pairs images up to 20 ms apart; ground truth at 100 Hz is always closer.
MAX_PAIR_GAP_S = 0.02


@dataclass
class Frame:
    index: int
    depth: Path
    color: Path | None
    timestamp: float | None = None
    T_world_frame: np.ndarray | None = None  # ground truth (camera to world), when known


@dataclass
class Sequence:
    folder: Path
    kind: str  # "tum", "numbered", "grabber"
    frames: list[Frame]
    calibration_file: Path | None = None
    listed: int = 0  # frames the index files name (some may be missing on disk)
    notes: list[str] = field(default_factory=list)


def _read_index(path: Path) -> list[tuple[float, str]]:
    rows = []
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        parts = line.split()
        try:
            rows.append((float(parts[0]), parts[1]))
        except (ValueError, IndexError):
            raise FormatError(f"{path}:{number}: expected 'timestamp filename'") from None
    return rows


def _nearest(times: list[float], t: float) -> int | None:
    if not times:
        return None
    i = bisect.bisect_left(times, t)
    best = min((j for j in (i - 1, i) if 0 <= j < len(times)), key=lambda j: abs(times[j] - t))
    return best if abs(times[best] - t) <= MAX_PAIR_GAP_S else None


def pose_from_tum(values: list[float]) -> np.ndarray:
    """tx ty tz qx qy qz qw (TUM's order) to a 4x4 camera-to-world matrix."""
    tx, ty, tz, qx, qy, qz, qw = values
    norm = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    if not norm > 0:
        raise FormatError("a ground-truth quaternion is zero")
    qx, qy, qz, qw = qx / norm, qy / norm, qz / norm, qw / norm
    pose = np.eye(4)
    pose[:3, :3] = [
        [1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), 2 * (qx * qz + qy * qw)],
        [2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * qw)],
        [2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), 1 - 2 * (qx * qx + qy * qy)],
    ]
    pose[:3, 3] = [tx, ty, tz]
    return pose


def _tum(folder: Path) -> Sequence:
    rgb = _read_index(folder / "rgb.txt")
    depth = _read_index(folder / "depth.txt")
    rgb_times = [t for t, _ in rgb]
    truth: list[tuple[float, list[float]]] = []
    if (folder / "groundtruth.txt").exists():
        for number, line in enumerate((folder / "groundtruth.txt").read_text().splitlines(), 1):
            if not line.strip() or line.lstrip().startswith("#"):
                continue
            try:
                values = [float(v) for v in line.split()]
            except ValueError:
                raise FormatError(f"{folder / 'groundtruth.txt'}:{number}: not numbers") from None
            if len(values) != 8:
                raise FormatError(f"{folder / 'groundtruth.txt'}:{number}: expected 8 values "
                                  "(timestamp tx ty tz qx qy qz qw)")
            truth.append((values[0], values[1:]))
    truth_times = [t for t, _ in truth]
    frames = []
    for t, name in depth:
        j = _nearest(rgb_times, t)
        if j is None:
            continue
        depth_path, color_path = folder / name, folder / rgb[j][1]
        if not (depth_path.exists() and color_path.exists()):
            continue
        k = _nearest(truth_times, t)
        pose = pose_from_tum(truth[k][1]) if k is not None else None
        frames.append(Frame(len(frames), depth_path, color_path, t, pose))
    sequence = Sequence(folder, "tum", frames, listed=len(depth))
    if len(frames) < len(depth):
        sequence.notes.append(f"depth.txt lists {len(depth)} frames; {len(frames)} have both "
                              "images on disk and were read")
    return sequence


def _numbered(name: str) -> int | None:
    digits = re.findall(r"\d+", Path(name).stem)
    return int(digits[-1]) if digits else None


def _images(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)


def _read_redwood_log(path: Path) -> dict[int, np.ndarray]:
    """Redwood/Open3D .log trajectories: a line 'i j k' then four rows of the 4x4 pose."""
    lines = [line for line in path.read_text().splitlines() if line.strip()]
    if len(lines) % 5 != 0:
        raise FormatError(f"{path}: a trajectory log holds 5 lines per pose")
    poses = {}
    for start in range(0, len(lines), 5):
        try:
            frame = int(lines[start].split()[0])
            matrix = np.array([[float(v) for v in lines[start + r].split()] for r in range(1, 5)])
        except (ValueError, IndexError):
            raise FormatError(f"{path}: pose at line {start + 1} is not numbers") from None
        if matrix.shape != (4, 4):
            raise FormatError(f"{path}: pose at line {start + 1} is not 4x4")
        poses[frame] = matrix
    return poses


def _frame_folder(folder: Path) -> Sequence | None:
    depth_dir = folder / "depth"
    color_dir = next((folder / n for n in ("color", "rgb", "image") if (folder / n).is_dir()), None)
    if depth_dir.is_dir():
        colors = {_numbered(p.name): p for p in _images(color_dir)} if color_dir else {}
        poses = {}
        for log in ("trajectory.log", "groundtruth.log"):
            if (folder / log).exists():
                poses = _read_redwood_log(folder / log)
                break
        frames = []
        for path in _images(depth_dir):
            number = _numbered(path.name)
            pose = poses.get(len(frames))
            frames.append(Frame(len(frames), path, colors.get(number), None, pose))
        return Sequence(folder, "numbered", frames, listed=len(frames))
    depths = sorted(p for p in _images(folder) if re.search(r"[_-]depth$", p.stem, re.I))
    if depths:
        frames = []
        for path in depths:
            stem = re.sub(r"[_-]depth$", "", path.stem, flags=re.I)
            color = next((c for c in _images(folder)
                          if re.fullmatch(re.escape(stem) + r"[_-](rgb|color|colour)", c.stem, re.I)),
                         None)
            match = re.search(r"(\d{8}T\d{6}(\.\d+)?)", stem)
            frames.append(Frame(len(frames), path, color, _grabber_time(match.group(1)) if match else None))
        return Sequence(folder, "grabber", frames, listed=len(frames))
    return None


def _grabber_time(text: str) -> float:
    """PCL grabber names frames 'frame_YYYYMMDDTHHMMSS.ffffff': seconds since midnight UTC."""
    hours, minutes, seconds = int(text[9:11]), int(text[11:13]), float(text[13:])
    return hours * 3600 + minutes * 60 + seconds


def find_sequence(folder: str | os.PathLike[str]) -> Sequence:
    """Detect the layout of a frame folder; raises FormatError saying what was expected."""
    path = Path(folder)
    if not path.is_dir():
        raise UsageError(f"{path}: not a folder of frames")
    if (path / "rgb.txt").exists() and (path / "depth.txt").exists():
        sequence = _tum(path)
    else:
        sequence = _frame_folder(path)
        if sequence is None:
            raise FormatError(
                f"{path}: no frames found: expected a TUM folder (rgb.txt, depth.txt), depth/ "
                "beside color/ or rgb/, or *_depth.png|tiff beside *_rgb files")
    if not sequence.frames:
        raise FormatError(f"{path}: the folder's index names no frame whose images are on disk")
    for name in CALIBRATION_NAMES:
        if (path / name).exists():
            sequence.calibration_file = path / name
            break
    else:
        cameras = sorted(path.glob("camera*.json"))
        if cameras:
            sequence.calibration_file = cameras[0]
    return sequence


def calibration_for(sequence: Sequence, intrinsics: str = "", overrides: dict[str, float] | None = None,
                    embedded: tuple[str, str] | None = None):
    """The calibration to use: an explicit file or preset, else the folder's file (or the
    ``embedded`` (text, name) a recording carries), else a TUM preset the folder name
    identifies; ``overrides`` (fx, fy, cx, cy, depth_unit_m) win."""
    source = ""
    if intrinsics:
        if Path(intrinsics).exists():
            calibration = _native.read_calibration(intrinsics)
        else:
            calibration = _native.preset_calibration(intrinsics)
        source = intrinsics
    elif embedded is not None:
        calibration = _native.parse_calibration(*embedded)
        source = embedded[1]
    elif sequence.calibration_file is not None:
        calibration = _native.read_calibration(str(sequence.calibration_file))
        source = str(sequence.calibration_file)
    elif sequence.kind == "tum" and re.search(r"freiburg([123])|fr([123])", sequence.folder.name):
        number = re.search(r"freiburg([123])|fr([123])", sequence.folder.name)
        preset = f"tum-fr{number.group(1) or number.group(2)}"
        calibration = _native.preset_calibration(preset)
        sequence.notes.append(f"no intrinsics given: the folder name says TUM {preset}, whose "
                              "published calibration was used")
        source = preset
    elif overrides and {"fx", "fy", "cx", "cy"} <= set(overrides):
        calibration = _native.RgbdCalibration()
        source = "flags"
    elif sequence.kind == "mkv":
        raise UsageError(f"{sequence.folder}: the recording carries no calibration.json: give "
                         "--intrinsics FILE (the device's calibration.json, or any intrinsics "
                         "file), or --fx --fy --cx --cy")
    else:
        raise UsageError(f"{sequence.folder}: no intrinsics: put intrinsics.xml / camera.json in "
                         "the folder, or give --intrinsics FILE|tum-fr1|tum-fr2|tum-fr3|kinect, "
                         "or --fx --fy --cx --cy")
    for key in ("fx", "fy", "cx", "cy"):
        if overrides and key in overrides:
            setattr(calibration.depth, key, float(overrides[key]))
    if overrides and "depth_unit_m" in overrides:
        calibration.depth_unit_m = float(overrides["depth_unit_m"])
    return calibration, source


def frames_to_clouds(
    sequence: Sequence,
    calibration: Any,
    options: Any,
    progress: Callable[[float], Any] | None = None,
) -> Iterator[tuple[Frame, Any, dict[str, Any]]]:
    """Yield (frame, cloud, report) one frame at a time: a long recording never sits in memory."""
    for number, frame in enumerate(sequence.frames):
        cloud, report = _native.rgbd_to_cloud(
            str(frame.depth), str(frame.color) if frame.color else None, calibration, options)
        if progress is not None:
            progress((number + 1) / len(sequence.frames))
        yield frame, cloud, report


# --- Recordings ---------------------------------------------------------------------------------

RECORDING_SUFFIXES = {".mkv"}


def is_recording(path: str | os.PathLike[str]) -> bool:
    """An Azure Kinect / Orbbec Femto recording (a Matroska file), not a folder of frames."""
    return Path(path).is_file() and Path(path).suffix.lower() in RECORDING_SUFFIXES


def open_recording(path: str | os.PathLike[str], intrinsics: str = "",
                   overrides: dict[str, float] | None = None):
    """(reader, calibration, source) for a recording: its calibration.json attachment unless
    ``intrinsics`` or ``overrides`` say otherwise."""
    reader = _native.MkvReader(str(path))
    text = reader.calibration_json
    embedded = None
    if text:
        try:
            embedded = (text.decode("utf-8"), f"{Path(path).name}: calibration.json")
        except UnicodeDecodeError:
            raise FormatError(f"{path}: its calibration.json attachment is not UTF-8 text") from None
    # A Sequence stands for the file so the calibration follows the same rules as folders.
    stand_in = Sequence(folder=Path(path), kind="mkv", frames=[])
    calibration, source = calibration_for(stand_in, intrinsics, overrides, embedded)
    return reader, calibration, source


def recording_clouds(reader: Any, calibration: Any, options: Any,
                     progress: Callable[[float], Any] | None = None,
                     step: int = 1) -> Iterator[tuple[dict, Any, dict]]:
    """Yield (frame info, cloud, report) for every ``step``-th capture, one at a time, decoded
    as it is read (the captures between are passed over undecoded)."""
    duration = reader.duration_s
    index = 0
    while True:
        if index % step:
            if not reader.skip_frame():
                return
            index += 1
            continue
        item = reader.next_cloud(calibration, options)
        if item is None:
            return
        index += 1
        info, cloud, report = item
        if progress is not None and duration > 0:
            progress(min(1.0, info["timestamp_us"] / 1e6 / duration))
        yield info, cloud, report
