# SPDX-License-Identifier: GPL-3.0-or-later
"""Plants of a layout as instances on the terrain (geometry nodes, one point per plant).

The layout's plants become the vertices of one point mesh, with the asset each shows, its size
(crown diameter across, height up; mature or as planted), its turn and its colours for the
season as attributes; a geometry-nodes modifier instances the asset library on them (the light
proxies in the viewport, the full assets in renders), and the library's materials read the
colours from each instance. So 100,000 plants are one object, and a new layout replaces the
points in place.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import bpy
import numpy as np

from . import scan_objects
from .render import PLANT_PASS_INDEX
from .core import assets

ASSET_COLLECTION = "Verdant Plant Assets"
PLANTS_OBJECT = "Verdant Plants"
PLANTS_NODE_GROUP = "Verdant Instance Plants"
KIND_ATTRIBUTE, SCALE_ATTRIBUTE, TURN_ATTRIBUTE = "verdant_asset", "verdant_scale", "verdant_turn"
# Which layout plant a point is (-1: an existing tree of the site), its species (an index into
# the object's SPECIES_KEY list) and whether the designer locked it.
PLANT_ATTRIBUTE, SPECIES_ATTRIBUTE, LOCKED_ATTRIBUTE = ("verdant_plant", "verdant_species",
                                                        "verdant_locked")
LAYOUT_KEY = "verdant_layout"
STAMP_KEY = "verdant_layout_stamp"  # the layout file's digest when its plants were instanced
SPECIES_KEY = "verdant_species_names"


def layout_stamp(path: str | os.PathLike[str]) -> str:
    """A digest of a layout.json's bytes: the plants object's points map onto the file's plants
    only while the file is the one they were made from."""
    import hashlib

    return hashlib.sha1(Path(path).read_bytes()).hexdigest()

# The asset library: assets/plants/plants.blend in a checkout, assets/plants.blend inside the
# installed package (scripts/build_extension.py puts it there).
LIBRARY = "plants.blend"
PROXY_COLLECTION, RENDER_COLLECTION = "Verdant Assets Proxy", "Verdant Assets Render"
LEAF_ATTRIBUTE, LEAF_OFF_ATTRIBUTE, FLOWER_ATTRIBUTE = ("verdant_leaf", "verdant_leaf_off",
                                                        "verdant_flower")
LOOK_ATTRIBUTE = "verdant_look"  # index into the object's LOOKS_KEY table
LOOKS_KEY = "verdant_looks"      # JSON: per species of the layout, then per existing tree
APPEARANCE_KEY = "verdant_appearance"
UNKNOWN_COLOURS_KEY = "verdant_unknown_colours"  # colour names the palette could not show
DEFAULT_APPEARANCE = {"season": "summer", "plant_size": "mature"}


def library_path() -> Path:
    here = Path(__file__).resolve().parent
    candidates = (here / "assets" / LIBRARY, here.parents[1] / "assets" / "plants" / LIBRARY)
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    raise FileNotFoundError(
        f"the plant asset library {LIBRARY} is missing (looked for "
        f"{' and '.join(str(c) for c in candidates)}); reinstall the add-on, or in a checkout "
        "make it again with 'make assets'")


def _check_library(collection: bpy.types.Collection, path: Path | str) -> None:
    # The instancing picks child 2 * kind + leaf-off: each kind, then its leaf-off version.
    held = [(obj.get("verdant_asset"), bool(obj.get("verdant_bare")))
            for obj in sorted(collection.objects, key=lambda o: o.name)]
    if held != [(kind, bare) for kind in assets.KINDS for bare in (False, True)]:
        raise ValueError(f"the plant asset library {path} holds {[k for k, _ in held[::2]]}, not "
                         f"this add-on's {list(assets.KINDS)}, each with its leaf-off version: "
                         "make it again with 'make assets'")


def asset_collection(scene: bpy.types.Scene) -> bpy.types.Collection:
    """The asset collections (appended once per file from the library): the proxies the
    viewport shows and the versions renders show, under one collection kept out of the view
    layer (instanced only)."""
    parent = bpy.data.collections.get(ASSET_COLLECTION)
    if parent is None or not all(n in parent.children for n in (PROXY_COLLECTION,
                                                                  RENDER_COLLECTION)):
        path = library_path()
        with bpy.data.libraries.load(str(path), link=False) as (source, target):
            missing = [n for n in (PROXY_COLLECTION, RENDER_COLLECTION)
                       if n not in source.collections]
            if missing:
                raise ValueError(f"{path} is not a Verdant plant library (it lacks "
                                 f"{', '.join(missing)}): make it again with 'make assets'")
            target.collections = [PROXY_COLLECTION, RENDER_COLLECTION]
        parent = parent or bpy.data.collections.new(ASSET_COLLECTION)
        for collection in target.collections:
            _check_library(collection, path)
            # The library shows its assets side by side; instances stand at their origin. Their
            # object index marks plants in a render's object-index pass (render.shoot_views).
            for obj in collection.objects:
                obj.location = (0.0, 0.0, 0.0)
                obj.pass_index = PLANT_PASS_INDEX
            parent.children.link(collection)
    if parent.name not in scene.collection.children:
        scene.collection.children.link(parent)
    layer = bpy.context.view_layer.layer_collection.children.get(parent.name)
    if layer is not None:
        layer.exclude = True
    return parent


def _version(parent: bpy.types.Collection, name: str) -> bpy.types.Collection:
    # Appending beside an older copy renames it "... .001": find it by its name's stem.
    return next(c for c in parent.children if c.name.split(".")[0] == name)


NODE_GROUP_VERSION = 3  # bump when the node tree changes, so older files get the new one


def _socket(sockets, name: str, kind: str | None = None):
    """A node's socket by name (and type), among those in use: Blender 3.x keeps one hidden
    socket per data type on the Switch node, 4.x only the active ones."""
    return next(s for s in sockets if s.name == name and s.enabled
                and (kind is None or s.type == kind))


def _node_group(collection: bpy.types.Collection) -> bpy.types.NodeTree:
    group = bpy.data.node_groups.get(PLANTS_NODE_GROUP)
    if group is not None and group.get("verdant_version") == NODE_GROUP_VERSION:
        return group
    if group is not None:
        bpy.data.node_groups.remove(group)
    group = bpy.data.node_groups.new(PLANTS_NODE_GROUP, "GeometryNodeTree")
    group["verdant_version"] = NODE_GROUP_VERSION
    scan_objects._new_group_socket(group, "INPUT", "NodeSocketGeometry", "Geometry")
    scan_objects._new_group_socket(group, "OUTPUT", "NodeSocketGeometry", "Geometry")
    nodes, links = group.nodes, group.links
    group_in, group_out = nodes.new("NodeGroupInput"), nodes.new("NodeGroupOutput")
    infos = []
    for name in (PROXY_COLLECTION, RENDER_COLLECTION):
        info = nodes.new("GeometryNodeCollectionInfo")
        info.name = name
        info.inputs["Collection"].default_value = _version(collection, name)
        info.inputs["Separate Children"].default_value = True
        info.inputs["Reset Children"].default_value = True
        infos.append(info)
    # The viewport draws the light proxies, a render the full assets.
    switch = nodes.new("GeometryNodeSwitch")
    switch.input_type = "GEOMETRY"
    viewport = nodes.new("GeometryNodeIsViewport")
    links.new(viewport.outputs[0], _socket(switch.inputs, "Switch"))
    links.new(infos[1].outputs[0], _socket(switch.inputs, "False", "GEOMETRY"))
    links.new(infos[0].outputs[0], _socket(switch.inputs, "True", "GEOMETRY"))
    instance = nodes.new("GeometryNodeInstanceOnPoints")
    instance.inputs["Pick Instance"].default_value = True

    def attribute(name: str, data_type: str, identifier: str):
        node = nodes.new("GeometryNodeInputNamedAttribute")
        node.data_type = data_type
        node.inputs["Name"].default_value = name
        # Blender 3.x has one output per data type; 4.x one output named "Attribute".
        return next((o for o in node.outputs if o.identifier == identifier), node.outputs[0])

    turn = nodes.new("ShaderNodeCombineXYZ")
    links.new(attribute(TURN_ATTRIBUTE, "FLOAT", "Attribute_Float"), turn.inputs["Z"])
    links.new(group_in.outputs["Geometry"], instance.inputs["Points"])
    links.new(_socket(switch.outputs, "Output", "GEOMETRY"), instance.inputs["Instance"])
    # Child 2 * kind + leaf-off of the library: the plant's asset, bare when its leaves fell.
    pick = nodes.new("ShaderNodeMath")
    pick.operation = "MULTIPLY_ADD"
    pick.inputs[1].default_value = 2.0
    links.new(attribute(KIND_ATTRIBUTE, "INT", "Attribute_Int"), pick.inputs[0])
    links.new(attribute(LEAF_OFF_ATTRIBUTE, "FLOAT", "Attribute_Float"), pick.inputs[2])
    links.new(pick.outputs[0], instance.inputs["Instance Index"])
    links.new(turn.outputs["Vector"], instance.inputs["Rotation"])
    links.new(attribute(SCALE_ATTRIBUTE, "FLOAT_VECTOR", "Attribute_Vector"), instance.inputs["Scale"])
    links.new(instance.outputs["Instances"], group_out.inputs["Geometry"])
    group_in.location, viewport.location, switch.location = (-500, 0), (-700, -150), (-250, -200)
    infos[0].location, infos[1].location = (-700, -300), (-700, -550)
    instance.location, group_out.location = (0, 0), (300, 0)
    return group


def plant_arrays(doc: dict[str, Any], appearance: dict[str, str] | None = None) -> dict[str, Any]:
    """The plants of a layout document (and its existing trees) as the columns the plants
    object holds, shown in ``appearance`` (season and plant size; DEFAULT_APPEARANCE where not
    given): one pass per field, each species' look worked out once."""
    table = assets.layout_looks(doc)
    plants, existing, names = table["plants"], table["existing"], table["species_names"]
    everything = plants + existing
    n = len(everything)
    lookup = {name: k for k, name in enumerate(names)}
    return point_arrays(
        np.array([(p["x"], p["y"], p["z"]) for p in everything], dtype=np.float64).reshape(-1, 3),
        np.array([lookup[p["species"]] for p in plants], dtype=np.int32),
        np.radians(np.fromiter((p.get("rotation_deg", 0.0) for p in everything), np.float64, n)),
        table["looks"], names, appearance,
        locked=np.array([bool(p.get("locked")) for p in plants], dtype=bool))


