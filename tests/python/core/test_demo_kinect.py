# SPDX-License-Identifier: GPL-3.0-or-later
"""verdant.core.demo_kinect and the [register] stage: the simulated Azure Kinect walk read back
through the device's calibration lands on the park it was cast from, and the pipeline registers
it, tries the fusion with the drone survey and scores both against the true poses."""

from __future__ import annotations

import json

import numpy as np
import pytest

from verdant.core import demo_kinect, demo_site, pipeline, rgbd
from verdant.core.errors import SceneError
from verdant.core.native import _native
from verdant.core.scene import load_scene


@pytest.fixture(scope="module")
def survey(tmp_path_factory):
    out = tmp_path_factory.mktemp("kinect")
    # The demo's frame spacing (40 frames over the walk) over its first fifth.
    demo_site.generate(out, seed=5, density_per_m2=20.0, kinect_frames=8, kinect_span=0.2)
    return out


def test_frames_land_on_the_true_surface(survey):
    # Read through the device's calibration.json (normalised parameters, the colour camera's
    # Rt), each frame at its true pose lies on the ground the park was cast from (known answer).
    seq = rgbd.find_sequence(survey / "kinect_walk")
    assert seq.kind == "tum" and len(seq.frames) == 8
    calibration, source = rgbd.calibration_for(seq)
    assert source.endswith("calibration.json")
    site = demo_site.DemoSite()
    origin = np.asarray(demo_site.SITE_ORIGIN)
    for frame in seq.frames[::5]:
        cloud, report = _native.rgbd_to_cloud(str(frame.depth), str(frame.color), calibration,
                                              _native.RgbdOptions())
        assert report["valid"] > 0.5 * report["pixels"]
        # Depth and colour cameras differ: some depth pixels have no colour.
        assert report["uncoloured"] > 0 and cloud.has_colors
        T = frame.T_world_frame.copy()
        T[:3, 3] -= origin
        points = np.asarray(cloud.points, dtype=float) @ T[:3, :3].T + T[:3, 3]
        residual = points[:, 2] - site.ground_z(points[:, 0], points[:, 1])
        ground = np.abs(residual) < 0.05
        assert ground.mean() > 0.6
        # Zero-mean noise within the sensor's few millimetres at these ranges.
        assert abs(residual[ground].mean()) < 0.002
        assert residual[ground].std() < 0.01
        # The garden's solids stand above the ground: the planters, kerbs and bollards.
        assert (residual > 0.1).sum() > 1000


def test_the_camera_model_is_the_device_mode():
    fx, fy, cx, cy = demo_kinect.intrinsics(demo_kinect.DEPTH_SIZE, demo_kinect.DEPTH_FOV_DEG)
    assert np.degrees(2 * np.arctan(320 / fx)) == pytest.approx(75.0)
    assert np.degrees(2 * np.arctan(288 / fy)) == pytest.approx(65.0)
    assert (cx, cy) == (319.5, 287.5)
    T = demo_kinect.color_from_depth()
    # The depth camera's axis, seen from the colour camera, points 6 degrees further down.
    axis = T[:3, :3] @ np.array([0.0, 0.0, 1.0])
    assert np.degrees(np.arctan2(axis[1], axis[2])) == pytest.approx(6.0)
    assert demo_kinect.noise_sigma_m(np.array([3.86]))[0] < 0.017
    for pose in demo_kinect.walk_poses(demo_site.DemoSite(), 5):
        R = pose[:3, :3]
        assert np.allclose(R @ R.T, np.eye(3)) and np.linalg.det(R) == pytest.approx(1.0)
        assert R[2, 2] < -0.5  # looking down


def test_a_walk_of_one_frame_is_refused(tmp_path):
    with pytest.raises(ValueError, match="2 to 1000"):
        demo_site.generate(tmp_path, density_per_m2=1.0, kinect_frames=1)


def _scene(survey, tmp_path, placement):
    text = f"""
[scene]
name = "walk"
output_dir = "{tmp_path / 'out'}"
[ingest]
inputs = ["{survey / 'drone_lidar.ply'}"]
units = "m"
[register]
sequence = "{survey / 'kinect_walk'}"
placement = "{placement}"
voxel_size_m = 0.08
[mesh]
method = "terrain"
resolution_m = 0.25
reference = "{survey / 'terrain_truth.ply'}"
"""
    path = tmp_path / "walk.toml"
    path.write_text(text)
    return load_scene(path)


def test_the_register_stage_scores_the_walk(survey, tmp_path):
    report = pipeline.run(_scene(survey, tmp_path, survey / "kinect_walk" / "placement.json"))
    r = report["stages"]["register"]
    assert r["frames"] == 8 and r["points"] > 1000
    g = r["ground_truth"]
    # The walk alone registers to centimetres, and the fusion takes it from a placement 0.3 m
    # and 4 degrees off to within centimetres of the truth.
    assert g["walk_ate_rmse_m"] < 0.1
    assert g["placement_error_m"] == pytest.approx(0.3, abs=0.15)
    assert r["fused"] and r["fusion"]["converged"]
    assert g["position_error_mean_m"] < 0.1 and g["rotation_error_mean_deg"] < 1.0
    written = tmp_path / "out" / "register" / "kinect_walk.ply"
    assert written.exists() and r["output"] == str(written)
    assert not (tmp_path / "out" / "register" / "kinect_walk.placed.ply").exists()
    md = (tmp_path / "out" / "report.md").read_text()
    assert "## Registration" in md and "against the true poses" in md
    # The terrain against the park's true ground: centimetres at 20 points per square metre.
    e = report["stages"]["mesh"]["reference"]
    assert e["covered"] > 0.95 * e["points"] and e["mean_abs_error_m"] < 0.05
    assert "Against the true ground" in md


