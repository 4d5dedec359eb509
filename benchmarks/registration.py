# SPDX-License-Identifier: GPL-3.0-or-later
"""bench registration: Verdant's registration against its peers, in one run on the same data.

Pairs (time and accuracy of each contender on the same clouds, from the same start):
  * Stanford bunny bun045 onto bun000 at 2 mm voxels from the identity (ground truth: bun.conf);
  * the pcl-test grabber frames pairwise at 1 cm voxels (no ground truth: inlier RMSE and
    fitness by one evaluation for every contender, Open3D's evaluate_registration at 1 voxel,
    and each contender's disagreement around the loop of frames 2 -> 1 -> 0 against 2 -> 0);
  * PCL's own test pair bun0 onto bun4 (ICP from the identity, max correspondence 5 cm, 50
    iterations), against the transform PCL's test expects.
Contenders: Verdant from Python and from C++, the stock PCL pipeline (VoxelGrid + NDT at 10 voxels
and 50 iterations + ICP with the trimmed rejector at 0.95, 20 iterations), Open3D point-to-point
ICP (5 voxels, 50 iterations) and Open3D FPFH + RANSAC + point-to-plane ICP (its tutorial's
global pipeline). Each peer's time includes its own voxel grid, as ours does.

Sequences: the six bunny scans (`register --sequence`, no guesses; each pose against bun.conf,
and how far multi-view ICP by Verdant and by Open3D moves the published poses themselves)
and the 12 TUM fr1_rpy frames (ATE after rigid alignment against groundtruth.txt) beside Open3D's
RGB-D odometry (hybrid term) chained over the same frames.

The paper's tables (Section III): time and per-axis RMSE of SAC-IA + FPFH/3DSC/SHOT (+ICP), NDT,
NDT+ICP and NDT+Trimmed ICP on the bunny, a TUM pair and a grabber pair.
"""

from __future__ import annotations

import json
import math
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.driver import ROOT, Bench, data_dir, peer_program, time_program, time_python

BASELINE = "Verdant (Python)"
PCL_TEST_EXPECTED = np.array([  # PCL's test/registration/test_registration.cpp, bun0 onto bun4
    [0.8806, 0.036481287330389023, -0.4724, 0.03453],
    [-0.02354, 0.9992, 0.03326, -0.001519],
    [0.4732, -0.01817, 0.8808, 0.04116],
    [0.0, 0.0, 0.0, 1.0]])


def _open3d():
    import open3d

    open3d.utility.set_verbosity_level(open3d.utility.VerbosityLevel.Error)
    return open3d


