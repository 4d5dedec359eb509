# SPDX-License-Identifier: GPL-3.0-or-later
"""verdant.core.registration and `bin/verdant register`: options, known answers, sequences,
the trajectory error, and every way a registration can fail honestly."""

from __future__ import annotations

import json
import math
import subprocess
from pathlib import Path

import numpy as np
import pytest

from benchmarks.registration import bunny_truth  # bun.conf's poses, shared with the benchmark
from datasets import shared_file
from verdant.core import registration
from verdant.core.errors import UsageError
from verdant.core.native import _native

ROOT = Path(__file__).resolve().parents[3]
VERDANT = ROOT / "bin" / "verdant"


def verdant(*args) -> subprocess.CompletedProcess:
    return subprocess.run([str(VERDANT), *map(str, args)], capture_output=True, text=True, encoding="utf-8",
                          timeout=600)


def rotation(axis, degrees: float) -> np.ndarray:
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    a = math.radians(degrees)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(a) * K + (1 - math.cos(a)) * K @ K


def rigid(axis, degrees: float, shift) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = rotation(axis, degrees)
    T[:3, 3] = shift
    return T


def angle_deg(T: np.ndarray) -> float:
    return math.degrees(math.acos(max(-1.0, min(1.0, (np.trace(T[:3, :3]) - 1) / 2))))


def terrain(x0=0.0, x1=6.0, y0=0.0, y1=4.0, step=0.04, seed=1) -> np.ndarray:
    """A hilly site: a gentle trend and mounds of random place, height and width over the whole
    9 x 6 m area, so that no window of it looks like another or like itself turned round."""
    rng = np.random.default_rng(seed)
    xs, ys = np.meshgrid(np.arange(x0, x1, step), np.arange(y0, y1, step))
    x, y = xs.ravel(), ys.ravel()
    z = 0.08 * x + 0.03 * y + 0.01 * x * y
    mounds = np.random.default_rng(7).uniform((0, 0, 0.1, 0.15), (9, 6, 0.7, 0.6), (40, 4))
    for cx, cy, h, w in mounds:
        z += h * np.exp(-((x - cx) ** 2 + (y - cy) ** 2) / (2 * w * w))
    return np.column_stack([x, y, z]) + rng.normal(0, 0.002, (len(x), 3))


def cloud(points: np.ndarray, T: np.ndarray | None = None, origin=(0.0, 0.0, 0.0)):
    if T is not None:
        points = points @ T[:3, :3].T + T[:3, 3]
    return _native.PointCloud(np.asarray(points, dtype=np.float64) - np.asarray(origin),
                              origin=origin)


def pose_error(T_est, T_gt) -> tuple[float, float]:
    dT = np.linalg.inv(np.asarray(T_gt)) @ np.asarray(T_est)
    return angle_deg(dT), float(np.linalg.norm(dT[:3, 3]))


# --- options ---------------------------------------------------------------------------------

def test_defaults_are_the_papers_pipeline():
    options = registration.default_options()
    assert options["method"] == "ndt-trimmed-icp"
    assert options["overlap"] == pytest.approx(0.95)
    assert set(registration.METHODS) >= {"ndt-trimmed-icp", "ndt-icp", "icp", "sacia-fpfh-icp",
                                         "sacia-shot-icp", "sacia-3dsc-icp", "ndt"}


@pytest.mark.parametrize("key, value, words", [
    ("method", "magic", "not one of"),
    ("overlap", 0.0, "overlap must be above 0"),
    ("overlap", 1.5, "at most 1"),
    ("voxel_size_m", -1.0, "voxel_size_m must be at least 0"),
    ("voxel_size_m", float("nan"), "must be a number"),
    ("max_iterations", 0, "integer of at least 1"),
    ("icp_metric", "point-to-line", "not one of"),
    ("fine_max_points", -5, "fine_max_points must be an integer of at least 0"),
    ("fine_max_points", 2.5, "fine_max_points must be an integer"),
    ("coarse_tolerance_voxels", -0.1, "coarse_tolerance_voxels must be at least 0"),
    ("colour", 1, "unknown registration option"),
])
def test_bad_options_name_the_key(key, value, words):
    with pytest.raises(UsageError, match=words):
        registration.check_options({key: value})


def test_a_guess_that_is_not_rigid_is_refused():
    source = cloud(terrain())
    sheared = np.eye(4)
    sheared[0, 1] = 0.3
    with pytest.raises((UsageError, ValueError), match="rigid|rotation"):
        registration.register(source, source, {"initial": sheared.tolist()})
    with pytest.raises(UsageError, match="16 finite numbers"):
        registration.check_options({"initial": [1, 2, 3]})


# --- pairs -------------------------------------------------------------------------------------

def test_known_pose_is_recovered_and_its_inverse_is_the_inverse():
    points = terrain()
    T = rigid((0.2, 0.3, 1.0), 12.0, (0.25, -0.15, 0.05))
    target, source = cloud(points), cloud(points, np.linalg.inv(T))
    forward = registration.register(source, target, {"voxel_size_m": 0.08})
    assert forward["converged"], forward["stop_reason"]
    rot, shift = pose_error(forward["T_target_source"], T)
    assert rot < 0.05 and shift < 0.005, (rot, shift)
    backward = registration.register(target, source, {"voxel_size_m": 0.08})
    assert backward["converged"]
    product = np.asarray(forward["T_target_source"]) @ np.asarray(backward["T_target_source"])
    assert angle_deg(product) < 0.05 and np.linalg.norm(product[:3, 3]) < 0.005
    for key in ("fitness", "inlier_rmse_m", "rmse_xyz_m", "stop_reason", "degenerate",
                "timings_ms", "iterations"):
        assert key in forward, key
    # The trimmed share the fine stage kept (k of Eq. 2); NDT alone has no fine stage.
    assert forward["overlap"] == pytest.approx(0.95)
    assert registration.register(source, target, {"voxel_size_m": 0.08,
                                                  "method": "ndt"})["overlap"] is None


