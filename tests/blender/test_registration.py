# SPDX-License-Identifier: GPL-3.0-or-later
from __future__ import annotations

import bpy

import verdant
from verdant import _native
from verdant.core import ingest


def test_operator_panel_and_settings_are_registered():
    assert hasattr(bpy.ops.verdant, "import_scan")
    panel = bpy.types.VIEW3D_PT_verdant_scan
    assert panel.bl_category == "Verdant" and panel.bl_region_type == "UI"
    assert isinstance(bpy.context.scene.verdant, bpy.types.PropertyGroup)
    assert "UNDO" in bpy.types.VERDANT_OT_import_scan.bl_options


def test_settings_defaults_come_from_the_native_options():
    settings = bpy.context.scene.verdant
    assert settings.drop_non_finite == _native.ReadOptions().drop_non_finite
    assert settings.units == ingest.default_options()["units"]
    units = [item.identifier for item in settings.bl_rna.properties["units"].enum_items]
    assert units == list(ingest.UNITS_TO_METRES)


def test_unregister_and_register_again_cleanly():
    verdant.unregister()
    assert not hasattr(bpy.types.Scene, "verdant")
    assert not hasattr(bpy.types, "VERDANT_OT_import_scan")
    verdant.register()
    assert hasattr(bpy.types.Scene, "verdant")
    assert bpy.ops.verdant.import_scan.poll()


def test_import_menu_entry():
    draw_funcs = bpy.types.TOPBAR_MT_file_import._dyn_ui_initialize()
    assert any(getattr(f, "__name__", "") == "menu_import" for f in draw_funcs)
