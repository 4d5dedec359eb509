# SPDX-License-Identifier: GPL-3.0-or-later
"""The panels' flow, operator by operator, on a small synthetic site: settings that come from
the scene-file schema, registration of scan objects, the terrain, the zones, the planting with
Generate / Optimise / Re-seed, the plan export and the renders; and bad input, which must give
an error report and change nothing."""

from __future__ import annotations

import csv
import json
import math

import bpy
import numpy as np
import pytest
from mathutils import Matrix

from verdant import flow, planting, properties, scan_objects
from verdant.core import assets, registration
from verdant.core import scene as core_scene
from verdant.core.native import _native

ORIGIN = (512000.0, 3500000.0, 3.0)  # UTM-sized, so float32 alone would lose the detail


def site_cloud(seed=0, n=40000, noise=0.003, x_within=(0.0, 40.0)):
    """A 40 m x 30 m lawn with relief, a 6 m x 4 m block and a low wall (so registration has
    something to hold on to in every direction), green, the block grey; the part of it whose x
    lies within `x_within`."""
    rng = np.random.default_rng(seed)
    x, y = rng.uniform(0, 40, n), rng.uniform(0, 30, n)
    z = 0.4 * np.sin(x / 6.0) + 0.3 * np.cos(y / 5.0)
    colours = np.tile(np.array([[70, 150, 60]], dtype=np.uint8), (n, 1))
    block = (x > 10) & (x < 16) & (y > 8) & (y < 12)
    z[block] += 3.0
    colours[block] = (150, 150, 150)
    wall = (x > 25) & (x < 25.4) & (y > 5) & (y < 25)
    z[wall] += 1.2
    points = np.column_stack([x, y, z + rng.normal(0, noise, n)])
    inside = (x >= x_within[0]) & (x <= x_within[1])
    return _native.PointCloud(points[inside], colors=colours[inside], origin=ORIGIN)


def add_scan(name, cloud):
    return scan_objects.cloud_to_object(bpy.context, cloud, name, f"{name}.ply", 0.05)


def use_work_folder(tmp_path):
    bpy.context.scene.verdant.work_dir = str(tmp_path / "work")
    return tmp_path / "work"


def site_plan(tmp_path):
    def square(x0, y0, w, h):
        return [[x0, y0], [x0 + w, y0], [x0 + w, y0 + h], [x0, y0 + h], [x0, y0]]

    origin_x, origin_y = ORIGIN[0], ORIGIN[1]
    features = [{"type": "Feature", "properties": {"zone": zone},
                 "geometry": {"type": "Polygon", "coordinates": [
                     [[origin_x + px, origin_y + py] for px, py in ring]]}}
                for zone, ring in (("lawn", square(0, 0, 40, 30)),
                                   ("building", square(10, 8, 6, 4)),
                                   ("path", square(0, 14, 40, 2)))]
    path = tmp_path / "plan.geojson"
    path.write_text(json.dumps({"type": "FeatureCollection", "features": features}))
    return path


def plan_ready(tmp_path):
    """A scene with the site's scan, its terrain and its zones from the site plan."""
    use_work_folder(tmp_path)
    add_scan("survey", site_cloud())
    settings = bpy.context.scene.verdant
    settings.mesh.ground = "all"
    assert bpy.ops.verdant.make_terrain() == {"FINISHED"}
    settings.site_source = "PLAN"
    settings.site_plan = str(site_plan(tmp_path))
    settings.site.units = "m"
    assert bpy.ops.verdant.find_zones() == {"FINISHED"}
    settings.plants.zone = "9a"
    settings.plants.light = "full-sun"
    settings.plants.region = "yangtze-delta"
    settings.plants.database = str(tmp_path / "plants.sqlite")
    return settings