def bunny_truth(name: str) -> np.ndarray:
    """W_name from bun.conf ('bmesh FILE tx ty tz qx qy qz qw'; the rotation stored transposed)."""
    for line in (data_dir() / "stanford-bunny-scans" / "bun.conf").read_text().splitlines():
        fields = line.split()
        if fields[:2] == ["bmesh", name]:
            tx, ty, tz, x, y, z, w = map(float, fields[2:9])
            R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                          [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                          [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
            T = np.eye(4)
            T[:3, :3], T[:3, 3] = R.T, (tx, ty, tz)
            return T
    raise KeyError(name)


def angle_deg(T: np.ndarray) -> float:
    return math.degrees(math.acos(max(-1.0, min(1.0, (np.trace(T[:3, :3]) - 1) / 2))))


def pose_error(T_est: Any, T_gt: Any) -> tuple[float, float]:
    """Rotation angle (degrees) and translation length (metres) of inverse(T_gt) * T_est."""
    dT = np.linalg.inv(np.asarray(T_gt, dtype=float)) @ np.asarray(T_est, dtype=float)
    return angle_deg(dT), float(np.linalg.norm(dT[:3, 3]))


def _o3d_cloud(o3d, cloud, origin) -> Any:
    pcd = o3d.geometry.PointCloud()
    pcd.points = o3d.utility.Vector3dVector(np.asarray(cloud.points, dtype=float)
                                            + np.asarray(cloud.origin) - origin)
    return pcd


def _local(T: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """An absolute transform in a frame whose origin is `origin`: S(-o) T S(o)."""
    S = np.eye(4)
    S[:3, 3] = origin
    return np.linalg.inv(S) @ T @ S


def _absolute(T: np.ndarray, origin: np.ndarray) -> np.ndarray:
    S = np.eye(4)
    S[:3, 3] = origin
    return S @ T @ np.linalg.inv(S)


class Pair:
    def __init__(self, case: str, source: Path, target: Path, voxel: float,
                 truth: np.ndarray | None, note: str = ""):
        from verdant.core import registration

        self.case, self.source_path, self.target_path = case, source, target
        self.voxel, self.truth, self.note = voxel, truth, note
        self.source, _ = registration.load(source)
        self.target, _ = registration.load(target)
        self.origin = np.asarray(self.target.origin, dtype=float)


def _pairs(tmp: Path, quick: bool) -> list[Pair]:
    d = data_dir()
    bunny = d / "stanford-bunny-scans"
    pairs = [Pair("bunny bun045 -> bun000, 2 mm", bunny / "bun045.ply", bunny / "bun000.ply", 0.002,
                  np.linalg.inv(bunny_truth("bun000.ply")) @ bunny_truth("bun045.ply"))]
    frames = sorted((d / "pcl-test" / "grabber_sequences" / "pcd").glob("*.pcd"))
    for k in range(1, len(frames) if not quick else 2):
        pairs.append(Pair(f"grabber frame {k} -> {k - 1}, 1 cm", frames[k], frames[k - 1], 0.01, None,
                          "Kinect frames 0.25 s apart; no ground truth"))
    return pairs


def _evaluate(o3d, pair: Pair, T_abs: np.ndarray) -> dict[str, float]:
    """One evaluation for every contender: Open3D's fitness and inlier RMSE of the voxelized
    clouds within one voxel, at the contender's transform; and the same RMSE against the whole
    target, whose points are far denser than the grid, so that it measures how close the
    source's grid lies to the target's surface rather than to the target grid's samples (which
    a point-to-point fit on those grids minimises by construction)."""
    if not hasattr(pair, "_down"):
        target = _o3d_cloud(o3d, pair.target, pair.origin)
        pair._down = (_o3d_cloud(o3d, pair.source, pair.origin).voxel_down_sample(pair.voxel),
                      target.voxel_down_sample(pair.voxel), target)
    local = _local(T_abs, pair.origin)
    evaluate = o3d.pipelines.registration.evaluate_registration
    ev = evaluate(pair._down[0], pair._down[1], pair.voxel, local)
    whole = evaluate(pair._down[0], pair._down[2], pair.voxel, local)
    out = {"fitness": float(ev.fitness), "inlier_rmse_mm": float(ev.inlier_rmse) * 1e3,
           "inlier_rmse_whole_target_mm": float(whole.inlier_rmse) * 1e3}
    if pair.truth is not None:
        rot, shift = pose_error(T_abs, pair.truth)
        out.update(rotation_error_deg=rot, translation_error_mm=shift * 1e3)
    return out


def _open3d_icp(o3d, pair: Pair):
    source = _o3d_cloud(o3d, pair.source, pair.origin)
    target = _o3d_cloud(o3d, pair.target, pair.origin)
    reg = o3d.pipelines.registration

    def run():
        s, t = source.voxel_down_sample(pair.voxel), target.voxel_down_sample(pair.voxel)
        return reg.registration_icp(s, t, 5 * pair.voxel, np.eye(4),
                                    reg.TransformationEstimationPointToPoint(),
                                    reg.ICPConvergenceCriteria(max_iteration=50)).transformation
    return run


def _open3d_global(o3d, pair: Pair):
    source = _o3d_cloud(o3d, pair.source, pair.origin)
    target = _o3d_cloud(o3d, pair.target, pair.origin)
    reg = o3d.pipelines.registration
    v = pair.voxel

    def features(pcd):
        down = pcd.voxel_down_sample(v)
        down.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2 * v, max_nn=30))
        fpfh = reg.compute_fpfh_feature(down, o3d.geometry.KDTreeSearchParamHybrid(radius=5 * v, max_nn=100))
        return down, fpfh

    def run():
        o3d.utility.random.seed(1)
        (s, sf), (t, tf) = features(source), features(target)
        coarse = reg.registration_ransac_based_on_feature_matching(
            s, t, sf, tf, True, 1.5 * v, reg.TransformationEstimationPointToPoint(False), 3,
            [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9),
             reg.CorrespondenceCheckerBasedOnDistance(1.5 * v)],
            reg.RANSACConvergenceCriteria(100000, 0.999))
        return reg.registration_icp(s, t, 0.4 * v, coarse.transformation,
                                    reg.TransformationEstimationPointToPlane()).transformation
    return run


