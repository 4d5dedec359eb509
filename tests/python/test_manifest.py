# SPDX-License-Identifier: GPL-3.0-or-later
"""blender_manifest.toml against the rules of Blender's extension schema 1.0.0, and the version
written in each place that carries one.

No Blender 4.2 is installed here, so the rules are restated from Blender's manifest validation
(scripts/addons_core/bl_pkg/cli/blender_ext.py): required keys and their types, the id as a
Python identifier without leading, trailing or double underscores, semantic versions, a tagline
of at most 64 characters not ending in punctuation, SPDX licences, known platforms.
"""

from __future__ import annotations

import ast
import re
import tomllib
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
MANIFEST = ROOT / "blender_manifest.toml"

SEMVER = re.compile(
    r"^(0|[1-9]\d*)\.(0|[1-9]\d*)\.(0|[1-9]\d*)"
    r"(?:-((?:0|[1-9]\d*|\d*[a-zA-Z-][0-9a-zA-Z-]*)(?:\.(?:0|[1-9]\d*|\d*[a-zA-Z-][0-9a-zA-Z-]*))*))?"
    r"(?:\+([0-9a-zA-Z-]+(?:\.[0-9a-zA-Z-]+)*))?$"
)
CONTROL = re.compile(r"[\x00-\x1f\x7f-\x9f]")
REQUIRED = {
    "schema_version": str, "id": str, "version": str, "name": str, "tagline": str,
    "maintainer": str, "type": str, "license": list, "blender_version_min": str,
}
OPTIONAL = {
    "blender_version_max": str, "website": str, "copyright": list, "permissions": dict,
    "tags": list, "platforms": list, "wheels": list, "build": dict,
}
PLATFORMS = {"windows-x64", "windows-arm64", "macos-x64", "macos-arm64", "linux-x64"}
PERMISSIONS = {"files", "network", "clipboard", "camera", "microphone"}
TAGS = {
    "3D View", "Add Curve", "Add Mesh", "Animation", "Bake", "Camera", "Compositing",
    "Development", "Game Engine", "Geometry Nodes", "Grease Pencil", "Import-Export", "Lighting",
    "Material", "Mesh", "Modeling", "Node", "Object", "Paint", "Pipeline", "Physics", "Render",
    "Rigging", "Scene", "Sculpt", "Sequencer", "System", "Text Editor", "Tracking",
    "User Interface", "UV",
}


def plain_text_error(value: str) -> str | None:
    if not value.strip():
        return "must not be empty"
    if value != value.strip():
        return "must not have leading or trailing white space"
    if CONTROL.search(value):
        return "must not contain control characters"
    return None


def terse_error(value: str) -> str | None:
    if len(value) > 64:
        return f"is {len(value)} characters; at most 64"
    if (error := plain_text_error(value)) is not None:
        return error
    if not (value[-1].isalnum() or value[-1] in ")]}"):
        return "must not end with punctuation"
    return None


def manifest_errors(data: dict) -> list[str]:
    errors = []
    for key, kind in REQUIRED.items():
        if key not in data:
            errors.append(f"{key}: missing")
        elif not isinstance(data[key], kind):
            errors.append(f"{key}: must be {kind.__name__}")
    for key in data:
        if key not in REQUIRED and key not in OPTIONAL:
            errors.append(f"{key}: unknown key")
        elif key in OPTIONAL and not isinstance(data[key], OPTIONAL[key]):
            errors.append(f"{key}: must be {OPTIONAL[key].__name__}")
    if errors:
        return errors
    ident = data["id"]
    if not ident.isidentifier() or "__" in ident or ident[0] == "_" or ident[-1] == "_":
        errors.append("id: must be a Python identifier without leading/trailing/double '_'")
    for key in ("schema_version", "version"):
        if not SEMVER.match(data[key]):
            errors.append(f"{key}: not a semantic version")
    for key in ("name", "maintainer"):
        if (error := plain_text_error(data[key])) is not None:
            errors.append(f"{key}: {error}")
    if (error := terse_error(data["tagline"])) is not None:
        errors.append(f"tagline: {error}")
    if data["type"] not in {"add-on", "theme"}:
        errors.append("type: must be add-on or theme")
    if not data["license"] or not all(
        isinstance(v, str) and v.startswith("SPDX:") and len(v) > 5 for v in data["license"]
    ):
        errors.append("license: a non-empty list of 'SPDX:<identifier>'")
    for key in ("blender_version_min", "blender_version_max"):
        value = data.get(key)
        if value and not all(part.isdigit() for part in value.split(".")):
            errors.append(f"{key}: numbers separated by '.'")
    if tuple(int(p) for p in data["blender_version_min"].split(".")) < (4, 2, 0):
        errors.append("blender_version_min: extensions start at 4.2.0")
    for platform in data.get("platforms", []):
        if platform not in PLATFORMS:
            errors.append(f"platforms: unknown platform {platform!r}")
    for tag in data.get("tags", []):
        if tag not in TAGS:
            errors.append(f"tags: unknown add-on tag {tag!r}")
    for key, reason in data.get("permissions", {}).items():
        if key not in PERMISSIONS:
            errors.append(f"permissions: unknown permission {key!r}")
        elif not isinstance(reason, str) or (error := terse_error(reason)) is not None:
            errors.append(f"permissions.{key}: {error or 'must be a string'}")
    return errors