def test_settings_defaults_bounds_and_choices_come_from_the_schema():
    settings = bpy.context.scene.verdant
    for section, names in properties.SECTION_KEYS.items():
        keys = core_scene.SCHEMA[section].keys
        group = getattr(settings, section)
        for name in names:
            key, prop = keys[name], group.bl_rna.properties[name]
            value = getattr(group, name)
            if key.kind == core_scene.CHOICE:
                assert [i.identifier for i in prop.enum_items] == \
                    [c or properties.NOT_GIVEN for c in key.choices], name
                assert value == (key.default or properties.NOT_GIVEN), name
            elif key.kind == core_scene.PATH:
                assert value == "", name
            elif key.kind == core_scene.FLOAT:
                assert value == pytest.approx(key.default, rel=1e-6), name
                if key.minimum is not None:
                    assert prop.hard_min == pytest.approx(key.minimum, rel=1e-6), name
            else:
                assert value == key.default, name
            assert prop.description.lower() == key.doc.lower(), name
    defaults = registration.default_options()
    for name in ("method", "voxel_size_m", "max_iterations", "global_search"):
        assert getattr(settings.register, name) == pytest.approx(defaults[name]), name
    assert settings.seed == core_scene.SCHEMA["scene"].keys["seed"].default
    # What the panels hold is the scene file's defaults once checked.
    assert properties.section_values(settings, "layout")["fill_fraction"] == \
        core_scene.SCHEMA["layout"].keys["fill_fraction"].default
    assert set(properties.section_values(settings, "mesh")) == set(properties.SECTION_KEYS["mesh"])


def test_panels_are_in_the_order_of_the_flow():
    names = [cls.bl_label for cls in (bpy.types.VIEW3D_PT_verdant_scan,
                                      bpy.types.VIEW3D_PT_verdant_register,
                                      bpy.types.VIEW3D_PT_verdant_surface,
                                      bpy.types.VIEW3D_PT_verdant_site,
                                      bpy.types.VIEW3D_PT_verdant_planting,
                                      bpy.types.VIEW3D_PT_verdant_output)]
    assert names == ["Scan", "Register", "Surface", "Site", "Planting", "Output"]
    for op in ("register_scans", "make_terrain", "find_zones", "generate_planting"):
        assert "UNDO" in getattr(bpy.types, f"VERDANT_OT_{op}").bl_options


def knocked_onto(target_cloud, source_cloud, shift, degrees):
    """Scans "target" and "source", the source knocked `degrees` about z and `shift` aside as a
    rough hand placement would leave it, both selected and the target active: the two objects,
    the source's true matrix and the knock."""
    target = add_scan("target", target_cloud)
    source = add_scan("source", source_cloud)
    true_matrix = source.matrix_world.copy()
    knock = Matrix.Translation(shift) @ Matrix.Rotation(math.radians(degrees), 4, "Z")
    source.matrix_world = knock @ true_matrix
    source.select_set(True)
    target.select_set(True)
    bpy.context.view_layer.objects.active = target
    return target, source, true_matrix, knock


def test_register_moves_the_scan_back_onto_the_target(tmp_path):
    use_work_folder(tmp_path)
    target, source, true_matrix, _ = knocked_onto(site_cloud(seed=1), site_cloud(seed=2),
                                                  (0.4, -0.3, 0.05), 3)
    # Large native buffers kept for reuse, as a job before this one would leave them.
    big = _native.PointCloud(np.random.default_rng(0).uniform(0, 9, (300_000, 3)).astype(np.float32))
    _native.voxel_grid(big, _native.VoxelGridOptions())
    assert _native.cached_memory_bytes() > 0
    assert bpy.ops.verdant.register_scans() == {"FINISHED"}
    # Points of the source where they belong, to within a few millimetres.
    corners = [np.array(c) for c in ((0, 0, 0), (40, 30, 0), (40, 0, 3), (0, 30, 1))]
    for c in corners:
        error = (source.matrix_world @ _v(c)) - (true_matrix @ _v(c))
        assert error.length < 0.01, error
    report = flow.recalled(bpy.context.scene, "register")["pairs"][0]
    assert report["converged"] and report["source"] == "source"
    # The step gave the buffers kept for reuse back: nothing stays mapped between steps.
    assert _native.cached_memory_bytes() == 0