def point_arrays(xyz: np.ndarray, species: np.ndarray, turn: np.ndarray,
                 looks: list[dict[str, Any]], names: list[str],
                 appearance: dict[str, str] | None = None,
                 locked: np.ndarray | None = None) -> dict[str, Any]:
    """Columns of the plants object from the layout's own columns: ``xyz`` of the layout's
    plants (``species`` indexes ``names``) followed by the existing trees (``looks`` after the
    species' own); vectorised, so a million plants cost no Python loop."""
    n, mine = len(xyz), len(species)
    existing = n - mine
    species_all = np.concatenate([species, np.full(existing, -1)]).astype(np.int32)
    look = np.concatenate([species, len(names) + np.arange(existing)]).astype(np.int32)
    shown = {**DEFAULT_APPEARANCE, **(appearance or {})}
    locks = np.zeros(mine, dtype=bool) if locked is None else locked
    return {
        "xyz": xyz, "turn": np.asarray(turn, dtype=np.float32),
        "plant": np.concatenate([np.arange(mine), np.full(existing, -1)]).astype(np.int32),
        "species": species_all,
        "locked": np.concatenate([locks, np.zeros(existing, dtype=bool)]).astype(np.int32),
        "look": look, **assets.look_columns(looks, look, xyz[:, :2], **shown),
        "species_names": list(names), "looks": looks, "appearance": shown,
    }


