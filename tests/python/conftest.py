# SPDX-License-Identifier: GPL-3.0-or-later
"""pytest outside Blender, under /usr/bin/python3, against the built module in addon/verdant."""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
for path in (ROOT / "addon", ROOT, ROOT / "tests"):
    if str(path) not in sys.path:
        sys.path.insert(0, str(path))
