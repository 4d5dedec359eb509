# SPDX-License-Identifier: GPL-3.0-or-later
"""pytest outside Blender, under /usr/bin/python3, against the built module in addon/verdant."""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
for path in (ROOT / "addon", ROOT, ROOT / "tests"):
    if str(path) not in sys.path:
        sys.path.insert(0, str(path))


import os  # noqa: E402

import pytest  # noqa: E402


@pytest.fixture(autouse=True, scope="session")
def _private_plant_database(tmp_path_factory):
    """Tests that open the default plant database get one of their own, not the user's."""
    if "VERDANT_PLANT_DB" not in os.environ:
        os.environ["VERDANT_PLANT_DB"] = str(tmp_path_factory.mktemp("plants") / "plants.sqlite")
    yield