def test_a_bad_placement_is_refused_clearly(survey, tmp_path):
    bad = tmp_path / "placement.json"
    bad.write_text(json.dumps({"T_world_frame": [[1, 0, 0]]}))
    with pytest.raises(SceneError, match="T_world_frame"):
        pipeline.run(_scene(survey, tmp_path, bad))
    assert not (tmp_path / "out" / "register" / "kinect_walk.ply").exists()


def test_loop_closures_do_not_pull_the_walk_off_its_chain(tmp_path):
    # 16 frames over two fifths of the walk: the lawn lets a loop slide along it by a voxel or
    # more at high fitness; such loops are rejected as disagreeing, so the pose graph ends at
    # least as close to the truth as the consecutive pairs alone. With 2 voxels allowed to every
    # loop, as before, three loops 14-17 cm off were kept at 12 cm voxels (graph 8.3 cm against
    # the chain's 0.5) and one 9 cm off at 9 cm (1.3 against 0.8).
    demo_site.generate(tmp_path, seed=5, density_per_m2=20.0, kinect_frames=16, kinect_span=0.4)
    from verdant.core import registration

    clouds, names, truth = registration.load_sequence([tmp_path / "kinect_walk"])
    for voxel in (0.08, 0.09, 0.12):
        said: list[str] = []
        walk = registration.register_sequence(clouds, names, {"voxel_size_m": voxel},
                                              log=said.append)
        assert walk["loops"]["kept"] > 0
        ate = registration.absolute_trajectory_error
        graph = ate(walk["poses"], truth)["ate_rmse_m"]
        chain = ate(walk["sequential_poses"], truth)["ate_rmse_m"]
        assert graph <= chain + 0.001, (voxel, graph, chain)
        for pair in walk["pairs"]:
            if pair["kind"] == "loop closure" and pair.get("kept"):
                assert pair["fitness"] >= 0.7
                true = np.linalg.inv(truth[pair["target"]]) @ truth[pair["source"]]
                error = np.linalg.inv(true) @ np.array(pair["T_target_source"])
                assert np.linalg.norm(error[:3, 3]) < 0.02, (voxel, pair["source"], pair["target"])
            elif pair["kind"] == "loop closure" and pair["converged"]:
                why = pair["rejected_because"]  # how far it moved the poses, and what was allowed
                assert "below" in why or ("moves them" in why and "frames" in why), why
                assert f"left out: {why}" in "\n".join(said)


def test_pairs_onto_the_targets_edge_do_not_hold_the_walk_back(tmp_path):
    # Frames 5 to 10 of the demo's 40-frame walk, the same bytes: the camera moves 15 cm a frame
    # along ground that constrains that motion little, and the source points beyond the target
    # frame's edge, paired with its edge, had held frame 8 onto 7 9.4 cm off at fitness 1.0.
    # Such pairs are left out of the point-to-plane solve (Turk & Levoy 1994).
    from verdant.core import registration

    demo_kinect.generate_walk(tmp_path / "walk", demo_site.DemoSite(), demo_site.SITE_ORIGIN,
                              40, 7, first=5, last=11)
    clouds, names, truth = registration.load_sequence([tmp_path / "walk"])
    assert len(clouds) == 6
    walk = registration.register_sequence(clouds, names, {"voxel_size_m": 0.08},
                                          {"loops_per_frame": 0})
    for pair in walk["pairs"]:
        if pair.get("kept"):
            true = np.linalg.inv(truth[pair["target"]]) @ truth[pair["source"]]
            error = np.linalg.inv(true) @ np.array(pair["T_target_source"])
            assert np.linalg.norm(error[:3, 3]) < 0.01, (pair["source"], error[:3, 3])
    with pytest.raises(ValueError, match="at least two frames"):
        demo_kinect.generate_walk(tmp_path / "bad", demo_site.DemoSite(), demo_site.SITE_ORIGIN,
                                  40, 7, first=5, last=6)


def test_a_pair_that_leaves_a_direction_free_keeps_the_guess_along_it(tmp_path):
    # The last five frames of the demo's 40-frame walk, the same bytes: frame 38 looks at ground
    # that leaves one translation free, and NDT from the constant-velocity guess (1 cm off) slid
    # 36 cm along it at fitness 0.96. ICP from the guess is tried too, and of the poses that
    # overlap as well the one nearest the guess is kept.
    from verdant.core import registration

    demo_kinect.generate_walk(tmp_path / "walk", demo_site.DemoSite(), demo_site.SITE_ORIGIN,
                              40, 7, first=35)
    clouds, names, truth = registration.load_sequence([tmp_path / "walk"])
    assert len(clouds) == 5
    walk = registration.register_sequence(clouds, names, {"voxel_size_m": 0.08},
                                          {"loops_per_frame": 0})
    again = [p for p in walk["pairs"] if p["kind"] == "sequential, degenerate: ICP from the guess"]
    assert again and all(p["degenerate"] and p["weak_directions"] for p in again)
    for pair in walk["pairs"]:
        if pair.get("kept"):
            true = np.linalg.inv(truth[pair["target"]]) @ truth[pair["source"]]
            error = np.linalg.inv(true) @ np.array(pair["T_target_source"])
            assert np.linalg.norm(error[:3, 3]) < 0.05, (pair["kind"], pair["source"])
    assert registration.absolute_trajectory_error(walk["poses"], truth)["ate_rmse_m"] < 0.03
    with pytest.raises(ValueError, match="from frame 39 of 40"):
        demo_kinect.generate_walk(tmp_path / "bad", demo_site.DemoSite(), demo_site.SITE_ORIGIN,
                                  40, 7, first=39)
