# SPDX-License-Identifier: GPL-3.0-or-later
"""The Import Terrain operator and the terrain in headless renders: geometry, origin, colours,
and bad files that must not crash Blender."""

from __future__ import annotations

import bpy
import numpy as np
import pytest

from verdant import _native, headless, scan_objects
from verdant.core import demo_site, surface


def make_terrain(tmp_path, origin=(500000.0, 4000000.0, 20.0)):
    rng = np.random.default_rng(1)
    x, y = rng.uniform(0, 20, 8000), rng.uniform(0, 10, 8000)
    points = np.column_stack([x, y, 0.1 * x + np.sin(y)])
    colours = np.tile(np.array([[40, 160, 60]], dtype=np.uint8), (len(points), 1))
    cloud = _native.PointCloud(points, colors=colours, origin=origin)
    path = tmp_path / "site.ply"
    _native.write_ply(cloud, str(path), _native.PlyWriteOptions())
    surface.mesh_file(path, tmp_path / "terrain.ply", {"ground": "all"})
    return tmp_path / "terrain.ply"


def test_terrain_imports_with_faces_colours_and_origin(tmp_path):
    path = make_terrain(tmp_path)
    expected = surface.read_mesh(path)
    assert bpy.ops.verdant.import_terrain(filepath=str(path)) == {"FINISHED"}
    obj = bpy.data.objects["terrain"]
    assert obj[scan_objects.OBJECT_KIND_KEY] == "terrain"
    assert len(obj.data.polygons) == len(expected["triangles"])
    assert len(obj.data.vertices) == len(expected["vertices"])
    assert list(obj[scan_objects.OBJECT_ORIGIN_KEY]) == [500000.0, 4000000.0, 20.0]
    assert list(bpy.context.scene[scan_objects.SITE_ORIGIN_KEY]) == [500000.0, 4000000.0, 20.0]
    colour = obj.data.color_attributes[scan_objects.COLOR_ATTRIBUTE]
    rgba = np.empty(len(obj.data.vertices) * 4, dtype=np.float32)
    colour.data.foreach_get("color_srgb", rgba)
    assert np.allclose(rgba.reshape(-1, 4)[:, :3] * 255, [40, 160, 60], atol=1)
    assert scan_objects.CONFIDENCE_ATTRIBUTE in obj.data.attributes
    # Faces point up, as the mesher wrote them.
    normals = np.empty(len(obj.data.polygons) * 3, dtype=np.float32)
    obj.data.polygons.foreach_get("normal", normals)
    assert (normals.reshape(-1, 3)[:, 2] > 0).all()


@pytest.mark.parametrize("content, message", [
    (b"", "not a PLY file"),
    (b"ply\nformat ascii 1.0\nelement vertex 0\nend_header\n", "binary_little_endian"),
    (b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
     b"property float z\nend_header\n\x00\x00", "ends inside element vertex"),
])
def test_bad_terrain_files_are_reported_not_crashed(tmp_path, content, message):
    path = tmp_path / "bad.ply"
    path.write_bytes(content)
    with pytest.raises(RuntimeError, match=message):
        bpy.ops.verdant.import_terrain(filepath=str(path))
    assert not scan_objects.terrain_objects(bpy.context.scene)


def test_headless_render_of_a_meshed_scene_shows_the_terrain(tmp_path):
    demo_site.generate(tmp_path / "site", seed=3, density_per_m2=4.0)
    scene_file = tmp_path / "demo.toml"
    scene_file.write_text(
        '[scene]\nname = "tiny"\n[ingest]\ninputs = ["site/drone_lidar.ply"]\nunits = "m"\n'
        '[mesh]\nmethod = "terrain"\n'
        "[render]\nsamples = 2\nresolution_x = 96\nresolution_y = 54\n"
    )
    report = headless.render_scene(scene_file, tmp_path / "out")
    assert report["stages"]["mesh"]["triangles"] > 1000
    assert report["render"]["objects"] == ["terrain"]
    scans = scan_objects.scan_objects(bpy.context.scene)
    assert scans and all(obj.hide_render for obj in scans)
