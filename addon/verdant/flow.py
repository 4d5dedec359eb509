# SPDX-License-Identifier: GPL-3.0-or-later
"""The panels' flow on the scene's objects: scans as clouds where the viewport shows them,
registration applied to their objects, the terrain, the zones overlay, the planting, the plan
and the renders. Each step writes its files into the work folder, laid out as a scene file's
output folder (mesh/, site/, layout/, cad/, render/), and calls the verdant.core function the
command line calls, so the panels and `bin/verdant` give the same results.
"""

from __future__ import annotations

import json
import tempfile
import threading
from pathlib import Path
from typing import Any, Callable

import bpy
import numpy as np

from . import planting, properties, render, scan_objects, site_objects
from .core import cad as core_cad
from .core import layout as core_layout
from .core import plants as core_plants
from .core import registration as core_registration
from .core import rgbd as core_rgbd
from .core import site as core_site
from .core import surface as core_surface
from .core.files import write_json
from .core.errors import Cancelled, UsageError
from .core.native import _native

ZONES_OBJECT = "Verdant Zones"
REPORT_KEY = "verdant_reports"  # the last report of each step, as JSON, for the panels
Progress = Callable[[float], Any]


class Step:
    """One step of the flow in three parts, so that the long middle can run off Blender's main
    thread: the step's function reads the scene and returns a Step; ``compute`` touches no bpy
    data (files and native work only, cancelled when ``progress`` returns False); ``finish``
    puts its result into the scene, on the main thread again."""

    def __init__(self, compute: Callable[[Progress | None], Any], finish: Callable[[Any], Any]):
        self.compute, self.finish = compute, finish

    def run(self, progress: Progress | None = None) -> Any:
        """Compute and finish in line (headless, scripts, tests)."""
        return self.finish(self.compute(progress))


class Job(threading.Thread):
    """A Step's compute on a worker thread: its progress readable, cancellable (the native
    loops stop at their next progress report with Cancelled), its result or error kept for
    the main thread to finish or report."""

    def __init__(self, step: Step):
        super().__init__(name="verdant-step", daemon=True)
        self.step = step
        self.fraction = 0.0
        self.result: Any = None
        self.error: BaseException | None = None
        self._cancel = threading.Event()

    def cancel(self) -> None:
        self._cancel.set()

    def _progress(self, fraction: float) -> bool:
        self.fraction = float(fraction)
        return not self._cancel.is_set()

    def run(self) -> None:
        try:
            if self._cancel.is_set():  # Esc before the work began
                raise Cancelled()
            self.result = self.step.compute(self._progress)
        except BaseException as error:  # handed to the main thread, which reports it
            self.error = error

    def finish(self) -> Any:
        """The step's finish on the computed result (on the main thread, once the job ended)."""
        result, self.result = self.result, None
        return self.step.finish(result)


def release_native_memory() -> None:
    """The native buffers kept for reuse within a step, back to the system once it is done (the
    operators call it when a step and its clouds are gone): a Blender session would otherwise hold
    up to 128 MiB of them between steps."""
    _native.release_cached_memory()


def work_folder(scene: bpy.types.Scene) -> Path:
    """The work folder, made when missing. A path relative to the .blend ('//') needs the file
    saved; until then the work goes to a temporary folder named after the scene."""
    chosen = scene.verdant.work_dir or "//verdant"
    if chosen.startswith("//") and not bpy.data.filepath:
        folder = Path(tempfile.gettempdir()) / f"verdant-{scene.name}" / chosen[2:]
    else:
        folder = Path(bpy.path.abspath(chosen))
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def remember(scene: bpy.types.Scene, step: str, report: dict[str, Any]) -> None:
    reports = json.loads(scene.get(REPORT_KEY, "{}"))
    reports[step] = report
    scene[REPORT_KEY] = json.dumps(reports)


def recalled(scene: bpy.types.Scene, step: str) -> dict[str, Any] | None:
    return json.loads(scene.get(REPORT_KEY, "{}")).get(step)


# --- Scans ---------------------------------------------------------------------------------