def _pair_benchmarks(bench: Bench, o3d, pairs: list[Pair],
                     transforms: dict[tuple[str, str], np.ndarray]) -> list[dict[str, Any]]:
    from verdant.core import registration

    program = peer_program("verdant_bench_registration")
    accuracy = []
    for pair in pairs:
        bench.describe_case(pair.case, source=str(pair.source_path), target=str(pair.target_path),
                            voxel_m=pair.voxel, ground_truth=pair.truth is not None, note=pair.note)
        options = {"voxel_size_m": pair.voxel}
        result: dict[str, Any] = {}

        def ours():
            result["report"] = registration.register(pair.source, pair.target, options)

        bench.add(pair.case, BASELINE, len(pair.source), time_python(ours, bench.repeat))
        report = result["report"]
        accuracy.append({"case": pair.case, "contender": BASELINE, "converged": report["converged"],
                         **_evaluate(o3d, pair, np.array(report["T_target_source"]))})
        transforms[(pair.case, BASELINE)] = np.array(report["T_target_source"])
        # The stock pipeline's own metric and grid: point-to-point ICP on the coarse voxel grid,
        # which is what the evaluation below measures (the default's point-to-plane on half the
        # voxel is not, so on the Kinect pairs it can lose by a fraction of a millimetre there).
        as_pcl = _as_pcl(pair.voxel)
        name = _as_pcl_name(pair.voxel)

        def ours_as_pcl():
            result["as_pcl"] = registration.register(pair.source, pair.target, as_pcl)

        bench.add(pair.case, name, len(pair.source), time_python(ours_as_pcl, bench.repeat))
        transforms[(pair.case, name)] = np.array(result["as_pcl"]["T_target_source"])
        accuracy.append({"case": pair.case, "contender": name, "converged": result["as_pcl"]["converged"],
                         **_evaluate(o3d, pair, np.array(result["as_pcl"]["T_target_source"]))})
        for name, impl in (("Verdant (C++)", "verdant"), ("stock PCL 1.13 (C++)", "pcl")):
            out = time_program([program, impl, pair.source_path, pair.target_path, pair.voxel,
                                bench.repeat])
            bench.add(pair.case, name, len(pair.source), out["samples_ms"])
            T = np.array(out["T"]).reshape(4, 4)
            transforms[(pair.case, name)] = T
            converged = out.get("converged", out.get("icp_converged"))
            accuracy.append({"case": pair.case, "contender": name, "converged": bool(converged),
                             **_evaluate(o3d, pair, T)})
        for name, make in ((f"Open3D {o3d.__version__} p2p ICP", _open3d_icp),
                           (f"Open3D {o3d.__version__} FPFH+RANSAC+ICP", _open3d_global)):
            run = make(o3d, pair)
            held: dict[str, Any] = {}

            def timed():
                held["T"] = run()

            bench.add(pair.case, name, len(pair.source), time_python(timed, bench.repeat))
            transforms[(pair.case, name)] = _absolute(np.asarray(held["T"]), pair.origin)
            accuracy.append({"case": pair.case, "contender": name, "converged": None,
                             **_evaluate(o3d, pair, transforms[(pair.case, name)])})
    return accuracy


def _as_pcl(voxel: float) -> dict[str, Any]:
    return {"voxel_size_m": voxel, "icp_metric": "point-to-point", "fine_voxel_size_m": voxel}


def _as_pcl_name(voxel: float) -> str:
    return f"{BASELINE}, point-to-point on the {voxel * 1e3:g} mm grid"


