# SPDX-License-Identifier: GPL-3.0-or-later
"""Operators: read the settings, call verdant.core, report. No pipeline logic lives here."""


from pathlib import Path

import bpy
from bpy_extras.io_utils import ImportHelper

from . import flow, planting, properties, scan_objects, site_objects
from .core import ingest as core_ingest
from .core import layout as core_layout
from .core import site as core_site
from .core import surface as core_surface
from .core.errors import EXPECTED_ERRORS, Cancelled


class VERDANT_OT_import_scan(bpy.types.Operator, ImportHelper):
    """Import a point cloud (PLY, PCD, LAS or XYZ/CSV/TXT/PTS text) as a mesh of points with
    its colours"""

    bl_idname = "verdant.import_scan"
    bl_label = "Import Scan"
    bl_options = {"REGISTER", "UNDO"}

    filename_ext = ""
    filter_glob: bpy.props.StringProperty(default="*.ply;*.pcd;*.las;*.xyz;*.csv;*.txt;*.pts",
                                          options={"HIDDEN"})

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

        radius = settings.point_radius or scan_objects.display_radius(cloud)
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


class _Step:
    """An operator that runs one step of the flow (verdant.flow.Step).

    From a button (invoke) the long part runs on a worker thread while Blender stays
    responsive: progress in the status bar, Esc cancels. From a script or headless (execute)
    it runs in line. Either way an expected error (bad input, a step that did not converge) is
    an error report, never a traceback, and a cancelled or failed step changes nothing.
    Subclasses give ``prepare(context) -> flow.Step`` and ``conclude(context, result)``.
    """

    _timer = None

    def _fail(self, error) -> set[str]:
        if isinstance(error, Cancelled):
            self.report({"WARNING"}, f"{self.bl_label}: cancelled; nothing was changed")
        else:
            self.report({"ERROR"}, " ".join(str(error).split()))
        return {"CANCELLED"}

    def execute(self, context):
        window_manager = context.window_manager
        window_manager.progress_begin(0, 100)
        try:
            step = self.prepare(context)
            result = step.run(lambda f: window_manager.progress_update(int(f * 100)))
            return self.conclude(context, result)
        except EXPECTED_ERRORS as error:
            return self._fail(error)
        finally:
            window_manager.progress_end()
            step = result = None  # and with them the clouds read from the scene, then:
            flow.release_native_memory()

    def invoke(self, context, event):
        if bpy.app.background or context.window is None:
            return self.execute(context)
        try:
            self._step = self.prepare(context)
        except EXPECTED_ERRORS as error:
            return self._fail(error)
        self._job = flow.Job(self._step)
        self._job.start()
        window_manager = context.window_manager
        window_manager.progress_begin(0, 100)
        self._timer = window_manager.event_timer_add(0.1, window=context.window)
        window_manager.modal_handler_add(self)
        context.workspace.status_text_set(f"{self.bl_label}: running (Esc to cancel)")
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        job = self._job
        if event.type == "ESC":
            job.cancel()
        if event.type != "TIMER" and event.type != "ESC":
            return {"PASS_THROUGH"}
        context.window_manager.progress_update(int(job.fraction * 100))
        if job.is_alive() and event.type == "TIMER":
            return {"RUNNING_MODAL"}
        job.join()
        self._end(context)
        self._job = self._step = None  # the step's clouds go with it
        try:
            if job.error is not None:
                return self._fail(job.error)
            return self.conclude(context, job.finish())
        except EXPECTED_ERRORS as error:
            return self._fail(error)
        finally:
            del job
            flow.release_native_memory()

    def _end(self, context):
        window_manager = context.window_manager
        if self._timer is not None:
            window_manager.event_timer_remove(self._timer)
            self._timer = None
        window_manager.progress_end()
        context.workspace.status_text_set(None)


def _object_mode(cls, context, what):
    if context.mode != "OBJECT":
        cls.poll_message_set(f"Switch to Object Mode to {what}")
        return False
    return True