def object_cloud(scene: bpy.types.Scene, obj: bpy.types.Object) -> Any:
    """A scan object's points where the viewport shows them (its transform applied), as a
    cloud in survey coordinates: float32 points about the site origin, which stays float64."""
    mesh = obj.data
    count = len(mesh.vertices)
    if count == 0:
        raise UsageError(f"{obj.name} has no points")
    local = np.empty(count * 3, dtype=np.float32)
    mesh.vertices.foreach_get("co", local)
    matrix = np.array(obj.matrix_world, dtype=np.float64)
    world = local.reshape(-1, 3).astype(np.float64) @ matrix[:3, :3].T + matrix[:3, 3]
    site = scan_objects.site_origin(scene)
    colours = None
    attribute = mesh.color_attributes.get(scan_objects.COLOR_ATTRIBUTE)
    if attribute is not None and attribute.domain == "POINT":
        rgba = np.empty(count * 4, dtype=np.float32)
        attribute.data.foreach_get("color_srgb", rgba)
        colours = np.clip(np.round(rgba.reshape(-1, 4)[:, :3] * 255), 0, 255).astype(np.uint8)
    return _native.PointCloud(np.ascontiguousarray(world, dtype=np.float32), colors=colours,
                              origin=tuple(float(v) for v in site))


def visible_scans(scene: bpy.types.Scene) -> list[bpy.types.Object]:
    return [obj for obj in scan_objects.scan_objects(scene) if obj.visible_get()]


def write_scans(scene: bpy.types.Scene, objects: list[bpy.types.Object], path: Path) -> Path:
    """The objects' clouds as one PLY (written to a temporary file, then renamed)."""
    if not objects:
        raise UsageError("there is no visible scan: import one (Scan panel) or unhide it")
    clouds = [object_cloud(scene, obj) for obj in objects]
    merged = clouds[0] if len(clouds) == 1 else _native.merge_clouds(clouds)[0]
    path.parent.mkdir(parents=True, exist_ok=True)
    options = _native.PlyWriteOptions()
    options.comment = "scans of " + ", ".join(obj.name for obj in objects)
    _native.write_ply(merged, str(path), options)
    return path


# --- Register ------------------------------------------------------------------------------

def import_rgbd(scene: bpy.types.Scene, path: str, step: int, radius: float,
                options: dict[str, Any]) -> Step:
    """The frames of an RGB-D folder or an Azure Kinect / Orbbec Femto recording (every
    ``step``-th), registered to each other (`register --sequence`) and merged into one scan
    object: the walk, upright at the 3D cursor (move it onto the survey and register it
    there)."""
    source = Path(bpy.path.abspath(path)) if path else None
    if source is None:
        raise UsageError("choose the recording (.mkv) or a file of the frame folder first")
    if source.is_file() and not core_rgbd.is_recording(source):
        source = source.parent  # a file of a frame folder: the folder
    if not (source.is_dir() or core_rgbd.is_recording(source)):
        raise UsageError(f"{source} is neither a recording (.mkv) nor a folder of RGB-D frames")
    name = source.stem if source.is_file() else source.name

    def compute(progress):
        def reading(fraction):
            return progress(0.6 * fraction) if progress else None

        clouds, names, _ = core_registration.load_sequence([source], step=step,
                                                           progress=reading)
        if len(clouds) < 2:
            raise UsageError(f"{source}: {len(clouds)} frame at a frame step of {step}; a walk "
                             "needs two: use a smaller step")
        walk = core_registration.register_sequence(clouds, names, options)
        if progress is not None and progress(0.95) is False:
            raise Cancelled("cancelled by the caller")
        merged, _ = core_registration.merge_posed(
            clouds, walk["poses"], walk["sequence_options"]["merged_voxel_size_m"])
        return {"cloud": merged, "source": str(source), "frames": len(clouds),
                "points": len(merged), "pose_graph": walk["pose_graph"],
                "warnings": walk["warnings"]}

    def finish(result):
        cloud = result.pop("cloud")
        obj = scan_objects.cloud_to_object(bpy.context, cloud, name, source,
                                           radius or scan_objects.display_radius(cloud))
        # The camera looks along +z with +y down: turned upright and set at the 3D cursor (put
        # it where the walk began), it is a starting point for registering onto the survey.
        upright = np.array([[1, 0, 0, 0], [0, 0, 1, 0], [0, -1, 0, 0], [0, 0, 0, 1]], dtype=float)
        upright[:3, 3] = tuple(scene.cursor.location)
        obj.matrix_world = _matrix(upright)
        result["object"] = obj.name
        return result

    return Step(compute, finish)


