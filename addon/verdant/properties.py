# SPDX-License-Identifier: GPL-3.0-or-later
"""The add-on's settings: one PropertyGroup on the scene (``scene.verdant``).

Defaults, bounds, choices and tooltips are never written a second time here: the stage
settings are made from the scene-file schema (verdant.core.scene, each stage's section), and
the rest from the native option structs through verdant.core. What the panels set is checked
by the same code that checks a scene file (:func:`section_values`).
"""


from pathlib import Path
from typing import Any

import bpy

from .core import ingest as core_ingest
from .core import registration as core_registration
from .core import scene as core_scene
from .core import pipeline  # noqa: F401  (defines the stages' sections of the schema)

_ingest_defaults = core_ingest.default_options()
_registration_defaults = core_registration.default_options()

_UNIT_LABELS = {
    "auto": ("From the File", "Take the units from the file's coordinate system (LAS); converted "
             "to metres"),
    "unknown": ("Unknown", "Keep coordinates as they are; their unit is not known"),
    "m": ("Metres", "Coordinates are in metres"),
    "ft": ("International feet", "Coordinates are in feet (0.3048 m); converted to metres"),
    "us-ft": ("US survey feet", "Coordinates are in US survey feet; converted to metres"),
}

# Blender enum identifiers cannot be empty; a scene file's "" (not given) is this one.
NOT_GIVEN = "NOT_GIVEN"

# The keys of each stage's section the panels show. Paths of the scene-file flow (its inputs
# and outputs) are left out: in Blender the inputs are the scene's objects.
SECTION_KEYS: dict[str, tuple[str, ...]] = {
    "mesh": ("method", "depth", "trim", "boundary", "samples_per_node", "screening",
             "resolution_m", "ground", "max_gap_m", "smoothing", "colour_neighbours"),
    "site": ("cell_size_m", "label_property", "layer_map", "units", "background"),
    "plants": ("zone", "light", "region", "water", "soil", "ph", "drought", "flood", "salt",
               "habitat", "forms", "max_height_m", "plants", "mix_forms", "diversity",
               "native_share", "budget", "distribution", "database"),
    # Whether to optimise is the button pressed (Generate or Optimise), not a setting.
    "layout": ("fill_fraction", "mean_polygon_area_m2", "gap_m", "rotations", "max_iterations",
               "particles", "priority_range"),
    "cad": ("project", "scale", "per_area"),
    "render": ("samples", "resolution_x", "resolution_y", "season", "plant_size"),
}


def _show_plants(self, context) -> None:
    """Season and plant size change how the plants look: show it at once."""
    from . import planting

    planting.refresh_scene(context.scene)


# Settings whose change updates the scene, by (section, key).
UPDATES = {("render", key): _show_plants for key in ("season", "plant_size")}


def _label(name: str) -> str:
    words = name.replace("_m2", " (m²)").replace("_m", " (m)").replace("_", " ").split(" ")
    return " ".join(w if w.startswith("(") else w.capitalize() for w in words)


def _choice_label(value: str) -> str:
    return "Not Given" if value == "" else value.replace("-", " ").title() if value.islower() \
        else value