def _v(a):
    from mathutils import Vector
    return Vector(tuple(float(v) for v in a))


def test_register_of_a_partial_overlap_warns_and_can_estimate_it(tmp_path):
    use_work_folder(tmp_path)
    # The source's x runs over [12, 40] and the target's over [0, 28]: 57 % of it overlaps.
    _, source, true_matrix, knock = knocked_onto(site_cloud(seed=1, x_within=(0.0, 28.0)),
                                                 site_cloud(seed=2, x_within=(12.0, 40.0)),
                                                 (0.3, -0.2, 0.05), 2)
    settings = bpy.context.scene.verdant.register
    assert not settings.auto_overlap  # the paper's fixed share by default
    assert bpy.ops.verdant.register_scans() == {"FINISHED"}
    fixed = flow.recalled(bpy.context.scene, "register")["pairs"][0]
    assert fixed["overlap"] == pytest.approx(0.95)
    assert any("Estimate Overlap" in w for w in fixed["warnings"]), fixed["warnings"]
    source.matrix_world = knock @ true_matrix
    settings.auto_overlap = True
    assert bpy.ops.verdant.register_scans() == {"FINISHED"}
    estimated = flow.recalled(bpy.context.scene, "register")["pairs"][0]
    assert estimated["overlap"] < 0.8, estimated
    assert not [w for w in estimated["warnings"] if "Estimate Overlap" in w], estimated
    for c in ((15, 5, 0), (25, 25, 1)):
        error = (source.matrix_world @ _v(c)) - (true_matrix @ _v(c))
        assert error.length < 0.01, error


def test_register_that_cannot_converge_leaves_the_scan_where_it_was(tmp_path):
    use_work_folder(tmp_path)
    target = add_scan("target", site_cloud(seed=1))
    far = add_scan("far", site_cloud(seed=2))
    far.matrix_world = Matrix.Translation((500.0, 0.0, 0.0)) @ far.matrix_world  # no overlap
    before = far.matrix_world.copy()
    far.select_set(True)
    target.select_set(True)
    bpy.context.view_layer.objects.active = target
    assert bpy.ops.verdant.register_scans() == {"CANCELLED"}
    assert far.matrix_world == before
    assert not flow.recalled(bpy.context.scene, "register")["pairs"][0]["converged"]


def test_register_polls_for_a_target_and_sources():
    add_scan("only", site_cloud(n=2000))
    bpy.context.view_layer.objects.active = None
    assert not bpy.ops.verdant.register_scans.poll()


