# SPDX-License-Identifier: GPL-3.0-or-later
"""The "Verdant" tab of the 3D View sidebar: Scan, Register, Surface, Site, Planting, Output,
in the order a designer works. Panels only draw settings, buttons and the last reports."""

from __future__ import annotations

import bpy

from . import flow, scan_objects, site_objects
from .operators import (VERDANT_OT_apply_edits, VERDANT_OT_export_plan,
                        VERDANT_OT_find_zones, VERDANT_OT_generate_planting, VERDANT_OT_tag_zone,
                        VERDANT_OT_import_rgbd, VERDANT_OT_import_scan,
                        VERDANT_OT_import_terrain,
                        VERDANT_OT_lock_plants, VERDANT_OT_make_terrain,
                        VERDANT_OT_register_scans, VERDANT_OT_render_views,
                        VERDANT_OT_swap_species)


class _VerdantPanel:
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Verdant"


def _report_lines(layout, lines: list[str], icon: str = "INFO") -> None:
    box = layout.box()
    column = box.column(align=True)
    for k, line in enumerate(lines):
        column.label(text=line, icon=icon if k == 0 else "BLANK1")


class VIEW3D_PT_verdant_scan(_VerdantPanel, bpy.types.Panel):
    bl_label = "Scan"

    def draw(self, context):
        layout = self.layout
        settings = context.scene.verdant
        column = layout.column(align=True)
        column.prop(settings, "units")
        column.prop(settings, "drop_non_finite")
        column.prop(settings, "point_radius")
        layout.operator(VERDANT_OT_import_scan.bl_idname, icon="IMPORT")
        column = layout.column(align=True)
        column.prop(settings, "rgbd_path")
        row = column.row(align=True)
        row.prop(settings, "rgbd_step")
        row.operator(VERDANT_OT_import_rgbd.bl_idname, icon="CAMERA_DATA")
        report = flow.recalled(context.scene, "rgbd")
        if report:
            _report_lines(layout, [f"{report['object']}: {report['frames']} frames, "
                                   f"{report['points']:,} points",
                                   f"pose graph: {report['pose_graph']['stop_reason']}"])
        layout.operator(VERDANT_OT_import_terrain.bl_idname, icon="MESH_GRID")
        layout.prop(settings, "work_dir")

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


class VIEW3D_PT_verdant_register(_VerdantPanel, bpy.types.Panel):
    bl_label = "Register"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context):
        layout = self.layout
        r = context.scene.verdant.register
        column = layout.column(align=True)
        for name in ("method", "voxel_size_m", "overlap", "auto_overlap", "max_iterations",
                     "global_search"):
            column.prop(r, name)
        layout.label(text="Select the scans, the target last (active)")
        layout.operator(VERDANT_OT_register_scans.bl_idname, icon="SNAP_ON")
        report = flow.recalled(context.scene, "register")
        if report:
            lines = []
            for pair in report["pairs"]:
                state = "converged" if pair["converged"] else "did not converge"
                lines.append(f"{pair['source']} onto {pair['target']}: {state}")
                lines.append(f"  fitness {pair['fitness']:.2f}, RMSE "
                             f"{pair['inlier_rmse_m'] * 1e3:.1f} mm, {pair['iterations']} "
                             f"iterations")
            _report_lines(layout, lines)


class VIEW3D_PT_verdant_surface(_VerdantPanel, bpy.types.Panel):
    bl_label = "Surface"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context):
        layout = self.layout
        mesh = context.scene.verdant.mesh
        column = layout.column(align=True)
        column.prop(mesh, "method")
        # Only the method's own settings: depth and trimming for screened Poisson, the grid and
        # its gaps for the terrain; the comparisons have none.
        if mesh.method == "screened-poisson":
            names = ("depth", "trim", "boundary", "samples_per_node", "screening")
        elif mesh.method == "terrain":
            names = ("resolution_m", "ground", "max_gap_m", "smoothing")
        else:
            names = ()
        for name in names + ("colour_neighbours",):
            column.prop(mesh, name)
        layout.operator(VERDANT_OT_make_terrain.bl_idname, icon="MESH_GRID")
        report = flow.recalled(context.scene, "mesh")
        if report:
            lines = [f"{report['triangles']:,} triangles ({report['method']})"]
            if report.get("trimmed") is not None:
                lines.append(f"depth {report['depth']}, {report['trimmed']:,} triangles trimmed")
            lines += [f"mean distance to the scans {report['mean_distance_m'] * 1e3:.1f} mm",
                      f"{report['outside_support'] * 100:.1f} % of the surface away from the data"]
            _report_lines(layout, lines)


