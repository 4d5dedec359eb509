#!/usr/bin/python3
# SPDX-License-Identifier: GPL-3.0-or-later
"""Screenshots of each panel of the Verdant sidebar on the planted demo park, for docs/images/.

    make demo
    xvfb-run -s "-screen 0 1600x1200x24" blender --factory-startup --enable-event-simulate \
        out/demo/demo_park.blend --python scripts/screenshot_flow.py -- out/demo docs/images

Takes the demo's output folder as the work folder and presses the buttons whose reports the
panels show (Find Zones from the demo's site plan, Generate, Export Plan), opens the sidebar on
the Verdant tab (a simulated click: Blender 3.4 has no API to choose a tab) and widens it (a
simulated drag), then shows one panel at a time, open, and saves a screenshot of each as
panel-<name>.png. Needs Debian's xvfb.
"""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "addon"))

import bpy  # noqa: E402

import verdant  # noqa: E402
from verdant import panels  # noqa: E402

WORK, OUTPUT = sys.argv[sys.argv.index("--") + 1:][:2]
verdant.register()
bpy.context.preferences.view.show_splash = False  # the splash would take the simulated click
state = {"panels": list(panels.CLASSES)}


def _view3d():
    window = bpy.context.window_manager.windows[0]
    area = max((a for a in window.screen.areas if a.type == "VIEW_3D"),
               key=lambda a: a.width * a.height)
    return window, area, next(r for r in area.regions if r.type == "WINDOW")


def prepare():
    window, area, region = _view3d()
    settings = bpy.context.scene.verdant
    work = Path(WORK).resolve()
    settings.work_dir = str(work)
    settings.site_source = "PLAN"
    settings.site_plan = str(work / "site" / "site_plan.geojson")
    settings.site.units = "m"
    # The Surface panel shows the chosen method's own settings: screened Poisson's depth and
    # trimming, which the demo's terrain does not use.
    settings.mesh.method = "screened-poisson"
    settings.plants.zone, settings.plants.light = "9a", "full-sun"
    settings.plants.region, settings.plants.habitat = "yangtze-delta", "park"
    with bpy.context.temp_override(window=window, area=area, region=region):
        bpy.ops.verdant.find_zones()
        bpy.ops.verdant.generate_planting()
        bpy.ops.verdant.export_plan()
        area.spaces.active.show_region_ui = True
        area.spaces.active.shading.type = "MATERIAL"
        for obj in bpy.context.view_layer.objects:
            obj.select_set(obj.name == "terrain")
        bpy.context.view_layer.objects.active = bpy.data.objects.get("terrain")
        bpy.ops.view3d.view_selected()
        bpy.ops.object.select_all(action="DESELECT")
    sidebar = next(r for r in area.regions if r.type == "UI")
    # The tabs run down the sidebar's right edge: Item, Tool, View, then Verdant.
    x, y = sidebar.x + sidebar.width - 10, sidebar.y + sidebar.height - 172
    state["events"] = [("MOUSEMOVE", "NOTHING", x, y), ("LEFTMOUSE", "PRESS", x, y),
                       ("LEFTMOUSE", "RELEASE", x, y)]
    state["then"] = widen
    bpy.app.timers.register(click, first_interval=1.0)


def click():
    window = bpy.context.window_manager.windows[0]
    kind, value, x, y = state["events"].pop(0)
    window.event_simulate(type=kind, value=value, x=x, y=y)
    if state["events"]:
        return 0.3
    bpy.app.timers.register(state.pop("then", show_next), first_interval=1.5)
    return None


def widen():
    """Drags the sidebar's left edge 180 pixels to the left, so labels are not cut short."""
    window, area, _ = _view3d()
    sidebar = next(r for r in area.regions if r.type == "UI")
    x, y = sidebar.x + 1, sidebar.y + sidebar.height // 2
    state["events"] = ([("MOUSEMOVE", "NOTHING", x, y), ("LEFTMOUSE", "PRESS", x, y)]
                       + [("MOUSEMOVE", "NOTHING", x - d, y) for d in range(20, 181, 20)]
                       + [("LEFTMOUSE", "RELEASE", x - 180, y)])
    bpy.app.timers.register(click, first_interval=0.5)
    return None


def show_next():
    """Shows the next panel alone, open: a panel type registered under a new name starts in
    its default state (Blender 3.4 has no API to open or close a panel)."""
    for cls in state.pop("registered", list(panels.CLASSES)):
        bpy.utils.unregister_class(cls)
    shown = state["panels"][0]
    alone = type(f"{shown.__name__}_alone", (shown,), {"bl_options": set()})
    bpy.utils.register_class(alone)
    state["registered"] = [alone]
    for area in bpy.context.window_manager.windows[0].screen.areas:
        area.tag_redraw()
    bpy.app.timers.register(shoot, first_interval=1.5)
    return None


def shoot():
    window, area, _ = _view3d()
    shown = state["panels"].pop(0)
    name = shown.bl_label.lower().replace(" ", "-")
    with bpy.context.temp_override(window=window, area=area):  # the 3D View and its sidebar
        bpy.ops.screen.screenshot_area(filepath=str(Path(OUTPUT).resolve() / f"panel-{name}.png"))
    if state["panels"]:
        bpy.app.timers.register(show_next, first_interval=0.5)
    else:
        bpy.ops.wm.quit_blender()
    return None


bpy.app.timers.register(prepare, first_interval=2.0)