def test_a_prepared_target_serves_several_registrations_with_the_same_answer():
    points = terrain()
    T = rigid((0.2, 0.3, 1.0), 12.0, (0.25, -0.15, 0.05))
    target, source = cloud(points), cloud(points, np.linalg.inv(T))
    options = {"voxel_size_m": 0.08}
    direct = registration.register(source, target, options)
    prepared = registration.prepare_target(target, options)
    assert prepared.voxel_size_m == pytest.approx(0.08)
    assert prepared.fine_voxel_size_m == pytest.approx(0.04) and 0 < len(prepared) <= len(target)
    for _ in range(2):
        again = registration.register(source, prepared, options)
        assert again["T_target_source"] == direct["T_target_source"]
        assert again["fitness"] == direct["fitness"]
    with pytest.raises(ValueError, match="prepared for a voxel of 0.08"):
        registration.register(source, prepared, {"voxel_size_m": 0.1})


def test_survey_coordinates_keep_their_precision():
    points = terrain()
    origin = (500000.0, 3500000.0, 12.0)
    # T_target_source is absolute: a 5 degree turn about a point of the site, written about
    # the absolute frame's origin, carries a translation of some 300 km.
    centre = np.array(origin) + (3.0, 2.0, 0.0)
    T = rigid((0, 0, 1), 5.0, (0.1, 0.2, 0.0))
    T[:3, 3] += centre - T[:3, :3] @ centre
    shifted = points + origin
    target = cloud(shifted, origin=origin)
    source = cloud(shifted, np.linalg.inv(T), origin=origin)
    report = registration.register(source, target, {"voxel_size_m": 0.08})
    assert report["converged"]
    rot, shift = pose_error(report["T_target_source"], T)
    assert rot < 0.05 and shift < 0.005, (rot, shift)


def test_clouds_that_do_not_overlap_are_not_success():
    a = cloud(terrain(0, 3, 0, 3))
    b = cloud(terrain(0, 3, 0, 3) + (40.0, 0.0, 0.0))
    report = registration.register(a, b, {"voxel_size_m": 0.08})
    assert not report["converged"]
    assert report["no_overlap"] or report["fitness"] < 0.3


def test_flat_ground_is_flagged_degenerate():
    xs, ys = np.meshgrid(np.arange(0, 5, 0.05), np.arange(0, 5, 0.05))
    flat = np.column_stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)])
    report = registration.register(cloud(flat), cloud(flat + (0.01, 0, 0)), {"voxel_size_m": 0.1})
    assert report["degenerate"]
    assert report["weak_directions"]


def test_empty_cloud_gets_a_clear_error():
    with pytest.raises(Exception, match="empty|no points|points"):
        registration.register(_native.PointCloud(np.zeros((0, 3))), cloud(terrain()))


# --- files and the command line ----------------------------------------------------------------

def write(path: Path, points: np.ndarray) -> Path:
    _native.write_ply(cloud(points), str(path), _native.PlyWriteOptions())
    return path


def test_cli_register_writes_aligned_and_merged(tmp_path):
    points = terrain()
    T = rigid((0.1, -0.2, 1.0), 8.0, (0.2, 0.1, 0.0))
    source = write(tmp_path / "source.ply", points @ np.linalg.inv(T)[:3, :3].T
                   + np.linalg.inv(T)[:3, 3])
    target = write(tmp_path / "target.ply", points)
    result = verdant("register", source, target, "--voxel-size", "0.08",
                     "--out", tmp_path / "aligned.ply", "--merged", tmp_path / "merged.ply",
                     "--json", tmp_path / "r.json")
    assert result.returncode == 0, result.stderr
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["converged"] and "converged (ndt-trimmed-icp)" in result.stdout
    rot, shift = pose_error(report["T_target_source"], T)
    assert rot < 0.05 and shift < 0.005
    aligned, _ = _native.read_cloud(str(tmp_path / "aligned.ply"))
    moved = np.asarray(aligned.points, dtype=float) + np.asarray(aligned.origin)
    assert np.abs(moved - points).max() < 0.01
    merged, _ = _native.read_cloud(str(tmp_path / "merged.ply"))
    assert len(merged) == 2 * len(points)


def test_a_fixed_overlap_above_the_clouds_share_is_warned_of(tmp_path):
    # The source's x runs over [1.6, 5.6] and the target's over [0, 4]: 60 % of it overlaps.
    points = terrain(0, 5.6, 0, 4)
    T = rigid((0.1, -0.2, 1.0), 3.0, (0.05, 0.02, 0.0))
    inverse = np.linalg.inv(T)
    source = write(tmp_path / "source.ply", points[points[:, 0] >= 1.6] @ inverse[:3, :3].T
                   + inverse[:3, 3])
    target = write(tmp_path / "target.ply", points[points[:, 0] < 4.0])
    fixed = registration.register_files(source, target, {"voxel_size_m": 0.08})
    assert fixed["overlap"] == pytest.approx(0.95) and fixed["fitness"] < 0.7
    [warning] = [w for w in fixed["warnings"] if "--auto-overlap" in w]
    assert "kept the nearest 95%" in warning and f"set to {fixed['fitness']:.2f}" in warning
    estimated = registration.register_files(source, target, {"voxel_size_m": 0.08,
                                                             "auto_overlap": True})
    assert estimated["overlap"] < 0.7
    assert not [w for w in estimated["warnings"] if "--auto-overlap" in w]
    rot, shift = pose_error(estimated["T_target_source"], T)
    assert rot < 0.1 and shift < 0.005, (rot, shift)


def test_cli_not_converged_writes_the_report_and_no_outputs(tmp_path):
    a = write(tmp_path / "a.ply", terrain(0, 3, 0, 3))
    b = write(tmp_path / "b.ply", terrain(0, 3, 0, 3) + (40.0, 0.0, 0.0))
    result = verdant("register", a, b, "--voxel-size", "0.08", "--out", tmp_path / "out.ply",
                     "--json", tmp_path / "r.json")
    assert result.returncode == 1
    assert result.stderr.startswith("verdant: error: registration did not converge")
    assert "Traceback" not in result.stderr
    assert not (tmp_path / "out.ply").exists()
    assert json.loads((tmp_path / "r.json").read_text())["converged"] is False