def _prop(key: core_scene.Key, update: Any = None) -> Any:
    """A bpy property for a schema key: same default, bounds, choices and description."""
    name, doc = _label(key.name), key.doc[:1].upper() + key.doc[1:]
    extra = {"update": update} if update is not None else {}
    default = None if key.default is core_scene.REQUIRED else key.default
    if key.kind == core_scene.BOOL:
        return bpy.props.BoolProperty(name=name, description=doc, **extra, default=bool(default))
    if key.kind == core_scene.INT:
        return bpy.props.IntProperty(
            name=name, description=doc, **extra, default=int(default or 0),
            min=int(key.minimum) if key.minimum is not None else -2**31,
            max=int(min(key.maximum, 2**31 - 1)) if key.maximum is not None else 2**31 - 1)
    if key.kind == core_scene.FLOAT:
        return bpy.props.FloatProperty(
            name=name, description=doc, **extra, default=float(default or 0.0),
            min=key.minimum if key.minimum is not None else -3.4e38,
            max=key.maximum if key.maximum is not None else 3.4e38,
            subtype="DISTANCE" if key.name.endswith("_m") else "NONE")
    if key.kind == core_scene.CHOICE:
        items = [(c or NOT_GIVEN, _choice_label(c), doc) for c in key.choices]
        return bpy.props.EnumProperty(name=name, description=doc, **extra, items=items,
                                      default=default or NOT_GIVEN)
    if key.kind == core_scene.PATH:
        return bpy.props.StringProperty(name=name, description=doc, **extra, default="",
                                        subtype="FILE_PATH")
    if key.kind == core_scene.STR:
        return bpy.props.StringProperty(name=name, description=doc, **extra, default=default or "")
    raise TypeError(f"no panel property for [{key.name}] of kind {key.kind}")


def _section_group(section: str) -> type:
    keys = core_scene.SCHEMA[section].keys
    annotations = {name: _prop(keys[name], UPDATES.get((section, name)))
                   for name in SECTION_KEYS[section]}
    return type(f"VerdantSettings_{section}", (bpy.types.PropertyGroup,),
                {"__annotations__": annotations, "__doc__": core_scene.SCHEMA[section].doc})


SECTION_GROUPS = {section: _section_group(section) for section in SECTION_KEYS}


def section_values(settings: Any, section: str) -> dict[str, Any]:
    """The values of one stage as a scene file would give them, checked by the scene schema;
    raises SceneError naming a bad value. Relative paths are taken from the .blend's folder."""
    group = getattr(settings, section)
    keys = core_scene.SCHEMA[section].keys
    values: dict[str, Any] = {}
    for name in SECTION_KEYS[section]:
        value = getattr(group, name)
        kind = keys[name].kind
        if kind == core_scene.CHOICE and value == NOT_GIVEN:
            value = ""
        if kind == core_scene.PATH:
            if not value:
                continue  # optional and not given
            value = bpy.path.abspath(value)
        if kind == core_scene.FLOAT:
            value = float(f"{value:.7g}")  # the float32 a property holds, as it was typed
        values[name] = value
    base = Path(bpy.path.abspath("//")) if bpy.data.filepath else Path.cwd()
    checked = core_scene.check_section(section, values, base, required=False)
    return {name: checked[name] for name in SECTION_KEYS[section]}


class VerdantRegisterSettings(bpy.types.PropertyGroup):
    """Registering scan objects onto the active one (defaults from the native options)."""

    method: bpy.props.EnumProperty(
        name="Method",
        description="Coarse + fine registration method (NDT + Trimmed ICP is the paper's)",
        items=[(m, m.upper().replace("-", " + ", 1).replace("-", " "), "")
               for m in core_registration.METHODS],
        default=_registration_defaults["method"])
    voxel_size_m: bpy.props.FloatProperty(
        name="Voxel Size", description="Voxel grid the clouds are reduced to; 0: three times "
        "the target's point spacing", default=_registration_defaults["voxel_size_m"], min=0.0,
        subtype="DISTANCE")
    overlap: bpy.props.FloatProperty(
        name="Overlap", description="Share of the source expected to overlap the target (the "
        "trimming of Trimmed ICP)", default=_registration_defaults["overlap"], min=0.01, max=1.0)
    auto_overlap: bpy.props.BoolProperty(
        name="Estimate Overlap", description="Estimate the share of the source that overlaps "
        "the target at every step (FICP) instead of trimming to Overlap: for scans that overlap "
        "partly, by an unknown amount", default=_registration_defaults["auto_overlap"])
    max_iterations: bpy.props.IntProperty(
        name="Max Iterations", description="Iteration cap of the fine stage",
        default=_registration_defaults["max_iterations"], min=1)
    global_search: bpy.props.BoolProperty(
        name="Global Search", description="Ignore where the scans are now and search every "
        "orientation (for scans far apart)", default=_registration_defaults["global_search"])


