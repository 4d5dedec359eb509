# SPDX-License-Identifier: GPL-3.0-or-later
"""examples/autzen_park.toml: the demo's flow on a real survey (PDAL's Autzen LiDAR) runs to
the end, every stage's output present."""

from __future__ import annotations

import json
from pathlib import Path

from datasets import shared_file
from verdant.core import pipeline
from verdant.core.scene import load_scene

ROOT = Path(__file__).resolve().parents[3]


def test_the_autzen_scene_runs_every_stage(tmp_path):
    shared_file("pdal-autzen/autzen_trim.las")
    scene = load_scene(ROOT / "examples" / "autzen_park.toml")
    report = pipeline.run(scene, tmp_path)
    assert list(report["stages"]) == ["ingest", "mesh", "plants", "site", "layout", "cad"]
    ingest = report["stages"]["ingest"]["clouds"][0]
    # The header says feet; ingest writes metres.
    assert ingest["points"] == 110000 and ingest["source_units"] == "ft" and ingest["units"] == "m"
    assert report["stages"]["mesh"]["triangles"] > 10000
    zones = json.loads((tmp_path / "site" / "zones.json").read_text())
    assert zones["counts"]["lawn"] > 0 and zones["trees"]
    layout_doc = json.loads((tmp_path / "layout" / "layout.json").read_text())
    assert layout_doc["plants"] and layout_doc["metrics"]["violations"]["total"] == 0
    for output in ("mesh/terrain.ply", "layout/layout.png", "cad/plan.dxf", "cad/schedule.csv",
                   "report.md"):
        assert (tmp_path / output).stat().st_size > 0, output