@pytest.mark.parametrize("args, words", [
    (["one.ply"], "register takes SOURCE and TARGET"),
    (["a.ply", "b.ply", "--overlap", "2"], "overlap must be"),
    (["a.ply", "b.ply", "--initial", "1,2,3"], "16"),
    (["a.ply", "b.ply", "--ndt-resolutions", "1,-2"], "positive"),
    (["a.ply", "b.ply", "--method", "magic"], "invalid choice"),
])
def test_cli_bad_arguments_are_usage_errors(tmp_path, args, words):
    for name in ("one.ply", "a.ply", "b.ply"):
        write(tmp_path / name, terrain(0, 2, 0, 2, step=0.1))
    result = verdant("register", *[tmp_path / a if a.endswith(".ply") else a for a in args])
    assert result.returncode == 2, result.stderr
    assert "usage: verdant register" in result.stderr and words in result.stderr


def test_cli_sequence_of_overlapping_windows(tmp_path):
    points = terrain(0, 9, 0, 4)
    truth = [np.eye(4), rigid((0, 0, 1), 6.0, (0.3, 0.1, 0.02)),
             rigid((0.1, 0, 1), -5.0, (-0.2, 0.3, 0.0))]
    files = []
    # Neighbours share 60 % of their area, so the fixed overlap ratio is wrong for every pair.
    for k, (x0, T) in enumerate(zip((0.0, 1.6, 3.2), truth)):
        window = points[(points[:, 0] >= x0) & (points[:, 0] < x0 + 4.0)]
        # The file holds the window in its own frame: world = T * file.
        inverse = np.linalg.inv(T)
        files.append(write(tmp_path / f"w{k}.ply", window @ inverse[:3, :3].T + inverse[:3, 3]))
    result = verdant("register", "--sequence", *files, "--voxel-size", "0.08",
                     "--out", tmp_path / "merged.ply", "--json", tmp_path / "r.json")
    assert result.returncode == 0, result.stderr
    report = json.loads((tmp_path / "r.json").read_text())
    assert len(report["poses"]) == 3 and report["pose_graph"]["converged"]
    for estimated, expected in zip(report["poses"], truth):
        rot, shift = pose_error(estimated, expected)
        assert rot < 0.1 and shift < 0.01, (rot, shift)
    assert (tmp_path / "merged.ply").is_file()
    # Windows 0 and 2 lie near each other but share a fifth of their area: not worth a loop.
    assert report["loops"] == {"nearby_pairs": 1, "measured_pairs": 1, "overlapping_pairs": 0,
                               "registered": 0, "kept": 0}
    result = verdant("register", "--sequence", *files, "--voxel-size", "0.08", "--loops-per-frame",
                     "0", "--out", tmp_path / "odometry.ply", "--json", tmp_path / "o.json")
    assert result.returncode == 0, result.stderr
    odometry = json.loads((tmp_path / "o.json").read_text())
    assert odometry["pairs"] and all(p["kind"].startswith("sequential") for p in odometry["pairs"])
    for estimated, expected in zip(odometry["poses"], truth):
        rot, shift = pose_error(estimated, expected)
        assert rot < 0.1 and shift < 0.01, (rot, shift)
    result = verdant("register", "--sequence", *files, "--loops-per-frame", "-1",
                     "--out", tmp_path / "bad.ply")
    assert result.returncode == 2 and "loops_per_frame must be an integer of at least 0" in result.stderr
    assert not (tmp_path / "bad.ply").exists()


def windows(step: float, count: int) -> tuple[list, list[np.ndarray]]:
    """Strips 4 m long of one terrain, `step` apart, each in a frame of its own (world = T file)."""
    points = terrain(0, step * (count - 1) + 4.0, 0, 4)
    clouds, truth = [], []
    for k in range(count):
        T = rigid((0.1 * k, 0, 1), 2.0 * k, (0.1 * k, 0.05 * k, 0.0))
        window = points[(points[:, 0] >= step * k) & (points[:, 0] < step * k + 4.0)]
        inverse = np.linalg.inv(T)
        clouds.append(cloud(window @ inverse[:3, :3].T + inverse[:3, 3]))
        truth.append(T)
    return clouds, truth


def test_a_dense_cloud_is_gridded_from_every_fourth_point_and_a_sparse_one_from_all():
    points = np.random.default_rng(3).uniform(0.0, 1.0, (40000, 3)) * [1.0, 1.0, 0.0]
    dense = cloud(points)
    grid = _native.VoxelGridOptions()

    def grid_of(c):
        return np.asarray(_native.voxel_grid(c, grid)[0].points)

    # 5 cm cells: 400 of them, 25 points each from every fourth point.
    grid.voxel_size_m = 0.05
    thinned = np.asarray(registration._fine_grid(dense, grid, 4, 2.0).points)
    np.testing.assert_array_equal(thinned, grid_of(cloud(points[::4])))
    assert not np.array_equal(thinned, grid_of(dense))
    # Every point where thinning is off...
    np.testing.assert_array_equal(registration._fine_grid(dense, grid, 1, 2.0).points,
                                  grid_of(dense))
    # ...and where every fourth point would leave fewer than two a cell (1 cm cells: 10,000
    # points in about 6,300 of them).
    grid.voxel_size_m = 0.01
    np.testing.assert_array_equal(registration._fine_grid(dense, grid, 4, 2.0).points,
                                  grid_of(dense))


