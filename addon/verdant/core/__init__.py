# SPDX-License-Identifier: GPL-3.0-or-later
"""Verdant's pipeline in pure Python (no bpy): what the CLI, the add-on and batch scripts call."""

from .errors import (
    Cancelled,
    EmptyInputError,
    FormatError,
    IoError,
    SceneError,
    UsageError,
    VerdantError,
)
from .ingest import ingest_file, read_cloud, summary
from .pipeline import run
from .scene import load_scene, parse_scene

__all__ = [
    "Cancelled",
    "EmptyInputError",
    "FormatError",
    "IoError",
    "SceneError",
    "UsageError",
    "VerdantError",
    "ingest_file",
    "load_scene",
    "parse_scene",
    "read_cloud",
    "run",
    "summary",
]
