#!/usr/bin/python3
# SPDX-License-Identifier: GPL-3.0-or-later
"""Screenshot of the Verdant sidebar on the planted demo park, for docs/images/.

    make demo
    xvfb-run -s "-screen 0 1600x1200x24" blender --factory-startup --enable-event-simulate \
        out/demo/demo_park.blend --python scripts/screenshot_flow.py -- out/demo \
        docs/images/panel-planting.png

Takes the demo's output folder as the work folder, presses Generate (so the Planting panel shows
its report), opens the sidebar on the Verdant tab (a simulated click: Blender 3.4 has no API to
choose a tab) and saves a screenshot. Needs Debian's xvfb.
"""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "addon"))

import bpy  # noqa: E402

import verdant  # noqa: E402

WORK, OUTPUT = sys.argv[sys.argv.index("--") + 1:][:2]
verdant.register()
bpy.context.preferences.view.show_splash = False  # the splash would take the simulated click
state = {}


def plant():
    window = bpy.context.window_manager.windows[0]
    area = max((a for a in window.screen.areas if a.type == "VIEW_3D"),
               key=lambda a: a.width * a.height)
    region = next(r for r in area.regions if r.type == "WINDOW")
    settings = bpy.context.scene.verdant
    settings.work_dir = str(Path(WORK).resolve())
    settings.plants.zone, settings.plants.light = "9a", "full-sun"
    settings.plants.region, settings.plants.habitat = "yangtze-delta", "park"
    with bpy.context.temp_override(window=window, area=area, region=region):
        bpy.ops.verdant.generate_planting()
        area.spaces.active.show_region_ui = True
        area.spaces.active.shading.type = "MATERIAL"
        for obj in bpy.context.view_layer.objects:
            obj.select_set(obj.name == "terrain")
        bpy.context.view_layer.objects.active = bpy.data.objects.get("terrain")
        bpy.ops.view3d.view_selected()
        bpy.ops.object.select_all(action="DESELECT")
    sidebar = next(r for r in area.regions if r.type == "UI")
    # The tabs run down the sidebar's right edge: Item, Tool, View, then Verdant.
    state["tab"] = (sidebar.x + sidebar.width - 10, sidebar.y + sidebar.height - 172)
    state["events"] = [("MOUSEMOVE", "NOTHING"), ("LEFTMOUSE", "PRESS"), ("LEFTMOUSE", "RELEASE")]
    bpy.app.timers.register(click, first_interval=1.0)


def click():
    window = bpy.context.window_manager.windows[0]
    kind, value = state["events"].pop(0)
    window.event_simulate(type=kind, value=value, x=state["tab"][0], y=state["tab"][1])
    if state["events"]:
        return 0.5
    bpy.app.timers.register(shoot, first_interval=3.0)
    return None


def shoot():
    window = bpy.context.window_manager.windows[0]
    with bpy.context.temp_override(window=window):
        bpy.ops.screen.screenshot(filepath=str(Path(OUTPUT).resolve()))
    bpy.ops.wm.quit_blender()


bpy.app.timers.register(plant, first_interval=2.0)