def register_objects(scene: bpy.types.Scene, target: bpy.types.Object,
                     sources: list[bpy.types.Object], options: dict[str, Any]) -> Step:
    """Registers each source scan onto the target from where they stand now, and moves each
    source whose registration converged; a source that did not converge stays where it was and
    its report says why."""
    if not sources:
        raise UsageError("select the scans to register and, last, the scan to register them onto "
                         "(the active object)")
    target_cloud = object_cloud(scene, target)
    clouds = [(obj.name, object_cloud(scene, obj)) for obj in sources]
    site = scan_objects.site_origin(scene)
    target_name = target.name

    def compute(progress):
        results = []
        for k, (name, cloud) in enumerate(clouds):
            def share(fraction, k=k):
                return progress((k + fraction) / len(clouds)) if progress else None

            report = core_registration.register(cloud, target_cloud, options, share)
            results.append({"source": name, "target": target_name, "method": report["method"],
                            "converged": bool(report["converged"]),
                            "stop_reason": report.get("stop_reason", ""),
                            "fitness": report["fitness"], "inlier_rmse_m": report["inlier_rmse_m"],
                            "iterations": report["iterations"],
                            "degenerate": report["degenerate"],
                            "overlap": report["overlap"],
                            "warnings": core_registration.pair_warnings(report, options),
                            "ms": report["timings_ms"].get("total"),
                            "T_target_source": report["T_target_source"]})
        return results

    def finish(results):
        for summary in results:
            if not summary["converged"]:
                continue
            obj = bpy.data.objects[summary["source"]]
            # T acts on survey coordinates; the viewport's are those less the site origin:
            # p' = R (p + site) + t - site.
            T = np.array(summary["T_target_source"], dtype=np.float64)
            in_view = np.array(T)
            in_view[:3, 3] = T[:3, :3] @ site + T[:3, 3] - site
            obj.matrix_world = _matrix(in_view @ np.array(obj.matrix_world, dtype=np.float64))
        return results

    return Step(compute, finish)


def _matrix(a: np.ndarray):
    from mathutils import Matrix

    return Matrix([[float(v) for v in row] for row in a])


# --- Surface -------------------------------------------------------------------------------

def make_terrain(context: bpy.types.Context, options: dict[str, Any]) -> Step:
    """The coloured terrain of the visible scans, as the scene's terrain object (an earlier
    Verdant terrain is replaced); `mesh/terrain.ply` in the work folder."""
    scene = context.scene
    folder = work_folder(scene) / "mesh"
    source = write_scans(scene, visible_scans(scene), folder / "scans.ply")

    def compute(progress):
        report = core_surface.mesh_file(source, folder / "terrain.ply", options, units="m",
                                        progress=progress)
        return report, core_surface.read_mesh(folder / "terrain.ply")

    def finish(computed):
        report, mesh_data = computed
        for old in scan_objects.terrain_objects(scene):
            mesh = old.data
            bpy.data.objects.remove(old)
            if mesh.users == 0:
                bpy.data.meshes.remove(mesh)
        obj = scan_objects.mesh_to_object(context, mesh_data, "Verdant Terrain",
                                          folder / "terrain.ply")
        return obj, report

    return Step(compute, finish)


# --- Site ----------------------------------------------------------------------------------

def find_zones(scene: bpy.types.Scene, source: str, plan: str, options: dict[str, Any]) -> Step:
    """`site/zones.json` from the visible scans, a site plan, or the objects the designer drew
    and tagged (written as the site plan `site/drawn_zones.geojson`), and the zones overlay."""
    folder = work_folder(scene) / "site"
    folder.mkdir(parents=True, exist_ok=True)
    if source == "OBJECTS":
        try:
            drawn = site_objects.drawn_plan(scene)
        except ValueError as error:
            raise UsageError(str(error)) from None
        path = folder / "drawn_zones.geojson"
        write_json(path, drawn)
        # Drawn in the scene's metres, each shape named by its tag.
        options = {**options, "units": "m", "label_property": "zone"}
    elif source == "PLAN":
        if not plan:
            raise UsageError("choose the site plan file (GeoJSON) first")
        path = Path(bpy.path.abspath(plan))
        if not path.is_file():
            raise UsageError(f"the site plan {path} does not exist")
    else:
        path = write_scans(scene, visible_scans(scene), folder / "scans.ply")
        options = {**options, "units": "m"}  # the scene's clouds are in metres

    def finish(report):
        zones_overlay(scene, folder / "zones.json")
        return report

    return Step(lambda progress: core_site.site_file(path, folder / "zones.json", options),
                finish)


