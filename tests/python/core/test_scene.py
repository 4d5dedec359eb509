# SPDX-License-Identifier: GPL-3.0-or-later
from __future__ import annotations

import pytest

from samples import coloured_ply
from verdant.core import scene as scene_module
from verdant.core.errors import SceneError
from verdant.core.scene import load_scene, parse_scene


def write_scene(tmp_path, text, with_input=True):
    if with_input:
        coloured_ply(tmp_path / "scan.ply")
    path = tmp_path / "site.toml"
    path.write_text(text)
    return path


def test_defaults_are_filled_and_paths_resolved(tmp_path):
    scene = load_scene(write_scene(tmp_path, '[ingest]\ninputs = ["scan.ply"]\n'))
    assert scene.name == "site"
    assert scene.output_dir == tmp_path / "out" / "site"
    ingest = scene.section("ingest")
    assert ingest["inputs"] == [tmp_path / "scan.ply"]
    # Every other key holds the default of the code that runs the stage (one source of defaults).
    from verdant.core import ingest as ingest_module

    assert {k: v for k, v in ingest.items() if k != "inputs"} == ingest_module.default_options()
    assert scene.section("scene")["seed"] == 0
    assert scene.effective()["ingest"]["inputs"] == [str(tmp_path / "scan.ply")]


@pytest.mark.parametrize(
    "text, message",
    [
        ('[ingets]\ninputs = ["scan.ply"]\n', r"unknown section \[ingets\] \(did you mean 'ingest'\?\)"),
        ('[ingest]\ninputs = ["scan.ply"]\nunits = "yard"\n', r"\[ingest\] units: 'yard' is not one of"),
        ('[ingest]\ninputs = ["scan.ply"]\ndrop_nonfinite = true\n',
         r"unknown key 'drop_nonfinite' \(did you mean 'drop_non_finite'\?\)"),
        ('[ingest]\ninputs = ["scan.ply"]\ndrop_non_finite = 1\n', "expected true or false, got an integer"),
        ('[ingest]\ninputs = ["missing.ply"]\n', r"'missing.ply' does not exist"),
        ('[ingest]\ninputs = []\n', "the list is empty"),
        ('[ingest]\nformat = "ply"\n', r"\[ingest\] inputs: required"),
        ('[scene]\nseed = -1\n[ingest]\ninputs = ["scan.ply"]\n', "below the minimum"),
        ('[scene]\nseed = 1.5\n[ingest]\ninputs = ["scan.ply"]\n', "expected an integer"),
        ('ingest = 3\n', "must be a section"),
        ('[ingest\ninputs = 3', "not valid TOML"),
    ],
)
def test_bad_scenes_are_rejected_naming_the_key(tmp_path, text, message):
    with pytest.raises(SceneError, match=message):
        load_scene(write_scene(tmp_path, text))


def test_every_problem_is_listed(tmp_path):
    text = '[ingest]\ninputs = ["scan.ply"]\nunits = "yard"\nfoo = 1\n[bar]\n'
    with pytest.raises(SceneError) as caught:
        load_scene(write_scene(tmp_path, text))
    message = str(caught.value)
    assert "and 2 more" in message and "foo" in message and "units" in message


def test_missing_and_unreadable_scene_files(tmp_path):
    with pytest.raises(SceneError, match="no such scene file"):
        load_scene(tmp_path / "nope.toml")
    with pytest.raises(SceneError, match="is a directory"):
        load_scene(tmp_path)
    (tmp_path / "binary.toml").write_bytes(b"\xff\xfe\x00")
    with pytest.raises(SceneError, match="not a text file"):
        load_scene(tmp_path / "binary.toml")


def test_sections_cannot_be_defined_twice():
    with pytest.raises(RuntimeError, match="defined twice"):
        scene_module.define_section("ingest", "again", [])


def test_schema_documentation_lists_every_key():
    text = scene_module.describe_schema()
    for section in scene_module.SCHEMA.values():
        assert f"[{section.name}]" in text
        for key in section.keys:
            assert f"`{key}`" in text


def test_parse_scene_without_a_file(tmp_path):
    coloured_ply(tmp_path / "scan.ply")
    scene = parse_scene('[ingest]\ninputs = "scan.ply"\n', tmp_path, default_name="inline")
    assert scene.name == "inline" and scene.section("ingest")["inputs"] == [tmp_path / "scan.ply"]


def test_a_batch_is_the_folder_s_scene_files_in_name_order(tmp_path):
    from verdant.core.scene import scene_files

    for name in ("b.toml", "a.toml", "notes.txt"):
        (tmp_path / name).write_text("")
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "c.toml").write_text("")
    assert [p.name for p in scene_files(tmp_path)] == ["a.toml", "b.toml"]
    assert scene_files(tmp_path / "b.toml") == [tmp_path / "b.toml"]
    with pytest.raises(SceneError, match="no such scene file or folder"):
        scene_files(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(SceneError, match="holds no scene file"):
        scene_files(tmp_path / "empty")


def test_shards_split_a_batch_once_and_only_once():
    from verdant.core.scene import shard

    items = list(range(11))
    parts = [shard(items, f"{i}/4") for i in range(1, 5)]
    assert sorted(x for part in parts for x in part) == items
    assert parts[0] == [0, 4, 8] and parts[3] == [3, 7]
    assert shard(items, None) == items
    for bad in ("0/4", "5/4", "2", "a/b", "1/0", "-1/3"):
        with pytest.raises(SceneError, match="--shard"):
            shard(items, bad)


def test_a_scene_from_data_is_checked_like_a_file(tmp_path):
    from verdant.core.scene import scene_from_data

    scene = scene_from_data({"layout": {"fill_fraction": 0.4}}, tmp_path, "scripted", "park")
    assert scene.name == "park" and scene.section("layout")["fill_fraction"] == 0.4
    assert scene.output_dir == tmp_path / "out" / "park"
    with pytest.raises(SceneError, match="unknown key 'fill'"):
        scene_from_data({"layout": {"fill": 0.4}}, tmp_path)
    # The PSO's species priorities are a scene key too, and reach the native options.
    from verdant.core import layout

    scene = scene_from_data({"layout": {"priority_range": 0.0}}, tmp_path)
    assert scene.section("layout")["priority_range"] == 0.0
    assert layout._native_options(dict(scene.section("layout")), 2).priority_range == 0.0
    with pytest.raises(SceneError, match="priority_range"):
        scene_from_data({"layout": {"priority_range": -1.0}}, tmp_path)
    with pytest.raises(SceneError, match="a table of sections"):
        scene_from_data(["layout"], tmp_path)
