# SPDX-License-Identifier: GPL-3.0-or-later
from __future__ import annotations

import numpy as np
import pytest

from datasets import shared_file
from samples import bad_files, coloured_ply
from verdant import _native
from verdant.core import errors, ingest


def test_ingest_writes_a_ply_that_keeps_the_origin(tmp_path):
    source = coloured_ply(tmp_path / "in.ply", origin=(612345.125, 4512345.5, 80.0))
    report = ingest.ingest_file(source, tmp_path / "out.ply")
    assert report["points"] == 4
    assert report["has_color"] is True and report["has_normals"] is False
    assert report["units"] == "unknown"
    assert report["bounds"] == {"min": [612345.125, 4512345.5, 80.0],
                                "max": [612346.125, 4512346.5, 80.5]}
    back, _ = _native.read_cloud(str(tmp_path / "out.ply"))
    assert back.origin.tolist() == [612345.125, 4512345.5, 80.0]
    assert b"obj_info verdant_origin 612345.125 4512345.5 80" in (tmp_path / "out.ply").read_bytes()


def test_known_units_are_converted_to_metres(tmp_path):
    source = coloured_ply(tmp_path / "ft.ply", origin=(1000.0, 2000.0, 0.0))
    report = ingest.ingest_file(source, tmp_path / "m.ply", {"units": "ft"})
    assert report["units"] == "m" and report["source_units"] == "ft"
    assert report["bounds"]["min"] == pytest.approx([304.8, 609.6, 0.0])
    assert report["bounds"]["max"] == pytest.approx([305.1048, 609.9048, 0.1524])
    us = ingest.ingest_file(source, tmp_path / "us.ply", {"units": "us-ft"})
    assert us["bounds"]["min"][0] == pytest.approx(1000.0 * 1200.0 / 3937.0)
    with pytest.raises(errors.UsageError, match="unknown units 'yards'"):
        ingest.ingest_file(source, tmp_path / "y.ply", {"units": "yards"})
    with pytest.raises(errors.UsageError, match="unknown ingest option"):
        ingest.ingest_file(source, tmp_path / "y.ply", {"colour": True})


@pytest.mark.parametrize(
    "name, error, message",
    [
        ("empty", errors.FormatError, "empty"),
        ("truncated", errors.FormatError, "truncated"),
        ("wrong_header", errors.FormatError, "header line"),
        ("directory", errors.IoError, "is a directory"),
        ("all_nan", errors.EmptyInputError, "no finite points"),
        ("unknown_format", errors.FormatError, "not a point-cloud format"),
    ],
)
def test_bad_files_get_a_clear_error_and_no_output(tmp_path, name, error, message):
    path = bad_files(tmp_path / "bad")[name]
    out = tmp_path / "out.ply"
    with pytest.raises(error, match=message):
        ingest.ingest_file(path, out)
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir()] == ["bad"]  # no temporary file either


def test_real_stanford_scan(tmp_path):
    path = shared_file("stanford-bunny-scans/bun000.ply")
    report = ingest.ingest_file(path, tmp_path / "bun000.ply")
    assert report["points"] == 40256
    assert report["read"]["ignored"] == ["range_grid"]
    reference = np.loadtxt(path, skiprows=24, max_rows=40256, dtype=np.float32)
    assert report["bounds"]["min"] == pytest.approx(reference.min(axis=0).tolist(), abs=0)
    assert report["bounds"]["max"] == pytest.approx(reference.max(axis=0).tolist(), abs=0)


def test_real_organized_kinect_pcd(tmp_path):
    import open3d  # the independent reader for the count of finite points

    path = shared_file("pcl-test/office1.pcd")
    report = ingest.ingest_file(path, tmp_path / "office1.ply")
    expected = np.asarray(open3d.io.read_point_cloud(str(path), remove_nan_points=True).points)
    assert report["points"] == len(expected) == 254456
    assert report["read"]["width"] == 640 and report["read"]["height"] == 480
    assert report["read"]["dropped_non_finite"] == 640 * 480 - len(expected)
    assert report["has_color"] is True
    assert report["bounds"]["min"] == pytest.approx(expected.min(axis=0).tolist(), abs=1e-6)


def test_autzen_feet_become_metres_from_its_wkt(tmp_path):
    path = shared_file("pdal-autzen/autzen_trim.las")
    report = ingest.ingest_file(path, tmp_path / "autzen.ply")
    assert report["points"] == 110000
    assert report["source_units"] == "ft" and report["units"] == "m"
    header = report["read"]["header_bounds"]
    # Heights in feet like the plan coordinates (the WKT has no vertical CRS; a warning says so).
    assert report["bounds"]["min"] == pytest.approx([v * 0.3048 for v in header["min"]], abs=0.01)
    assert report["bounds"]["max"] == pytest.approx([v * 0.3048 for v in header["max"]], abs=0.01)
    assert any("no vertical unit" in w for w in report["warnings"])
    back, _ = _native.read_cloud(str(tmp_path / "autzen.ply"))
    assert back.classification is not None and back.intensity is not None
    assert (back.classification == 2).sum() > 10000