def test_a_pair_carried_far_from_its_guess_is_registered_again_from_it(monkeypatch):
    # The coarse stage may carry a frame into another basin of a self-similar surface (the demo's
    # walk: frame 38 52 cm off at a poorer score): here frame 2's first registration is moved
    # half a metre at nine tenths of its score (close enough to the surface to be accepted), and
    # ICP alone from the constant-velocity guess finds it: first a look on a quarter of the
    # points, then every point from where the look landed.
    clouds, truth = windows(0.2, 4)  # neighbours overlap by 95 %
    names = [f"w{k}" for k in range(4)]
    real = registration.register
    calls = []
    moved = {2}  # the calls whose pose is moved
    by = [0.5]  # how far along x, in metres

    def astray(source, target, options, *args, **kwargs):
        report = real(source, target, options, *args, **kwargs)
        calls.append(options.get("method"))
        if len(calls) in moved:  # 2: frame 2's first attempt (the loops use register_batch)
            T = np.array(report["T_target_source"])
            T[0, 3] += by[0]
            report.update(T_target_source=T.tolist(),
                          alignment_score=0.9 * report["alignment_score"])
        return report

    def frame_2(seq):
        calls.clear()
        report = registration.register_sequence(clouds, names, {"voxel_size_m": 0.08},
                                                dict(seq, loops_per_frame=0))
        kept = np.linalg.inv(report["poses"][1]) @ np.array(report["poses"][2])
        return [p for p in report["pairs"] if p["source"] == 2], pose_error(kept, relative)[1]

    monkeypatch.setattr(registration, "register", astray)
    relative = np.linalg.inv(truth[1]) @ truth[2]
    far, shift = frame_2({})
    assert [p["kind"] for p in far] == [
        "sequential", "sequential, far from the guess: a look from the guess",
        "sequential, far from the guess: ICP from the guess"]
    assert calls[2:4] == ["icp", "icp"]
    assert "ICP on 2500 points" in far[1]["stages"][-1]
    assert "ICP on 2500" not in far[2]["stages"][-1]
    assert shift < 0.01
    # A look that lands where the first attempt did (here moved alike) confirms it: nothing more
    # is registered, and the first pose stays.
    moved = {2, 3}
    far, shift = frame_2({})
    assert [p["kind"] for p in far] == [
        "sequential", "sequential, far from the guess: a look from the guess"]
    assert shift > 0.4
    # Without the retry the moved pose stays.
    moved = {2}
    far, shift = frame_2({"retry_beyond_voxels": 0.0})
    assert [p["kind"] for p in far] == ["sequential"] and shift > 0.4
    # A slip of 1.75 voxels (14 cm at 8 cm) is looked at too: beyond the default 1.5, not the 2
    # voxels once used.
    by[0] = 0.14
    far, shift = frame_2({})
    assert [p["kind"] for p in far][1:] == [
        "sequential, far from the guess: a look from the guess",
        "sequential, far from the guess: ICP from the guess"]
    assert shift < 0.01
    far, shift = frame_2({"retry_beyond_voxels": 2.0})
    assert [p["kind"] for p in far] == ["sequential"] and shift > 0.1


def test_sequence_warns_of_links_whose_data_leave_a_direction_free():
    # Strips of flat ground 0.2 m apart: nothing fixes a link's shift along the ground, and the
    # report says so for each link, naming the direction; hilly strips get no such warning.
    rng = np.random.default_rng(5)
    xs, ys = np.meshgrid(np.arange(0, 4.6, 0.04), np.arange(0, 3, 0.04))
    ground = np.column_stack([xs.ravel(), ys.ravel(), rng.normal(0, 0.002, xs.size)])
    strips = [cloud(ground[(ground[:, 0] >= 0.2 * k) & (ground[:, 0] < 0.2 * k + 4.0)])
              for k in range(4)]
    names = [f"s{k}" for k in range(4)]
    flat = registration.register_sequence(strips, names, {"voxel_size_m": 0.08})
    free = [w for w in flat["warnings"] if "is not fixed by them" in w]
    assert len(free) == 3, flat["warnings"]
    assert free[0].startswith("s1 onto s0: the data leave translation along (")
    hilly, _ = windows(0.2, 4)
    report = registration.register_sequence(hilly, names, {"voxel_size_m": 0.08})
    assert not [w for w in report["warnings"] if "is not fixed by them" in w], report["warnings"]


def test_a_pair_of_little_overlap_at_its_guess_estimates_it_from_the_start():
    # Strips 1.2 m apart share 70 % of their area, below estimate_overlap_below (0.9): from the
    # third frame on, whose guess carries the last step's motion, the overlap at the guess says
    # so and FICP runs first, where the second frame, from the identity, tries the fixed ratio
    # and then FICP.
    clouds, truth = windows(1.2, 4)
    args = (clouds, [f"w{k}" for k in range(4)], {"voxel_size_m": 0.08})
    report = registration.register_sequence(*args, {"loops_per_frame": 0, "accept_fitness": 0.5})
    kinds = [[p["kind"] for p in report["pairs"] if p["source"] == k] for k in range(1, 4)]
    assert kinds == [["sequential", "sequential, estimated overlap"],
                     ["sequential, estimated overlap"], ["sequential, estimated overlap"]]
    for estimated, expected in zip(report["poses"], truth):
        rot, shift = pose_error(estimated, expected)
        assert rot < 0.1 and shift < 0.01, (rot, shift)
    # Below the bar the fixed ratio is tried first, as for the second frame.
    fixed = registration.register_sequence(*args, {"loops_per_frame": 0, "accept_fitness": 0.5,
                                                   "estimate_overlap_below": 0.6})
    assert [[p["kind"] for p in fixed["pairs"] if p["source"] == k] for k in range(1, 4)] == [
        ["sequential"]] * 3


def test_sequence_registers_only_the_loops_that_overlap_enough():
    # Strips 0.8 m apart: neighbours share 80 % of their area, two apart 60 %, three apart 40 %.
    clouds, truth = windows(0.8, 4)
    names = [f"w{k}" for k in range(4)]
    options = {"voxel_size_m": 0.08}
    report = registration.register_sequence(clouds, names, options)
    assert report["loops"]["nearby_pairs"] == 3
    assert report["loops"]["registered"] == 0 and report["pose_graph"]["edges"] == 3  # none at 0.7
    # Every frame its own two-frame loop (by default one every second frame: the test below).
    lower = registration.register_sequence(clouds, names, options,
                                           {"loop_min_fitness": 0.5, "short_loops_every": 1})
    loops = [p for p in lower["pairs"] if p["kind"] == "loop closure"]
    assert sorted((p["target"], p["source"]) for p in loops) == [(0, 2), (1, 3)]
    assert lower["loops"]["overlapping_pairs"] == 2 and lower["loops"]["kept"] == 2
    for p in loops:
        # Measured before the registration, at the poses so far; the registration agrees.
        assert 0.5 <= p["predicted_overlap"] < 0.8 and p["kept"], p
        assert abs(p["fitness"] - p["predicted_overlap"]) < 0.05, p
        # Estimated (FICP): the two share 60 %, and lambda = 2 trims a little tighter.
        assert 0.45 <= p["overlap"] <= 0.65, p
    for estimated, expected in zip(lower["poses"], truth):
        rot, shift = pose_error(estimated, expected)
        assert rot < 0.1 and shift < 0.01, (rot, shift)
    with pytest.raises(UsageError, match="loop_min_fitness"):
        registration.register_sequence(clouds, names, options, {"loop_min_fitness": 1.5})


