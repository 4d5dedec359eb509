# SPDX-License-Identifier: GPL-3.0-or-later
"""Headless entry: run a scene file's pipeline inside Blender, build the scene, render, save.

    blender -b --factory-startup --python-exit-code 1 --python addon/verdant/headless.py \
        -- SCENE.toml [--out DIR] [--json FILE]

``bin/verdant render`` starts this. It runs the same verdant.core pipeline as ``bin/verdant
run``, then imports its clouds through the add-on's operator, frames a bird's-eye camera,
renders with Cycles on the CPU and saves the .blend beside the other outputs.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import bpy  # noqa: E402

import verdant  # noqa: E402
from verdant import planting, render, scan_objects, site_objects  # noqa: E402
from verdant.core import pipeline  # noqa: E402
from verdant.core import site as site_stage  # noqa: E402
from verdant.core.native import _native  # noqa: E402
from verdant.core.errors import EXPECTED_ERRORS  # noqa: E402
from verdant.core import report as report_md  # noqa: E402
from verdant.core.files import write_json  # noqa: E402
from verdant.core.scene import Scene, load_scene  # noqa: E402


def render_scene(scene_path: str | Path | Scene, out_dir: str | Path | None = None) -> dict:
    """Run a scene (a file, or a Scene made by verdant.batch.scene) and render it."""
    scene_file = scene_path if isinstance(scene_path, Scene) else load_scene(scene_path)
    out = Path(out_dir) if out_dir is not None else scene_file.output_dir
    report = pipeline.run(scene_file, out, log=print)
    options = scene_file.section("render") if scene_file.has("render") else pipeline.render_defaults()

    started = time.perf_counter()
    print("[render] building the Blender scene")
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    surveys = [cloud["output"] for cloud in report["stages"].get("ingest", {}).get("clouds", [])]
    for survey in surveys:
        bpy.ops.verdant.import_scan(filepath=survey)
    terrain = report["stages"].get("mesh", {}).get("outputs", {}).get("mesh")
    if terrain:
        bpy.ops.verdant.import_terrain(filepath=terrain)
        # The surface stands for the ground the scans sampled: render it, keep the scans in the
        # file for reference.
        for obj in scan_objects.scan_objects(scene):
            obj.hide_render = True
    buildings = []
    zones_json = report["stages"].get("site", {}).get("zones")
    if zones_json and surveys:
        # Blocks on the building zones at the heights the survey measured on them.
        clouds = [_native.read_cloud(survey)[0] for survey in surveys]
        buildings = site_stage.buildings(site_stage.read_zones(zones_json), clouds)
        site_objects.add_buildings(scene, buildings)
    layout_json = report["stages"].get("layout", {}).get("layout")
    appearance = {key: options[key] for key in planting.DEFAULT_APPEARANCE}
    plants = planting.instance_layout(scene, layout_json, appearance=appearance) \
        if layout_json else None
    objects = scan_objects.terrain_objects(scene) or scan_objects.scan_objects(scene)
    if not objects:
        raise ValueError(f"{scene_file.path or scene_file.name}: the scene produced nothing to render")
    settings, bounds = render.stage_views(scene, objects, options["samples"],
                                          options["resolution_x"], options["resolution_y"])
    built = time.perf_counter()
    print(f"[render] Cycles CPU, {options['samples']} samples, "
          f"{options['resolution_x']}x{options['resolution_y']}")
    images, shares = render.shoot_views(scene, bounds, out / "render", planted=plants is not None)
    rendered = time.perf_counter()
    blend = render.save_blend(out / f"{scene_file.name}.blend")
    report["render"] = {
        **settings,
        "images": images,
        "blend": str(blend),
        "objects": [obj.name for obj in objects],
        "plant_instances": planting.instance_count(plants) if plants else 0,
        "plant_share": shares,
        "appearance": appearance,
        "unknown_colours": list(plants.get(planting.UNKNOWN_COLOURS_KEY, [])) if plants else [],
        "buildings": len(buildings),
        "timings_ms": {
            "build": round((built - started) * 1e3, 3),
            "render": round((rendered - built) * 1e3, 3),
            "save": round((time.perf_counter() - rendered) * 1e3, 3),
        },
    }
    write_json(out / "report.json", report)
    report_md.write(report, out / "report.md")
    for name, image in images.items():
        share = f" (plants on {shares[name] * 100:.1f} % of the pixels)" if name in shares else ""
        print(f"[render] {image}{share}")
    print(f"[render] {blend}")
    return report


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="verdant render")
    parser.add_argument("scene")
    parser.add_argument("--out")
    parser.add_argument("--json")
    parser.add_argument("--debug", action="store_true")
    args = parser.parse_args(argv)
    verdant.register()
    try:
        report = render_scene(args.scene, args.out)
        if args.json:
            write_json(args.json, report)
    except EXPECTED_ERRORS as error:
        if args.debug:
            raise
        print(f"verdant: error: {' '.join(str(error).splitlines())}", file=sys.stderr)
        return 1
    finally:
        verdant.unregister()
    return 0


if __name__ == "__main__":
    arguments = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    sys.exit(main(arguments))
