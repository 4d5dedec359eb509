# SPDX-License-Identifier: GPL-3.0-or-later
"""The headless path of bin/verdant render: pipeline, scene, Cycles render, saved .blend."""

from __future__ import annotations

import json

import bpy
import numpy as np
import pytest

from samples import bad_files
from verdant import headless, scan_objects
from verdant.core import demo_site


def test_demo_site_renders_and_saves(tmp_path):
    demo_site.generate(tmp_path / "site", seed=3, density_per_m2=4.0)
    scene_file = tmp_path / "demo.toml"
    scene_file.write_text(
        '[scene]\nname = "tiny"\n[ingest]\ninputs = ["site/drone_lidar.ply"]\nunits = "m"\n'
        "[render]\nsamples = 2\nresolution_x = 96\nresolution_y = 54\n"
    )
    report = headless.render_scene(scene_file, tmp_path / "out")
    png = tmp_path / "out" / "render" / "birdseye.png"
    assert report["render"]["images"]["birdseye"] == str(png)
    assert report["render"]["denoise"] is False  # this Blender has no OpenImageDenoise
    assert json.loads((tmp_path / "out" / "report.json").read_text())["render"]["samples"] == 2
    assert not list((tmp_path / "out" / "render").glob(".*"))  # no partial file left

    image = bpy.data.images.load(str(png))
    pixels = np.array(image.pixels[:], dtype=np.float32).reshape(54, 96, 4)[:, :, :3]
    sky = pixels[0, 0]
    # The site covers a good part of the frame, and lawn is greener than the sky is.
    differs = np.abs(pixels - sky).sum(axis=2) > 0.05
    assert differs.mean() > 0.15
    greener = pixels[differs][:, 1] > pixels[differs][:, 2]
    assert greener.mean() > 0.5

    blend = tmp_path / "out" / "tiny.blend"
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    scans = scan_objects.scan_objects(bpy.context.scene)
    assert [obj.name for obj in scans] == ["drone_lidar"]
    assert len(scans[0].data.vertices) == report["stages"]["ingest"]["points"]
    assert list(bpy.context.scene[scan_objects.SITE_ORIGIN_KEY]) == list(demo_site.SITE_ORIGIN)
    assert bpy.context.scene.camera is not None


def test_a_scene_with_a_bad_input_fails_cleanly(tmp_path):
    bad = bad_files(tmp_path)["truncated"]
    scene_file = tmp_path / "bad.toml"
    scene_file.write_text(f'[ingest]\ninputs = ["{bad.name}"]\n')
    with pytest.raises(ValueError, match="truncated"):
        headless.render_scene(scene_file, tmp_path / "out")
    assert not (tmp_path / "out" / "render").exists()


def test_a_relative_output_folder_is_taken_from_the_working_folder(tmp_path, monkeypatch):
    # `make demo` passes `--out out/demo`; Blender itself reads relative paths against the open
    # .blend file, and refuses them when saving.
    demo_site.generate(tmp_path / "site", seed=3, density_per_m2=2.0)
    (tmp_path / "s.toml").write_text(
        '[scene]\nname = "rel"\n[ingest]\ninputs = ["site/drone_lidar.ply"]\nunits = "m"\n'
        "[render]\nsamples = 1\nresolution_x = 32\nresolution_y = 18\n")
    monkeypatch.chdir(tmp_path)
    report = headless.render_scene("s.toml", "out")
    assert (tmp_path / "out" / "render" / "birdseye.png").is_file()
    assert (tmp_path / "out" / "rel.blend").is_file()
    assert report["render"]["blend"] == str(tmp_path / "out" / "rel.blend")