def zones_overlay(scene: bpy.types.Scene, zones_path: Path) -> bpy.types.Object:
    """The zones as a coloured plane above the site (viewport only, not rendered), coloured as
    the plan PNG colours them; replaces an earlier one."""
    doc = core_site.read_zones(zones_path)
    grid = doc["_grid"]
    h, w = grid.shape
    palette = np.array([core_layout.ZONE_COLOURS[name] for name in core_site.LABELS],
                       dtype=np.float32) / 255.0
    rgba = np.ones((h, w, 4), dtype=np.float32)
    rgba[..., :3] = palette[grid] ** 2.2  # sRGB to the linear values images store
    rgba[..., 3] = np.where(grid == core_site.LABELS.index("outside"), 0.0, 0.6)
    name = ZONES_OBJECT
    image = bpy.data.images.get(name)
    if image is not None and tuple(image.size) != (w, h):
        bpy.data.images.remove(image)
        image = None
    if image is None:
        image = bpy.data.images.new(name, w, h, alpha=True, float_buffer=False)
    image.pixels.foreach_set(rgba.ravel())  # rows run south to north, as images do
    image.pack()

    old = bpy.data.objects.get(name)
    if old is not None:
        mesh = old.data
        bpy.data.objects.remove(old)
        bpy.data.meshes.remove(mesh)
    origin = np.array([doc["origin"][0], doc["origin"][1], 0.0])
    site = scan_objects.ensure_site_origin(scene, origin)
    size_x, size_y = w * float(doc["cell_size"]), h * float(doc["cell_size"])
    top = _site_top(scene)
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata([(0, 0, 0), (size_x, 0, 0), (size_x, size_y, 0), (0, size_y, 0)], [],
                     [(0, 1, 2, 3)])
    uv = mesh.uv_layers.new(name="UVMap")
    uv.data.foreach_set("uv", [0, 0, 1, 0, 1, 1, 0, 1])
    mesh.materials.append(_overlay_material(image))
    obj = bpy.data.objects.new(name, mesh)
    obj.location = (float(origin[0] - site[0]), float(origin[1] - site[1]), top)
    obj.hide_render = True
    obj[scan_objects.OBJECT_KIND_KEY] = "zones"
    scene.collection.objects.link(obj)
    return obj


def _site_top(scene: bpy.types.Scene) -> float:
    objects = scan_objects.terrain_objects(scene) or scan_objects.scan_objects(scene)
    try:
        return float(render.world_bounds(objects)[1][2]) + 0.1 if objects else 0.0
    except ValueError:
        return 0.0


def _overlay_material(image: bpy.types.Image) -> bpy.types.Material:
    material = bpy.data.materials.get(ZONES_OBJECT) or bpy.data.materials.new(ZONES_OBJECT)
    material.use_nodes = True
    material.blend_method = "BLEND"
    nodes, links = material.node_tree.nodes, material.node_tree.links
    nodes.clear()
    texture = nodes.new("ShaderNodeTexImage")
    texture.image = image
    texture.interpolation = "Closest"  # cells, not a blur
    emission = nodes.new("ShaderNodeEmission")
    transparent = nodes.new("ShaderNodeBsdfTransparent")
    mix = nodes.new("ShaderNodeMixShader")
    output = nodes.new("ShaderNodeOutputMaterial")
    links.new(texture.outputs["Color"], emission.inputs["Color"])
    links.new(texture.outputs["Alpha"], mix.inputs["Fac"])
    links.new(transparent.outputs[0], mix.inputs[1])
    links.new(emission.outputs[0], mix.inputs[2])
    links.new(mix.outputs[0], output.inputs["Surface"])
    return material


# --- Planting ------------------------------------------------------------------------------