class VERDANT_OT_register_scans(_Step, bpy.types.Operator):
    """Register the selected scans onto the active one, from where they stand now, and move
    each that converged"""

    bl_idname = "verdant.register_scans"
    bl_label = "Register Scans"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        if not _object_mode(cls, context, "register scans"):
            return False
        active = context.active_object
        if active is None or active.get(scan_objects.OBJECT_KIND_KEY) != "scan":
            cls.poll_message_set("Make the scan to register onto the active object")
            return False
        if not any(o is not active and o.get(scan_objects.OBJECT_KIND_KEY) == "scan"
                   for o in context.selected_objects):
            cls.poll_message_set("Select the scans to register as well as the active one")
            return False
        return True

    def prepare(self, context):
        target = context.active_object
        sources = [o for o in context.selected_objects
                   if o is not target and o.get(scan_objects.OBJECT_KIND_KEY) == "scan"]
        options = properties.registration_options(context.scene.verdant)
        return flow.register_objects(context.scene, target, sources, options)

    def conclude(self, context, results):
        flow.remember(context.scene, "register", {"pairs": [
            {k: v for k, v in r.items() if k != "T_target_source"} for r in results]})
        moved = [r for r in results if r["converged"]]
        for r in results:
            if not r["converged"]:
                self.report({"WARNING"}, f"{r['source']} did not converge ({r['stop_reason']}); "
                            "left where it was: move it closer by hand or try Global Search")
        if not moved:
            return {"CANCELLED"}
        for r in moved:
            for warning in r["warnings"]:
                self.report({"WARNING"}, f"{r['source']}: {warning}")
        self.report({"INFO"}, "Registered " + ", ".join(
            f"{r['source']} (fitness {r['fitness']:.2f}, RMSE {r['inlier_rmse_m'] * 1e3:.1f} mm)"
            for r in moved) + f" onto {results[0]['target']}")
        return {"FINISHED"}


class VERDANT_OT_make_terrain(_Step, bpy.types.Operator):
    """Reconstruct the coloured terrain surface from the visible scans"""

    bl_idname = "verdant.make_terrain"
    bl_label = "Make Terrain"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        if not _object_mode(cls, context, "make the terrain"):
            return False
        if not scan_objects.scan_objects(context.scene):
            cls.poll_message_set("Import a scan first")
            return False
        return True

    def prepare(self, context):
        return flow.make_terrain(context, properties.section_values(context.scene.verdant, "mesh"))

    def conclude(self, context, made):
        obj, report = made
        q = report["quality"]
        flow.remember(context.scene, "mesh", {
            "triangles": report["triangles"], "method": report["method"],
            "resolution_m": report.get("terrain", {}).get("resolution_m"),
            "depth": report["options"]["depth"],
            "trimmed": report.get("mesher", {}).get("triangles_trimmed"),
            "mean_distance_m": q["mean_distance_m"],
            "outside_support": q["fraction_outside_support"], "warnings": report["warnings"]})
        for warning in report["warnings"]:
            self.report({"WARNING"}, warning)
        self.report({"INFO"}, f"{obj.name}: {report['triangles']:,} triangles, mean distance to "
                    f"the scans {q['mean_distance_m'] * 1e3:.1f} mm")
        return {"FINISHED"}


class VERDANT_OT_import_rgbd(_Step, bpy.types.Operator):
    """Register the frames of an RGB-D recording (.mkv) or frame folder to each other and
    import the walk as one scan"""

    bl_idname = "verdant.import_rgbd"
    bl_label = "Import RGB-D"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        if not _object_mode(cls, context, "import RGB-D frames"):
            return False
        if not context.scene.verdant.rgbd_path:
            cls.poll_message_set("Choose the recording (.mkv) or a file of the frame folder")
            return False
        return True

    def prepare(self, context):
        settings = context.scene.verdant
        return flow.import_rgbd(context.scene, settings.rgbd_path, settings.rgbd_step,
                                settings.point_radius, properties.registration_options(settings))

    def conclude(self, context, report):
        flow.remember(context.scene, "rgbd", report)
        for warning in report.get("warnings", []):
            self.report({"WARNING"}, warning)
        graph = report["pose_graph"]
        self.report({"INFO"}, f"{report['frames']} frames registered into {report['object']} "
                    f"({report['points']:,} points); pose graph: {graph['stop_reason']}")
        return {"FINISHED"}


