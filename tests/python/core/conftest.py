# SPDX-License-Identifier: GPL-3.0-or-later
"""Fixtures of the core tests."""

from __future__ import annotations

import pytest

from verdant.core import plants


@pytest.fixture
def plant_db(tmp_path):
    """A plant database freshly created from the built-in catalogue."""
    database = plants.open_database(tmp_path / "plants.sqlite")
    yield database
    database.close()
