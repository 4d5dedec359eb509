# SPDX-License-Identifier: GPL-3.0-or-later
"""Cameras, light and Cycles settings for headless renders, and safe file output."""

from __future__ import annotations

import math
import os
from pathlib import Path

import bpy
import numpy as np
from mathutils import Vector


def denoiser_available() -> bool:
    """Debian's Blender 3.4 is built without OpenImageDenoise; other builds may have it."""
    try:
        import _cycles
    except ImportError:
        return False
    return bool(getattr(_cycles, "with_openimagedenoise", False))


def world_bounds(objects: list[bpy.types.Object]) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned bounds of the objects' vertices in world coordinates."""
    lows, highs = [], []
    for obj in objects:
        mesh = obj.data
        co = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
        mesh.vertices.foreach_get("co", co)
        co = co.reshape(-1, 3).astype(np.float64)
        if len(co) == 0:
            continue
        matrix = np.array(obj.matrix_world)
        world = co @ matrix[:3, :3].T + matrix[:3, 3]
        lows.append(world.min(axis=0))
        highs.append(world.max(axis=0))
    if not lows:
        raise ValueError("nothing to frame: the objects have no vertices")
    return np.min(lows, axis=0), np.max(highs, axis=0)


def add_birdseye_camera(scene: bpy.types.Scene, low: np.ndarray, high: np.ndarray,
                        name: str = "Verdant Bird's-eye") -> bpy.types.Object:
    """An oblique camera from the south-west, 40 degrees above the horizon, framing the box."""
    centre = (low + high) / 2
    radius = float(np.linalg.norm(high - low)) / 2
    camera_data = bpy.data.cameras.new(name)
    camera_data.lens = 35.0
    camera_data.clip_end = max(1000.0, radius * 20)
    camera = bpy.data.objects.new(name, camera_data)
    scene.collection.objects.link(camera)
    elevation, azimuth = math.radians(40.0), math.radians(225.0)
    # Far enough that the site's half-diagonal fits the lens's vertical half-angle (16:9 frame);
    # the oblique view foreshortens the site, so this leaves a margin.
    half_height = camera_data.sensor_width * 9 / 16 / 2
    distance = radius * camera_data.lens / half_height * 0.9
    offset = Vector((math.cos(elevation) * math.cos(azimuth), math.cos(elevation) * math.sin(azimuth),
                     math.sin(elevation))) * distance
    camera.location = Vector(centre.tolist()) + offset
    camera.rotation_euler = (-offset).to_track_quat("-Z", "Y").to_euler()
    scene.camera = camera
    return camera


def add_eye_level_camera(scene: bpy.types.Scene, low: np.ndarray, high: np.ndarray,
                         name: str = "Verdant Eye level") -> bpy.types.Object:
    """A visitor's view: eye height (1.7 m) a few metres south of the site's south edge, looking
    north over it, so no plant stands in front of the lens."""
    centre = (low + high) / 2
    x, edge = float(centre[0]), float(low[1])
    depsgraph = bpy.context.evaluated_depsgraph_get()
    hit, location, *_ = scene.ray_cast(depsgraph, Vector((x, edge + 0.5, float(high[2]) + 100.0)),
                                       Vector((0.0, 0.0, -1.0)))
    ground = location.z if hit else float(low[2])
    y = edge - 4.0
    camera_data = bpy.data.cameras.new(name)
    camera_data.lens = 24.0
    camera_data.clip_end = max(1000.0, float(np.linalg.norm(high - low)) * 4)
    camera = bpy.data.objects.new(name, camera_data)
    scene.collection.objects.link(camera)
    camera.location = (x, y, ground + 1.7)
    target = Vector((float(centre[0]), float(centre[1]), ground + 1.2))
    camera.rotation_euler = (target - camera.location).to_track_quat("-Z", "Y").to_euler()
    return camera


def add_sun(scene: bpy.types.Scene, name: str = "Verdant Sun") -> bpy.types.Object:
    light = bpy.data.lights.new(name, "SUN")
    light.energy = 3.5
    light.angle = math.radians(3.0)
    sun = bpy.data.objects.new(name, light)
    sun.rotation_euler = (math.radians(50.0), 0.0, math.radians(30.0))
    scene.collection.objects.link(sun)
    return sun


def set_sky(scene: bpy.types.Scene, strength: float = 0.9) -> None:
    world = scene.world or bpy.data.worlds.new("Verdant World")
    scene.world = world
    world.use_nodes = True
    background = world.node_tree.nodes.get("Background")
    background.inputs["Color"].default_value = (0.62, 0.74, 0.9, 1.0)
    background.inputs["Strength"].default_value = strength


def configure_cycles(scene: bpy.types.Scene, samples: int, width: int, height: int) -> dict:
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = samples
    scene.cycles.use_adaptive_sampling = True
    denoise = denoiser_available()
    scene.cycles.use_denoising = denoise
    scene.render.resolution_x, scene.render.resolution_y = width, height
    scene.render.resolution_percentage = 100
    scene.render.image_settings.file_format = "PNG"
    scene.render.image_settings.color_mode = "RGBA"
    scene.render.film_transparent = False
    return {"engine": "CYCLES", "device": "CPU", "samples": samples, "denoise": denoise,
            "resolution": [width, height]}


BIRDSEYE, EYE_LEVEL, SUN = "Verdant Bird's-eye", "Verdant Eye level", "Verdant Sun"