def instance_layout(scene: bpy.types.Scene, layout_path: str | os.PathLike[str],
                    doc: dict[str, Any] | None = None,
                    appearance: dict[str, str] | None = None) -> bpy.types.Object:
    """Put the plants of a layout.json (``doc`` when already read) and the site's existing trees
    on the scene as instances, shown as ``appearance`` says (else as the scene's render settings
    say); replaces earlier ones."""
    if doc is None:
        doc = json.loads(Path(layout_path).read_text(encoding="utf-8"))
    if not doc.get("plants"):
        raise ValueError(f"{layout_path} holds no plants to instance")
    arrays = plant_arrays(doc, appearance if appearance is not None else scene_appearance(scene))
    obj = instance_plants(scene, np.asarray(doc["origin"], dtype=np.float64), arrays, layout_path)
    obj[STAMP_KEY] = layout_stamp(layout_path)
    return obj


# Point attributes the plants object holds: name, type, column of plant_arrays.
ATTRIBUTES = ((KIND_ATTRIBUTE, "INT", "kind"), (SCALE_ATTRIBUTE, "FLOAT_VECTOR", "size"),
              (TURN_ATTRIBUTE, "FLOAT", "turn"), (PLANT_ATTRIBUTE, "INT", "plant"),
              (SPECIES_ATTRIBUTE, "INT", "species"), (LOCKED_ATTRIBUTE, "INT", "locked"),
              (LOOK_ATTRIBUTE, "INT", "look"), (LEAF_ATTRIBUTE, "FLOAT_COLOR", "leaf"),
              (LEAF_OFF_ATTRIBUTE, "FLOAT", "leaf_off"), (FLOWER_ATTRIBUTE, "FLOAT_COLOR", "flower"))