def load_manifest() -> dict:
    return tomllib.loads(MANIFEST.read_text())


def test_manifest_follows_the_extension_schema():
    data = load_manifest()
    assert manifest_errors(data) == []
    assert data["id"] == "verdant" and data["type"] == "add-on"
    assert data["license"] == ["SPDX:GPL-3.0-or-later"]
    assert data["platforms"] == ["linux-x64"]


@pytest.mark.parametrize(
    "change, expected",
    [
        ({"id": "2verdant"}, "id:"),
        ({"id": "_verdant"}, "id:"),
        ({"version": "1.0"}, "version: not a semantic version"),
        ({"tagline": "Ends with a full stop."}, "tagline: must not end with punctuation"),
        ({"tagline": "x" * 65}, "at most 64"),
        ({"license": ["GPL-3.0-or-later"]}, "license:"),
        ({"platforms": ["linux-arm"]}, "unknown platform"),
        ({"blender_version_min": "3.4.0"}, "extensions start at 4.2.0"),
        ({"colour": "green"}, "colour: unknown key"),
        ({"type": "addon"}, "type:"),
    ],
)
def test_the_validator_catches_what_blender_would_refuse(change, expected):
    data = {**load_manifest(), **change}
    assert any(expected in error for error in manifest_errors(data)), manifest_errors(data)
    data = load_manifest()
    del data["maintainer"]
    assert "maintainer: missing" in manifest_errors(data)


def bl_info() -> dict:
    tree = ast.parse((ROOT / "addon" / "verdant" / "__init__.py").read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and getattr(node.targets[0], "id", None) == "bl_info":
            return ast.literal_eval(node.value)
    raise AssertionError("no bl_info in addon/verdant/__init__.py")


def test_bl_info_for_blender_3_4_to_4_1():
    info = bl_info()
    assert info["blender"] == (3, 4, 0)
    assert info["name"] == load_manifest()["name"]
    for key in ("name", "author", "version", "blender", "location", "description", "category"):
        assert key in info


def test_every_version_agrees():
    from verdant import _native
    import verdant

    version = load_manifest()["version"]
    assert ".".join(map(str, bl_info()["version"])) == version
    assert verdant.__version__ == version
    assert _native.__version__ == version
    cmake = (ROOT / "CMakeLists.txt").read_text()
    assert re.search(rf"project\(verdant VERSION {re.escape(version)}\b", cmake)


def test_extension_zip_holds_the_package_module_and_manifest(tmp_path):
    import subprocess

    subprocess.run(["/usr/bin/python3", str(ROOT / "scripts" / "build_extension.py"),
                    "--out", str(tmp_path)], check=True, capture_output=True)
    (zip_path,) = tmp_path.glob("verdant-*-linux-x64.zip")
    names = zipfile.ZipFile(zip_path).namelist()
    assert "verdant/__init__.py" in names and "verdant/blender_manifest.toml" in names
    assert any(re.fullmatch(r"verdant/_native\.cpython-311-x86_64-linux-gnu\.so", n) for n in names)
    assert not any("__pycache__" in n or n.endswith(".pyc") for n in names)
    assert [p.name for p in tmp_path.iterdir()] == [zip_path.name]  # no temporary left