def _grabber_loop(o3d, transforms: dict[tuple[str, str], np.ndarray]) -> list[dict[str, Any]]:
    """The grabber frames have no ground truth, and the inlier RMSE at one voxel favours a
    point-to-point fit on that voxel grid, which is not the same as the right pose. What does not
    depend on the metric: the frames' three registrations must compose, frame 2 onto 1 onto 0
    against 2 onto 0 directly. Each contender's disagreement around that loop (its rotation
    angle and translation) is at most the sum of its three registrations' errors, so it bounds
    that sum from below."""
    from verdant.core import registration

    frames = sorted((data_dir() / "pcl-test" / "grabber_sequences" / "pcd").glob("*.pcd"))
    if len(frames) < 3:
        return []
    direct = Pair("grabber frame 2 -> 0, 1 cm", frames[2], frames[0], 0.01, None)
    one, two = "grabber frame 1 -> 0, 1 cm", "grabber frame 2 -> 1, 1 cm"
    program = peer_program("verdant_bench_registration")
    runs = {
        BASELINE: lambda: registration.register(direct.source, direct.target,
                                                {"voxel_size_m": direct.voxel})["T_target_source"],
        _as_pcl_name(direct.voxel): lambda: registration.register(
            direct.source, direct.target, _as_pcl(direct.voxel))["T_target_source"],
        "stock PCL 1.13 (C++)": lambda: np.array(time_program(
            [program, "pcl", direct.source_path, direct.target_path, direct.voxel, 1])["T"]
        ).reshape(4, 4),
        f"Open3D {o3d.__version__} p2p ICP": lambda: _absolute(
            np.asarray(_open3d_icp(o3d, direct)()), direct.origin),
        f"Open3D {o3d.__version__} FPFH+RANSAC+ICP": lambda: _absolute(
            np.asarray(_open3d_global(o3d, direct)()), direct.origin),
    }
    rows = []
    for name, run in runs.items():
        if (one, name) not in transforms or (two, name) not in transforms:
            continue
        loop = np.linalg.inv(np.array(run())) @ transforms[(one, name)] @ transforms[(two, name)]
        rot, shift = pose_error(loop, np.eye(4))
        rows.append({"contender": name, "loop_rotation_deg": rot,
                     "loop_translation_mm": shift * 1e3})
    return rows


def _pcl_known_answer(bench: Bench) -> dict[str, Any]:
    """PCL's own registration test, bun0 onto bun4, with PCL's settings."""
    from verdant.core import registration

    d = data_dir() / "pcl-test"
    source, _ = registration.load(d / "bun0.pcd")
    target, _ = registration.load(d / "bun4.pcd")
    options = {"method": "icp", "voxel_size_m": 0.005, "fine_on_full_source": True,
               "icp_metric": "point-to-point", "max_correspondence_m": 0.05, "max_iterations": 50}
    held: dict[str, Any] = {}

    def ours():
        held["r"] = registration.register(source, target, options)

    case = "PCL test bun0 -> bun4, ICP"
    bench.describe_case(case, source=str(d / "bun0.pcd"), target=str(d / "bun4.pcd"),
                        note="PCL's settings: max correspondence 5 cm, 50 iterations")
    bench.add(case, BASELINE, len(source), time_python(ours, bench.repeat))
    r = held["r"]
    rot, shift = pose_error(r["T_target_source"], PCL_TEST_EXPECTED)
    return {"case": case, "converged": r["converged"],
            "mean_squared_distance_m2": r["mean_squared_distance_m2"],
            "rotation_from_pcl_expected_deg": rot, "translation_from_pcl_expected_mm": shift * 1e3}


def _bunny_sequence(bench: Bench) -> dict[str, Any]:
    from verdant.core import registration

    bunny = data_dir() / "stanford-bunny-scans"
    names = ["bun000.ply", "bun045.ply", "bun090.ply", "bun180.ply", "bun270.ply", "bun315.ply"]
    clouds = [registration.load(bunny / n)[0] for n in names]
    started = time.perf_counter()
    report = registration.register_sequence(clouds, names, {"voxel_size_m": 0.002})
    ms = (time.perf_counter() - started) * 1e3
    errors = []
    for name, pose in zip(names, report["poses"]):
        rot, shift = pose_error(pose, bunny_truth(name))
        errors.append({"scan": name, "rotation_error_deg": rot, "translation_error_mm": shift * 1e3})
    case = "bunny, 6 scans as a sequence, 2 mm"
    bench.describe_case(case, files=[str(bunny / n) for n in names], note="no initial guesses")
    bench.add(case, BASELINE, sum(len(c) for c in clouds), [ms])
    return {"case": case, "ms": ms, "poses": errors, "pose_graph_edges": report["pose_graph"]["edges"]}