class VERDANT_OT_find_zones(_Step, bpy.types.Operator):
    """Find the site's zones (lawn, buildings, water, paths, existing trees) from the scans or
    a site plan, and show them over the site"""

    bl_idname = "verdant.find_zones"
    bl_label = "Find Zones"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        if not _object_mode(cls, context, "find the zones"):
            return False
        settings = context.scene.verdant
        if settings.site_source == "SCANS" and not scan_objects.scan_objects(context.scene):
            cls.poll_message_set("Import a scan first, or take the zones from a site plan")
            return False
        if settings.site_source == "OBJECTS" and not site_objects.tagged_objects(context.scene):
            cls.poll_message_set("Draw the zones and tag them (Tag Zone) first")
            return False
        return True

    def prepare(self, context):
        settings = context.scene.verdant
        return flow.find_zones(context.scene, settings.site_source, settings.site_plan,
                               properties.section_values(settings, "site"))

    def conclude(self, context, report):
        flow.remember(context.scene, "site", report)
        for warning in report.get("warnings", []):
            self.report({"WARNING"}, warning)
        area = report["area_m2"]
        self.report({"INFO"}, f"Zones {report['width']} x {report['height']} cells: lawn "
                    f"{area.get('lawn', 0):,.0f} m², {report['trees']} existing trees")
        return {"FINISHED"}


ZONE_NONE = "NONE"
_ZONE_ITEMS = [(ZONE_NONE, "No Zone", "Remove the zone tag")] + [
    (name, name.title(), f"The shape is {name}" if name != "tree" else
     "An existing tree: its place, crown (its width) and height (its height)")
    for name in core_site.LABELS if name != "outside"]


class VERDANT_OT_tag_zone(bpy.types.Operator):
    """Tag the selected objects as a zone of the site (Site panel, Zones From: Drawn): shapes
    for areas seen from above, any object for an existing tree"""

    bl_idname = "verdant.tag_zone"
    bl_label = "Tag Zone"
    bl_options = {"REGISTER", "UNDO"}
    bl_property = "zone"

    zone: bpy.props.EnumProperty(name="Zone", items=_ZONE_ITEMS)

    @classmethod
    def poll(cls, context):
        if not context.selected_objects:
            cls.poll_message_set("Select the shapes you drew first")
            return False
        return True

    def invoke(self, context, event):
        context.window_manager.invoke_search_popup(self)
        return {"RUNNING_MODAL"}

    def execute(self, context):
        tagged = 0
        for obj in context.selected_objects:
            if self.zone == ZONE_NONE:
                if site_objects.ZONE_KEY in obj:
                    del obj[site_objects.ZONE_KEY]
                    tagged += 1
                continue
            if self.zone != "tree" and obj.type not in ("MESH", "CURVE", "FONT", "SURFACE"):
                self.report({"WARNING"}, f"{obj.name} is a {obj.type.lower()}, not a shape: "
                            "left untagged")
                continue
            obj[site_objects.ZONE_KEY] = self.zone
            # Solid view in Object colour shows the zones as the plan colours them.
            obj.color = (*(c / 255.0 for c in core_layout.ZONE_COLOURS[self.zone]), 1.0)
            tagged += 1
        if not tagged:
            self.report({"WARNING"}, "No object was tagged")
            return {"CANCELLED"}
        what = "untagged" if self.zone == ZONE_NONE else f"tagged {self.zone}"
        self.report({"INFO"}, f"{tagged} objects {what}")
        return {"FINISHED"}


