# SPDX-License-Identifier: GPL-3.0-or-later
"""Runs the pytest suite inside Blender:

    blender -b --factory-startup --python-exit-code 1 --python tests/blender/run.py [-- PYTEST ARGS]

The exit status is pytest's, so a failing test fails the run.
"""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
for path in (ROOT / "addon", ROOT / "tests", ROOT / "tests" / "blender"):
    if str(path) not in sys.path:
        sys.path.insert(0, str(path))

import pytest  # noqa: E402  (after the path set-up)

extra = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
code = pytest.main([
    "--rootdir", str(ROOT), "-c", str(ROOT / "pyproject.toml"),
    "-p", "no:cacheprovider", str(ROOT / "tests" / "blender"), *extra,
])
sys.exit(int(code))