def registration_options(settings: Any) -> dict[str, Any]:
    r = settings.register
    return core_registration.check_options({
        "method": r.method, "voxel_size_m": r.voxel_size_m, "overlap": r.overlap,
        "auto_overlap": r.auto_overlap, "max_iterations": r.max_iterations,
        "global_search": r.global_search})


_SITE_SOURCES = [
    ("SCANS", "Scans", "Classify the scene's scans: ground, buildings, water, paving, trees"),
    ("PLAN", "Site Plan", "Rasterise a GeoJSON or DXF site plan"),
    ("OBJECTS", "Drawn", "Rasterise the shapes drawn in the scene and tagged with a zone "
     "(Tag Zone); seen from above"),
]


class VerdantSettings(bpy.types.PropertyGroup):
    drop_non_finite: bpy.props.BoolProperty(
        name="Drop Non-Finite Points",
        description="Drop points whose coordinates are NaN or infinite",
        default=_ingest_defaults["drop_non_finite"],
    )
    units: bpy.props.EnumProperty(
        name="Units",
        description="Units of the scan's coordinates",
        items=[(key, *_UNIT_LABELS[key]) for key in core_ingest.UNITS_TO_METRES],
        default=_ingest_defaults["units"],
    )
    point_radius: bpy.props.FloatProperty(
        name="Point Radius",
        description="Radius of the points shown for a scan; 0 chooses one from the point spacing",
        default=0.0,
        min=0.0,
        soft_max=1.0,
        subtype="DISTANCE",
    )
    rgbd_path: bpy.props.StringProperty(
        name="RGB-D", description="An Azure Kinect / Orbbec Femto recording (.mkv), or any "
        "file of a folder of RGB-D frames (TUM, depth/ + color/, PCL grabber)", default="",
        subtype="FILE_PATH")
    rgbd_step: bpy.props.IntProperty(
        name="Frame Step", description="Register every n-th frame (a walk at 30 fps moves "
        "little between frames)", default=5, min=1)
    work_dir: bpy.props.StringProperty(
        name="Work Folder",
        description="Where the stages write their files (terrain, zones, layout, plan, renders); "
        "relative to the .blend file, or a temporary folder while the file is unsaved",
        default="//verdant", subtype="DIR_PATH")
    seed: bpy.props.IntProperty(
        name="Seed", description="Seed of the layout's random choices: the same seed gives the "
        "same planting", default=core_scene.SCHEMA["scene"].keys["seed"].default, min=0)
    site_source: bpy.props.EnumProperty(name="Zones From", items=_SITE_SOURCES, default="SCANS")
    site_plan: bpy.props.StringProperty(
        name="Site Plan", description="GeoJSON or DXF site plan whose polygons (or layers) "
        "name their zones",
        default="", subtype="FILE_PATH")
    register: bpy.props.PointerProperty(type=VerdantRegisterSettings)
    mesh: bpy.props.PointerProperty(type=SECTION_GROUPS["mesh"])
    site: bpy.props.PointerProperty(type=SECTION_GROUPS["site"])
    plants: bpy.props.PointerProperty(type=SECTION_GROUPS["plants"])
    layout: bpy.props.PointerProperty(type=SECTION_GROUPS["layout"])
    cad: bpy.props.PointerProperty(type=SECTION_GROUPS["cad"])
    render: bpy.props.PointerProperty(type=SECTION_GROUPS["render"])


# Groups before the group that points to them.
CLASSES = (*SECTION_GROUPS.values(), VerdantRegisterSettings, VerdantSettings)


def register_properties():
    bpy.types.Scene.verdant = bpy.props.PointerProperty(type=VerdantSettings)


def unregister_properties():
    del bpy.types.Scene.verdant
