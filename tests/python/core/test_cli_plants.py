# SPDX-License-Identifier: GPL-3.0-or-later
"""`bin/verdant plants ...` and the scene's [plants] stage, end to end through the command line."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

from datasets import shared_file
from verdant.core import pipeline
from verdant.core.errors import SceneError
from verdant.core.scene import load_scene

ROOT = Path(__file__).resolve().parents[3]
VERDANT = ROOT / "bin" / "verdant"


def verdant(*args, db=None) -> subprocess.CompletedProcess:
    extra = ["--db", str(db)] if db else []
    return subprocess.run([str(VERDANT), *map(str, args), *extra], capture_output=True,
                          text=True, encoding="utf-8", timeout=600)


def test_query_json_contract(tmp_path):
    out = tmp_path / "q.json"
    run = verdant("plants", "query", "--zone", "9a", "--light", "full-sun", "--region",
                  "yangtze-delta", "--habitat", "park", "--plants", "40", "--native-share",
                  "0.5", "--json", out, db=tmp_path / "p.sqlite")
    assert run.returncode == 0, run.stderr
    answer = json.loads(out.read_text())
    assert answer["species"] and answer["communities"] and answer["mix"]["met"]
    for e in answer["species"]:
        for key in ("botanical_name", "common_name", "family", "genus", "form", "score",
                    "reasons"):
            assert key in e
    assert "mix of 40/40 plants" in run.stdout


def test_empty_query_exits_zero_and_says_which_screen(tmp_path):
    out = tmp_path / "q.json"
    run = verdant("plants", "query", "--zone", "1", "--form", "palm", "--json", out,
                  db=tmp_path / "p.sqlite")
    assert run.returncode == 0, run.stderr
    assert "the hardiness screen eliminated the last 10 candidates" in run.stdout
    assert json.loads(out.read_text())["species"] == []


def test_bad_condition_is_a_one_line_error(tmp_path):
    run = verdant("plants", "query", "--zone", "hot", db=tmp_path / "p.sqlite")
    assert run.returncode == 2
    assert "not a USDA zone" in run.stderr and "Traceback" not in run.stderr


def test_database_that_is_a_directory(tmp_path):
    run = verdant("plants", "list", db=tmp_path)
    assert run.returncode == 1
    assert "is a directory" in run.stderr and "Traceback" not in run.stderr


def test_list_show_graph(tmp_path):
    db = tmp_path / "p.sqlite"
    listing = verdant("plants", "list", "--form", "palm", "--json", tmp_path / "l.json", db=db)
    assert listing.returncode == 0 and "10 species" in listing.stdout
    show = verdant("plants", "show", "Sophora japonica", db=db)
    assert show.returncode == 0 and "Styphnolobium japonicum" in show.stdout
    missing = verdant("plants", "show", "Quercus imaginaria", db=db)
    assert missing.returncode == 2 and "not in the plant database" in missing.stderr
    graph = verdant("plants", "graph", "--out", tmp_path / "g.graphml", db=db)
    assert graph.returncode == 0 and (tmp_path / "g.graphml").stat().st_size > 10000


def test_import_reports_lines(tmp_path):
    db = tmp_path / "p.sqlite"
    run = verdant("plants", "import",
                  shared_file("plants-sage-usda-natcap/plantdb_export_zone10.csv"),
                  "--map", "natcap", "--show", "2", "--json", tmp_path / "i.json", db=db)
    assert run.returncode == 0, run.stderr
    assert "plantdb_export_zone10.csv:2: skipped:" in run.stderr
    assert "356 rows:" in run.stdout
    report = json.loads((tmp_path / "i.json").read_text())
    assert report["rejected_rows"] == len(report["rejected"])


def test_scene_plants_stage(tmp_path):
    scene = tmp_path / "site.toml"
    scene.write_text(f"""
[scene]
name = "plants_only"
output_dir = "out"

[plants]
zone = "9a"
light = "full-sun"
region = "yangtze-delta"
habitat = "park"
plants = 30
native_share = 0.5
database = "{tmp_path / 'p.sqlite'}"
""")
    report = pipeline.run(load_scene(scene))
    answer = json.loads((tmp_path / "out" / "plants" / "plants.json").read_text())
    assert report["stages"]["plants"]["mix_met"] is True
    assert answer["mix"]["allocated"] == 30
    assert (tmp_path / "out" / "plants" / "options.json").exists()
    assert "## Plants" in (tmp_path / "out" / "report.md").read_text()


@pytest.mark.parametrize("line, message", [
    ('zone = "hot"', "not a USDA zone"),
    ('region = "atlantis"', "unknown region"),
    ('diversity = "30-20-10"', "grow from species"),
])
def test_scene_plants_bad_values_fail_at_load(tmp_path, line, message):
    scene = tmp_path / "bad.toml"
    scene.write_text(f"[plants]\n{line}\n")
    with pytest.raises(SceneError, match=message):
        load_scene(scene)