def test_terrain_zones_planting_plan_and_renders(tmp_path):
    settings = plan_ready(tmp_path)
    work = tmp_path / "work"
    terrain = scan_objects.terrain_objects(bpy.context.scene)
    assert len(terrain) == 1 and len(terrain[0].data.polygons) > 1000
    assert (work / "mesh" / "terrain.ply").is_file()
    # The zones overlay: one pixel per zone cell, shown in the viewport only.
    zones = json.loads((work / "site" / "zones.json").read_text())
    overlay = bpy.data.objects[flow.ZONES_OBJECT]
    assert tuple(bpy.data.images[flow.ZONES_OBJECT].size) == (zones["width"], zones["height"])
    assert overlay.hide_render and overlay.dimensions.x == pytest.approx(40.0, abs=0.51)

    assert bpy.ops.verdant.generate_planting() == {"FINISHED"}
    layout = json.loads((work / "layout" / "layout.json").read_text())
    plants = bpy.data.objects[planting.PLANTS_OBJECT]
    assert planting.instance_count(plants) == len(layout["plants"]) + len(layout["existing_trees"])
    assert layout["plants"] and layout["pso"]["iterations"] == 0  # Generate: the heuristic alone
    # The plants stand on the terrain the panel made.
    z = np.array([p["z"] for p in layout["plants"]])
    assert np.all(np.abs(z - ORIGIN[2]) < 1.0)

    first = [(p["x"], p["y"]) for p in layout["plants"]]
    assert bpy.ops.verdant.generate_planting(reseed=True) == {"FINISHED"}
    assert settings.seed == 1
    again = json.loads((work / "layout" / "layout.json").read_text())
    assert [(p["x"], p["y"]) for p in again["plants"]] != first
    assert sum(1 for o in bpy.data.objects if o.name.startswith(planting.PLANTS_OBJECT)) == 1

    settings.layout.max_iterations = 40
    assert bpy.ops.verdant.generate_planting(optimise=True) == {"FINISHED"}
    optimised = json.loads((work / "layout" / "layout.json").read_text())
    assert optimised["pso"]["iterations"] > 0
    m = optimised["metrics"]["objective"]
    assert m["final"]["objective"] <= m["heuristic"]["objective"]

    assert bpy.ops.verdant.export_plan() == {"FINISHED"}
    dxf = (work / "cad" / "plan.dxf").read_text()
    assert "\nHEADER\n" in dxf and dxf.endswith("  0\nEOF\n")
    assert flow.recalled(bpy.context.scene, "cad")["plants"] == len(optimised["plants"])
    with open(work / "cad" / "schedule.csv", newline="") as stream:
        rows = list(csv.DictReader(stream))
    # Rows without a spacing are counted plants; the rest are mass plantings by area.
    assert sum(int(r["quantity"]) for r in rows if not r["spacing_m"]) == len(optimised["plants"])

    settings.render.resolution_x, settings.render.resolution_y = 64, 36
    settings.render.samples = 1
    assert bpy.ops.verdant.render_views() == {"FINISHED"}
    for name in ("birdseye", "eye_level"):
        assert (work / "render" / f"{name}.png").read_bytes().startswith(b"\x89PNG")


def test_zones_from_the_scans(tmp_path):
    use_work_folder(tmp_path)
    add_scan("survey", site_cloud())
    assert bpy.ops.verdant.find_zones() == {"FINISHED"}
    report = flow.recalled(bpy.context.scene, "site")
    assert report["area_m2"]["lawn"] > 0.5 * 40 * 30


@pytest.mark.parametrize("setup, operator, message", [
    (lambda s, t: None, "generate_planting", "find the site zones first"),
    (lambda s, t: setattr(s, "site_source", "PLAN"), "find_zones", "choose the site plan"),
    (lambda s, t: (setattr(s, "site_source", "PLAN"), setattr(s, "site_plan", str(t / "no.geojson"))),
     "find_zones", "does not exist"),
    (lambda s, t: None, "export_plan", "generate the planting first"),
])
def test_bad_input_is_an_error_report_and_nothing_changes(tmp_path, setup, operator, message):
    use_work_folder(tmp_path)
    add_scan("survey", site_cloud(n=5000))
    setup(bpy.context.scene.verdant, tmp_path)
    objects = set(bpy.data.objects.keys())
    with pytest.raises(RuntimeError, match=message):
        getattr(bpy.ops.verdant, operator)()
    assert set(bpy.data.objects.keys()) == objects


def test_a_bad_setting_is_named_in_the_report(tmp_path):
    settings = plan_ready(tmp_path)
    settings.plants.zone = "99z"
    with pytest.raises(RuntimeError, match="hardiness zone '99z'"):
        bpy.ops.verdant.generate_planting()
    assert planting.PLANTS_OBJECT not in bpy.data.objects


class _Layout:
    """Stands in for a panel's UILayout: records what a draw() asks for and checks it exists."""

    def __init__(self, seen):
        self.seen = seen

    def _child(self, *args, **kwargs):
        return _Layout(self.seen)

    column = row = box = split = _child

    def prop(self, data, name, **kwargs):
        assert name in data.bl_rna.properties, f"{type(data).__name__} has no property {name}"
        self.seen.append(("prop", name))

    def operator(self, idname, **kwargs):
        module, name = idname.split(".")
        assert hasattr(getattr(bpy.ops, module), name), idname
        self.seen.append(("operator", idname))

        class Properties:
            pass
        return Properties()

    def label(self, **kwargs):
        self.seen.append(("label", kwargs.get("text", "")))


