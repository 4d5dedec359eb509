# SPDX-License-Identifier: GPL-3.0-or-later
"""Verdant: turn scans of a real site into a planted landscape design.

The package has three layers: ``verdant._native`` (the compiled C++ library), ``verdant.core``
(pure Python, no bpy: scene files, the pipeline, the command line) and the Blender add-on
modules (properties, operators, panels), which are imported only by :func:`register`, so that
``verdant.core`` runs under a plain Python interpreter.
"""

# Blender 3.4-4.1 read bl_info; Blender 4.2+ reads blender_manifest.toml beside this file.
bl_info = {
    "name": "Verdant",
    "author": "Verdant developers",
    "version": (0, 1, 0),
    "blender": (3, 4, 0),
    "location": "View3D > Sidebar > Verdant",
    "description": "Scans of a real site to a planted landscape design",
    "category": "Import-Export",
}

__version__ = "0.1.0"


def register():
    from . import registration

    registration.register()


def unregister():
    from . import registration

    registration.unregister()
