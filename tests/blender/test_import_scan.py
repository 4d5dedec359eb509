# SPDX-License-Identifier: GPL-3.0-or-later
"""The Import Scan operator: real files, origins, colours, and bad files that must not crash."""

from __future__ import annotations

import bpy
import numpy as np
import pytest

from datasets import shared_file
from samples import COLOURED_POINTS, bad_files, coloured_ply
from verdant import _native, flow, scan_objects


def imported(name: str) -> bpy.types.Object:
    return bpy.data.objects[name]


def vertex_array(obj: bpy.types.Object) -> np.ndarray:
    co = np.empty(len(obj.data.vertices) * 3, dtype=np.float32)
    obj.data.vertices.foreach_get("co", co)
    return co.reshape(-1, 3)


def test_real_bunny_scan_becomes_a_point_mesh():
    path = shared_file("stanford-bunny-scans/bun000.ply")
    assert bpy.ops.verdant.import_scan(filepath=str(path)) == {"FINISHED"}
    obj = imported("bun000")
    cloud, _ = _native.read_cloud(str(path))
    assert len(obj.data.vertices) == 40256 and len(obj.data.polygons) == 0
    assert np.array_equal(vertex_array(obj), cloud.points)
    assert obj[scan_objects.OBJECT_KIND_KEY] == "scan"
    assert obj.modifiers[scan_objects.POINTS_MODIFIER].node_group.name == "Verdant Scan Points"
    assert bpy.context.view_layer.objects.active == obj and obj.select_get()


def test_real_kinect_pcd_keeps_its_colours():
    path = shared_file("pcl-test/office1.pcd")
    assert bpy.ops.verdant.import_scan(filepath=str(path)) == {"FINISHED"}
    obj = imported("office1")
    cloud, report = _native.read_cloud(str(path))
    assert len(obj.data.vertices) == len(cloud) == report["points_in_file"] - report["dropped_non_finite"]
    attribute = obj.data.color_attributes[scan_objects.COLOR_ATTRIBUTE]
    assert attribute.domain == "POINT" and attribute.data_type == "FLOAT_COLOR"
    rgba = np.empty(len(cloud) * 4, dtype=np.float32)
    attribute.data.foreach_get("color_srgb", rgba)
    stored = np.round(rgba.reshape(-1, 4)[:, :3] * 255).astype(np.uint8)
    assert np.array_equal(stored, cloud.colors)


def test_survey_origin_is_kept_in_double_precision(tmp_path):
    first = coloured_ply(tmp_path / "first.ply", origin=(612345.25, 4512345.5, 80.0))
    second = coloured_ply(tmp_path / "second.ply", origin=(612355.75, 4512340.5, 81.0))
    bpy.ops.verdant.import_scan(filepath=str(first))
    bpy.ops.verdant.import_scan(filepath=str(second))
    scene = bpy.context.scene
    assert list(scene[scan_objects.SITE_ORIGIN_KEY]) == [612345.0, 4512346.0, 80.0]
    assert list(imported("second")[scan_objects.OBJECT_ORIGIN_KEY]) == [612355.75, 4512340.5, 81.0]
    assert tuple(imported("second").location) == pytest.approx((10.75, -5.5, 1.0))
    assert tuple(imported("first").location) == pytest.approx((0.25, -0.5, 0.0))
    colours = imported("first").data.color_attributes["Col"]
    # sRGB in, scene-linear stored, sRGB out: equal to well within one 8-bit step.
    assert tuple(colours.data[0].color_srgb) == pytest.approx((1.0, 0.0, 0.0, 1.0), abs=1e-3)
    assert len(scan_objects.scan_objects(scene)) == 2


def test_units_setting_converts_feet_to_metres(tmp_path):
    bpy.context.scene.verdant.units = "ft"
    bpy.ops.verdant.import_scan(filepath=str(coloured_ply(tmp_path / "ft.ply")))
    co = vertex_array(imported("ft"))
    expected = np.array([p for p, _ in COLOURED_POINTS], dtype=np.float32) * np.float32(0.3048)
    assert np.allclose(co, expected)