def loop_spans(report):
    """(target, source) of a sequence report's loop closures, sorted."""
    return sorted((p["target"], p["source"]) for p in report["pairs"]
                  if p["kind"] == "loop closure")


def test_one_short_loop_every_second_frame_spans_every_link():
    # Strips 0.8 m apart: each frame overlaps the one two back by 60 %. A loop onto that frame
    # spans two links, so one every second frame spans each link once: (0, 2) the links into 1
    # and 2, (2, 4) those into 3 and 4; the last link is the chain's alone.
    clouds, truth = windows(0.8, 6)
    args = (clouds, [f"w{k}" for k in range(6)], {"voxel_size_m": 0.08})
    halved = registration.register_sequence(*args, {"loop_min_fitness": 0.5})
    assert loop_spans(halved) == [(0, 2), (2, 4)] and halved["loops"]["kept"] == 2
    for estimated, expected in zip(halved["poses"], truth):
        rot, shift = pose_error(estimated, expected)
        assert rot < 0.1 and shift < 0.01, (rot, shift)
    every = registration.register_sequence(*args, {"loop_min_fitness": 0.5,
                                                   "short_loops_every": 1})
    assert loop_spans(every) == [(0, 2), (1, 3), (2, 4), (3, 5)]
    # A weak link (here every one: their fitness, 0.85-0.86, is below the bar raised to 0.9)
    # gets a loop of its own whatever the frame before registered.
    weak = registration.register_sequence(*args, {"loop_min_fitness": 0.5, "accept_fitness": 0.9})
    assert loop_spans(weak) == [(0, 2), (1, 3), (2, 4), (3, 5)]
    with pytest.raises(UsageError, match="short_loops_every"):
        registration.register_sequence(*args, {"short_loops_every": 0})


def test_a_loops_allowance_grows_with_the_square_root_of_its_span():
    # The chain's drift over a span of independent pair errors grows as a random walk's.
    assert registration.loop_translation_limit(0.03, 2) == pytest.approx(0.03)
    assert registration.loop_translation_limit(0.03, 8) == pytest.approx(0.06)
    assert registration.loop_translation_limit(0.03, 32) == pytest.approx(0.12)
    assert registration.loop_translation_limit(0.0, 8) == 0.0


@pytest.mark.parametrize("overlaps, most, expected", [
    # Frame 9. Everything back to 0 overlaps: one run, its newest (the shortest span).
    ({j: 0.9 for j in range(9)}, 3, [7]),
    # 7 and 6 go on from 8; 5 and 4 do not overlap; the camera comes back to 3 and 2, where 2
    # overlaps most; 0 is past another gap.
    ({7: 0.8, 6: 0.9, 3: 0.75, 2: 0.95, 0: 0.85}, 3, [0, 2, 7]),
    # The same, two at most: the newest runs.
    ({7: 0.8, 6: 0.9, 3: 0.75, 2: 0.95, 0: 0.85}, 2, [2, 7]),
    # 7 does not overlap: no run goes on from 8, and 6..4 is one come back to (5 overlaps most).
    ({6: 0.8, 5: 0.9, 4: 0.7}, 3, [5]),
    # Below the threshold is a gap; a tie in overlap goes to the newer frame.
    ({7: 0.69, 6: 0.8, 5: 0.8}, 3, [6]),
    ({}, 3, []),
    ({7: 0.9}, 0, []),
])
def test_loop_partners_take_one_frame_a_run_of_overlapping_frames(overlaps, most, expected):
    # frame - 1 (8) is the chain's own pair and never a partner, whatever its overlap.
    assert registration.loop_partners(9, {**overlaps, 8: 1.0}, 0.7, most) == expected


def test_loop_partners_pass_over_frames_not_measured():
    # 5 and 4 were near but not measured: no gap, so 7 to 2 are one run, its newest taken.
    overlaps = {7: 0.8, 6: 0.9, 3: 0.75, 2: 0.95, 0: 0.85}
    assert registration.loop_partners(9, overlaps, 0.7, 3, unknown={5, 4}) == [0, 7]
    assert registration.loop_partners(9, overlaps, 0.7, 3) == [0, 2, 7]


def test_a_frame_measures_the_overlap_of_its_nearest_frames_only():
    # Strips 0.2 m apart: every frame is near every other. Capped at two a frame, each measures
    # the two nearest (the frame two back among them) and finds the same loops.
    clouds, truth = windows(0.2, 8)
    args = (clouds, [f"w{k}" for k in range(8)], {"voxel_size_m": 0.08})
    every = registration.register_sequence(*args, {"overlaps_per_frame": 0})
    capped = registration.register_sequence(*args, {"overlaps_per_frame": 2})
    assert every["loops"]["measured_pairs"] == every["loops"]["nearby_pairs"] == 21
    assert capped["loops"]["nearby_pairs"] == 21 and capped["loops"]["measured_pairs"] == 11
    assert loop_spans(capped) == loop_spans(every) == [(0, 2), (2, 4), (4, 6)]
    with pytest.raises(UsageError, match="overlaps_per_frame must be an integer of at least 0"):
        registration.register_sequence(*args, {"overlaps_per_frame": -1})
    for estimated, expected in zip(capped["poses"], truth):
        rot, shift = pose_error(estimated, expected)
        assert rot < 0.1 and shift < 0.01, (rot, shift)


