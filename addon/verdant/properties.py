# SPDX-License-Identifier: GPL-3.0-or-later
"""The add-on's settings: one PropertyGroup on the scene. Defaults come from the native option
structs through verdant.core, never written a second time here."""


import bpy

from .core import ingest as core_ingest

_ingest_defaults = core_ingest.default_options()

_UNIT_LABELS = {
    "auto": ("From the File", "Take the units from the file's coordinate system (LAS); converted "
             "to metres"),
    "unknown": ("Unknown", "Keep coordinates as they are; their unit is not known"),
    "m": ("Metres", "Coordinates are in metres"),
    "ft": ("International feet", "Coordinates are in feet (0.3048 m); converted to metres"),
    "us-ft": ("US survey feet", "Coordinates are in US survey feet; converted to metres"),
}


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


CLASSES = (VerdantSettings,)


def register_properties():
    bpy.types.Scene.verdant = bpy.props.PointerProperty(type=VerdantSettings)


def unregister_properties():
    del bpy.types.Scene.verdant