def _bunny_fixed_point(o3d, rounds: int = 3) -> dict[str, Any]:
    """How far the data's own optimum lies from bun.conf: every scan but bun000 registered in turn
    onto the union of the other five at their current poses (multi-view ICP, Bergevin et al.
    1996), starting at the published poses, by Verdant and by Open3D's point-to-plane ICP. Were
    the published poses the data's optimum, neither would move them; what they drift to bounds
    from below what any registration of these scans can reach against bun.conf. Then each scan
    alone onto bun_zipper.ply, the surface zippered from all ten scans of bun.conf (four of them
    not in the data) at its poses, from its published pose: were the poses off that surface, this
    would move them too."""
    from verdant import _native
    from verdant.core import registration

    bunny = data_dir() / "stanford-bunny-scans"
    names = ["bun000.ply", "bun045.ply", "bun090.ply", "bun180.ply", "bun270.ply", "bun315.ply"]
    truth = [bunny_truth(n) for n in names]
    grid = _native.VoxelGridOptions()
    grid.voxel_size_m = 0.001  # the sequence's fine grid at 2 mm voxels
    clouds = [_native.voxel_grid(registration.load(bunny / n)[0], grid)[0] for n in names]

    def posed(cloud: Any, pose: np.ndarray) -> Any:
        copy, _ = _native.merge_clouds([cloud])
        _native.transform_cloud(copy, pose)
        return copy

    ours = [t.copy() for t in truth]
    for _ in range(rounds):
        for k in range(1, len(names)):
            others = [posed(clouds[j], ours[j]) for j in range(len(names)) if j != k]
            union, _ = _native.merge_clouds(others)
            result = registration.register(clouds[k], union, {
                "voxel_size_m": 0.002, "method": "icp", "auto_overlap": True,
                "initial": ours[k].tolist()})
            ours[k] = np.array(result["T_target_source"])
    pcds = []
    for cloud in clouds:
        pcd = _o3d_cloud(o3d, cloud, np.zeros(3))
        pcd.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(16))
        pcds.append(pcd)
    reg = o3d.pipelines.registration
    theirs = [t.copy() for t in truth]
    for _ in range(rounds):
        for k in range(1, len(names)):
            union = o3d.geometry.PointCloud()
            for j in range(len(names)):
                if j != k:
                    union += o3d.geometry.PointCloud(pcds[j]).transform(theirs[j])
            theirs[k] = reg.registration_icp(
                pcds[k], union, 0.002, theirs[k], reg.TransformationEstimationPointToPlane(),
                reg.ICPConvergenceCriteria(max_iteration=100)).transformation
    zipper = registration.load(bunny / "bun_zipper.ply")[0]
    zipped = registration.prepare_target(zipper, {"voxel_size_m": 0.002, "method": "icp"})
    ours_zipped = [np.array(registration.register(cloud, zipped, {
        "voxel_size_m": 0.002, "method": "icp", "auto_overlap": True,
        "initial": pose.tolist()})["T_target_source"]) for cloud, pose in zip(clouds, truth)]
    surface = _o3d_cloud(o3d, zipper, np.zeros(3))
    surface.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(16))
    theirs_zipped = [reg.registration_icp(
        pcd, surface, 0.002, pose, reg.TransformationEstimationPointToPlane(),
        reg.ICPConvergenceCriteria(max_iteration=100)).transformation
        for pcd, pose in zip(pcds, truth)]
    return {"rounds": rounds, "scans": [
        {"scan": n, "verdant_drift_deg": pose_error(a, t)[0],
         "open3d_drift_deg": pose_error(b, t)[0],
         "verdant_onto_zipper_deg": pose_error(c, t)[0],
         "open3d_onto_zipper_deg": pose_error(d, t)[0]}
        for n, a, b, c, d, t in zip(names, ours, theirs, ours_zipped, theirs_zipped, truth)]}


def tum_inputs() -> tuple[Any, list[Any], list[str], list[np.ndarray]]:
    """TUM fr1_rpy: the sequence, its clouds (made as `register --sequence` makes them), their
    names and the ground-truth poses."""
    from verdant.core import rgbd
    from verdant import _native

    sequence = rgbd.find_sequence(data_dir() / "tum-rgbd-fr1-rpy")
    calibration, _ = rgbd.calibration_for(sequence)
    truth = [f.T_world_frame for f in sequence.frames]
    clouds = [c for _, c, _ in rgbd.frames_to_clouds(sequence, calibration, _native.RgbdOptions())]
    return sequence, clouds, [f.depth.name for f in sequence.frames], truth


