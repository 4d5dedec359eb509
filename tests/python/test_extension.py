# SPDX-License-Identifier: GPL-3.0-or-later
"""The zip of `make extension` installs into Blender and works, compiled module included."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

INSTALL_SCRIPT = r"""
import sys, addon_utils, bpy
zip_path, scan = sys.argv[sys.argv.index("--") + 1:]
bpy.ops.preferences.addon_install(filepath=zip_path)
addon_utils.enable("verdant", default_set=True, handle_error=None)
import verdant
assert verdant.__file__.startswith(bpy.utils.user_resource("SCRIPTS")), verdant.__file__
bpy.ops.wm.read_homefile(use_empty=True)
assert bpy.ops.verdant.import_scan(filepath=scan) == {"FINISHED"}
print("IMPORTED", len(bpy.data.objects["scan"].data.vertices))
from verdant import planting
library = str(planting.library_path())
assert library.startswith(bpy.utils.user_resource("SCRIPTS")), library
planting.asset_collection(bpy.context.scene)  # the packaged library loads
print("LIBRARY", library)
addon_utils.disable("verdant")
assert not hasattr(bpy.types.Scene, "verdant")
"""


@pytest.mark.skipif(shutil.which("blender") is None, reason="Blender is not installed")
def test_zip_installs_and_imports_a_scan(tmp_path):
    sys.path.insert(0, str(ROOT / "tests"))
    from samples import coloured_ply

    subprocess.run(["/usr/bin/python3", str(ROOT / "scripts" / "build_extension.py"),
                    "--out", str(tmp_path / "dist")], check=True, capture_output=True)
    (zip_path,) = (tmp_path / "dist").glob("*.zip")
    scan = coloured_ply(tmp_path / "scan.ply")
    script = tmp_path / "install.py"
    script.write_text(INSTALL_SCRIPT)
    # A private user folder, so the test installs nowhere a person would notice.
    env = {**os.environ, "BLENDER_USER_SCRIPTS": str(tmp_path / "scripts"),
           "BLENDER_USER_CONFIG": str(tmp_path / "config")}
    result = subprocess.run(
        ["blender", "-b", "--factory-startup", "--python-exit-code", "1", "--python", str(script),
         "--", str(zip_path), str(scan)],
        capture_output=True, text=True, encoding="utf-8", env=env, cwd=tmp_path, timeout=300,
    )
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    assert "IMPORTED 4" in result.stdout
    assert "LIBRARY" in result.stdout  # the plant assets came with the package
    assert (tmp_path / "scripts" / "addons" / "verdant" / "blender_manifest.toml").exists()
