# SPDX-License-Identifier: GPL-3.0-or-later
"""The site's objects in the scene: buildings as blocks on their footprints, and the zones a
designer draws and tags (as a site plan the site stage reads)."""

from __future__ import annotations

from typing import Any

import bmesh
import bpy
import numpy as np

from . import scan_objects

BUILDINGS_OBJECT = "Verdant Buildings"
ZONE_KEY = "verdant_zone"  # the zone an object the designer drew stands for


def _material() -> bpy.types.Material:
    material = bpy.data.materials.get("Verdant Building") or bpy.data.materials.new("Verdant Building")
    material.diffuse_color = (0.62, 0.58, 0.55, 1.0)
    material.use_nodes = True
    bsdf = material.node_tree.nodes.get("Principled BSDF")
    if bsdf is not None:
        bsdf.inputs["Base Color"].default_value = (0.62, 0.58, 0.55, 1.0)
        bsdf.inputs["Roughness"].default_value = 0.8
    return material


def add_buildings(scene: bpy.types.Scene, buildings: list[dict[str, Any]]) -> bpy.types.Object | None:
    """One object of blocks, a footprint extruded from its base to its roof per building
    (site.buildings); replaces an earlier one. None when there is no building."""
    old = bpy.data.objects.get(BUILDINGS_OBJECT)
    if old is not None:
        mesh = old.data
        bpy.data.objects.remove(old)
        bpy.data.meshes.remove(mesh)
    if not buildings:
        return None
    site = scan_objects.site_origin(scene)
    if site is None:
        site = np.array([*buildings[0]["outline"][0], buildings[0]["base_z"]], dtype=np.float64)
        site = scan_objects.ensure_site_origin(scene, site)
    bm = bmesh.new()
    for b in buildings:
        ring = np.asarray(b["outline"], dtype=np.float64) - site[:2]
        base, top = b["base_z"] - site[2], b["top_z"] - site[2]
        verts = [bm.verts.new((float(x), float(y), float(base))) for x, y in ring]
        face = bm.faces.new(verts)
        # Keep the floor: the block is closed, so its normals can be made to face out.
        extruded = bmesh.ops.extrude_face_region(bm, geom=[face], use_keep_orig=True)
        moved = [g for g in extruded["geom"] if isinstance(g, bmesh.types.BMVert)]
        bmesh.ops.translate(bm, verts=moved, vec=(0.0, 0.0, float(top - base)))
    bmesh.ops.recalc_face_normals(bm, faces=bm.faces[:])
    mesh = bpy.data.meshes.new(BUILDINGS_OBJECT)
    bm.to_mesh(mesh)
    bm.free()
    mesh.materials.append(_material())
    obj = bpy.data.objects.new(BUILDINGS_OBJECT, mesh)
    scene.collection.objects.link(obj)
    return obj


def tagged_objects(scene: bpy.types.Scene) -> list[bpy.types.Object]:
    """The scene's objects tagged with a zone, by name."""
    return sorted((o for o in scene.objects if o.get(ZONE_KEY)), key=lambda o: o.name)


def drawn_plan(scene: bpy.types.Scene) -> dict[str, Any]:
    """The tagged objects as a GeoJSON site plan in survey coordinates (the site origin added
    back): each face of a drawn shape (mesh, or a filled curve) a polygon of its zone, seen from
    above, so where shapes overlap the higher one wins (a path drawn over the lawn); an object
    tagged "tree" an existing tree at its place, its crown its width and its height its height
    (or the crown_diameter_m / height_m / species it carries)."""
    objects = tagged_objects(scene)
    if not objects:
        raise ValueError("no object is tagged with a zone: draw the zones (a plane, a filled "
                         "outline or curve), select them and use Tag Zone")
    site = scan_objects.site_origin(scene)
    site = np.zeros(3) if site is None else site
    depsgraph = bpy.context.evaluated_depsgraph_get()
    shapes, features = [], []
    for obj in objects:
        label = str(obj[ZONE_KEY])
        matrix = np.array(obj.matrix_world, dtype=np.float64)
        if label == "tree":
            width = max(obj.dimensions.x, obj.dimensions.y)
            properties = {"zone": "tree",
                          "crown_diameter_m": obj.get("crown_diameter_m") or width or None,
                          "height_m": obj.get("height_m") or obj.dimensions.z or None,
                          "species": obj.get("species")}
            if not properties["crown_diameter_m"]:
                raise ValueError(f"{obj.name} is tagged as an existing tree but has no width: "
                                 "give it a crown_diameter_m property, or scale it to its crown")
            x, y = matrix[:2, 3] + site[:2]
            features.append({"type": "Feature", "properties": properties,
                             "geometry": {"type": "Point", "coordinates": [x, y]}})
            continue
        evaluated = obj.evaluated_get(depsgraph)
        try:
            mesh = evaluated.to_mesh()
        except RuntimeError:
            mesh = None
        if mesh is None or not len(mesh.polygons):
            if mesh is not None:
                evaluated.to_mesh_clear()
            raise ValueError(f"{obj.name} is tagged '{label}' but has no faces: fill its outline "
                             "(F in Edit Mode), or give its curve a fill")
        co = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
        mesh.vertices.foreach_get("co", co)
        world = co.reshape(-1, 3).astype(np.float64) @ matrix[:3, :3].T + matrix[:3, 3]
        xy = world[:, :2] + site[:2]
        rings = []
        for polygon in mesh.polygons:
            ring = xy[list(polygon.vertices)]
            local = ring - ring[0]  # survey coordinates are large: the area from differences
            area = 0.5 * abs(np.dot(local[:, 0], np.roll(local[:, 1], -1))
                             - np.dot(local[:, 1], np.roll(local[:, 0], -1)))
            if area < 1e-6:
                continue  # a face seen edge-on from above covers no ground
            rings.append([ring.tolist() + [ring[0].tolist()]])
        evaluated.to_mesh_clear()
        if not rings:
            raise ValueError(f"{obj.name} is tagged '{label}' but its faces stand on edge: draw "
                             "zones flat, as seen from above")
        shapes.append((float(world[:, 2].max()), obj.name, {
            "type": "Feature", "properties": {"zone": label, "object": obj.name},
            "geometry": {"type": "MultiPolygon", "coordinates": rings}}))
    # The site stage paints later polygons over earlier ones: the highest shape last.
    shapes.sort(key=lambda shape: shape[:2])
    return {"type": "FeatureCollection", "features": [s[2] for s in shapes] + features}