def tum_contenders(o3d, sequence, clouds, names) -> dict[str, Any]:
    """The TUM contenders as calls that keep their poses in the returned dict's "poses"."""
    from verdant.core import registration

    held: dict[str, Any] = {}

    def ours():
        held["verdant"] = registration.register_sequence(clouds, names, {"voxel_size_m": 0.02})

    # Consecutive pairs only (--loops-per-frame 0): the same task as the chained odometry below.
    def odometry_only():
        held["consecutive"] = registration.register_sequence(clouds, names, {"voxel_size_m": 0.02},
                                                             {"loops_per_frame": 0})

    # Open3D's RGB-D odometry (Steinbruecker 2011 / Park 2017 hybrid term), chained.
    intrinsic = o3d.camera.PinholeCameraIntrinsic(640, 480, 517.3, 516.5, 318.6, 255.3)
    images = []
    for f in sequence.frames:
        color, depth = o3d.io.read_image(str(f.color)), o3d.io.read_image(str(f.depth))
        images.append(o3d.geometry.RGBDImage.create_from_color_and_depth(
            color, depth, depth_scale=5000.0, depth_trunc=4.0, convert_rgb_to_intensity=True))
    odometry = o3d.pipelines.odometry

    def open3d():
        poses = [np.eye(4)]
        for k in range(1, len(images)):
            ok, T, _ = odometry.compute_rgbd_odometry(
                images[k], images[k - 1], intrinsic, np.eye(4),
                odometry.RGBDOdometryJacobianFromHybridTerm(), odometry.OdometryOption())
            poses.append(poses[-1] @ (T if ok else np.eye(4)))
        held["open3d"] = {"poses": poses}

    return {"verdant": ours, "consecutive": odometry_only, "open3d": open3d, "held": held}


def _alone(contender: str, repeat: int) -> list[float]:
    """A TUM contender timed in a fresh process of its own (benchmarks/tum_alone.py): how it runs
    for a user, whatever the bench ran before it. Open3D's odometry is as fast as glibc's malloc
    lets it be, and inside the bench, after other work has raised glibc's thresholds, it ran at
    253-256 ms a frame against 285-430 alone."""
    import subprocess
    import sys

    result = subprocess.run([sys.executable, "-m", "benchmarks.tum_alone", contender, str(repeat)],
                            capture_output=True, text=True, check=False, cwd=ROOT)
    if result.returncode != 0:
        raise RuntimeError(f"tum_alone {contender} failed: {result.stderr.strip()}")
    return json.loads(result.stdout)["samples_ms"]


def _tum(bench: Bench, o3d) -> dict[str, Any]:
    from verdant.core import registration

    sequence, clouds, names, truth = tum_inputs()
    n = len(clouds)
    case = f"TUM fr1_rpy, {n} frames as a sequence, 2 cm"
    bench.describe_case(case, folder=str(data_dir() / "tum-rgbd-fr1-rpy"),
                        note="clouds made before timing; ATE vs groundtruth.txt")
    runs = tum_contenders(o3d, sequence, clouds, names)
    held = runs["held"]
    points = sum(len(c) for c in clouds)
    repeat = 1 if bench.quick else min(bench.repeat, 3)
    o3d_name = f"Open3D {o3d.__version__} RGB-D odometry"
    samples = {}
    for key, name in (("verdant", BASELINE), ("consecutive", f"{BASELINE}, consecutive pairs only"),
                      ("open3d", o3d_name)):
        samples[key] = time_python(runs[key], repeat)
        bench.add(case, name, points, samples[key])
    for key, name in (("verdant", BASELINE), ("open3d", o3d_name)):
        samples[f"{key}_alone"] = _alone(key, repeat)
        bench.add(case, f"{name}, alone in a fresh process", points, samples[f"{key}_alone"])
    ate = {key: registration.absolute_trajectory_error(held[key]["poses"], truth)["ate_rmse_m"] * 100
           for key in ("verdant", "consecutive", "open3d")}
    per_frame = lambda s: float(np.median(s)) / (n - 1)  # noqa: E731 - registrations per frame
    return {"case": case, "frames": n,
            "verdant": {"ate_rmse_cm": ate["verdant"], "ms_per_frame": per_frame(samples["verdant"]),
                        "ms_per_frame_alone": per_frame(samples["verdant_alone"]),
                        "pose_graph_edges": held["verdant"]["pose_graph"]["edges"]},
            "verdant_consecutive": {"ate_rmse_cm": ate["consecutive"],
                                    "ms_per_frame": per_frame(samples["consecutive"]),
                                    "pose_graph_edges": held["consecutive"]["pose_graph"]["edges"]},
            "open3d": {"ate_rmse_cm": ate["open3d"], "ms_per_frame": per_frame(samples["open3d"]),
                       "ms_per_frame_alone": per_frame(samples["open3d_alone"])}}


PAPER_METHODS = ("sacia-fpfh-icp", "sacia-3dsc-icp", "sacia-shot-icp", "ndt", "ndt-icp",
                 "ndt-trimmed-icp")