class VIEW3D_PT_verdant_site(_VerdantPanel, bpy.types.Panel):
    bl_label = "Site"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context):
        layout = self.layout
        settings = context.scene.verdant
        layout.prop(settings, "site_source", expand=True)
        if settings.site_source == "PLAN":
            layout.prop(settings, "site_plan")
        elif settings.site_source == "OBJECTS":
            row = layout.row(align=True)
            row.operator(VERDANT_OT_tag_zone.bl_idname, icon="OUTLINER_DATA_GP_LAYER")
            row.label(text=f"{len(site_objects.tagged_objects(context.scene))} tagged")
        column = layout.column(align=True)
        for name in ("cell_size_m", "label_property", "layer_map", "units", "background"):
            if name in ("label_property", "layer_map", "units") and settings.site_source != "PLAN":
                continue
            column.prop(settings.site, name)
        layout.operator(VERDANT_OT_find_zones.bl_idname, icon="MOD_MASK")
        report = flow.recalled(context.scene, "site")
        if report:
            area = report["area_m2"]
            _report_lines(layout, [f"{report['width']} x {report['height']} cells of "
                                   f"{report['cell_size']:g} m"]
                          + [f"{name}: {value:,.0f} m²" for name, value in area.items() if value]
                          + [f"{report['trees']} existing trees kept"])


class VIEW3D_PT_verdant_planting(_VerdantPanel, bpy.types.Panel):
    bl_label = "Planting"

    def draw(self, context):
        layout = self.layout
        settings = context.scene.verdant
        plants = settings.plants
        column = layout.column(align=True)
        column.label(text="Site")
        for name in ("zone", "light", "region", "habitat", "water", "soil"):
            column.prop(plants, name)
        column = layout.column(align=True)
        column.label(text="Rules")
        for name in ("native_share", "diversity", "budget", "max_height_m", "forms"):
            column.prop(plants, name)
        column = layout.column(align=True)
        column.label(text="Layout")
        for name in ("fill_fraction", "mean_polygon_area_m2", "gap_m", "rotations"):
            column.prop(settings.layout, name)
        column.prop(settings, "seed")
        row = layout.row(align=True)
        row.operator(VERDANT_OT_generate_planting.bl_idname, text="Generate", icon="OUTLINER_OB_POINTCLOUD")
        optimise = row.operator(VERDANT_OT_generate_planting.bl_idname, text="Optimise",
                                icon="MODIFIER")
        optimise.optimise = True
        reseed = row.operator(VERDANT_OT_generate_planting.bl_idname, text="Re-seed",
                              icon="FILE_REFRESH")
        reseed.reseed = True
        column = layout.column(align=True)
        column.label(text="Edit the plants in Edit Mode of Verdant Plants")
        row = column.row(align=True)
        row.operator(VERDANT_OT_lock_plants.bl_idname, text="Lock", icon="LOCKED").lock = True
        row.operator(VERDANT_OT_lock_plants.bl_idname, text="Unlock", icon="UNLOCKED").lock = False
        row.operator(VERDANT_OT_swap_species.bl_idname, text="Swap", icon="ARROW_LEFTRIGHT")
        column.operator(VERDANT_OT_apply_edits.bl_idname, icon="CHECKMARK")
        report = flow.recalled(context.scene, "layout")
        if report:
            objective = report["objective"]
            _report_lines(layout, [
                f"{report['trees']} trees, {report['shrubs']} shrubs in {report['polygons']} beds",
                f"canopy cover {report['canopy_cover'] * 100:.1f} %, seed {report['seed']}",
                f"objective {objective['heuristic']['objective']:.4f} -> "
                f"{objective['final']['objective']:.4f}",
                f"rule violations: {report['violations']}"])


class VIEW3D_PT_verdant_output(_VerdantPanel, bpy.types.Panel):
    bl_label = "Output"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context):
        layout = self.layout
        settings = context.scene.verdant
        column = layout.column(align=True)
        for name in ("project", "scale", "per_area"):
            column.prop(settings.cad, name)
        layout.operator(VERDANT_OT_export_plan.bl_idname, icon="EXPORT")
        # How the plants look (changing these updates them in the viewport at once).
        column = layout.column(align=True)
        for name in ("season", "plant_size"):
            column.prop(settings.render, name)
        column = layout.column(align=True)
        for name in ("samples", "resolution_x", "resolution_y"):
            column.prop(settings.render, name)
        layout.operator(VERDANT_OT_render_views.bl_idname, icon="RENDER_STILL")
        lines = []
        cad = flow.recalled(context.scene, "cad")
        if cad:
            lines.append(f"plan: {cad['inserts']} plants, {cad['species']} species")
        images = flow.recalled(context.scene, "render")
        if images:
            lines += [f"{name}: {bpy.path.basename(path)}" for name, path in images.items()]
        if lines:
            _report_lines(layout, lines)


CLASSES = (VIEW3D_PT_verdant_scan, VIEW3D_PT_verdant_register, VIEW3D_PT_verdant_surface,
           VIEW3D_PT_verdant_site, VIEW3D_PT_verdant_planting, VIEW3D_PT_verdant_output)