def test_every_panel_draws_its_settings_buttons_and_reports(tmp_path):
    settings = plan_ready(tmp_path)
    assert bpy.ops.verdant.generate_planting() == {"FINISHED"}
    assert bpy.ops.verdant.export_plan() == {"FINISHED"}
    settings.site_source = "PLAN"
    drawn = {}
    for cls in (bpy.types.VIEW3D_PT_verdant_scan, bpy.types.VIEW3D_PT_verdant_register,
                bpy.types.VIEW3D_PT_verdant_surface, bpy.types.VIEW3D_PT_verdant_site,
                bpy.types.VIEW3D_PT_verdant_planting, bpy.types.VIEW3D_PT_verdant_output):
        seen = []
        panel = type("Stub", (), {"layout": _Layout(seen)})()
        cls.draw(panel, bpy.context)
        drawn[cls.bl_label] = seen
    assert ("operator", "verdant.make_terrain") in drawn["Surface"]
    assert ("operator", "verdant.generate_planting") in drawn["Planting"]
    assert ("prop", "site_plan") in drawn["Site"]
    labels = [text for kind, text in drawn["Planting"] if kind == "label"]
    assert any("trees" in text and "beds" in text for text in labels)
    labels = [text for kind, text in drawn["Output"] if kind == "label"]
    assert any(text.startswith("plan: ") for text in labels)


def test_a_step_on_a_worker_thread_reports_progress_and_can_be_cancelled(tmp_path):
    from verdant.core.errors import Cancelled

    work = use_work_folder(tmp_path)
    add_scan("survey", site_cloud())
    settings = bpy.context.scene.verdant
    settings.mesh.ground = "all"
    options = properties.section_values(settings, "mesh")
    job = flow.Job(flow.make_terrain(bpy.context, options))
    job.cancel()  # Esc before the native loop's first report
    job.start()
    job.join(timeout=120)
    assert isinstance(job.error, Cancelled)
    assert not (work / "mesh" / "terrain.ply").exists()  # no half-written mesh either
    assert not scan_objects.terrain_objects(bpy.context.scene)

    job = flow.Job(flow.make_terrain(bpy.context, options))
    job.start()
    job.join(timeout=120)
    assert job.error is None
    assert not scan_objects.terrain_objects(bpy.context.scene)  # nothing until finished
    obj, report = job.step.finish(job.result)
    assert scan_objects.terrain_objects(bpy.context.scene) == [obj]
    assert len(obj.data.polygons) == report["triangles"]


def test_invoked_without_a_window_the_step_runs_in_line(tmp_path):
    use_work_folder(tmp_path)
    add_scan("survey", site_cloud(n=5000))
    bpy.context.scene.verdant.mesh.ground = "all"
    assert bpy.ops.verdant.make_terrain("INVOKE_DEFAULT") == {"FINISHED"}
    assert scan_objects.terrain_objects(bpy.context.scene)


def test_esc_stops_the_optimisation_in_its_native_loop(tmp_path):
    import time

    from verdant.core.errors import Cancelled

    use_work_folder(tmp_path)
    settings = bpy.context.scene.verdant
    side = 400.0  # a 16 ha lawn: seconds of work, so Esc comes in the middle of it
    ring = [[ORIGIN[0] + x, ORIGIN[1] + y] for x, y in ((0, 0), (side, 0), (side, side),
                                                           (0, side), (0, 0))]
    (tmp_path / "big.geojson").write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"zone": "lawn"},
         "geometry": {"type": "Polygon", "coordinates": [ring]}}]}))
    settings.site_source, settings.site_plan = "PLAN", str(tmp_path / "big.geojson")
    settings.site.units = "m"
    assert bpy.ops.verdant.find_zones() == {"FINISHED"}
    settings.plants.zone, settings.plants.region = "9a", "yangtze-delta"
    settings.plants.database = str(tmp_path / "plants.sqlite")
    job = flow.Job(flow.plant(bpy.context.scene, optimise=True))
    job.start()
    waited = 0.0
    while job.fraction <= 0.0 and job.is_alive() and waited < 60:
        time.sleep(0.01)
        waited += 0.01
    assert job.is_alive(), "the layout finished before it could be cancelled"
    job.cancel()
    job.join(timeout=120)
    assert isinstance(job.error, Cancelled)
    assert not (tmp_path / "work" / "layout" / "layout.json").exists()
    assert planting.PLANTS_OBJECT not in bpy.data.objects


