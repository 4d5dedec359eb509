# SPDX-License-Identifier: GPL-3.0-or-later
from __future__ import annotations

import json

import numpy as np
import pytest

from datasets import shared_file
from verdant import _native
from verdant.core import ingest, rgbd
from verdant.core.errors import FormatError, UsageError


def test_tum_sequence_pairs_frames_and_reads_ground_truth(tmp_path):
    folder = shared_file("tum-rgbd-fr1-rpy")
    sequence = rgbd.find_sequence(folder)
    assert sequence.kind == "tum" and len(sequence.frames) == 12 and sequence.listed == 722
    for frame in sequence.frames:
        assert abs(float(frame.color.stem) - float(frame.depth.stem)) < 0.02
        assert frame.T_world_frame is not None
        rotation = frame.T_world_frame[:3, :3]
        assert np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-9)
    # The ground-truth row nearest the first depth frame (1305031229.528784) in groundtruth.txt.
    row = None
    for line in (folder / "groundtruth.txt").read_text().splitlines():
        if not line.startswith("#") and line.strip():
            values = [float(v) for v in line.split()]
            if row is None or abs(values[0] - 1305031229.528784) < abs(row[0] - 1305031229.528784):
                row = values
    assert sequence.frames[0].T_world_frame[:3, 3].tolist() == row[1:4]
    calibration, source = rgbd.calibration_for(sequence)
    assert source == "tum-fr1" and calibration.depth_unit_m == pytest.approx(1 / 5000)


def test_tum_ingest_writes_frames_and_index(tmp_path):
    folder = shared_file("tum-rgbd-fr1-rpy")
    report = ingest.ingest_sequence(folder, tmp_path / "frames", {"voxel_size_m": 0.02})
    index = json.loads((tmp_path / "frames" / "frames.json").read_text())
    assert index == json.loads(json.dumps(report))
    assert len(index["frames"]) == 12
    first = index["frames"][0]
    cloud, _ = _native.read_cloud(str(tmp_path / "frames" / first["file"]))
    assert len(cloud) == first["points"] and cloud.has_colors
    assert np.array_equal(cloud.sensor_pose, np.eye(4))
    low, high = cloud.bounds()
    assert 0.3 < low[2] < high[2] < 5.0  # a room seen by a Kinect, in metres
    assert first["T_world_frame_ground_truth"] is not None
    assert any("722" in note for note in index["notes"])


def test_open3d_folder_with_its_trajectory(tmp_path):
    folder = shared_file("open3d-testdata-rgbd")
    sequence = rgbd.find_sequence(folder)
    assert sequence.kind == "numbered" and len(sequence.frames) == 5
    assert sequence.calibration_file.name == "camera_primesense.json"
    assert all(f.color is not None and f.T_world_frame is not None for f in sequence.frames)
    report = ingest.ingest_sequence(folder, tmp_path / "o3d")
    assert report["calibration"]["fx"] == 525.0


def test_grabber_folder_and_its_timestamps(tmp_path):
    folder = shared_file("pcl-test/grabber_sequences/tiff")
    sequence = rgbd.find_sequence(folder)
    assert sequence.kind == "grabber" and len(sequence.frames) == 3
    times = [f.timestamp for f in sequence.frames]
    assert times[1] - times[0] == pytest.approx(0.254471, abs=1e-6)


def test_bad_folders_and_missing_intrinsics(tmp_path):
    with pytest.raises(FormatError, match="no frames found"):
        rgbd.find_sequence(tmp_path)
    with pytest.raises(UsageError, match="not a folder"):
        rgbd.find_sequence(tmp_path / "missing")
    (tmp_path / "depth").mkdir()
    (tmp_path / "color").mkdir()
    image = np.zeros((4, 4), dtype=np.uint16)
    _ = image  # a valid folder layout but no intrinsics anywhere
    (tmp_path / "depth" / "0001.png").write_bytes(b"not really a png")
    sequence = rgbd.find_sequence(tmp_path)
    with pytest.raises(UsageError, match="no intrinsics"):
        rgbd.calibration_for(sequence)
    calibration, source = rgbd.calibration_for(sequence, "kinect")
    assert source == "kinect"
    with pytest.raises(FormatError, match="not a PNG"):
        ingest.ingest_sequence(tmp_path, tmp_path / "out", {"intrinsics": "kinect"})
    with pytest.raises(ValueError, match="unknown camera preset"):
        ingest.ingest_sequence(tmp_path, tmp_path / "out", {"intrinsics": "hal9000"})
