# SPDX-License-Identifier: GPL-3.0-or-later
"""Plants of a layout as instances on the terrain (geometry nodes, one point per plant).

The layout's plants become the vertices of one point mesh, with the asset each shows, its size
(crown diameter across, mature height up) and its turn as attributes; a geometry-nodes modifier
instances the asset collection on them. So 100,000 plants are one object, and a new layout
replaces the points in place.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import bpy
import numpy as np

from . import scan_objects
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

COLOURS = {"bark": (0.23, 0.15, 0.09, 1), "leaf": (0.16, 0.36, 0.12, 1),
           "needle": (0.10, 0.26, 0.13, 1), "frond": (0.22, 0.42, 0.15, 1),
           "shrub": (0.24, 0.45, 0.17, 1), "grass": (0.45, 0.55, 0.25, 1),
           "perennial": (0.55, 0.35, 0.55, 1)}


def _material(name: str) -> bpy.types.Material:
    key = f"Verdant {name}"
    material = bpy.data.materials.get(key)
    if material is None:
        material = bpy.data.materials.new(key)
        material.use_nodes = True
        shader = material.node_tree.nodes.get("Principled BSDF")
        shader.inputs["Base Color"].default_value = COLOURS[name]
        shader.inputs["Roughness"].default_value = 0.8
        material.diffuse_color = COLOURS[name]
    return material


def _mesh_object(name: str, parts: list[tuple[bpy.types.Mesh, str]]) -> bpy.types.Object:
    """One object from (mesh, material) parts, joined without operators (works headless)."""
    vertices, faces, materials, offset = [], [], [], 0
    for mesh, material in parts:
        vertices += [tuple(v.co) for v in mesh.vertices]
        for polygon in mesh.polygons:
            faces.append([i + offset for i in polygon.vertices])
            materials.append(material)
        offset += len(mesh.vertices)
        bpy.data.meshes.remove(mesh)
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(vertices, [], faces)
    names = sorted(set(materials))
    for material in names:
        mesh.materials.append(_material(material))
    mesh.polygons.foreach_set("material_index", [names.index(m) for m in materials])
    for polygon in mesh.polygons:
        polygon.use_smooth = True
    mesh.update()
    return bpy.data.objects.new(name, mesh)


def _primitive(kind: str, **shape: Any) -> bpy.types.Mesh:
    import bmesh

    bm = bmesh.new()
    if kind == "sphere":
        bmesh.ops.create_icosphere(bm, subdivisions=2, radius=0.5)
    elif kind == "cone":
        bmesh.ops.create_cone(bm, cap_ends=True, segments=12, radius1=0.5, radius2=0.0, depth=1.0)
    else:
        bmesh.ops.create_cone(bm, cap_ends=True, segments=8, radius1=0.5, radius2=0.5, depth=1.0)
    sx, sy, sz = shape.get("scale", (1, 1, 1))
    tx, ty, tz = shape.get("at", (0, 0, 0))
    for v in bm.verts:
        v.co.x, v.co.y, v.co.z = v.co.x * sx + tx, v.co.y * sy + ty, v.co.z * sz + tz
    mesh = bpy.data.meshes.new(f"verdant_part_{kind}")
    bm.to_mesh(mesh)
    bm.free()
    return mesh


def _build(kind: str) -> bpy.types.Object:
    """A unit asset: 1 m across its crown, 1 m tall, standing on its origin."""
    if kind == "tree_round":
        parts = [(_primitive("cylinder", scale=(0.06, 0.06, 0.45), at=(0, 0, 0.225)), "bark"),
                 (_primitive("sphere", scale=(1.0, 1.0, 0.7), at=(0, 0, 0.62)), "leaf")]
    elif kind == "tree_conical":
        parts = [(_primitive("cylinder", scale=(0.05, 0.05, 0.2), at=(0, 0, 0.1)), "bark"),
                 (_primitive("cone", scale=(1.0, 1.0, 0.85), at=(0, 0, 0.575)), "needle")]
    elif kind == "tree_columnar":
        parts = [(_primitive("cylinder", scale=(0.08, 0.08, 0.1), at=(0, 0, 0.05)), "bark"),
                 (_primitive("sphere", scale=(1.0, 1.0, 0.92), at=(0, 0, 0.54)), "needle")]
    elif kind == "palm":
        parts = [(_primitive("cylinder", scale=(0.05, 0.05, 0.85), at=(0, 0, 0.425)), "bark"),
                 (_primitive("sphere", scale=(1.0, 1.0, 0.25), at=(0, 0, 0.88)), "frond")]
    elif kind == "shrub_mound":
        parts = [(_primitive("sphere", scale=(1.0, 1.0, 1.0), at=(0, 0, 0.45)), "shrub")]
    elif kind == "grass_clump":
        parts = [(_primitive("cone", scale=(1.0, 1.0, 1.0), at=(0, 0, 0.5)), "grass")]
    else:
        parts = [(_primitive("sphere", scale=(1.0, 1.0, 0.8), at=(0, 0, 0.4)), "perennial")]
    return _mesh_object(f"{assets.KINDS.index(kind):02d}_{kind}", parts)


def asset_collection(scene: bpy.types.Scene) -> bpy.types.Collection:
    """The asset collection (built once per file): kept out of the view layer, instanced only."""
    collection = bpy.data.collections.get(ASSET_COLLECTION)
    if collection is None:
        collection = bpy.data.collections.new(ASSET_COLLECTION)
        # Numbered names: Collection Info lists children by name, and the index picks them.
        for kind in assets.KINDS:
            collection.objects.link(_build(kind))
    if collection.name not in scene.collection.children:
        scene.collection.children.link(collection)
    layer = bpy.context.view_layer.layer_collection.children.get(collection.name)
    if layer is not None:
        layer.exclude = True
    return collection


def _node_group(collection: bpy.types.Collection) -> bpy.types.NodeTree:
    group = bpy.data.node_groups.get(PLANTS_NODE_GROUP)
    if group is not None:
        return group
    group = bpy.data.node_groups.new(PLANTS_NODE_GROUP, "GeometryNodeTree")
    scan_objects._new_group_socket(group, "INPUT", "NodeSocketGeometry", "Geometry")
    scan_objects._new_group_socket(group, "OUTPUT", "NodeSocketGeometry", "Geometry")
    nodes, links = group.nodes, group.links
    group_in, group_out = nodes.new("NodeGroupInput"), nodes.new("NodeGroupOutput")
    info = nodes.new("GeometryNodeCollectionInfo")
    info.inputs["Collection"].default_value = collection
    info.inputs["Separate Children"].default_value = True
    info.inputs["Reset Children"].default_value = True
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
    links.new(info.outputs[0], instance.inputs["Instance"])  # "Geometry" in 3.x, "Instances" in 4.x
    links.new(attribute(KIND_ATTRIBUTE, "INT", "Attribute_Int"), instance.inputs["Instance Index"])
    links.new(turn.outputs["Vector"], instance.inputs["Rotation"])
    links.new(attribute(SCALE_ATTRIBUTE, "FLOAT_VECTOR", "Attribute_Vector"), instance.inputs["Scale"])
    links.new(instance.outputs["Instances"], group_out.inputs["Geometry"])
    group_in.location, info.location = (-500, 0), (-500, -200)
    instance.location, group_out.location = (0, 0), (300, 0)
    return group


def plant_arrays(doc: dict[str, Any]) -> dict[str, Any]:
    """The plants of a layout document (and its existing trees) as the columns the plants
    object holds: one pass per field, the asset kind looked up once per species."""
    plants = doc.get("plants") or []
    # The existing trees the survey found, with the sizes it measured, as round-crowned trees
    # where their species is unknown.
    existing = [{"species": t.get("species") or "", "form": "tree", "rotation_deg": 0.0, **t}
                for t in doc.get("existing_trees") or []
                if t.get("crown_diameter_m", 0) > 0 and t.get("height_m", 0) > 0]
    everything = plants + existing
    n = len(everything)
    species_names = sorted({p["species"] for p in plants})
    lookup = {name: k for k, name in enumerate(species_names)}
    kind_of: dict[tuple[str, str, str], int] = {}

    def kind(p: dict[str, Any]) -> int:
        key = (p["species"], p["form"], p.get("genus", ""))
        if key not in kind_of:
            kind_of[key] = assets.KINDS.index(assets.asset_kind(*key))
        return kind_of[key]

    crown = np.fromiter((p["crown_diameter_m"] for p in everything), np.float32, n)
    return {
        "xyz": np.array([(p["x"], p["y"], p["z"]) for p in everything],
                        dtype=np.float64).reshape(-1, 3),
        "kind": np.fromiter((kind(p) for p in everything), np.int32, n),
        "size": np.column_stack([crown, crown, np.fromiter((p["height_m"] for p in everything),
                                                           np.float32, n)]),
        "turn": np.radians(np.fromiter((p.get("rotation_deg", 0.0) for p in everything),
                                       np.float64, n)).astype(np.float32),
        "plant": np.concatenate([np.arange(len(plants)), np.full(len(existing), -1)]).astype(np.int32),
        "species": np.array([lookup[p["species"]] for p in plants] + [-1] * len(existing),
                            dtype=np.int32),
        "locked": np.array([int(bool(p.get("locked"))) for p in plants] + [0] * len(existing),
                           dtype=np.int32),
        "species_names": species_names,
    }


def instance_layout(scene: bpy.types.Scene, layout_path: str | os.PathLike[str],
                    doc: dict[str, Any] | None = None) -> bpy.types.Object:
    """Put the plants of a layout.json (``doc`` when already read) and the site's existing trees
    on the scene as instances; replaces earlier ones."""
    if doc is None:
        doc = json.loads(Path(layout_path).read_text(encoding="utf-8"))
    if not doc.get("plants"):
        raise ValueError(f"{layout_path} holds no plants to instance")
    obj = instance_plants(scene, np.asarray(doc["origin"], dtype=np.float64), plant_arrays(doc),
                          layout_path)
    obj[STAMP_KEY] = layout_stamp(layout_path)
    return obj


def instance_plants(scene: bpy.types.Scene, origin: np.ndarray, arrays: dict[str, Any],
                    layout_path: str | os.PathLike[str] | None = None) -> bpy.types.Object:
    """The plants object from columns (plant_arrays): a point per plant at ``xyz`` (relative
    to ``origin``, float64) with its asset kind, size, turn, plant index, species and lock;
    replaces an earlier one. Vectorised: a million plants cost no Python loop."""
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
    for name, kind, key in ((KIND_ATTRIBUTE, "INT", "kind"), (SCALE_ATTRIBUTE, "FLOAT_VECTOR", "size"),
                            (TURN_ATTRIBUTE, "FLOAT", "turn"), (PLANT_ATTRIBUTE, "INT", "plant"),
                            (SPECIES_ATTRIBUTE, "INT", "species"), (LOCKED_ATTRIBUTE, "INT", "locked")):
        attribute = mesh.attributes.new(name, kind, "POINT")
        values = np.ascontiguousarray(arrays[key], dtype=np.int32 if kind == "INT" else np.float32)
        attribute.data.foreach_set("vector" if kind == "FLOAT_VECTOR" else "value", values.ravel())
    mesh.update()
    obj = bpy.data.objects.new(PLANTS_OBJECT, mesh)
    # The layout's origin relative to the site origin: float64 differences, then float32.
    obj.location = tuple(float(v) for v in (origin - site))
    if layout_path is not None:
        obj[LAYOUT_KEY] = str(Path(layout_path).resolve())
    obj[SPECIES_KEY] = list(arrays["species_names"])
    scene.collection.objects.link(obj)
    modifier = obj.modifiers.new("Verdant Plants", "NODES")
    modifier.node_group = _node_group(asset_collection(scene))
    return obj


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
    out = {"world": world}
    for key, name in (("plant", PLANT_ATTRIBUTE), ("species", SPECIES_ATTRIBUTE),
                      ("locked", LOCKED_ATTRIBUTE)):
        values = np.zeros(n, dtype=np.int32)
        attribute = mesh.attributes.get(name)
        if attribute is None:
            raise ValueError(f"{obj.name} lacks its {name} attribute: generate the planting again")
        attribute.data.foreach_get("value", values)
        out[key] = values
    return out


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
    n = len(mesh.vertices)
    selected = np.zeros(n, dtype=bool)
    mesh.vertices.foreach_get("select", selected)
    plant = np.zeros(n, dtype=np.int32)
    mesh.attributes[PLANT_ATTRIBUTE].data.foreach_get("value", plant)
    values = np.zeros(n, dtype=np.int32)
    mesh.attributes[name].data.foreach_get("value", values)
    chosen = selected & (plant >= 0)
    values[chosen] = value
    mesh.attributes[name].data.foreach_set("value", values)
    mesh.update()
    return int(chosen.sum())


def instance_count(obj: bpy.types.Object) -> int:
    """Instances the evaluated plants object holds (for tests and reports)."""
    depsgraph = bpy.context.evaluated_depsgraph_get()
    return sum(1 for inst in depsgraph.object_instances
               if inst.is_instance and inst.parent is not None and inst.parent.original == obj)
