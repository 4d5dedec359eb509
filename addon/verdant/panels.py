# SPDX-License-Identifier: GPL-3.0-or-later
"""The "Verdant" tab of the 3D View sidebar."""

from __future__ import annotations

import bpy

from . import scan_objects
from .operators import VERDANT_OT_import_scan, VERDANT_OT_import_terrain


class VIEW3D_PT_verdant_scan(bpy.types.Panel):
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Verdant"
    bl_label = "Scan"

    def draw(self, context):
        layout = self.layout
        settings = context.scene.verdant
        column = layout.column(align=True)
        column.prop(settings, "units")
        column.prop(settings, "drop_non_finite")
        column.prop(settings, "point_radius")
        layout.operator(VERDANT_OT_import_scan.bl_idname, icon="IMPORT")
        layout.operator(VERDANT_OT_import_terrain.bl_idname, icon="MESH_GRID")

        scans = scan_objects.scan_objects(context.scene)
        if not scans:
            layout.label(text="No scans yet", icon="INFO")
            return
        box = layout.box()
        for obj in scans:
            split = box.split(factor=0.55)
            split.label(text=obj.name, icon="OUTLINER_OB_POINTCLOUD")
            split.label(text=f"{len(obj.data.vertices):,} pts")
        origin = scan_objects.site_origin(context.scene)
        if origin is not None:
            column = layout.column(align=True)
            column.label(text="Site origin (float64):")
            column.label(text="  ".join(f"{v:.2f}" for v in origin))


CLASSES = (VIEW3D_PT_verdant_scan,)
