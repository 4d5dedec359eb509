# SPDX-License-Identifier: GPL-3.0-or-later
"""Where the real public data lives for the Python and Blender tests (../shared/data).

Under CI (``CI=true``) a missing file fails the test; elsewhere the test is skipped with a
message saying where the data should be.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def shared_data_dir() -> Path:
    override = os.environ.get("VERDANT_DATA")
    return Path(override) if override else ROOT.parent / "shared" / "data"


def shared_file(relative: str) -> Path:
    path = shared_data_dir() / relative
    if path.exists():
        return path
    if os.environ.get("CI") == "true":
        pytest.fail(f"shared data missing under CI: {path}")
    pytest.skip(f"shared data not found at {path} (put ../shared/data beside the checkout or "
                "set VERDANT_DATA)")