def _select_only(obj, indices):
    import bmesh

    bm = bmesh.from_edit_mesh(obj.data)
    bm.verts.ensure_lookup_table()
    for v in bm.verts:
        v.select = v.index in indices
    bmesh.update_edit_mesh(obj.data)


def test_designer_edits_go_into_the_layout_and_survive_reseed_and_export(tmp_path):
    import bmesh

    plan_ready(tmp_path)
    work = tmp_path / "work"
    assert bpy.ops.verdant.generate_planting() == {"FINISHED"}
    doc = json.loads((work / "layout" / "layout.json").read_text())
    assert len(doc["plants"]) >= 6
    obj = bpy.data.objects[planting.PLANTS_OBJECT]
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)
    names = list(obj[planting.SPECIES_KEY])
    other = next(n for n in names if n != doc["plants"][1]["species"])

    bpy.ops.object.mode_set(mode="EDIT")
    _select_only(obj, {1})
    assert bpy.ops.verdant.swap_species(species=other) == {"FINISHED"}
    _select_only(obj, {2})
    assert bpy.ops.verdant.lock_plants(lock=True) == {"FINISHED"}
    bm = bmesh.from_edit_mesh(obj.data)
    bm.verts.ensure_lookup_table()
    bm.verts[0].co.x += 1.5  # moved by hand
    bmesh.ops.delete(bm, geom=[bm.verts[3]], context="VERTS")  # deleted
    bmesh.update_edit_mesh(obj.data)
    bpy.ops.object.mode_set(mode="OBJECT")
    # The swapped plant shows its new species' asset at once.
    kinds = np.zeros(len(obj.data.vertices), dtype=np.int32)
    obj.data.attributes[planting.KIND_ATTRIBUTE].data.foreach_get("value", kinds)
    asset = next(p["asset"] for p in doc["plants"] if p["species"] == other)
    assert kinds[1] == assets.KINDS.index(asset)

    assert bpy.ops.verdant.apply_edits() == {"FINISHED"}
    edited = json.loads((work / "layout" / "layout.json").read_text())
    e = edited["metrics"]["edits"]
    assert (e["moved"], e["swapped"], e["deleted"]) == (1, 1, 1)
    assert len(edited["plants"]) == len(doc["plants"]) - 1
    kept = edited["plants"][:3]
    assert kept[0]["x"] == pytest.approx(doc["plants"][0]["x"] + 1.5, abs=1e-3)
    # The moved plant stands on the terrain at its new place (the site's relief, +- the mesh).
    x, y = kept[0]["x"], kept[0]["y"]
    ground = ORIGIN[2] + 0.4 * math.sin(x / 6.0) + 0.3 * math.cos(y / 5.0)
    assert kept[0]["z"] == pytest.approx(ground, abs=0.05)
    assert kept[1]["species"] == other
    assert all(p.get("locked") for p in kept)
    # Re-seed: a new layout around the three locked plants, which stay as they were.
    assert bpy.ops.verdant.generate_planting(reseed=True) == {"FINISHED"}
    again = json.loads((work / "layout" / "layout.json").read_text())
    locked = [p for p in again["plants"] if p.get("locked")]
    assert [(p["species"], p["x"], p["y"]) for p in locked] == \
        [(p["species"], p["x"], p["y"]) for p in kept]
    # The plan and schedule show them.
    assert bpy.ops.verdant.export_plan() == {"FINISHED"}
    with open(work / "cad" / "schedule.csv", newline="") as stream:
        rows = {r["botanical_name"]: int(r["quantity"]) for r in csv.DictReader(stream)
                if not r["spacing_m"]}
    expected = {}
    for p in again["plants"]:
        expected[p["species"]] = expected.get(p["species"], 0) + 1
    assert rows == expected and rows[other] >= 1