class VERDANT_OT_generate_planting(_Step, bpy.types.Operator):
    """Lay out the plant communities on the lawn and instance them on the terrain"""

    bl_idname = "verdant.generate_planting"
    bl_label = "Generate Planting"
    bl_options = {"REGISTER", "UNDO"}

    optimise: bpy.props.BoolProperty(
        name="Optimise", description="Refine the heuristic layout by particle-swarm optimisation",
        default=False)
    reseed: bpy.props.BoolProperty(
        name="Re-seed", description="Take the next seed first, for another layout of the same "
        "rules", default=False)

    @classmethod
    def description(cls, context, properties_):
        if properties_.reseed:
            return "Take the next seed and lay out the planting again"
        if properties_.optimise:
            return "Lay out the planting and refine it by particle-swarm optimisation"
        return cls.__doc__

    @classmethod
    def poll(cls, context):
        return _object_mode(cls, context, "plant")

    def prepare(self, context):
        # Re-seed takes the next seed, kept only when the new layout is made.
        self._seed = context.scene.verdant.seed + int(self.reseed)
        return flow.plant(context.scene, self.optimise, self._seed)

    def conclude(self, context, made):
        settings = context.scene.verdant
        settings.seed = self._seed
        obj, doc = made
        m = doc["metrics"]
        pso = doc.get("pso") or {}
        flow.remember(context.scene, "layout", {
            "seed": self._seed, "trees": m["trees"], "shrubs": m["shrubs"],
            "polygons": m["polygons"]["placed"], "canopy_cover": m["canopy_cover"],
            "objective": m["objective"], "violations": m["violations"]["total"],
            "pso": {k: v for k, v in pso.items() if k != "history"}})
        if self.optimise and pso and not pso.get("converged", True):
            self.report({"WARNING"}, f"the optimisation stopped at its cap: {pso['stop_reason']}")
        self.report({"INFO"}, f"{m['trees']} trees and {m['shrubs']} shrubs in "
                    f"{m['polygons']['placed']} beds (seed {settings.seed})")
        return {"FINISHED"}


def _plants_object(cls, context):
    obj = context.active_object
    if obj is None or obj.name != planting.PLANTS_OBJECT:
        cls.poll_message_set("Make the plants (\"Verdant Plants\") the active object and select "
                             "the plants in Edit Mode")
        return None
    return obj


class VERDANT_OT_lock_plants(bpy.types.Operator):
    """Lock the selected plants, so that Generate, Optimise and Re-seed leave them where they are"""

    bl_idname = "verdant.lock_plants"
    bl_label = "Lock Plants"
    bl_options = {"REGISTER", "UNDO"}

    lock: bpy.props.BoolProperty(name="Lock", default=True,
                                 description="Lock the selected plants; off: unlock them")

    @classmethod
    def description(cls, context, properties_):
        return cls.__doc__ if properties_.lock else "Unlock the selected plants"

    @classmethod
    def poll(cls, context):
        return _plants_object(cls, context) is not None

    def execute(self, context):
        obj = context.active_object
        changed = planting.set_selected(obj, planting.LOCKED_ATTRIBUTE, int(self.lock))
        if not changed:
            self.report({"WARNING"}, "No plant is selected (existing trees are the site's, not "
                        "the planting's)")
            return {"CANCELLED"}
        self.report({"INFO"}, f"{'Locked' if self.lock else 'Unlocked'} {changed} plants")
        return {"FINISHED"}


def _layout_species(self, context):
    obj = bpy.data.objects.get(planting.PLANTS_OBJECT)
    names = list(obj.get(planting.SPECIES_KEY, [])) if obj is not None else []
    # Blender keeps the strings of a dynamic enum only while the list lives: keep it here.
    _layout_species.items = [(name, name, f"Plant {name} here") for name in names] or [
        ("NONE", "No Species", "Generate the planting first")]
    return _layout_species.items


class VERDANT_OT_swap_species(bpy.types.Operator):
    """Give the selected plants another of the layout's species (they are locked with it)"""

    bl_idname = "verdant.swap_species"
    bl_label = "Swap Species"
    bl_options = {"REGISTER", "UNDO"}
    bl_property = "species"

    species: bpy.props.EnumProperty(name="Species", items=_layout_species)

    @classmethod
    def poll(cls, context):
        return _plants_object(cls, context) is not None

    def invoke(self, context, event):
        context.window_manager.invoke_search_popup(self)
        return {"RUNNING_MODAL"}

    def execute(self, context):
        obj = context.active_object
        names = list(obj.get(planting.SPECIES_KEY, []))
        if self.species not in names:
            self.report({"ERROR"}, f"{self.species} is not among the layout's species")
            return {"CANCELLED"}
        changed = planting.set_selected(obj, planting.SPECIES_ATTRIBUTE, names.index(self.species))
        if not changed:
            self.report({"WARNING"}, "No plant is selected")
            return {"CANCELLED"}
        planting.set_selected(obj, planting.LOCKED_ATTRIBUTE, 1)
        planting.refresh(obj, planting.scene_appearance(context.scene))
        self.report({"INFO"}, f"{changed} plants are now {self.species} (and locked)")
        return {"FINISHED"}


