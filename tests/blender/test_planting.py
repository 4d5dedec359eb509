# SPDX-License-Identifier: GPL-3.0-or-later
"""A layout's plants as geometry-node instances on the terrain: one instance per plant, standing
on the terrain, sized and turned as the layout says; a second layout replaces the first."""

from __future__ import annotations

import json
import math

import bpy
import numpy as np
import pytest

from verdant import planting
from verdant.core import assets, layout, site


def layout_file(tmp_path, seed=1):
    side = 60.0
    ring = [[0, 0], [side, 0], [side, side], [0, side], [0, 0]]
    plan = {"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"zone": "lawn"},
         "geometry": {"type": "Polygon", "coordinates": [ring]}}]}
    (tmp_path / "plan.geojson").write_text(json.dumps(plan))
    site.site_file(tmp_path / "plan.geojson", tmp_path / "zones.json",
                   {**site.default_options(), "units": "m"})
    out = tmp_path / f"layout_{seed}.json"
    layout.layout_file(tmp_path / "zones.json", out, {"zone": "9a", "light": "full-sun",
                                                      "region": "yangtze-delta"},
                       {"seed": seed}, database=tmp_path / "plants.sqlite")
    return out


def test_every_plant_is_one_instance_of_its_asset(tmp_path):
    path = layout_file(tmp_path)
    doc = json.loads(path.read_text())
    obj = planting.instance_layout(bpy.context.scene, path)
    assert len(obj.data.vertices) == len(doc["plants"])
    assert planting.instance_count(obj) == len(doc["plants"])
    kinds = np.empty(len(doc["plants"]), dtype=np.int32)
    obj.data.attributes[planting.KIND_ATTRIBUTE].data.foreach_get("value", kinds)
    # The asset the layout names for each plant's species, from the library's proxies.
    assert kinds.tolist() == [assets.KINDS.index(p["asset"]) for p in doc["plants"]]
    depsgraph = bpy.context.evaluated_depsgraph_get()
    # (An instance of the iteration lives only until the next: read it there.)
    shown = [(inst.object.original.name, inst.object.original["verdant_asset"],
              tuple(inst.matrix_world.to_scale())) for inst in depsgraph.object_instances
             if inst.is_instance and inst.parent.original == obj]
    assert all(name.endswith(".proxy") for name, _, _ in shown)
    assert [asset for _, asset, _ in shown] == [p["asset"] for p in doc["plants"]]
    # Instances are scaled to the crown and height the layout gives, each a little different
    # (within 8 % across, 12 % up) and the same each time.
    heights = np.array([scale[2] for _, _, scale in shown])
    crowns = np.array([scale[0] for _, _, scale in shown])
    mature = np.array([p["height_m"] for p in doc["plants"]])
    across = np.array([p["crown_diameter_m"] for p in doc["plants"]])
    assert np.all(np.abs(crowns / across - 1) <= 0.08 + 1e-6)
    assert np.all(np.abs(heights / mature - 1) <= 0.125)
    assert np.std(heights / mature) > 0.005  # not all alike
    again = planting.instance_layout(bpy.context.scene, path)
    repeat = np.empty(len(doc["plants"]) * 3, dtype=np.float32)
    again.data.attributes[planting.SCALE_ATTRIBUTE].data.foreach_get("vector", repeat)
    assert np.allclose(np.sort(repeat.reshape(-1, 3)[:, 2]), np.sort(heights), atol=1e-4)
    # One object for all the plants, not one per plant.
    assert sum(1 for o in bpy.data.objects if o.name.startswith("Verdant Plants")) == 1


def test_a_new_layout_replaces_the_old_in_place(tmp_path):
    first = planting.instance_layout(bpy.context.scene, layout_file(tmp_path, seed=1))
    first_count = planting.instance_count(first)
    second_path = layout_file(tmp_path, seed=2)
    second = planting.instance_layout(bpy.context.scene, second_path)
    assert planting.instance_count(second) == len(json.loads(second_path.read_text())["plants"])
    assert sum(1 for o in bpy.data.objects if o.name.startswith("Verdant Plants")) == 1
    assert first_count > 0


def test_existing_trees_stand_with_the_plants_at_their_measured_size(tmp_path):
    path = layout_file(tmp_path)
    doc = json.loads(path.read_text())
    doc["existing_trees"] = [{"x": 5.0, "y": 5.0, "z": 0.0, "crown_diameter_m": 9.0,
                              "height_m": 13.5, "species": None},
                             {"x": 9.0, "y": 9.0, "z": 0.0, "crown_diameter_m": 0.0,
                              "height_m": 0.0, "species": None}]  # no size: not drawn
    path.write_text(json.dumps(doc))
    obj = planting.instance_layout(bpy.context.scene, path)
    assert planting.instance_count(obj) == len(doc["plants"]) + 1
    depsgraph = bpy.context.evaluated_depsgraph_get()
    heights = [round(inst.matrix_world.to_scale()[2], 3) for inst in depsgraph.object_instances
               if inst.is_instance and inst.parent.original == obj]
    assert 13.5 in heights


def test_a_layout_without_plants_is_refused(tmp_path):
    empty = tmp_path / "empty.json"
    empty.write_text(json.dumps({"origin": [0, 0, 0], "plants": []}))
    with pytest.raises(ValueError, match="no plants"):
        planting.instance_layout(bpy.context.scene, empty)


def test_headless_render_of_a_planted_scene(tmp_path):
    from verdant import headless
    from verdant.core import demo_site

    demo_site.generate(tmp_path / "site", seed=7, density_per_m2=20.0)
    scene_file = tmp_path / "planted.toml"
    scene_file.write_text(
        '[scene]\nname = "planted"\nseed = 3\n[ingest]\ninputs = ["site/drone_lidar.ply"]\n'
        'units = "m"\n[mesh]\n[plants]\nzone = "9a"\nlight = "full-sun"\n'
        'region = "yangtze-delta"\nhabitat = "park"\n'
        f'database = "{tmp_path / "plants.sqlite"}"\n'
        '[site]\nplan = ["site/site_plan.geojson"]\n[layout]\n'
        "[render]\nsamples = 2\nresolution_x = 96\nresolution_y = 54\n")
    report = headless.render_scene(scene_file, tmp_path / "out")
    doc = json.loads((tmp_path / "out" / "layout" / "layout.json").read_text())
    # The plants and the park's four existing trees.
    assert len(doc["existing_trees"]) == 4
    assert report["render"]["plant_instances"] == len(doc["plants"]) + 4 > 4
    # The park's building as a block on its footprint, as tall as the survey saw it.
    assert report["render"]["buildings"] == 1
    block = bpy.data.objects["Verdant Buildings"]
    assert block.dimensions.z == pytest.approx(demo_site.DemoSite().building_height_m, abs=0.5)
    assert (tmp_path / "out" / "render" / "birdseye.png").exists()
    assert (tmp_path / "out" / "render" / "eye_level.png").exists()
    text = (tmp_path / "out" / "report.md").read_text()
    assert "## Layout" in text and "plant instances" in text
    # The object-index pass: plants on a real share of the bird's-eye pixels, more of the
    # visitor's view (they stand in front of the lens), and the masks cleaned up.
    share = report["render"]["plant_share"]
    print("plant share", share)
    assert 0.03 < share["birdseye"] < 0.6 and share["eye_level"] > share["birdseye"]
    assert "object-index pass" in text
    assert not (tmp_path / "out" / "render" / ".plant-masks").exists()