def test_a_link_of_little_overlap_that_no_loop_confirms_is_reported():
    # Strips 2 m apart: neighbours share half their area, two apart nothing, so no loop can
    # confirm a link; 0.8 m apart every link overlaps by 80 %.
    clouds, truth = windows(2.0, 3)
    report = registration.register_sequence(clouds, ["a", "b", "c"], {"voxel_size_m": 0.08})
    for estimated, expected in zip(report["poses"], truth):
        rot, shift = pose_error(estimated, expected)
        assert rot < 0.2 and shift < 0.02, (rot, shift)
    kept = [p for p in report["pairs"] if p["kind"].startswith("sequential") and p.get("kept")]
    assert len(kept) == 2 and all(p["fitness"] < 0.7 for p in kept)
    unconfirmed = [w for w in report["warnings"] if "no loop closure spans it" in w]
    assert len(unconfirmed) == 2, report["warnings"]
    assert unconfirmed[0].startswith("b rests on its registration onto a alone")
    assert unconfirmed[1].startswith("c rests on its registration onto b alone")
    # With the bar lowered to the overlap these strips have, the same links pass quietly.
    lowered = registration.register_sequence(clouds, ["a", "b", "c"], {"voxel_size_m": 0.08},
                                             {"accept_fitness": 0.3})
    assert not [w for w in lowered["warnings"] if "no loop closure spans it" in w]
    overlapping, _ = windows(0.8, 4)
    well = registration.register_sequence(overlapping, ["w0", "w1", "w2", "w3"],
                                          {"voxel_size_m": 0.08})
    assert not [w for w in well["warnings"] if "no loop closure spans it" in w], well["warnings"]


def test_loops_looked_for_while_the_chain_runs_give_what_waiting_for_it_gives(monkeypatch):
    # The worker that registers the chained frames' loops on the second core shares out work,
    # never changes it: the same poses to the bit and the same pairs in the same order as with
    # one core, where the loops wait for the whole chain.
    clouds, _ = windows(0.8, 6)
    names = [f"w{k}" for k in range(6)]
    args = (clouds, names, {"voxel_size_m": 0.08},
            {"loop_min_fitness": 0.5, "short_loops_every": 1})
    shared = registration.register_sequence(*args)
    monkeypatch.setattr(registration.os, "cpu_count", lambda: 1)
    waited = registration.register_sequence(*args)
    assert shared["loops"] == waited["loops"] and shared["loops"]["registered"] >= 4
    assert ([(p["source"], p["target"], p["kind"], p.get("kept")) for p in shared["pairs"]]
            == [(p["source"], p["target"], p["kind"], p.get("kept")) for p in waited["pairs"]])
    for a, b in zip(shared["poses"], waited["poses"]):
        assert np.array_equal(np.array(a), np.array(b))


def test_a_failure_in_the_loops_worker_reaches_the_caller(monkeypatch):
    clouds, _ = windows(0.8, 5)

    def broken(*_args):
        raise RuntimeError("overlap measure failed")

    monkeypatch.setattr(registration._native, "overlap_at", broken)
    with pytest.raises(RuntimeError, match="overlap measure failed"):
        registration.register_sequence(clouds, [f"w{k}" for k in range(5)], {"voxel_size_m": 0.08})


@pytest.mark.parametrize("cores", [1, 2])
def test_a_cloud_that_cannot_be_gridded_is_named_and_stops_the_sequence(monkeypatch, cores):
    # The grids are made as they are wanted (ahead of the chain by the loops' worker on two
    # cores): a bad cloud deep in the sequence is found out when its grid is made, and named.
    monkeypatch.setattr(registration.os, "cpu_count", lambda: cores)
    clouds, _ = windows(0.8, 6)
    clouds[4] = cloud(np.full((50, 3), np.nan))
    gridded = []
    real = registration._fine_grid

    def spy(source, *args):
        gridded.append(next(k for k, c in enumerate(clouds) if c is source))
        return real(source, *args)

    monkeypatch.setattr(registration, "_fine_grid", spy)
    with pytest.raises(ValueError, match="^w4: .*non-finite"):
        registration.register_sequence(clouds, [f"w{k}" for k in range(6)], {"voxel_size_m": 0.08})
    assert {0, 1, 2, 3, 4} <= set(gridded)


def test_a_sequence_within_a_small_target_budget_gives_the_same_poses(monkeypatch):
    # Targets dropped and made again, loops in runs of one target: only the memory changes.
    clouds, _ = windows(0.8, 4)
    names = [f"w{k}" for k in range(4)]
    args = (clouds, names, {"voxel_size_m": 0.08},
            {"loop_min_fitness": 0.5, "short_loops_every": 1})
    kept = registration.register_sequence(*args)
    monkeypatch.setattr(registration, "_TARGET_CACHE_POINTS", 1)
    dropped = registration.register_sequence(*args)
    assert dropped["loops"] == kept["loops"] and kept["loops"]["registered"] == 2
    for a, b in zip(kept["poses"], dropped["poses"]):
        assert np.array_equal(np.array(a), np.array(b))


def test_a_batch_of_registrations_gives_what_each_gives_alone():
    clouds, truth = windows(0.8, 3)
    options = registration.check_options({"voxel_size_m": 0.08, "auto_overlap": True})
    native = registration.native_options(options)
    targets = [_native.RegistrationTarget(c, native) for c in clouds[:2]]
    batch = _native.register_batch([clouds[1], clouds[2], clouds[2]],
                                   [targets[0], targets[1], targets[0]], [native] * 3)
    for result, (s, t) in zip(batch, [(1, 0), (2, 1), (2, 0)]):
        alone = _native.register_clouds(clouds[s], _native.RegistrationTarget(clouds[t], native),
                                        native)
        assert np.array_equal(result["T_target_source"], alone["T_target_source"])
        assert result["fitness"] == alone["fitness"] and result["iterations"] == alone["iterations"]
        if result["converged"]:
            rot, shift = pose_error(result["T_target_source"], np.linalg.inv(truth[t]) @ truth[s])
            assert rot < 0.1 and shift < 0.01, (s, t, rot, shift)
    # Overlap at the true pose: about the shared share of the strip (80 %, 60 %), none far away.
    for (s, t), share in [((1, 0), 0.8), ((2, 0), 0.6)]:
        at_truth = _native.overlap_at(clouds[s], targets[t], np.linalg.inv(truth[t]) @ truth[s],
                                      0.24)
        assert share - 0.02 < at_truth < share + 0.1, (s, t, at_truth)
    assert _native.overlap_at(clouds[1], targets[0], rigid((0, 0, 1), 0.0, (50, 0, 0)), 0.24) == 0.0
    with pytest.raises(ValueError, match="as many targets and options as sources"):
        _native.register_batch([clouds[1]], targets, [native])
    with pytest.raises(ValueError, match="positive"):
        _native.overlap_at(clouds[1], targets[0], np.eye(4), 0.0)


