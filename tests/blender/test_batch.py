# SPDX-License-Identifier: GPL-3.0-or-later
"""Scripted scenes and batches (verdant.batch, bin/verdant render FOLDER --shard): two scenes
rendered one after the other, each into its own folder; a failing scene reported without
stopping the others; shards that split a batch."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import pytest

from verdant import batch
from verdant.core import demo_site
from verdant.core.errors import SceneError

ROOT = Path(__file__).resolve().parents[2]
SMALL = {"render": {"samples": 1, "resolution_x": 64, "resolution_y": 36}}


def survey(tmp_path):
    demo_site.generate(tmp_path / "site", seed=5, density_per_m2=2.0, kinect_frames=0)
    return tmp_path / "site"


def scripted(tmp_path, name, seed):
    return batch.scene({"scene": {"name": name, "seed": seed},
                        "ingest": {"inputs": ["site/drone_lidar.ply"], "units": "m"},
                        "mesh": {}, "site": {"plan": "site/site_plan.geojson"},
                        "plants": {"zone": "9a", "light": "full-sun", "region": "yangtze-delta",
                                   "database": "plants.sqlite"},
                        "layout": {"optimise": False}, **SMALL}, base_dir=tmp_path, name=name)


def test_a_batch_of_two_scripted_scenes_and_a_bad_one(tmp_path):
    survey(tmp_path)
    first, second = scripted(tmp_path, "north", 1), scripted(tmp_path, "south", 2)
    bad = batch.scene({"scene": {"name": "broken"}, "ingest": {"inputs": ["site/drone_lidar.ply"],
                                                               "units": "m"},
                       "site": {"plan": "site/site_plan.geojson"}, "layout": {}, **SMALL},
                      base_dir=tmp_path, name="broken")  # [layout] without [plants]
    results = batch.render([first, bad, second], out_dir=tmp_path / "out")
    assert [(r["scene"], r["ok"]) for r in results] == [("north", True), ("broken", False),
                                                         ("south", True)]
    assert "[layout] needs a [plants] section" in results[1]["error"]
    layouts = []
    for name in ("north", "south"):
        out = tmp_path / "out" / name
        for output in ("render/birdseye.png", "render/eye_level.png", f"{name}.blend",
                       "report.json", "layout/layout.json"):
            assert (out / output).is_file(), output
        layouts.append(json.loads((out / "layout" / "layout.json").read_text())["plants"])
    assert layouts[0] != layouts[1]  # each scene's own seed


def test_scene_names_that_would_share_a_folder_are_refused(tmp_path):
    survey(tmp_path)
    with pytest.raises(SceneError, match="share the name"):
        batch.render([scripted(tmp_path, "same", 1), scripted(tmp_path, "same", 2)],
                     out_dir=tmp_path / "out")


def test_the_command_line_renders_its_shard_of_a_folder(tmp_path):
    survey(tmp_path)
    scenes = tmp_path / "scenes"
    scenes.mkdir()
    for name in ("a", "b", "c"):
        (scenes / f"{name}.toml").write_text(
            f'[scene]\nname = "{name}"\n[ingest]\ninputs = ["../site/drone_lidar.ply"]\n'
            'units = "m"\n[render]\nsamples = 1\nresolution_x = 48\nresolution_y = 27\n')
    result = subprocess.run([str(ROOT / "bin" / "verdant"), "render", str(scenes), "--shard",
                             "2/2", "--out", str(tmp_path / "out"), "--json",
                             str(tmp_path / "batch.json")],
                            capture_output=True, text=True, env={**os.environ}, check=False)
    assert result.returncode == 0, result.stderr[-2000:]
    summary = json.loads((tmp_path / "batch.json").read_text())
    assert [Path(r["scene"]).name for r in summary["scenes"]] == ["b.toml"]
    assert (tmp_path / "out" / "b" / "render" / "birdseye.png").is_file()
    assert not (tmp_path / "out" / "a").exists() and not (tmp_path / "out" / "c").exists()