def test_units_given_by_the_user_win(tmp_path):
    path = shared_file("pdal-autzen/autzen_trim.las")
    report = ingest.ingest_file(path, tmp_path / "a.ply", {"units": "unknown"})
    assert report["units"] == "unknown"
    assert report["bounds"]["min"] == pytest.approx(report["read"]["header_bounds"]["min"], abs=0.01)


def test_reprojection_through_proj(tmp_path):
    path = shared_file("pdal-autzen/autzen_trim.las")
    report = ingest.ingest_file(path, tmp_path / "utm.ply", {"crs": "EPSG:32610"})
    assert report["units"] == "m" and report["crs"]["epsg"] == 32610
    low, high = report["bounds"]["min"], report["bounds"]["max"]
    # Autzen Stadium, Eugene, Oregon, in UTM 10N: about 494 km E, 4877 km N; heights in metres.
    assert 493_000 < low[0] < high[0] < 496_000
    assert 4_876_000 < low[1] < high[1] < 4_879_000
    assert 120 < low[2] < high[2] < 160
    with pytest.raises(errors.UsageError, match="no CRS"):
        ingest.ingest_file(coloured_ply(tmp_path / "c.ply"), tmp_path / "x.ply",
                           {"crs": "EPSG:32610"})
    with pytest.raises(ValueError, match="PROJ cannot"):
        ingest.ingest_file(path, tmp_path / "y.ply", {"crs": "EPSG:999999"})


def test_topography_is_already_in_metres(tmp_path):
    path = shared_file("lidr-extdata/Topography.las")
    report = ingest.ingest_file(path, tmp_path / "t.ply")
    assert report["units"] == "m" and report["source_units"] == "m"
    assert report["crs"]["epsg"] == 2949
    assert report["bounds"]["min"][2] == pytest.approx(report["read"]["header_bounds"]["min"][2],
                                                      abs=1e-3)


def test_laz_gets_a_way_out(tmp_path):
    path = shared_file("lidr-extdata/Topography.laz")
    with pytest.raises(errors.FormatError, match="convert it to LAS"):
        ingest.ingest_file(path, tmp_path / "t.ply")


def test_preprocessing_steps_run_in_order_and_report(tmp_path):
    path = shared_file("pdal-autzen/autzen_trim.las")
    report = ingest.ingest_file(path, tmp_path / "a.ply", {
        "outliers": "statistical", "voxel_size_m": 0.5, "normals": "estimate",
        "normal_orientation": "up", "ground": "smrf"})
    steps = report["preprocess"]
    assert list(steps) == ["outliers", "voxel_grid", "normals", "ground"]
    assert steps["voxel_grid"]["input_points"] == steps["outliers"]["kept"]
    assert report["points"] == steps["voxel_grid"]["voxels"]
    assert steps["normals"]["orientation"] == "up"
    back, _ = _native.read_cloud(str(tmp_path / "a.ply"))
    assert back.has_normals and (back.normals[:, 2] >= 0).all()
    assert set(np.unique(back.classification)) == {1, 2}


def test_crop_box_and_its_errors(tmp_path):
    source = coloured_ply(tmp_path / "c.ply", origin=(1000.0, 2000.0, 0.0))
    report = ingest.ingest_file(source, tmp_path / "o.ply",
                                {"crop_box": [999, 1999, -1, 1000.5, 2000.5, 1]})
    assert report["points"] == 1 and report["preprocess"]["crop"]["removed"] == 3
    with pytest.raises(errors.EmptyInputError, match="no points left after preprocessing"):
        ingest.ingest_file(source, tmp_path / "o.ply", {"crop_box": [0, 0, 0, 1, 1, 1]})
    with pytest.raises(errors.UsageError, match="six finite numbers"):
        ingest.ingest_file(source, tmp_path / "o.ply", {"crop_box": [0, 0, 0]})
    with pytest.raises(errors.UsageError, match="voxel_size_m"):
        ingest.ingest_file(source, tmp_path / "o.ply", {"voxel_size_m": -1.0})
    with pytest.raises(errors.UsageError, match="normal_orientation"):
        ingest.ingest_file(source, tmp_path / "o.ply", {"normal_orientation": "sideways"})