@pytest.mark.parametrize(
    "name, message",
    [
        ("empty", "empty"),
        ("truncated", "truncated"),
        ("wrong_header", "header line"),
        ("directory", "is a directory"),
        ("all_nan", "no finite points"),
        ("unknown_format", "not a point-cloud format"),
    ],
)
def test_bad_files_are_reported_not_crashed(tmp_path, name, message):
    path = bad_files(tmp_path)[name]
    objects_before = len(bpy.data.objects)
    # An operator that reports an error raises RuntimeError when called from Python.
    with pytest.raises(RuntimeError, match=message):
        bpy.ops.verdant.import_scan(filepath=str(path))
    assert len(bpy.data.objects) == objects_before
    assert scan_objects.SITE_ORIGIN_KEY not in bpy.context.scene
    # Blender is still fine: a good file imports right after.
    assert bpy.ops.verdant.import_scan(filepath=str(coloured_ply(tmp_path / "ok.ply"))) == {"FINISHED"}


def test_poll_refuses_outside_object_mode(tmp_path):
    bpy.ops.verdant.import_scan(filepath=str(coloured_ply(tmp_path / "a.ply")))
    bpy.ops.object.mode_set(mode="EDIT")
    assert not bpy.ops.verdant.import_scan.poll()
    bpy.ops.object.mode_set(mode="OBJECT")
    assert bpy.ops.verdant.import_scan.poll()


def test_real_las_survey_is_imported_in_metres():
    path = shared_file("pdal-autzen/autzen_trim.las")
    assert bpy.ops.verdant.import_scan(filepath=str(path)) == {"FINISHED"}
    obj = imported("autzen_trim")
    assert len(obj.data.vertices) == 110000
    # International feet in the file's CRS (1,177.46 ft across), converted to metres.
    extent = np.ptp(vertex_array(obj), axis=0)
    assert extent[0] == pytest.approx(1177.46 * 0.3048, abs=0.01)


def test_rgbd_frames_are_registered_into_one_walk(tmp_path):
    from verdant.core import demo_kinect, demo_site

    folder = tmp_path / "walk"
    demo_kinect.generate_walk(folder, demo_site.DemoSite(), (0.0, 0.0, 0.0), frames=6, span=0.2)
    settings = bpy.context.scene.verdant
    settings.rgbd_path = str(folder / "rgb.txt")  # any file of the folder names the folder
    settings.rgbd_step = 2
    assert bpy.ops.verdant.import_rgbd() == {"FINISHED"}
    obj = imported("walk")
    assert obj[scan_objects.OBJECT_KIND_KEY] == "scan"
    report = flow.recalled(bpy.context.scene, "rgbd")
    assert report["frames"] == 3 and report["object"] == obj.name  # 6 frames, every 2nd
    assert len(obj.data.vertices) == report["points"] > 10000
    # A few metres of the park in front of the camera, in the first frame's coordinates.
    extent = np.ptp(vertex_array(obj), axis=0)
    assert extent.max() < 10.0 and report["pose_graph"]["converged"]
    # Stood upright at the 3D cursor: the camera's forward (+z) is the scene's +y, its down
    # (+y) the scene's -z.
    assert tuple(obj.matrix_world.translation) == pytest.approx(
        tuple(bpy.context.scene.cursor.location))
    assert tuple(obj.matrix_world.col[2][:3]) == pytest.approx((0, 1, 0), abs=1e-6)
    assert tuple(obj.matrix_world.col[1][:3]) == pytest.approx((0, 0, -1), abs=1e-6)


def test_rgbd_import_refuses_what_is_not_frames(tmp_path):
    settings = bpy.context.scene.verdant
    assert not bpy.ops.verdant.import_rgbd.poll()  # nothing chosen
    settings.rgbd_path = str(tmp_path / "nothing.mkv")
    with pytest.raises(RuntimeError, match="neither a recording"):
        bpy.ops.verdant.import_rgbd()
    cloud = coloured_ply(tmp_path / "one.ply")
    settings.rgbd_path = str(cloud)  # a folder holding a cloud, not frames
    with pytest.raises(RuntimeError, match="no frames found"):
        bpy.ops.verdant.import_rgbd()
    assert not scan_objects.scan_objects(bpy.context.scene)
