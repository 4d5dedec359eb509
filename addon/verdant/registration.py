# SPDX-License-Identifier: GPL-3.0-or-later
"""Registers the add-on's classes, properties and menu entries (imported by register())."""

from __future__ import annotations

import bpy

from . import operators, panels, properties

_register_classes, _unregister_classes = bpy.utils.register_classes_factory(
    properties.CLASSES + operators.CLASSES + panels.CLASSES
)


def register():
    _register_classes()
    properties.register_properties()
    bpy.types.TOPBAR_MT_file_import.append(operators.menu_import)


def unregister():
    bpy.types.TOPBAR_MT_file_import.remove(operators.menu_import)
    properties.unregister_properties()
    _unregister_classes()
