# SPDX-License-Identifier: GPL-3.0-or-later
"""The plant asset library (assets/plants): regenerable from its seed, every growth form as a
light proxy and a full render version, and materials that show each plant's species and
season in a render."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import bpy
import numpy as np
import pytest

from verdant import planting
from verdant.core import assets

ROOT = Path(__file__).resolve().parents[2]


def generator():
    spec = importlib.util.spec_from_file_location("verdant_generate",
                                                  ROOT / "assets" / "plants" / "generate.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_committed_library_is_what_its_seed_makes():
    gen = generator()
    library = ROOT / "assets" / "plants" / "plants.blend"
    stored, rebuilt = gen.check(library)
    assert stored == rebuilt
    seed = bpy.context.scene[gen.SEED_KEY]
    # The digest sees the content: another seed makes other assets.
    gen.build(seed + 1)
    assert gen.digest() != rebuilt


def test_every_kind_has_a_light_proxy_and_a_full_render_version():
    parent = planting.asset_collection(bpy.context.scene)
    proxy = planting._version(parent, planting.PROXY_COLLECTION)
    render = planting._version(parent, planting.RENDER_COLLECTION)
    for collection in (proxy, render):
        ordered = sorted(collection.objects, key=lambda o: o.name)
        # Each kind, then its leaf-off version: the instancing picks 2 * kind + leaf-off.
        assert [(o["verdant_asset"], o["verdant_bare"]) for o in ordered] == \
            [(k, bare) for k in assets.KINDS for bare in (False, True)]
        for full, bare in zip(ordered[::2], ordered[1::2]):
            assert "Verdant Foliage" in full.data.materials
            assert "Verdant Foliage" not in bare.data.materials
            assert len(bare.data.polygons) < len(full.data.polygons)
    for p, r in zip(sorted(proxy.objects, key=lambda o: o.name)[::2],
                    sorted(render.objects, key=lambda o: o.name)[::2]):
        faces_p, faces_r = len(p.data.polygons), len(r.data.polygons)
        assert faces_p <= 400 and faces_r >= 4 * faces_p, (p.name, faces_p, faces_r)
        # 1 m across and 1 m tall, on its origin (the instancing scales it to the species).
        for obj in (p, r):
            co = np.empty(len(obj.data.vertices) * 3)
            obj.data.vertices.foreach_get("co", co)
            co = co.reshape(-1, 3)
            assert -0.03 <= co[:, 2].min() <= 0.05, obj.name
            assert 0.85 <= co[:, 2].max() <= 1.1, obj.name
            assert 0.8 <= np.ptp(co[:, 0]) <= 1.15, obj.name
    names = {m.name for o in render.objects for m in o.data.materials}
    assert names == {"Verdant Bark", "Verdant Foliage", "Verdant Flower"}
    foliage = bpy.data.materials["Verdant Foliage"].node_tree.nodes
    reads = {n.attribute_name: n.attribute_type for n in foliage if n.bl_idname == "ShaderNodeAttribute"}
    assert reads == {planting.LEAF_ATTRIBUTE: "INSTANCER"}


def test_a_missing_or_foreign_library_is_refused_with_what_to_do(tmp_path, monkeypatch):
    monkeypatch.setattr(planting, "LIBRARY", "no-such-library.blend")
    with pytest.raises(FileNotFoundError, match="make assets"):
        planting.asset_collection(bpy.context.scene)
    monkeypatch.undo()
    foreign = tmp_path / "other.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(foreign), check_existing=False)
    bpy.ops.wm.read_homefile(use_empty=True)
    monkeypatch.setattr(planting, "library_path", lambda: foreign)
    with pytest.raises(ValueError, match="not a Verdant plant library"):
        planting.asset_collection(bpy.context.scene)


# --- in a render -------------------------------------------------------------------------------

MAPLE = {"species": "Acer rubrum", "common_name": "red maple", "symbol": "ACRU", "form": "tree",
         "genus": "Acer", "asset": "tree_round", "foliage": "deciduous", "flowering": [3, 4],
         "flower_colour": "white", "autumn_colour": "red", "crown_diameter_m": 8.0,
         "height_m": 8.0, "planting_height_m": 3.0, "planting_size": "cal-5cm",
         "x": 0.0, "y": 0.0, "z": 0.0, "rotation_deg": 0.0}


def one_plant(tmp_path, plant=MAPLE, season="summer"):
    import json

    path = tmp_path / "layout.json"
    path.write_text(json.dumps({"origin": [0.0, 0.0, 0.0], "plants": [plant]}))
    return planting.instance_layout(bpy.context.scene, path,
                                    appearance={"season": season, "plant_size": "mature"})


def top_view(tmp_path, name, size=10.0):
    """A top-down orthographic render (transparent film, white sun): RGBA pixels."""
    scene = bpy.context.scene
    if scene.camera is None:
        camera = bpy.data.objects.new("top", bpy.data.cameras.new("top"))
        camera.data.type = "ORTHO"
        camera.data.ortho_scale = size
        camera.location = (0.0, 0.0, 30.0)
        scene.collection.objects.link(camera)
        scene.camera = camera
        sun = bpy.data.objects.new("sun", bpy.data.lights.new("sun", "SUN"))
        sun.data.energy = 4.0
        scene.collection.objects.link(sun)
        scene.render.engine = "CYCLES"
        scene.cycles.samples = 4
        scene.cycles.use_denoising = False
        scene.cycles.device = "CPU"
        scene.render.film_transparent = True
        scene.render.resolution_x = scene.render.resolution_y = 40
        scene.render.image_settings.file_format = "PNG"
        scene.render.image_settings.color_mode = "RGBA"
    scene.render.filepath = str(tmp_path / f"{name}.png")
    bpy.ops.render.render(write_still=True)
    image = bpy.data.images.load(str(tmp_path / f"{name}.png"))
    pixels = np.array(image.pixels[:]).reshape(40, 40, 4)
    bpy.data.images.remove(image)
    return pixels


def coverage(pixels):
    return float((pixels[..., 3] > 0.5).mean())


def mean_colour(pixels):
    solid = pixels[..., 3] > 0.5
    return pixels[solid, :3].mean(axis=0)


def test_renders_show_the_full_assets_and_the_viewport_the_proxies(tmp_path):
    grass = {**MAPLE, "species": "Miscanthus sinensis", "genus": "Miscanthus", "form": "grass",
             "asset": "grass_clump", "crown_diameter_m": 8.0, "height_m": 8.0}
    obj = one_plant(tmp_path, grass)
    full = coverage(top_view(tmp_path, "render"))
    # The same render with the proxy in place of the render version: a solid cone from above.
    group = obj.modifiers[0].node_group
    switch = next(n for n in group.nodes if n.bl_idname == "GeometryNodeSwitch")
    proxy = group.nodes[planting.PROXY_COLLECTION]
    group.links.new(proxy.outputs[0], planting._socket(switch.inputs, "False", "GEOMETRY"))
    solid = coverage(top_view(tmp_path, "proxy"))
    assert solid > 0.3
    assert full < 0.7 * solid  # blades, not a cone


def test_the_season_shows_in_the_render(tmp_path):
    obj = one_plant(tmp_path, season="summer")
    summer = top_view(tmp_path, "summer")
    planting.refresh(obj, {"season": "autumn", "plant_size": "mature"})
    autumn = top_view(tmp_path, "autumn")
    planting.refresh(obj, {"season": "winter", "plant_size": "mature"})
    winter = top_view(tmp_path, "winter")
    g, a = mean_colour(summer), mean_colour(autumn)
    assert g[1] > g[0] and g[1] > g[2]  # green leaves
    assert a[0] > a[1]                  # red autumn leaves (the species' autumn colour)
    # Bare in winter: from above, only branches and trunk (the leaf-off version).
    assert coverage(winter) < 0.25 * coverage(summer)
    assert coverage(summer) > 0.2


def test_season_and_year_one_settings_update_the_plants_in_place(tmp_path):
    scene = bpy.context.scene
    obj = one_plant(tmp_path)

    def values(name, width):
        out = np.zeros(len(obj.data.vertices) * width, dtype=np.float32)
        field = {1: "value", 3: "vector", 4: "color"}[width]
        obj.data.attributes[name].data.foreach_get(field, out)
        return out.reshape(-1, width) if width > 1 else out

    assert values(planting.LEAF_OFF_ATTRIBUTE, 1)[0] == 0
    scene.verdant.render.season = "winter"      # the panel's setting: an update, not a rebuild
    assert bpy.data.objects[planting.PLANTS_OBJECT] == obj
    assert values(planting.LEAF_OFF_ATTRIBUTE, 1)[0] == 1
    scene.verdant.render.season = "spring"
    assert values(planting.FLOWER_ATTRIBUTE, 4)[0, 3] == 1  # in flower in March-April
    mature = values(planting.SCALE_ATTRIBUTE, 3)[0, 2]
    assert mature == pytest.approx(8.0, rel=0.13)
    scene.verdant.render.plant_size = "planting"            # the "year one" view
    planted = values(planting.SCALE_ATTRIBUTE, 3)[0]
    assert planted[2] == pytest.approx(mature * 3.0 / 8.0, rel=1e-5)
    assert planted[0] == pytest.approx(values(planting.SCALE_ATTRIBUTE, 3)[0, 1])


def test_the_object_index_pass_counts_the_plants_and_nothing_else(tmp_path):
    from verdant import render

    obj = one_plant(tmp_path)
    bpy.ops.mesh.primitive_plane_add(size=30.0)
    ground = bpy.context.active_object
    _, bounds = render.stage_views(bpy.context.scene, [ground], 2, 48, 27)
    images, shares = render.shoot_views(bpy.context.scene, bounds, tmp_path / "shots", True)
    assert set(images) == set(shares) == {"birdseye", "eye_level"}
    assert shares["birdseye"] > 0.01
    obj.hide_render = True  # the same views without the plant: no plant pixel
    _, hidden = render.shoot_views(bpy.context.scene, bounds, tmp_path / "shots", True)
    assert hidden == {"birdseye": 0.0, "eye_level": 0.0}
    assert sorted(p.name for p in (tmp_path / "shots").iterdir()) == ["birdseye.png",
                                                                      "eye_level.png"]
