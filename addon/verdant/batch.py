# SPDX-License-Identifier: GPL-3.0-or-later
"""Scripted scenes and batches inside Blender: the same pipeline and render as
``bin/verdant render``, from Python.

    import verdant.batch
    site = verdant.batch.scene({"site": {"plan": "plan.geojson"}, "plants": {"zone": "9a"},
                                "layout": {}}, base_dir="/surveys/park", name="park")
    reports = verdant.batch.render([site, "/surveys/other.toml"], out_dir="/renders")

Each scene is checked against the scene-file schema as a file would be (verdant.core.scene),
runs every stage it has a section for, and is built, rendered and saved in the open Blender,
one after the other (the file is replaced by each scene's: save your work first).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Iterable

from . import headless
from .core import scene as core_scene
from .core.errors import EXPECTED_ERRORS


def scene(values: dict[str, Any], base_dir: str | os.PathLike[str] | None = None,
          name: str = "scene") -> core_scene.Scene:
    """A scene from data (the sections and keys of a scene file); relative paths are taken
    from ``base_dir`` (default: the working folder). Raises SceneError naming a bad key."""
    base = Path(base_dir) if base_dir is not None else Path.cwd()
    return core_scene.scene_from_data(values, base.resolve(), f"scene '{name}'", name)


def render(scenes: Iterable[core_scene.Scene | str | os.PathLike[str]],
           out_dir: str | os.PathLike[str] | None = None, shard: str | None = None,
           keep_going: bool = True) -> list[dict[str, Any]]:
    """Render each scene (Scene objects, scene files or folders of them), the ``shard`` "i/N"
    of them when given. With ``out_dir`` each scene's outputs go to ``out_dir/<scene name>``.
    Returns one entry per scene: its report, or its error when it failed (then the next runs
    unless ``keep_going`` is False)."""
    items: list[core_scene.Scene] = []
    for item in scenes:
        if isinstance(item, core_scene.Scene):
            items.append(item)
        else:
            items += [core_scene.load_scene(path) for path in core_scene.scene_files(item)]
    items = core_scene.shard(items, shard)
    names = [s.name for s in items]
    clash = sorted({n for n in names if names.count(n) > 1})
    if out_dir is not None and clash:
        raise core_scene.SceneError(f"scenes share the name(s) {', '.join(clash)}: their outputs "
                                    "would overwrite each other; name them apart")
    results = []
    for item in items:
        out = Path(out_dir) / item.name if out_dir is not None else None
        try:
            report = headless.render_scene(item, out)
            results.append({"scene": item.name, "ok": True, "report": report})
        except EXPECTED_ERRORS as error:
            results.append({"scene": item.name, "ok": False, "error": " ".join(str(error).split())})
            if not keep_going:
                break
    return results