def test_edit_operators_poll_for_the_plants_object(tmp_path):
    use_work_folder(tmp_path)
    add_scan("survey", site_cloud(n=2000))
    assert not bpy.ops.verdant.lock_plants.poll()
    assert not bpy.ops.verdant.swap_species.poll()
    assert not bpy.ops.verdant.apply_edits.poll()


def test_plants_of_an_older_layout_file_are_not_matched_to_a_new_one(tmp_path):
    settings = plan_ready(tmp_path)
    work = tmp_path / "work"
    assert bpy.ops.verdant.generate_planting() == {"FINISHED"}
    # Another run (a script, bin/verdant) writes the work folder's layout anew.
    path = work / "layout" / "layout.json"
    doc = json.loads(path.read_text())
    doc["plants"] = doc["plants"][:-2]
    path.write_text(json.dumps(doc))
    with pytest.raises(RuntimeError, match="has changed since these plants were made"):
        bpy.ops.verdant.apply_edits()
    with pytest.raises(RuntimeError, match="has changed since these plants were made"):
        bpy.ops.verdant.export_plan()
    assert not (work / "cad" / "plan.dxf").exists()
    # Generate makes new plants from the file it writes; they match it again.
    assert bpy.ops.verdant.generate_planting() == {"FINISHED"}
    assert bpy.ops.verdant.apply_edits() == {"FINISHED"}
    assert settings.seed == 0


def _plane(name, x0, y0, w, h, z=0.0):
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata([(x0, y0, z), (x0 + w, y0, z), (x0 + w, y0 + h, z), (x0, y0 + h, z)], [],
                     [(0, 1, 2, 3)])
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(obj)
    return obj


def _select(*objects):
    for obj in bpy.context.scene.objects:
        obj.select_set(obj in objects)
    bpy.context.view_layer.objects.active = objects[0]


def test_zones_from_shapes_the_designer_draws_and_tags(tmp_path):
    work = use_work_folder(tmp_path)
    settings = bpy.context.scene.verdant
    settings.site_source = "OBJECTS"
    assert not bpy.ops.verdant.find_zones.poll()  # nothing tagged yet
    lawn = _plane("Lawn", 0, 0, 40, 30)
    path = _plane("Path", 0, 14, 40, 2, z=0.1)   # drawn over the lawn: it wins
    pond = _plane("Pond", 25, 20, 10, 6, z=0.1)
    bpy.ops.mesh.primitive_cube_add(size=1.0, location=(8.0, 5.0, 4.5))
    tree = bpy.context.active_object
    tree.dimensions = (6.0, 6.0, 9.0)
    _select(lawn)
    assert bpy.ops.verdant.tag_zone(zone="lawn") == {"FINISHED"}
    _select(path)
    assert bpy.ops.verdant.tag_zone(zone="path") == {"FINISHED"}
    _select(pond)
    assert bpy.ops.verdant.tag_zone(zone="water") == {"FINISHED"}
    _select(tree)
    assert bpy.ops.verdant.tag_zone(zone="tree") == {"FINISHED"}
    assert tuple(round(c, 3) for c in pond.color[:3]) != (1.0, 1.0, 1.0)  # shown in its colour
    settings.site.cell_size_m = 0.5
    assert bpy.ops.verdant.find_zones() == {"FINISHED"}
    zones = json.loads((work / "site" / "zones.json").read_text())
    cells = np.array(zones["cells"]).reshape(zones["height"], zones["width"])
    area = {name: (cells == i).sum() * 0.25 for i, name in enumerate(zones["labels"])}
    assert area["path"] == pytest.approx(80, abs=2)
    assert area["water"] == pytest.approx(60, abs=2)
    # The lawn less what covers it, the tree's root zone included.
    assert 1200 - 80 - 60 - 30 < area["lawn"] < 1200 - 80 - 60 + 1
    (trunk,) = zones["trees"]
    assert (trunk["x"], trunk["y"]) == pytest.approx((8.0, 5.0), abs=1e-4)
    assert trunk["crown_diameter_m"] == pytest.approx(6.0) and trunk["height_m"] == pytest.approx(9.0)
    assert bpy.data.objects.get(flow.ZONES_OBJECT) is not None  # shown in the viewport
    # Untag: the shape no longer counts.
    _select(pond)
    assert bpy.ops.verdant.tag_zone(zone="NONE") == {"FINISHED"}
    assert "verdant_zone" not in pond