class VERDANT_OT_apply_edits(bpy.types.Operator):
    """Write the plants as they are now (moved, deleted, swapped, locked) back into the layout,
    so that the plan, the schedule and the next layout follow them"""

    bl_idname = "verdant.apply_edits"
    bl_label = "Apply Edits"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        if not _object_mode(cls, context, "apply the edits"):
            return False
        if planting.PLANTS_OBJECT not in bpy.data.objects:
            cls.poll_message_set("Generate the planting first")
            return False
        return True

    def execute(self, context):
        try:
            edits = flow.sync_edits(context.scene)
        except EXPECTED_ERRORS as error:
            self.report({"ERROR"}, " ".join(str(error).split()))
            return {"CANCELLED"}
        if edits is None:
            self.report({"ERROR"}, "the plants object is not of the work folder's layout; "
                        "generate the planting again")
            return {"CANCELLED"}
        flow.remember(context.scene, "edits", edits)
        overlaps = edits["crown_overlaps"]
        if overlaps:
            self.report({"WARNING"}, f"{overlaps} pairs of crowns now overlap")
        self.report({"INFO"}, f"Edits applied: {edits['moved']} moved, {edits['swapped']} "
                    f"swapped, {edits['deleted']} deleted; {edits['locked']} plants locked")
        return {"FINISHED"}


class VERDANT_OT_export_plan(_Step, bpy.types.Operator):
    """Write the planting plan (DXF) and the plant schedule (CSV) into the work folder"""

    bl_idname = "verdant.export_plan"
    bl_label = "Export Plan"
    bl_options = {"REGISTER"}

    def prepare(self, context):
        return flow.export_plan(context.scene)

    def conclude(self, context, report):
        flow.remember(context.scene, "cad", {k: report[k] for k in ("dxf", "schedule", "inserts",
                                                                    "plants", "species")
                                             if k in report})
        self.report({"INFO"}, f"{report['inserts']} plants of {report['species']} species in "
                    f"{report['dxf']}")
        return {"FINISHED"}


class VERDANT_OT_render_views(bpy.types.Operator):
    """Render a bird's-eye and an eye-level view of the site (Cycles) into the work folder"""

    bl_idname = "verdant.render_views"
    bl_label = "Render Views"
    bl_options = {"REGISTER"}

    @classmethod
    def poll(cls, context):
        return _object_mode(cls, context, "render")

    def execute(self, context):
        try:
            images = flow.render_views(context.scene)
        except EXPECTED_ERRORS as error:
            self.report({"ERROR"}, " ".join(str(error).split()))
            return {"CANCELLED"}
        flow.remember(context.scene, "render", images)
        self.report({"INFO"}, "Rendered " + ", ".join(images.values()))
        return {"FINISHED"}


def menu_import(self, context):
    self.layout.operator(VERDANT_OT_import_scan.bl_idname,
                         text="Verdant Scan (.ply, .pcd, .las, .xyz)")
    self.layout.operator(VERDANT_OT_import_terrain.bl_idname, text="Verdant Terrain (.ply)")


CLASSES = (VERDANT_OT_import_scan, VERDANT_OT_import_rgbd, VERDANT_OT_import_terrain,
           VERDANT_OT_register_scans,
           VERDANT_OT_make_terrain, VERDANT_OT_find_zones, VERDANT_OT_tag_zone,
           VERDANT_OT_generate_planting,
           VERDANT_OT_lock_plants, VERDANT_OT_swap_species, VERDANT_OT_apply_edits,
           VERDANT_OT_export_plan, VERDANT_OT_render_views)
