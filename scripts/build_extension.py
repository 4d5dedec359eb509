#!/usr/bin/python3
# SPDX-License-Identifier: GPL-3.0-or-later
"""Build the installable zip: the add-on package with its compiled module and the manifest.

The files sit in one folder, verdant/, inside the zip: Blender 3.4-4.1 install an add-on zip
that holds its package folder, and Blender 4.2+ accept an extension whose files are inside one
folder.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "addon" / "verdant"
EXCLUDED_DIRS = {"__pycache__"}
EXCLUDED_SUFFIXES = {".pyc", ".pyo"}


def version() -> str:
    import tomllib

    return tomllib.loads((ROOT / "blender_manifest.toml").read_text())["version"]


def build(out_dir: Path) -> Path:
    modules = sorted(PACKAGE.glob("_native*.so"))
    if not modules:
        raise SystemExit("build_extension: addon/verdant/_native*.so is missing; run 'make build'")
    library = ROOT / "assets" / "plants" / "plants.blend"
    if not library.is_file():
        raise SystemExit(f"build_extension: {library} is missing; run 'make assets'")
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / f"verdant-{version()}-linux-x64.zip"
    fd, temp = tempfile.mkstemp(prefix=".verdant-", suffix=".zip", dir=out_dir)
    os.close(fd)
    try:
        with zipfile.ZipFile(temp, "w", compression=zipfile.ZIP_DEFLATED) as archive:
            for path in sorted(PACKAGE.rglob("*")):
                relative = path.relative_to(PACKAGE)
                if path.is_dir() or EXCLUDED_DIRS & set(relative.parts):
                    continue
                if path.suffix in EXCLUDED_SUFFIXES or relative.name.startswith("."):
                    continue
                archive.write(path, f"verdant/{relative.as_posix()}")
            # The plant asset library, where verdant.planting looks inside the package.
            archive.write(library, "verdant/assets/plants.blend")
            archive.write(ROOT / "blender_manifest.toml", "verdant/blender_manifest.toml")
            archive.write(ROOT / "LICENSE", "verdant/LICENSE")
        # mkstemp's file is private (0600); a package to hand on gets the usual permissions.
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(temp, 0o666 & ~umask)
        os.replace(temp, target)
    finally:
        if os.path.exists(temp):
            os.unlink(temp)
    return target


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", type=Path, default=ROOT / "dist")
    args = parser.parse_args()
    print(build(args.out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