def _paper_tables(bench: Bench, pairs: list[Pair]) -> list[dict[str, Any]]:
    """Section III's comparison: every method on the same pairs, from the same start."""
    from verdant.core import registration, rgbd
    from verdant import _native

    scenes = [pairs[0]]
    if len(pairs) > 1:
        scenes.append(pairs[1])
    folder = data_dir() / "tum-rgbd-fr1-rpy"
    sequence = rgbd.find_sequence(folder)
    calibration, _ = rgbd.calibration_for(sequence)
    frames = [sequence.frames[0], sequence.frames[4]]
    tum = []
    for frame in frames:
        cloud, _ = _native.rgbd_to_cloud(str(frame.depth), str(frame.color), calibration,
                                         _native.RgbdOptions())
        tum.append(cloud)
    tum_pair = Pair.__new__(Pair)
    tum_pair.case, tum_pair.voxel, tum_pair.note = "TUM frame 4 -> 0, 2 cm", 0.02, ""
    tum_pair.source, tum_pair.target = tum[1], tum[0]
    tum_pair.truth = np.linalg.inv(frames[0].T_world_frame) @ frames[1].T_world_frame
    tum_pair.origin = np.asarray(tum[0].origin, dtype=float)
    scenes.insert(1, tum_pair)
    rows = []
    for scene in scenes:
        for method in PAPER_METHODS:
            options = {"method": method, "voxel_size_m": scene.voxel}
            feature = method.startswith("sacia")
            samples, report = [], None
            for _ in range(1 if feature or bench.quick else min(bench.repeat, 3)):
                started = time.perf_counter()
                report = registration.register(scene.source, scene.target, options)
                samples.append((time.perf_counter() - started) * 1e3)
            row = {"scene": scene.case, "method": method, "ms": float(np.median(samples)),
                   "converged": report["converged"], "fitness": report["fitness"],
                   "rmse_xyz_mm": [v * 1e3 for v in report["rmse_xyz_m"]],
                   "inlier_rmse_mm": report["inlier_rmse_m"] * 1e3}
            if scene.truth is not None:
                rot, shift = pose_error(report["T_target_source"], scene.truth)
                row.update(rotation_error_deg=rot, translation_error_mm=shift * 1e3)
            rows.append(row)
            bench.log(f"  {scene.case:<34} {method:<20} {row['ms']:10.1f} ms")
    return rows


def _fmt(v: Any, digits: int = 3) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    return f"{v:.{digits}f}"


def accuracy_table(rows: list[dict[str, Any]]) -> str:
    lines = ["| case | contender | converged | rotation error deg | translation error mm | "
             "fitness (1 voxel) | inlier RMSE mm | against the whole target mm |",
             "| --- | --- | --- | ---: | ---: | ---: | ---: | ---: |"]
    for r in rows:
        lines.append(f"| {r['case']} | {r['contender']} | {_fmt(r['converged'])} | "
                     f"{_fmt(r.get('rotation_error_deg'))} | {_fmt(r.get('translation_error_mm'))} | "
                     f"{_fmt(r['fitness'])} | {_fmt(r['inlier_rmse_mm'])} | "
                     f"{_fmt(r.get('inlier_rmse_whole_target_mm'))} |")
    return "\n".join(lines)


def paper_table(rows: list[dict[str, Any]]) -> str:
    lines = ["| scene | method | ms | converged | RMSE x / y / z mm | rotation error deg | "
             "translation error mm |", "| --- | --- | ---: | --- | ---: | ---: | ---: |"]
    for r in rows:
        x, y, z = r["rmse_xyz_mm"]
        lines.append(f"| {r['scene']} | {r['method']} | {r['ms']:.1f} | {_fmt(r['converged'])} | "
                     f"{x:.3f} / {y:.3f} / {z:.3f} | {_fmt(r.get('rotation_error_deg'))} | "
                     f"{_fmt(r.get('translation_error_mm'))} |")
    return "\n".join(lines)


