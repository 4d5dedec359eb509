# SPDX-License-Identifier: GPL-3.0-or-later
"""The bindings (native/python/module.cpp): views without copies, errors as Python types."""

from __future__ import annotations

import numpy as np
import pytest

from samples import coloured_ply
from verdant import _native


def make_cloud(n: int = 5) -> _native.PointCloud:
    points = np.arange(n * 3, dtype=np.float32).reshape(n, 3)
    colors = np.full((n, 3), 7, dtype=np.uint8)
    return _native.PointCloud(points, colors=colors, origin=(1e6, 2e6, 3.0))


def test_views_alias_the_cloud_without_copying():
    cloud = make_cloud()
    first, second = cloud.points, cloud.points
    assert np.shares_memory(first, second)
    first[0, 0] = 42.0
    assert cloud.points[0, 0] == 42.0
    assert cloud.colors.dtype == np.uint8 and cloud.colors.shape == (5, 3)
    assert cloud.normals is None
    del cloud
    assert first[0, 0] == 42.0  # the view keeps the cloud alive


def test_constructor_checks_shapes_and_lengths():
    with pytest.raises(ValueError, match=r"shape \(N, 3\)"):
        _native.PointCloud(np.zeros((4, 2), dtype=np.float32))
    with pytest.raises(ValueError, match="colors has 2 rows for 4 points"):
        _native.PointCloud(np.zeros((4, 3)), colors=np.zeros((2, 3), dtype=np.uint8))
    with pytest.raises(ValueError, match="finite"):
        make_cloud().origin = (float("nan"), 0, 0)
    assert len(_native.PointCloud(np.zeros((0, 3)))) == 0


def test_bounds_are_absolute_float64():
    low, high = make_cloud().bounds()
    assert low.tolist() == [1e6, 2e6 + 1, 5.0]
    assert high.tolist() == [1e6 + 12, 2e6 + 13, 17.0]
    with pytest.raises(ValueError, match="empty cloud"):
        _native.PointCloud().bounds()


def test_error_types_are_standard_python_types(tmp_path):
    assert issubclass(_native.FormatError, ValueError)
    assert issubclass(_native.IoError, OSError)
    assert issubclass(_native.FormatError, _native.VerdantError)
    (tmp_path / "bad.ply").write_text("ply\nformat ascii 9\n")
    with pytest.raises(_native.FormatError, match="bad.ply"):
        _native.read_cloud(str(tmp_path / "bad.ply"))
    with pytest.raises(_native.IoError, match="No such file"):
        _native.read_cloud(str(tmp_path / "missing.ply"))
    with pytest.raises(ValueError, match="unknown cloud format"):
        _native.ReadOptions().format = "e57"


def test_round_trip_keeps_origin_colour_and_points(tmp_path):
    cloud = make_cloud(100)
    options = _native.PlyWriteOptions()
    options.encoding = "ascii"
    _native.write_ply(cloud, str(tmp_path / "c.ply"), options)
    back, report = _native.read_cloud(str(tmp_path / "c.ply"))
    assert report["encoding"] == "ascii"
    assert back.origin.tolist() == cloud.origin.tolist()
    assert np.array_equal(back.points, cloud.points)
    assert np.array_equal(back.colors, cloud.colors)


def test_progress_callback_reports_and_cancels(tmp_path):
    path = tmp_path / "big.ply"
    n = 300_000
    header = ("ply\nformat ascii 1.0\nelement vertex %d\nproperty float x\nproperty float y\n"
              "property float z\nend_header\n" % n)
    path.write_text(header + "1 2 3\n" * n)
    seen: list[float] = []
    options = _native.ReadOptions()
    options.progress = seen.append  # returns None: keep going
    cloud, _ = _native.read_cloud(str(path), options)
    assert len(cloud) == n and seen[-1] == 1.0
    options.progress = lambda fraction: False
    with pytest.raises(_native.Cancelled):
        _native.read_cloud(str(path), options)

    def explode(fraction):
        raise KeyError("from the callback")

    options.progress = explode
    with pytest.raises(KeyError, match="from the callback"):
        _native.read_cloud(str(path), options)


def test_reads_a_file_written_by_the_tests(tmp_path):
    cloud, report = _native.read_cloud(str(coloured_ply(tmp_path / "c.ply", (10.5, 20.0, 0.0))))
    assert len(cloud) == 4 and report["format"] == "ply"
    assert cloud.origin.tolist() == [10.5, 20.0, 0.0]
    assert cloud.colors[3].tolist() == [128, 128, 128]


def test_defaults_exposed_once():
    assert _native.ReadOptions().drop_non_finite is True
    assert _native.ReadOptions().format == "auto"
    assert _native.PlyWriteOptions().encoding == "binary_little_endian"


def test_replacing_points_keeps_attributes_aligned():
    cloud = make_cloud(5)
    cloud.points = np.ones((5, 3), dtype=np.float32)  # same count: colours stay valid
    assert cloud.colors.shape == (5, 3)
    with pytest.raises(ValueError, match="set those to None first"):
        cloud.points = np.ones((7, 3), dtype=np.float32)
    cloud.colors = None
    cloud.points = np.ones((7, 3), dtype=np.float32)
    assert len(cloud) == 7 and cloud.colors is None


def test_las_like_fields_scalar_fields_and_sensor_pose(tmp_path):
    cloud = make_cloud(3)
    cloud.intensity = np.array([1, 2, 65535])
    cloud.classification = np.array([2, 1, 2], dtype=np.uint8)
    cloud.set_scalar_field("gps_time", np.array([1.5, 2.5, 3.5]))
    pose = np.eye(4)
    pose[:3, 3] = [1e6, 2e6, 10.0]
    cloud.sensor_pose = pose
    assert cloud.intensity.dtype == np.uint16 and cloud.intensity[2] == 65535
    cloud.classification[1] = 6  # a view: writes go to the cloud
    with pytest.raises(ValueError, match="2 values for 3 points"):
        cloud.intensity = np.array([1, 2])
    _native.write_ply(cloud, str(tmp_path / "c.ply"))
    back, _ = _native.read_cloud(str(tmp_path / "c.ply"))
    assert back.classification.tolist() == [2, 6, 2]
    assert back.intensity.tolist() == [1, 2, 65535]
    assert back.scalar_fields["gps_time"].tolist() == [1.5, 2.5, 3.5]
    assert np.array_equal(back.sensor_pose, pose)
    back.set_scalar_field("gps_time", None)
    assert back.scalar_fields == {} and back.return_number is None
    assert "classification" in repr(back)


def test_buffers_kept_for_reuse_go_back_to_the_system_on_request():
    # A voxel grid of 300,000 points sorts them in megabytes of scratch, which the allocator
    # keeps for the next job; a long-lived process (a Blender session) releases it between jobs.
    _native.release_cached_memory()
    rng = np.random.default_rng(3)
    cloud = _native.PointCloud(rng.uniform(0, 10, (300_000, 3)).astype(np.float32))
    options = _native.VoxelGridOptions()
    options.voxel_size_m = 0.05
    _native.voxel_grid(cloud, options)
    kept = _native.cached_memory_bytes()
    assert kept >= 1 << 20
    assert _native.release_cached_memory() == kept
    assert _native.cached_memory_bytes() == 0
    assert _native.release_cached_memory() == 0