_FIELD = {"INT": "value", "FLOAT": "value", "FLOAT_VECTOR": "vector", "FLOAT_COLOR": "color"}


def _write(mesh: bpy.types.Mesh, name: str, kind: str, values: np.ndarray) -> None:
    attribute = mesh.attributes.get(name) or mesh.attributes.new(name, kind, "POINT")
    values = np.ascontiguousarray(values, dtype=np.int32 if kind == "INT" else np.float32)
    attribute.data.foreach_set(_FIELD[kind], values.ravel())


def instance_plants(scene: bpy.types.Scene, origin: np.ndarray, arrays: dict[str, Any],
                    layout_path: str | os.PathLike[str] | None = None) -> bpy.types.Object:
    """The plants object from columns (plant_arrays): a point per plant at ``xyz`` (relative
    to ``origin``, float64) with its asset kind, size, turn, plant index, species, lock and
    look; replaces an earlier one. Vectorised: a million plants cost no Python loop."""
    site = scan_objects.ensure_site_origin(scene, origin)
    n = len(arrays["xyz"])
    old = bpy.data.objects.get(PLANTS_OBJECT)
    if old is not None:
        mesh = old.data
        bpy.data.objects.remove(old)
        bpy.data.meshes.remove(mesh)
    mesh = bpy.data.meshes.new(PLANTS_OBJECT)
    mesh.vertices.add(n)
    mesh.vertices.foreach_set("co", np.ascontiguousarray(arrays["xyz"], dtype=np.float32).ravel())
    for name, kind, key in ATTRIBUTES:
        _write(mesh, name, kind, arrays[key])
    mesh.update()
    obj = bpy.data.objects.new(PLANTS_OBJECT, mesh)
    # The layout's origin relative to the site origin: float64 differences, then float32.
    obj.location = tuple(float(v) for v in (origin - site))
    if layout_path is not None:
        obj[LAYOUT_KEY] = str(Path(layout_path).resolve())
    obj[SPECIES_KEY] = list(arrays["species_names"])
    obj[LOOKS_KEY] = json.dumps(arrays["looks"])
    obj[APPEARANCE_KEY] = json.dumps(arrays["appearance"])
    obj[UNKNOWN_COLOURS_KEY] = list(arrays["unknown_colours"])
    scene.collection.objects.link(obj)
    modifier = obj.modifiers.new("Verdant Plants", "NODES")
    modifier.node_group = _node_group(asset_collection(scene))
    return obj


def scene_appearance(scene: bpy.types.Scene) -> dict[str, str]:
    """Season and plant size as the scene's render settings have them."""
    settings = getattr(scene, "verdant", None)
    if settings is None:
        return dict(DEFAULT_APPEARANCE)
    return {key: getattr(settings.render, key) for key in DEFAULT_APPEARANCE}


def refresh(obj: bpy.types.Object, appearance: dict[str, str]) -> None:
    """Show the plants object's plants as they are now (a swapped species takes its asset and
    colours) in ``appearance``, in place: the points, and what the designer did to them, stay."""
    if LOOKS_KEY not in obj:
        raise ValueError(f"{obj.name} has no looks table: generate the planting again")
    editing = obj.mode == "EDIT"
    if editing:  # the edit mesh holds the points until Edit Mode is left
        bpy.ops.object.mode_set(mode="OBJECT")
    try:
        looks = json.loads(obj[LOOKS_KEY])
        mesh = obj.data
        n = len(mesh.vertices)
        co = np.empty(n * 3, dtype=np.float32)
        mesh.vertices.foreach_get("co", co)
        # A layout plant looks like its species (perhaps swapped); an existing tree like itself.
        index = np.where(_ints(obj, PLANT_ATTRIBUTE) >= 0, _ints(obj, SPECIES_ATTRIBUTE),
                         _ints(obj, LOOK_ATTRIBUTE))
        shown = {**DEFAULT_APPEARANCE, **appearance}
        out = {"look": index, **assets.look_columns(looks, index, co.reshape(-1, 3)[:, :2], **shown)}
        for name, kind, key in ATTRIBUTES:
            if key in out:
                _write(mesh, name, kind, out[key])
        mesh.update()
        obj[APPEARANCE_KEY] = json.dumps(shown)
        obj[UNKNOWN_COLOURS_KEY] = list(out["unknown_colours"])
    finally:
        if editing:
            bpy.ops.object.mode_set(mode="EDIT")


