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


def shoot_views(scene: bpy.types.Scene, bounds: tuple[np.ndarray, np.ndarray],
                folder: str | os.PathLike[str], planted: bool) -> dict[str, str]:
    """Renders the bird's-eye view, and for a planted site the view a visitor has too, into
    ``folder``; the bird's-eye camera stays the scene's."""
    birdseye = scene.camera
    images = {"birdseye": str(render_still(scene, Path(folder) / "birdseye.png"))}
    if planted:
        scene.camera = add_eye_level_camera(scene, *bounds, EYE_LEVEL)
        images["eye_level"] = str(render_still(scene, Path(folder) / "eye_level.png"))
        scene.camera = birdseye
    return images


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