def sync_edits(scene: bpy.types.Scene) -> dict[str, Any] | None:
    """The designer's edits of the plants object (moved, deleted, swapped, locked points) written
    back into layout/layout.json, and the plants instanced again from it. None when there is no
    planting to edit; UsageError when the file has changed since the plants were made from it
    (another run wrote it), for then the points no longer map onto its plants."""
    obj = bpy.data.objects.get(planting.PLANTS_OBJECT)
    path = work_folder(scene) / "layout" / "layout.json"
    if obj is None or not path.is_file() or obj.get(planting.LAYOUT_KEY) != str(path.resolve()):
        return None
    if obj.get(planting.STAMP_KEY) != planting.layout_stamp(path):
        raise UsageError(f"{path} has changed since these plants were made from it; the edits "
                         "cannot be matched to it: generate the planting again (or undo to "
                         "before the other run)")
    doc = json.loads(path.read_text(encoding="utf-8"))
    points = planting.read_points(obj)
    names = list(obj[planting.SPECIES_KEY])
    site = scan_objects.site_origin(scene)
    origin = np.asarray(doc["origin"], dtype=np.float64)
    local = points["world"] + site - origin
    mine = points["plant"] >= 0
    z = local[mine, 2]
    terrain = scan_objects.terrain_objects(scene)
    if terrain and mine.any():  # moved plants stand on the ground where they now are
        xy = local[mine, :2]
        under = planting.terrain_heights(terrain[0], xy + origin[:2] - site[:2])
        z = core_layout.fill_missing_heights(xy, under) + site[2]
    edits = [{"index": int(i), "x": float(x), "y": float(y), "z": float(h),
              "species": names[int(k)], "locked": bool(lock)}
             for i, (x, y), h, k, lock in zip(points["plant"][mine], local[mine, :2], z,
                                               points["species"][mine], points["locked"][mine])]
    edited = core_layout.edit_layout(doc, edits)
    zones = folder_zones(scene)
    core_layout.write_layout(edited, core_site.read_zones(zones) if zones.is_file() else None,
                             path)
    planting.instance_layout(scene, path, edited)
    return edited["metrics"]["edits"] | {"locked": edited["metrics"]["locked"]}


def folder_zones(scene: bpy.types.Scene) -> Path:
    return work_folder(scene) / "site" / "zones.json"


def plant(scene: bpy.types.Scene, optimise: bool, seed: int | None = None) -> Step:
    """`layout/layout.json` on the zones with the panel's conditions, rules and seed, set on the
    terrain when there is one, and its plants instanced on the scene."""
    settings = scene.verdant
    folder = work_folder(scene)
    zones = folder / "site" / "zones.json"
    if not zones.is_file():
        raise UsageError("find the site zones first (Site panel)")
    # The designer's edits first: the plants they locked (or moved, or swapped) stay. Plants
    # made from an older layout file have no edits that could still apply: they are replaced.
    try:
        sync_edits(scene)
    except UsageError:
        pass
    previous = folder / "layout" / "layout.json"
    keep = (core_layout.locked_plants(json.loads(previous.read_text(encoding="utf-8")))
            if previous.is_file() else [])
    values = properties.section_values(settings, "plants")
    conditions = {key: values[key] for key in core_plants.CONDITION_KEYS}
    database = values.get("database")
    options = {**properties.section_values(settings, "layout"),
               "seed": settings.seed if seed is None else seed, "optimise": optimise}
    terrain = folder / "mesh" / "terrain.ply"
    (folder / "layout").mkdir(exist_ok=True)
    out = folder / "layout" / "layout.json"

    def compute(progress):
        return core_layout.layout_file(zones, out, conditions, options,
                                       terrain=terrain if terrain.is_file() else None,
                                       database=database, progress=progress, keep=keep)

    return Step(compute, lambda doc: (planting.instance_layout(scene, out, doc), doc))


# --- Output --------------------------------------------------------------------------------

def export_plan(scene: bpy.types.Scene) -> Step:
    folder = work_folder(scene)
    layout_path = folder / "layout" / "layout.json"
    if not layout_path.is_file():
        raise UsageError("generate the planting first (Planting panel)")
    sync_edits(scene)  # the plan shows the planting as the designer left it
    values = properties.section_values(scene.verdant, "cad")
    zones = folder / "site" / "zones.json"
    (folder / "cad").mkdir(exist_ok=True)
    project = values["project"] or Path(bpy.data.filepath).stem or scene.name

    def compute(progress):
        return core_cad.export(layout_path, folder / "cad" / "plan.dxf",
                               schedule_path=folder / "cad" / "schedule.csv",
                               per_area=values["per_area"], project=project,
                               scale=values["scale"],
                               zones_path=zones if zones.is_file() else None)

    return Step(compute, lambda report: report)


def render_views(scene: bpy.types.Scene) -> dict[str, str]:
    """A bird's-eye and an eye-level still of the site (Cycles), in render/ of the work folder.
    Blender's renderer runs on the main thread (it shows its own progress), so this is not a
    Step."""
    objects = scan_objects.terrain_objects(scene) or scan_objects.scan_objects(scene)
    if not objects:
        raise UsageError("there is nothing to render: import a scan or make the terrain first")
    values = properties.section_values(scene.verdant, "render")
    _, bounds = render.stage_views(scene, objects, values["samples"], values["resolution_x"],
                                   values["resolution_y"])
    images, _ = render.shoot_views(scene, bounds, work_folder(scene) / "render",
                                   planted=bpy.data.objects.get(planting.PLANTS_OBJECT) is not None)
    return images