def test_sequence_needs_two_clouds_and_no_initial(tmp_path):
    one = write(tmp_path / "one.ply", terrain(0, 2, 0, 2, step=0.1))
    result = verdant("register", "--sequence", one, "--out", tmp_path / "m.ply")
    assert result.returncode == 2 and "at least two clouds" in result.stderr
    result = verdant("register", "--sequence", one, one, "--initial",
                     ",".join(["1", "0", "0", "0"] * 4))
    assert result.returncode == 2 and "--initial is for one pair" in result.stderr


# --- the trajectory error ----------------------------------------------------------------------

def test_ate_is_zero_for_a_rigidly_moved_trajectory_and_known_for_an_offset():
    truth = [rigid((0, 0, 1), 10.0 * k, (k, 0.5 * k, 0.0)) for k in range(5)]
    world = rigid((1, 1, 0), 30.0, (3, -2, 1))
    moved = [world @ T for T in truth]
    assert registration.absolute_trajectory_error(moved, truth)["ate_rmse_m"] < 1e-9
    noisy = [T.copy() for T in truth]
    for k, T in enumerate(noisy):
        T[2, 3] += 0.01 if k % 2 else -0.01  # zero mean, so alignment cannot absorb it
    ate = registration.absolute_trajectory_error(noisy, truth)["ate_rmse_m"]
    assert ate == pytest.approx(0.01 * math.sqrt(24 / 25), rel=0.05)
    with pytest.raises(UsageError):
        registration.absolute_trajectory_error(truth[:1], truth[:1])


# --- pose graph and cloud helpers through the bindings --------------------------------------

def test_pose_graph_spreads_a_loop_closure_over_the_chain():
    truth = [rigid((0, 0, 1), 20.0 * k, (math.cos(k) - 1.0, math.sin(k), 0.0)) for k in range(6)]
    information = np.eye(6) * 100.0
    pivot = np.zeros(3)
    edges = []
    drift = rigid((0, 0, 1), 1.0, (0.02, 0.0, 0.0))
    for k in range(1, 6):
        measured = np.linalg.inv(truth[k - 1]) @ truth[k] @ drift  # each step drifts a little
        edges.append(_native.PoseGraphEdge(k - 1, k, measured, information, pivot))
    edges.append(_native.PoseGraphEdge(0, 5, np.linalg.inv(truth[0]) @ truth[5],
                                       information * 10, pivot))
    chained = [np.eye(4)]
    for edge_index in range(5):
        chained.append(chained[-1] @ (np.linalg.inv(truth[edge_index]) @ truth[edge_index + 1] @ drift))
    graph = _native.optimize_pose_graph(chained, edges, _native.PoseGraphOptions())
    assert graph["converged"]
    before = pose_error(chained[5], truth[5])
    after = pose_error(np.asarray(graph["poses"][5]), truth[5])
    assert after[0] < 0.5 * before[0] and after[1] < 0.5 * before[1]
    with pytest.raises(Exception, match="no chain of edges"):
        _native.optimize_pose_graph(chained + [np.eye(4)], edges, _native.PoseGraphOptions())


def test_transform_and_merge_keep_the_origin():
    origin = (600000.0, 4000000.0, 50.0)
    a = cloud(terrain(0, 1, 0, 1, step=0.1) + origin, origin=origin)
    before = np.asarray(a.points, dtype=float) + np.asarray(a.origin)
    T = rigid((0, 0, 1), 90.0, (1.0, 2.0, 3.0))
    _native.transform_cloud(a, T)
    after = np.asarray(a.points, dtype=float) + np.asarray(a.origin)
    expected = before @ T[:3, :3].T + T[:3, 3]
    assert np.abs(after - expected).max() < 1e-3
    merged, dropped = _native.merge_clouds([a, a])
    assert len(merged) == 2 * len(a) and list(dropped) == []


# --- real data -------------------------------------------------------------------------------

def test_bunny_045_onto_000_from_the_identity():
    report = registration.register_files(shared_file("stanford-bunny-scans/bun045.ply"),
                                         shared_file("stanford-bunny-scans/bun000.ply"),
                                         {"voxel_size_m": 0.002})
    truth = np.linalg.inv(bunny_truth("bun000.ply")) @ bunny_truth("bun045.ply")
    assert report["converged"]
    rot, shift = pose_error(report["T_target_source"], truth)
    assert rot < 0.1 and shift < 3e-4, (rot, shift)