def test_a_tagged_shape_without_faces_is_refused(tmp_path):
    use_work_folder(tmp_path)
    settings = bpy.context.scene.verdant
    settings.site_source = "OBJECTS"
    mesh = bpy.data.meshes.new("Outline")
    mesh.from_pydata([(0, 0, 0), (10, 0, 0), (10, 10, 0), (0, 10, 0)],
                     [(0, 1), (1, 2), (2, 3), (3, 0)], [])
    outline = bpy.data.objects.new("Outline", mesh)
    bpy.context.scene.collection.objects.link(outline)
    _select(outline)
    assert bpy.ops.verdant.tag_zone(zone="lawn") == {"FINISHED"}
    with pytest.raises(RuntimeError, match="Outline is tagged 'lawn' but has no faces"):
        bpy.ops.verdant.find_zones()
    bpy.ops.object.empty_add(location=(1, 1, 0))
    empty = bpy.context.active_object
    # An empty is no shape: left untagged, with a warning.
    assert bpy.ops.verdant.tag_zone(zone="path") == {"CANCELLED"}
    assert "verdant_zone" not in empty


def test_the_surface_panel_offers_depth_and_trimming_for_screened_poisson(tmp_path):
    use_work_folder(tmp_path)
    add_scan("survey", site_cloud(n=20000))
    mesh = bpy.context.scene.verdant.mesh
    mesh.method = "screened-poisson"
    mesh.depth = 6
    mesh.trim = "auto"

    def drawn():
        seen = []
        panel = type("Stub", (), {"layout": _Layout(seen)})()
        bpy.types.VIEW3D_PT_verdant_surface.draw(panel, bpy.context)
        return seen

    seen = drawn()
    for name in ("method", "depth", "trim", "boundary", "samples_per_node", "screening",
                 "colour_neighbours"):
        assert ("prop", name) in seen, name
    assert ("prop", "resolution_m") not in seen  # the terrain's grid is not this method's
    assert bpy.ops.verdant.make_terrain() == {"FINISHED"}
    obj = scan_objects.terrain_objects(bpy.context.scene)[0]
    report = flow.recalled(bpy.context.scene, "mesh")
    assert report["method"] == "screened-poisson" and report["depth"] == 6
    # A one-sided lawn: Poisson closes it into a slab and the automatic trim takes the rest off.
    assert report["trimmed"] > 0 and report["outside_support"] < 0.01
    assert len(obj.data.polygons) == report["triangles"]
    labels = [text for kind, text in drawn() if kind == "label"]
    assert any(text.startswith("depth 6, ") and "trimmed" in text for text in labels)
    mesh.method = "terrain"
    seen = drawn()
    assert ("prop", "resolution_m") in seen and ("prop", "depth") not in seen


def test_esc_stops_screened_poisson_in_its_solver(tmp_path):
    from verdant.core.errors import Cancelled

    work = use_work_folder(tmp_path)
    add_scan("survey", site_cloud(n=20000))
    settings = bpy.context.scene.verdant
    settings.mesh.method = "screened-poisson"
    options = properties.section_values(settings, "mesh")
    job = flow.Job(flow.make_terrain(bpy.context, options))
    job.cancel()
    job.start()
    job.join(timeout=120)
    assert isinstance(job.error, Cancelled)
    assert not (work / "mesh" / "terrain.ply").exists()
