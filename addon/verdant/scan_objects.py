# SPDX-License-Identifier: GPL-3.0-or-later
"""Point clouds as Blender objects: vertices, a colour attribute, and a display modifier.

Survey coordinates do not fit Blender's float32 locations, so the scene keeps one float64 *site
origin* (an ID property, which Blender stores as double) and every scan object sits at
``cloud.origin - site_origin``; the exact origin of each scan is kept on its object.
"""

from __future__ import annotations

from pathlib import Path

import bpy
import numpy as np

SITE_ORIGIN_KEY = "verdant_site_origin"
OBJECT_ORIGIN_KEY = "verdant_origin"
OBJECT_SOURCE_KEY = "verdant_source"
OBJECT_KIND_KEY = "verdant_kind"
COLOR_ATTRIBUTE = "Col"
NORMAL_ATTRIBUTE = "verdant_normal"
POINTS_NODE_GROUP = "Verdant Scan Points"
POINTS_MATERIAL = "Verdant Scan Colour"
POINTS_MODIFIER = "Verdant Points"


def site_origin(scene: bpy.types.Scene) -> np.ndarray | None:
    value = scene.get(SITE_ORIGIN_KEY)
    return None if value is None else np.array(value, dtype=np.float64)


def ensure_site_origin(scene: bpy.types.Scene, origin: np.ndarray) -> np.ndarray:
    """The scene's site origin; the first scan sets it (rounded to whole units)."""
    current = site_origin(scene)
    if current is None:
        current = np.round(np.asarray(origin, dtype=np.float64))
        scene[SITE_ORIGIN_KEY] = [float(v) for v in current]
    return current


def scan_objects(scene: bpy.types.Scene) -> list[bpy.types.Object]:
    return [obj for obj in scene.objects if obj.get(OBJECT_KIND_KEY) == "scan"]


def _colour_material(name: str, roughness: float | None = None) -> bpy.types.Material:
    """A material whose base colour is the colour attribute `Col` (made once, then reused)."""
    material = bpy.data.materials.get(name)
    if material is not None:
        return material
    material = bpy.data.materials.new(name)
    material.use_nodes = True
    nodes = material.node_tree.nodes
    shader = nodes.get("Principled BSDF")
    if roughness is not None:
        shader.inputs["Roughness"].default_value = roughness
    attribute = nodes.new("ShaderNodeAttribute")
    attribute.attribute_name = COLOR_ATTRIBUTE
    attribute.location = (-300, 200)
    material.node_tree.links.new(attribute.outputs["Color"], shader.inputs["Base Color"])
    return material


def _points_material() -> bpy.types.Material:
    return _colour_material(POINTS_MATERIAL)


def _new_group_socket(group: bpy.types.NodeTree, in_out: str, socket_type: str, name: str):
    # Blender 4.0 moved node-group sockets to NodeTree.interface; 3.x has inputs/outputs.
    if hasattr(group, "interface"):
        return group.interface.new_socket(name, in_out=in_out, socket_type=socket_type)
    sockets = group.inputs if in_out == "INPUT" else group.outputs
    return sockets.new(socket_type, name)


def _points_node_group() -> bpy.types.NodeTree:
    """Mesh to Points with the scan colour material, so scans show in the viewport and render."""
    group = bpy.data.node_groups.get(POINTS_NODE_GROUP)
    if group is not None:
        return group
    group = bpy.data.node_groups.new(POINTS_NODE_GROUP, "GeometryNodeTree")
    _new_group_socket(group, "INPUT", "NodeSocketGeometry", "Geometry")
    radius = _new_group_socket(group, "INPUT", "NodeSocketFloat", "Radius")
    radius.default_value = 0.01
    radius.min_value = 0.0
    _new_group_socket(group, "OUTPUT", "NodeSocketGeometry", "Geometry")
    nodes = group.nodes
    group_in = nodes.new("NodeGroupInput")
    group_out = nodes.new("NodeGroupOutput")
    to_points = nodes.new("GeometryNodeMeshToPoints")
    set_material = nodes.new("GeometryNodeSetMaterial")
    set_material.inputs["Material"].default_value = _points_material()
    group_in.location, to_points.location = (-400, 0), (-150, 0)
    set_material.location, group_out.location = (100, 0), (350, 0)
    links = group.links
    links.new(group_in.outputs["Geometry"], to_points.inputs["Mesh"])
    links.new(group_in.outputs["Radius"], to_points.inputs["Radius"])
    links.new(to_points.outputs["Points"], set_material.inputs["Geometry"])
    links.new(set_material.outputs["Geometry"], group_out.inputs["Geometry"])
    return group


def _radius_input_identifier(group: bpy.types.NodeTree) -> str:
    if hasattr(group, "interface"):
        for item in group.interface.items_tree:
            if getattr(item, "in_out", None) == "INPUT" and item.name == "Radius":
                return item.identifier
    return group.inputs["Radius"].identifier


