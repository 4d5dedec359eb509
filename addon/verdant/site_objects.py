# SPDX-License-Identifier: GPL-3.0-or-later
"""The site's built objects in the scene: buildings as blocks on their footprints."""

from __future__ import annotations

from typing import Any

import bmesh
import bpy
import numpy as np

from . import scan_objects

BUILDINGS_OBJECT = "Verdant Buildings"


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
