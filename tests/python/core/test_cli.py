# SPDX-License-Identifier: GPL-3.0-or-later
"""bin/verdant as a user runs it: exit codes, one-line reasons, the --json reports."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

from datasets import shared_file
from samples import bad_files, coloured_ply

ROOT = Path(__file__).resolve().parents[3]
VERDANT = ROOT / "bin" / "verdant"


def verdant(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([str(VERDANT), *map(str, args)], capture_output=True, text=True, encoding="utf-8",
                          cwd=cwd, timeout=600)


def test_ingest_json_has_the_contract_fields(tmp_path):
    path = shared_file("pcl-test/table_scene_mug_stereo_textured.pcd")
    result = verdant("ingest", path, "--out", tmp_path / "mug.ply", "--json", tmp_path / "r.json")
    assert result.returncode == 0, result.stderr
    report = json.loads((tmp_path / "r.json").read_text())
    for key in ("points", "bounds", "has_color", "has_normals", "units"):
        assert key in report
    assert report["points"] == 209280 and report["has_color"] is True
    assert "209280 points" in result.stdout


def test_ingest_of_a_bunny_scan_round_trips(tmp_path):
    path = shared_file("stanford-bunny-scans/bun045.ply")
    assert verdant("ingest", path, "--out", tmp_path / "a.ply").returncode == 0
    result = verdant("ingest", tmp_path / "a.ply", "--out", tmp_path / "b.ply",
                     "--json", tmp_path / "b.json")
    assert result.returncode == 0, result.stderr
    assert json.loads((tmp_path / "b.json").read_text())["points"] == 40097


@pytest.mark.parametrize("name", ["empty", "truncated", "wrong_header", "all_nan", "unknown_format"])
def test_failures_print_one_line_and_exit_1(tmp_path, name):
    path = bad_files(tmp_path / "bad")[name]
    result = verdant("ingest", path, "--out", tmp_path / "out.ply")
    assert result.returncode == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("verdant: error: "), result.stderr
    assert "Traceback" not in result.stderr
    assert not (tmp_path / "out.ply").exists()


def test_a_folder_is_a_sequence_and_needs_out_dir(tmp_path):
    path = bad_files(tmp_path / "bad")["directory"]
    result = verdant("ingest", path, "--out", tmp_path / "out.ply")
    assert result.returncode == 2 and "usage: verdant ingest" in result.stderr
    assert "is a folder of frames: give --out-dir DIR" in result.stderr
    empty = verdant("ingest", path, "--out-dir", tmp_path / "frames")
    assert empty.returncode == 1 and "no frames found" in empty.stderr
    assert not (tmp_path / "frames").exists()


def test_debug_shows_the_traceback(tmp_path):
    result = verdant("--debug", "ingest", tmp_path / "missing.ply", "--out", tmp_path / "o.ply")
    assert result.returncode == 1 and "Traceback" in result.stderr


@pytest.mark.parametrize(
    "args",
    [
        [],
        ["frobnicate"],
        ["ingest"],
        ["ingest", "x.ply"],  # --out is required
        ["ingest", "x.ply", "--out", "y.ply", "--units", "yards"],
        ["run"],
        ["bench", "everything"],
    ],
)
def test_usage_errors_exit_2_with_usage(args):
    result = verdant(*args)
    assert result.returncode == 2
    assert "usage: verdant" in result.stderr


def test_run_a_scene_file(tmp_path):
    coloured_ply(tmp_path / "scan.ply")
    (tmp_path / "s.toml").write_text('[ingest]\ninputs = ["scan.ply"]\n')
    result = verdant("run", tmp_path / "s.toml", "--out", tmp_path / "out",
                     "--json", tmp_path / "report.json")
    assert result.returncode == 0, result.stderr
    assert "[1/1] ingest" in result.stdout
    assert (tmp_path / "out" / "ingest" / "scan.ply").exists()
    assert json.loads((tmp_path / "report.json").read_text())["stages"]["ingest"]["points"] == 4


def test_a_bad_scene_file_is_rejected_before_any_work(tmp_path):
    coloured_ply(tmp_path / "scan.ply")
    (tmp_path / "s.toml").write_text('[ingest]\ninputs = ["scan.ply"]\nunits = "furlong"\n')
    result = verdant("run", tmp_path / "s.toml", "--out", tmp_path / "out")
    assert result.returncode == 1
    assert "[ingest] units: 'furlong' is not one of" in result.stderr
    assert not (tmp_path / "out").exists()


def test_version():
    result = verdant("--version")
    assert result.returncode == 0 and result.stdout.startswith("verdant 0.")


def test_render_refuses_a_bad_scene_before_starting_blender(tmp_path):
    (tmp_path / "s.toml").write_text('[render]\nsamples = 0\n')
    result = verdant("render", tmp_path / "s.toml", "--out", tmp_path / "out")
    assert result.returncode == 1 and "[render] samples: 0 is below the minimum 1" in result.stderr
    assert not (tmp_path / "out").exists()


def test_render_says_when_blender_is_missing(tmp_path, monkeypatch):
    coloured_ply(tmp_path / "scan.ply")
    (tmp_path / "s.toml").write_text('[ingest]\ninputs = ["scan.ply"]\n')
    monkeypatch.setenv("VERDANT_BLENDER", str(tmp_path / "no-blender"))
    result = verdant("render", tmp_path / "s.toml")
    assert result.returncode == 1 and "is not an executable file" in result.stderr


def test_demo_site_is_deterministic(tmp_path):
    for name in ("a", "b"):
        result = verdant("demo-site", "--out", tmp_path / name, "--seed", "5", "--density", "3",
                         "--kinect-frames", "2", "--json", tmp_path / f"{name}.json")
        assert result.returncode == 0, result.stderr
    first = (tmp_path / "a" / "drone_lidar.ply").read_bytes()
    assert first == (tmp_path / "b" / "drone_lidar.ply").read_bytes()
    # The Kinect walk too, frame by frame, whichever core cast it.
    walk = sorted(p.relative_to(tmp_path / "a") for p in (tmp_path / "a" / "kinect_walk").rglob("*")
                  if p.is_file())
    assert len(walk) == 2 * 2 + 5  # depth and colour per frame, three indexes, calibration, placement
    for name in walk:
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name
    assert b"obj_info verdant_origin 243700 3486000 4" in first
    summary = json.loads((tmp_path / "a.json").read_text())
    assert summary["points"] > 5000 and summary["crs"] == "EPSG:32651"
    other = verdant("demo-site", "--out", tmp_path / "c", "--seed", "6", "--density", "3",
                    "--kinect-frames", "0")
    assert other.returncode == 0
    assert (tmp_path / "c" / "drone_lidar.ply").read_bytes() != first
    assert not (tmp_path / "c" / "kinect_walk").exists()
    bad = verdant("demo-site", "--out", tmp_path / "d", "--density", "-1")
    assert bad.returncode == 1 and "outside (0, 2000]" in bad.stderr