def cloud_to_object(
    context: bpy.types.Context,
    cloud,
    name: str,
    source: str | Path,
    point_radius: float,
) -> bpy.types.Object:
    """Create a mesh object holding the cloud's points (and colours, normals) in the scene."""
    count = len(cloud)
    mesh = bpy.data.meshes.new(name)
    mesh.vertices.add(count)
    # foreach_set wants a flat buffer; the cloud's points are already contiguous float32.
    mesh.vertices.foreach_set("co", np.ascontiguousarray(cloud.points, dtype=np.float32).ravel())
    if cloud.has_colors:
        # Float colour, not byte colour: Cycles 3.4 does not pass byte colour attributes on to
        # the point cloud that Mesh to Points makes, so a byte attribute renders grey.
        attribute = mesh.color_attributes.new(COLOR_ATTRIBUTE, "FLOAT_COLOR", "POINT")
        rgba = np.ones((count, 4), dtype=np.float32)
        rgba[:, :3] = cloud.colors / np.float32(255.0)
        # Scan colours are sRGB; color_srgb converts them to the scene-linear values stored.
        attribute.data.foreach_set("color_srgb", rgba.ravel())
        mesh.color_attributes.active_color = attribute
    if cloud.has_normals:
        normals = mesh.attributes.new(NORMAL_ATTRIBUTE, "FLOAT_VECTOR", "POINT")
        normals.data.foreach_set("vector", np.ascontiguousarray(cloud.normals).ravel())
    mesh.update()

    obj = bpy.data.objects.new(name, mesh)
    origin = np.asarray(cloud.origin, dtype=np.float64)
    base = ensure_site_origin(context.scene, origin)
    obj.location = tuple(float(v) for v in (origin - base))
    obj[OBJECT_ORIGIN_KEY] = [float(v) for v in origin]
    obj[OBJECT_SOURCE_KEY] = str(source)
    obj[OBJECT_KIND_KEY] = "scan"

    group = _points_node_group()
    modifier = obj.modifiers.new(POINTS_MODIFIER, "NODES")
    modifier.node_group = group
    modifier[_radius_input_identifier(group)] = float(point_radius)

    context.collection.objects.link(obj)
    return obj


TERRAIN_MATERIAL = "Verdant Terrain Colour"
CONFIDENCE_ATTRIBUTE = "verdant_confidence"


def terrain_objects(scene: bpy.types.Scene) -> list[bpy.types.Object]:
    return [obj for obj in scene.objects if obj.get(OBJECT_KIND_KEY) == "terrain"]


def _terrain_material() -> bpy.types.Material:
    return _colour_material(TERRAIN_MATERIAL, roughness=0.9)


def mesh_to_object(context: bpy.types.Context, mesh_data: dict, name: str,
                   source: str | Path) -> bpy.types.Object:
    """A terrain mesh (verdant.core.surface.read_mesh) as an object placed by the site origin,
    with its vertex colours and confidence as attributes."""
    vertices, triangles = mesh_data["vertices"], mesh_data["triangles"]
    mesh = bpy.data.meshes.new(name)
    mesh.vertices.add(len(vertices))
    mesh.vertices.foreach_set("co", np.ascontiguousarray(vertices, dtype=np.float32).ravel())
    mesh.loops.add(3 * len(triangles))
    mesh.loops.foreach_set("vertex_index", np.ascontiguousarray(triangles, dtype=np.int32).ravel())
    mesh.polygons.add(len(triangles))
    mesh.polygons.foreach_set("loop_start", np.arange(0, 3 * len(triangles), 3, dtype=np.int32))
    mesh.polygons.foreach_set("loop_total", np.full(len(triangles), 3, dtype=np.int32))
    if mesh_data["colors"] is not None:
        attribute = mesh.color_attributes.new(COLOR_ATTRIBUTE, "FLOAT_COLOR", "POINT")
        rgba = np.ones((len(vertices), 4), dtype=np.float32)
        rgba[:, :3] = mesh_data["colors"] / np.float32(255.0)
        attribute.data.foreach_set("color_srgb", rgba.ravel())
        mesh.color_attributes.active_color = attribute
    if mesh_data["confidence"] is not None:
        confidence = mesh.attributes.new(CONFIDENCE_ATTRIBUTE, "FLOAT", "POINT")
        confidence.data.foreach_set("value", np.ascontiguousarray(mesh_data["confidence"]))
    mesh.update(calc_edges=True)
    mesh.validate(clean_customdata=False)
    mesh.materials.append(_terrain_material())

    obj = bpy.data.objects.new(name, mesh)
    origin = np.asarray(mesh_data["origin"], dtype=np.float64)
    base = ensure_site_origin(context.scene, origin)
    obj.location = tuple(float(v) for v in (origin - base))
    obj[OBJECT_ORIGIN_KEY] = [float(v) for v in origin]
    obj[OBJECT_SOURCE_KEY] = str(source)
    obj[OBJECT_KIND_KEY] = "terrain"
    context.collection.objects.link(obj)
    return obj


def display_radius(cloud) -> float:
    """0.6 of the mean spacing of points spread over the cloud's bounding box, so neighbouring
    points just overlap (a display guess)."""
    import math

    low, high = cloud.bounds()
    extent = sorted(float(h - l) for l, h in zip(low, high))
    # Scans are surfaces: spread the points over the two largest extents of the box.
    area = max(extent[1] * extent[2], 1e-12)
    return 0.6 * math.sqrt(area / max(len(cloud), 1))