def paper_claims(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """NDT + Trimmed ICP against NDT + ICP per scene, as the paper states its result: time
    change and RMSE reduction (the paper: -2 % time, -71.4 % / -87.5 % RMSE)."""
    out = []
    for scene in dict.fromkeys(r["scene"] for r in rows):
        by = {r["method"]: r for r in rows if r["scene"] == scene}
        a, b = by["ndt-trimmed-icp"], by["ndt-icp"]
        ra, rb = np.linalg.norm(a["rmse_xyz_mm"]), np.linalg.norm(b["rmse_xyz_mm"])
        entry = {"scene": scene, "time_change_pct": 100 * (a["ms"] / b["ms"] - 1),
                 "rmse_change_pct": 100 * (ra / rb - 1) if rb else None}
        if "rotation_error_deg" in a:
            entry["rotation_error_deg"] = {"ndt-trimmed-icp": a["rotation_error_deg"],
                                           "ndt-icp": b["rotation_error_deg"]}
        out.append(entry)
    return out


def run(bench: Bench) -> None:
    o3d = _open3d()
    with tempfile.TemporaryDirectory(prefix="verdant-bench-") as tmp:
        pairs = _pairs(Path(tmp), bench.quick)
        transforms: dict[tuple[str, str], np.ndarray] = {}
        accuracy = _pair_benchmarks(bench, o3d, pairs, transforms)
        loop = _grabber_loop(o3d, transforms)
    known = _pcl_known_answer(bench)
    bunny = _bunny_sequence(bench)
    bunny["fixed_point"] = _bunny_fixed_point(o3d)
    tum = _tum(bench, o3d)
    paper = _paper_tables(bench, pairs)
    claims = paper_claims(paper)
    bench.extra.update(accuracy=accuracy, grabber_loop=loop, pcl_known_answer=known,
                       bunny_sequence=bunny, tum_sequence=tum, paper_table=paper,
                       paper_claims=claims)
    bench.log("\nAccuracy of each contender (one evaluation for all: Open3D's, at one voxel):\n")
    bench.log(accuracy_table(accuracy))
    if loop:
        bench.log("\nGrabber frames 2 -> 1 -> 0 against 2 -> 0 (no ground truth: how far each "
                  "contender's registrations disagree around the loop):\n")
        bench.log("| contender | loop rotation deg | loop translation mm |\n| --- | ---: | ---: |")
        for r in loop:
            bench.log(f"| {r['contender']} | {r['loop_rotation_deg']:.3f} | "
                      f"{r['loop_translation_mm']:.2f} |")
    bench.log(f"\nPCL's test pair: mean squared distance {known['mean_squared_distance_m2']:.2e} m^2, "
              f"{known['rotation_from_pcl_expected_deg']:.3f} deg and "
              f"{known['translation_from_pcl_expected_mm']:.2f} mm from PCL's expected transform")
    bench.log(f"\nBunny sequence ({bunny['ms']:.0f} ms, {bunny['pose_graph_edges']} pose-graph edges):")
    for p in bunny["poses"]:
        bench.log(f"  {p['scan']}: {p['rotation_error_deg']:.3f} deg, {p['translation_error_mm']:.3f} mm")
    fixed = bunny["fixed_point"]
    bench.log(f"  multi-view ICP from the published poses, {fixed['rounds']} rounds (drift in "
              "degrees): " + ", ".join(f"{p['scan']} {p['verdant_drift_deg']:.3f} "
                                       f"(Open3D {p['open3d_drift_deg']:.3f})"
                                       for p in fixed["scans"][1:]))
    bench.log("  each scan alone onto bun_zipper.ply, the surface of all ten scans at the published "
              "poses, from its published pose (degrees moved): "
              + ", ".join(f"{p['scan']} {p['verdant_onto_zipper_deg']:.3f} "
                          f"(Open3D {p['open3d_onto_zipper_deg']:.3f})" for p in fixed["scans"]))
    bench.log(f"\nTUM fr1_rpy, {tum['frames']} frames: Verdant ATE {tum['verdant']['ate_rmse_cm']:.2f} cm, "
              f"{tum['verdant']['ms_per_frame']:.0f} ms/frame (consecutive pairs only: "
              f"{tum['verdant_consecutive']['ate_rmse_cm']:.2f} cm, "
              f"{tum['verdant_consecutive']['ms_per_frame']:.0f} ms/frame); Open3D odometry ATE "
              f"{tum['open3d']['ate_rmse_cm']:.2f} cm, {tum['open3d']['ms_per_frame']:.0f} ms/frame; "
              f"each alone in a fresh process: Verdant {tum['verdant']['ms_per_frame_alone']:.0f}, "
              f"Open3D {tum['open3d']['ms_per_frame_alone']:.0f} ms/frame")
    bench.log("\nThe paper's comparison (Section III):\n")
    bench.log(paper_table(paper))
    for c in claims:
        bench.log(f"  {c['scene']}: NDT+Trimmed ICP vs NDT+ICP: time {c['time_change_pct']:+.1f} %, "
                  f"RMSE {_fmt(c['rmse_change_pct'], 1)} % (paper: -2 %, -71.4 % / -87.5 %)")
