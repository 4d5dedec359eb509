# SPDX-License-Identifier: GPL-3.0-or-later
"""Fixtures for tests inside Blender: the add-on registered once, a fresh empty file per test."""

from __future__ import annotations

import bpy
import pytest

import verdant


@pytest.fixture(scope="session", autouse=True)
def addon():
    verdant.register()
    yield
    verdant.unregister()


@pytest.fixture(autouse=True)
def fresh_file():
    bpy.ops.wm.read_homefile(use_empty=True)
    yield