def refresh_scene(scene: bpy.types.Scene) -> None:
    obj = bpy.data.objects.get(PLANTS_OBJECT)
    if obj is not None and LOOKS_KEY in obj:
        refresh(obj, scene_appearance(scene))


def terrain_heights(obj: bpy.types.Object, xy_site: np.ndarray) -> np.ndarray:
    """Heights of a terrain object under points (survey coordinates less the site origin, as
    the viewport has them), sampled by the native library on the object's own triangles; NaN
    where the terrain does not reach."""
    from .core.native import _native

    mesh = obj.data
    co = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    mesh.vertices.foreach_get("co", co)
    mesh.calc_loop_triangles()
    tris = np.empty(len(mesh.loop_triangles) * 3, dtype=np.int32)
    mesh.loop_triangles.foreach_get("vertices", tris)
    matrix = np.array(obj.matrix_world, dtype=np.float64)
    world = co.reshape(-1, 3).astype(np.float64) @ matrix[:3, :3].T + matrix[:3, 3]
    terrain = _native.TriangleMesh(world.astype(np.float32), tris.reshape(-1, 3))
    return np.asarray(_native.sample_heights(terrain, np.ascontiguousarray(xy_site,
                                                                          dtype=np.float64)))


def read_points(obj: bpy.types.Object) -> dict[str, np.ndarray]:
    """The plants object's points as the designer left them: world positions (float64), and
    the plant, species and lock of each. Reads Edit Mode changes too."""
    if obj.mode == "EDIT":
        obj.update_from_editmode()
    mesh = obj.data
    n = len(mesh.vertices)
    co = np.empty(n * 3, dtype=np.float32)
    mesh.vertices.foreach_get("co", co)
    matrix = np.array(obj.matrix_world, dtype=np.float64)
    world = co.reshape(-1, 3).astype(np.float64) @ matrix[:3, :3].T + matrix[:3, 3]
    return {"world": world, "plant": _ints(obj, PLANT_ATTRIBUTE),
            "species": _ints(obj, SPECIES_ATTRIBUTE), "locked": _ints(obj, LOCKED_ATTRIBUTE)}


def _ints(obj: bpy.types.Object, name: str) -> np.ndarray:
    """An integer point attribute of the plants object (not in Edit Mode) as an array."""
    attribute = obj.data.attributes.get(name)
    if attribute is None:
        raise ValueError(f"{obj.name} lacks its {name} attribute: generate the planting again")
    values = np.zeros(len(obj.data.vertices), dtype=np.int32)
    attribute.data.foreach_get("value", values)
    return values


def set_selected(obj: bpy.types.Object, name: str, value: int) -> int:
    """Sets an integer attribute on the selected points (Edit Mode or not); returns how many
    layout plants it changed (existing trees are the site's, not the designer's)."""
    import bmesh

    mesh = obj.data
    if obj.mode == "EDIT":
        bm = bmesh.from_edit_mesh(mesh)
        layer = bm.verts.layers.int.get(name)
        plant = bm.verts.layers.int.get(PLANT_ATTRIBUTE)
        changed = 0
        for v in bm.verts:
            if v.select and v[plant] >= 0:
                v[layer] = value
                changed += 1
        bmesh.update_edit_mesh(mesh)
        return changed
    selected = np.zeros(len(mesh.vertices), dtype=bool)
    mesh.vertices.foreach_get("select", selected)
    values = _ints(obj, name)
    chosen = selected & (_ints(obj, PLANT_ATTRIBUTE) >= 0)
    values[chosen] = value
    mesh.attributes[name].data.foreach_set("value", values)
    mesh.update()
    return int(chosen.sum())


def instance_count(obj: bpy.types.Object) -> int:
    """Instances the evaluated plants object holds (for tests and reports)."""
    depsgraph = bpy.context.evaluated_depsgraph_get()
    return sum(1 for inst in depsgraph.object_instances
               if inst.is_instance and inst.parent is not None and inst.parent.original == obj)