def test_a_consecutive_pose_off_the_surface_is_searched_again():
    # The bunny's 000, 045 and 090 scans at 2.5 mm voxels. 090 onto 045 from the constant-velocity
    # guess had converged 5 degrees off at fitness 0.70, enough overlap, with its inliers far from
    # the surface (closeness 0.40), and the closeness test sent it to the global search; since
    # pairs onto the target's edge are left out of the solve, that attempt no longer converges at
    # all, and the search finds the pose whose inliers lie on the surface either way.
    names = ["bun000.ply", "bun045.ply", "bun090.ply"]
    clouds = [registration.load(shared_file(f"stanford-bunny-scans/{n}"))[0] for n in names]
    report = registration.register_sequence(clouds, names, {"voxel_size_m": 0.0025})
    kept = [p for p in report["pairs"] if p.get("kept") and p["source"] == 2]
    assert len(kept) == 1 and kept[0]["kind"] == "sequential, global search", kept
    assert kept[0]["alignment_score"] / kept[0]["fitness"] > 0.8
    assert pose_error(report["poses"][2], bunny_truth("bun090.ply"))[0] < 0.2
    # 045 onto 000 converges on the surface (closeness 0.8-0.9): kept at once by default, but
    # searched again when more closeness is asked for, and the user hears when no retry reaches it.
    first = [p["kind"] for p in report["pairs"] if p["source"] == 1]
    assert first == ["sequential"], first
    strict = registration.register_sequence(clouds, names, {"voxel_size_m": 0.0025},
                                            {"accept_closeness": 0.95})
    retried = [p["kind"] for p in strict["pairs"] if p["source"] == 1]
    assert retried[0] == "sequential" and "sequential, global search" in retried, retried
    assert any(w.startswith("bun090.ply rests on its registration onto bun045.ply alone")
               and "inliers off the surface" in w for w in strict["warnings"]), strict["warnings"]
    with pytest.raises(UsageError, match="accept_closeness"):
        registration.register_sequence(clouds, names, {}, {"accept_closeness": 2.0})


def test_an_attempt_that_ran_out_of_iterations_closer_to_the_surface_goes_on():
    # The bunny's 000 to 180 scans at 1.5 mm voxels: 180 onto 090 (under half their surface in
    # common) with the overlap estimated is capped at 50 iterations 3.7 deg off, while the global
    # search converges 129 deg off with its inliers further from the surface; ICP goes on from the
    # capped pose and that result is kept.
    names = ["bun000.ply", "bun045.ply", "bun090.ply", "bun180.ply"]
    clouds = [registration.load(shared_file(f"stanford-bunny-scans/{n}"))[0] for n in names]
    report = registration.register_sequence(clouds, names, {"voxel_size_m": 0.0015})
    tried = {p["kind"]: p for p in report["pairs"] if p["source"] == 3}
    capped = tried["sequential, estimated overlap"]
    assert not capped["converged"] and capped["stop_reason"].startswith("iteration cap"), capped
    resumed = tried["sequential, resumed"]
    assert resumed["kept"] and resumed["converged"], resumed
    assert resumed["alignment_score"] > capped["alignment_score"]
    assert resumed["alignment_score"] > tried["sequential, global search"]["alignment_score"]
    # Without the ring's last scans no loop closes on 180, so its pose is that pair's (0.6 deg).
    for name, pose in zip(names, report["poses"]):
        assert pose_error(pose, bunny_truth(name))[0] < 1.0, name


@pytest.mark.parametrize("method, limit_deg", [("ndt", 3.0), ("ndt-icp", 2.0), ("ndt-trimmed-icp", 3.0)])
def test_tum_frame_4_onto_0_stays_in_the_right_basin(method, limit_deg):
    """Frames 4 and 0 of fr1_rpy are 0.13 s apart and overlap partly: NDT from the identity
    must settle near the truth, not in the basin 35-37 degrees away (where it went once the
    coarse grid was made from the fine grid's centroids)."""
    from verdant.core import rgbd

    sequence = rgbd.find_sequence(shared_file("tum-rgbd-fr1-rpy"))
    calibration, _ = rgbd.calibration_for(sequence)
    frames = [sequence.frames[0], sequence.frames[4]]
    target, source = (_native.rgbd_to_cloud(str(f.depth), str(f.color), calibration, _native.RgbdOptions())[0]
                      for f in frames)
    report = registration.register(source, target, {"method": method, "voxel_size_m": 0.02})
    truth = np.linalg.inv(frames[0].T_world_frame) @ frames[1].T_world_frame
    rot, shift = pose_error(report["T_target_source"], truth)
    assert rot < limit_deg and shift < 0.05, (method, rot, shift)


def test_tum_sequence_with_loop_closures_beats_chained_odometry():
    """The 12 fr1_rpy frames as a sequence: an ATE below Open3D's chained RGB-D odometry's
    (1.05 cm, BENCHMARK.md), loops only where the frames overlap by loop_min_fitness, and the
    loops' batch giving what a loop registered alone gives."""
    from verdant.core import rgbd

    sequence = rgbd.find_sequence(shared_file("tum-rgbd-fr1-rpy"))
    calibration, _ = rgbd.calibration_for(sequence)
    clouds = [c for _, c, _ in rgbd.frames_to_clouds(sequence, calibration, _native.RgbdOptions())]
    names = [f.depth.name for f in sequence.frames]
    report = registration.register_sequence(clouds, names, {"voxel_size_m": 0.02})
    truth = [f.T_world_frame for f in sequence.frames]
    ate = registration.absolute_trajectory_error(report["poses"], truth)
    assert ate["ate_rmse_m"] < 0.0105, ate
    loops = [p for p in report["pairs"] if p["kind"] == "loop closure"]
    assert report["loops"]["registered"] == len(loops) > 0 and report["loops"]["kept"] > 0
    assert all(p["predicted_overlap"] >= 0.7 for p in loops)
    assert report["loops"]["overlapping_pairs"] < report["loops"]["nearby_pairs"]
    # One loop again, alone, from the same start: the same pose to the bit.
    loop = loops[0]
    j, i = loop["target"], loop["source"]
    grid = _native.VoxelGridOptions()
    grid.voxel_size_m = 0.01  # the fine grid: half the voxel, as the sequence thins it
    seq = registration.default_sequence_options()
    fine = {k: registration._fine_grid(clouds[k], grid, seq["grid_thinning"],
                                       seq["grid_min_points_per_cell"]) for k in (i, j)}
    poses = [np.array(p) for p in report["sequential_poses"]]
    native = registration.native_options(registration.check_options({
        "voxel_size_m": 0.02, "fine_voxel_size_m": 0.01, "auto_overlap": True, "max_iterations": 25,
        "initial": np.linalg.inv(poses[j]) @ poses[i]}))
    native.reduce_target = False
    alone = _native.register_clouds(fine[i], _native.RegistrationTarget(fine[j], native), native)
    assert np.array_equal(alone["T_target_source"], np.array(loop["T_target_source"]))
