#!/usr/bin/python3
# SPDX-License-Identifier: GPL-3.0-or-later
"""Screenshot of the Verdant sidebar with a scan imported, for docs/images/.

    xvfb-run -s "-screen 0 1600x900x24" blender --factory-startup --enable-event-simulate \
        --python scripts/screenshot_panel.py -- CLOUD.ply docs/images/panel-scan.png

Needs Debian's xvfb (apt-get install xvfb). Blender 3.4 has no API to choose a sidebar tab, so
the script clicks the "Verdant" tab with a simulated event.
"""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "addon"))

import bpy  # noqa: E402

import verdant  # noqa: E402

CLOUD, OUTPUT = sys.argv[sys.argv.index("--") + 1:][:2]
verdant.register()
bpy.context.preferences.view.show_splash = False  # the splash would take the simulated click
state = {}


def import_scan():
    window = bpy.context.window_manager.windows[0]
    area = max((a for a in window.screen.areas if a.type == "VIEW_3D"),
               key=lambda a: a.width * a.height)
    region = next(r for r in area.regions if r.type == "WINDOW")
    with bpy.context.temp_override(window=window, area=area, region=region):
        for name in ("Cube", "Camera", "Light"):
            if name in bpy.data.objects:
                bpy.data.objects.remove(bpy.data.objects[name])
        bpy.ops.verdant.import_scan(filepath=CLOUD)
        area.spaces.active.show_region_ui = True
        # "VERTEX" in Blender 3.x, "ATTRIBUTE" from 4.0: the active colour attribute.
        shading = area.spaces.active.shading
        shading.color_type = "ATTRIBUTE" if bpy.app.version >= (4, 0, 0) else "VERTEX"
        bpy.ops.view3d.view_selected()
        bpy.ops.object.select_all(action="DESELECT")  # so the scan shows its own colours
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
    bpy.app.timers.register(shoot, first_interval=1.5)
    return None


def shoot():
    window = bpy.context.window_manager.windows[0]
    with bpy.context.temp_override(window=window):
        bpy.ops.screen.screenshot(filepath=str(Path(OUTPUT).resolve()))
    bpy.ops.wm.quit_blender()


bpy.app.timers.register(import_scan, first_interval=2.0)
