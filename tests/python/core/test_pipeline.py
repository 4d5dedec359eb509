# SPDX-License-Identifier: GPL-3.0-or-later
from __future__ import annotations

import json

import pytest

from samples import coloured_ply
from verdant import _native
from verdant.core import pipeline
from verdant.core.errors import SceneError
from verdant.core.scene import load_scene


def test_run_writes_outputs_effective_options_and_report(tmp_path):
    coloured_ply(tmp_path / "a.ply", origin=(100.0, 200.0, 0.0))
    (tmp_path / "more").mkdir()
    coloured_ply(tmp_path / "more" / "a.ply")
    (tmp_path / "park.toml").write_text(
        '[scene]\nname = "park"\noutput_dir = "results"\n'
        '[ingest]\ninputs = ["a.ply", "more/a.ply"]\nencoding = "ascii"\n'
    )
    lines: list[str] = []
    report = pipeline.run(load_scene(tmp_path / "park.toml"), log=lines.append)
    out = tmp_path / "results"
    assert report["stages"]["ingest"]["points"] == 8
    # Two inputs with the same name do not overwrite each other.
    assert sorted(p.name for p in (out / "ingest").iterdir()) == ["a.ply", "a_2.ply", "options.json"]
    assert (out / "ingest" / "a.ply").read_bytes().startswith(b"ply\nformat ascii 1.0\n")
    effective = json.loads((out / "scene.effective.json").read_text())
    assert effective["ingest"]["encoding"] == "ascii"
    assert effective["ingest"]["drop_non_finite"] is True  # the default, written out
    assert json.loads((out / "ingest" / "options.json").read_text()) == effective["ingest"]
    assert json.loads((out / "report.json").read_text()) == report
    cloud, _ = _native.read_cloud(str(out / "ingest" / "a.ply"))
    assert cloud.origin.tolist() == [100.0, 200.0, 0.0]
    assert lines[0] == "[1/1] ingest" and "a.ply: 4 points" in lines[1]


def test_out_dir_overrides_the_scene(tmp_path):
    coloured_ply(tmp_path / "a.ply")
    (tmp_path / "s.toml").write_text('[ingest]\ninputs = ["a.ply"]\n')
    report = pipeline.run(load_scene(tmp_path / "s.toml"), tmp_path / "elsewhere")
    assert report["output_dir"] == str(tmp_path / "elsewhere")
    assert (tmp_path / "elsewhere" / "ingest" / "a.ply").exists()
    assert not (tmp_path / "out").exists()


def test_a_scene_without_stages_is_refused(tmp_path):
    (tmp_path / "s.toml").write_text('[scene]\nname = "x"\n')
    with pytest.raises(SceneError, match=r"names no stage to run; add a section for one of: \[ingest\]"):
        pipeline.run(load_scene(tmp_path / "s.toml"))