def stage_views(scene: bpy.types.Scene, objects: list[bpy.types.Object], samples: int,
                width: int, height: int) -> tuple[dict, tuple[np.ndarray, np.ndarray]]:
    """The bird's-eye camera framing ``objects`` (an earlier Verdant camera replaced), the sun
    (once), the sky and Cycles; returns the render settings and the objects' bounds."""
    low, high = world_bounds(objects)
    for name in (BIRDSEYE, EYE_LEVEL):
        old = bpy.data.objects.get(name)
        if old is not None:
            data = old.data
            bpy.data.objects.remove(old)
            bpy.data.cameras.remove(data)
    scene.camera = add_birdseye_camera(scene, low, high, BIRDSEYE)
    if bpy.data.objects.get(SUN) is None:
        add_sun(scene, SUN)
    set_sky(scene)
    return configure_cycles(scene, samples, width, height), (low, high)


# Object index of the plant assets (verdant.planting sets it): the object-index pass tells which
# pixels show plants.
PLANT_PASS_INDEX = 1
MASK_NODE, MASK_OUTPUT_NODE = "Verdant Plant Mask", "Verdant Plant Mask Output"


def _plant_mask(scene: bpy.types.Scene, folder: Path) -> bpy.types.Node | None:
    """A compositor branch writing the plants' object-index mask beside each render (the
    scene's own compositing is left as it is); None when the scene does not composite."""
    if not scene.render.use_compositing:
        return None
    bpy.context.view_layer.use_pass_object_index = True
    scene.use_nodes = True
    tree = scene.node_tree
    layers = next((n for n in tree.nodes if n.bl_idname == "CompositorNodeRLayers"), None)
    if layers is None:
        layers = tree.nodes.new("CompositorNodeRLayers")
        composite = tree.nodes.new("CompositorNodeComposite")
        tree.links.new(layers.outputs["Image"], composite.inputs["Image"])
    mask = tree.nodes.get(MASK_NODE) or tree.nodes.new("CompositorNodeIDMask")
    mask.name, mask.index = MASK_NODE, PLANT_PASS_INDEX
    output = tree.nodes.get(MASK_OUTPUT_NODE) or tree.nodes.new("CompositorNodeOutputFile")
    output.name = MASK_OUTPUT_NODE
    output.base_path = str(folder)
    output.format.file_format, output.format.color_mode = "PNG", "BW"
    tree.links.new(layers.outputs["IndexOB"], mask.inputs["ID value"])
    tree.links.new(mask.outputs["Alpha"], output.inputs[0])
    return output


def _plant_share(output: bpy.types.Node | None, folder: Path, name: str) -> float | None:
    """The share of a render's pixels that show plants, from the mask the compositor wrote."""
    if output is None:
        return None
    masks = sorted(folder.glob(f"{name}_plants_*.png"))
    if not masks:
        return None
    image = bpy.data.images.load(str(masks[-1]))
    try:
        pixels = np.empty(image.size[0] * image.size[1] * image.channels, dtype=np.float32)
        image.pixels.foreach_get(pixels)
        share = float((pixels.reshape(-1, image.channels)[:, 0] > 0.5).mean())
    finally:
        bpy.data.images.remove(image)
        for mask in masks:
            mask.unlink()
    return share


def shoot_views(scene: bpy.types.Scene, bounds: tuple[np.ndarray, np.ndarray],
                folder: str | os.PathLike[str], planted: bool) -> tuple[dict[str, str],
                                                                         dict[str, float]]:
    """Renders the bird's-eye view, and for a planted site the view a visitor has too, into
    ``folder``; the bird's-eye camera stays the scene's. Returns the images and, for a planted
    site, the share of each image's pixels that show plants (object-index pass)."""
    folder = Path(folder)
    masks = folder / ".plant-masks"
    output = _plant_mask(scene, masks) if planted else None
    images, shares = {}, {}
    birdseye = scene.camera
    views = [("birdseye", birdseye)]
    if planted:
        views.append(("eye_level", add_eye_level_camera(scene, *bounds, EYE_LEVEL)))
    try:
        for name, camera in views:
            scene.camera = camera
            if output is not None:
                output.file_slots[0].path = f"{name}_plants_"
            images[name] = str(render_still(scene, folder / f"{name}.png"))
            share = _plant_share(output, masks, name)
            if share is not None:
                shares[name] = round(share, 4)
    finally:
        scene.camera = birdseye
        if masks.is_dir() and not any(masks.iterdir()):
            masks.rmdir()
    return images, shares


def render_still(scene: bpy.types.Scene, path: str | os.PathLike[str]) -> Path:
    """Render the active camera to a PNG; written beside the target, then renamed into place."""
    # Blender reads relative paths against the open .blend ('//'), not the working folder.
    target = Path(path).resolve()
    target.parent.mkdir(parents=True, exist_ok=True)
    temp = target.with_name(f".{target.stem}.partial.png")
    scene.render.filepath = str(temp)
    try:
        bpy.ops.render.render(write_still=True)
        if not temp.exists():
            raise RuntimeError(f"Blender rendered nothing to {temp}")
        os.replace(temp, target)
    finally:
        if temp.exists():
            temp.unlink()
    return target


def save_blend(path: str | os.PathLike[str]) -> Path:
    """Save the open file. Blender writes to '<path>@' and renames, so no half file remains."""
    target = Path(path).resolve()  # Blender refuses a relative path here
    target.parent.mkdir(parents=True, exist_ok=True)
    bpy.ops.wm.save_as_mainfile(filepath=str(target), check_existing=False, compress=True)
    return target
