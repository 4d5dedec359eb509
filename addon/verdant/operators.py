# SPDX-License-Identifier: GPL-3.0-or-later
"""Operators: read the settings, call verdant.core, report. No pipeline logic lives here."""


import math
from pathlib import Path

import bpy
from bpy_extras.io_utils import ImportHelper

from . import scan_objects
from .core import ingest as core_ingest
from .core import surface as core_surface
from .core.errors import EXPECTED_ERRORS


def _display_radius(cloud) -> float:
    """0.6 of the mean spacing of points spread over the cloud's bounding box, so neighbouring
    points just overlap (a display guess)."""
    low, high = cloud.bounds()
    extent = sorted(float(h - l) for l, h in zip(low, high))
    # Scans are surfaces: spread the points over the two largest extents of the box.
    area = max(extent[1] * extent[2], 1e-12)
    return 0.6 * math.sqrt(area / max(len(cloud), 1))


class VERDANT_OT_import_scan(bpy.types.Operator, ImportHelper):
    """Import a point cloud (PLY or PCD) as a mesh of points with its colours"""

    bl_idname = "verdant.import_scan"
    bl_label = "Import Scan"
    bl_options = {"REGISTER", "UNDO"}

    filename_ext = ""
    filter_glob: bpy.props.StringProperty(default="*.ply;*.pcd", options={"HIDDEN"})

    @classmethod
    def poll(cls, context):
        if context.mode != "OBJECT":
            cls.poll_message_set("Switch to Object Mode to import a scan")
            return False
        return True

    def execute(self, context):
        settings = context.scene.verdant
        path = Path(self.filepath)
        window_manager = context.window_manager
        window_manager.progress_begin(0, 100)
        try:
            cloud, report = core_ingest.read_cloud(
                path,
                drop_non_finite=settings.drop_non_finite,
                progress=lambda fraction: window_manager.progress_update(int(fraction * 100)),
            )
            core_ingest.require_points(cloud, path, report)
            placed = core_ingest.place_in_metres(cloud, report, settings.units)
            units = placed["units"]
        except EXPECTED_ERRORS as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        finally:
            window_manager.progress_end()

        radius = settings.point_radius or _display_radius(cloud)
        obj = scan_objects.cloud_to_object(context, cloud, path.stem, path, radius)
        for other in context.selected_objects:
            other.select_set(False)
        obj.select_set(True)
        context.view_layer.objects.active = obj
        dropped = report["dropped_non_finite"]
        self.report(
            {"INFO"},
            f"Imported {len(cloud)} points from {path.name}"
            + (f" ({dropped} non-finite dropped)" if dropped else "")
            + (f", units {units}" if units != "unknown" else ""),
        )
        return {"FINISHED"}


class VERDANT_OT_import_terrain(bpy.types.Operator, ImportHelper):
    """Import a terrain mesh written by Verdant (bin/verdant mesh) with its colours"""

    bl_idname = "verdant.import_terrain"
    bl_label = "Import Terrain"
    bl_options = {"REGISTER", "UNDO"}

    filename_ext = ".ply"
    filter_glob: bpy.props.StringProperty(default="*.ply", options={"HIDDEN"})

    @classmethod
    def poll(cls, context):
        if context.mode != "OBJECT":
            cls.poll_message_set("Switch to Object Mode to import a terrain")
            return False
        return True

    def execute(self, context):
        path = Path(self.filepath)
        try:
            mesh = core_surface.read_mesh(path)
        except EXPECTED_ERRORS as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        obj = scan_objects.mesh_to_object(context, mesh, path.stem, path)
        for other in context.selected_objects:
            other.select_set(False)
        obj.select_set(True)
        context.view_layer.objects.active = obj
        self.report({"INFO"}, f"Imported {len(mesh['triangles'])} triangles from {path.name}")
        return {"FINISHED"}


def menu_import(self, context):
    self.layout.operator(VERDANT_OT_import_scan.bl_idname, text="Verdant Scan (.ply, .pcd)")
    self.layout.operator(VERDANT_OT_import_terrain.bl_idname, text="Verdant Terrain (.ply)")


CLASSES = (VERDANT_OT_import_scan, VERDANT_OT_import_terrain)
