# SPDX-License-Identifier: GPL-3.0-or-later
"""bench ingest: Verdant's readers and preprocessing against PCL's and Open3D's.

Readers: read time of PLY and PCD against PCL and Open3D, and LAS throughput (neither peer
reads LAS). Preprocessing on a million points: voxel grid and PCA normals (k = 16) against PCL's
VoxelGrid and NormalEstimationOMP (both cores) and Open3D's voxel_down_sample and
estimate_normals. Ground filter: agreement with the ground class of real LiDAR files.

Every contender reads the same files in the same run: the six Stanford bunny scans (ASCII PLY
with a range_grid element), PCL's organized Kinect frame office1.pcd (binary_compressed) and
small ascii bun0.pcd, and files written for the run by Open3D (so not by Verdant): the bunny
scan as binary PLY, the Kinect frame as binary PCD, and a million coloured points as binary PLY.
PCL loads into a typed cloud (PointXYZ, or PointXYZRGB when the file has colour), as PCL users
do; Open3D and Verdant drop non-finite points.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from benchmarks.driver import Bench, data_dir, peer_program, time_program, time_python

BASELINE = "Verdant (Python)"


def _open3d():
    import open3d

    open3d.utility.set_verbosity_level(open3d.utility.VerbosityLevel.Error)
    return open3d


def _cases(tmp: Path, quick: bool) -> list[tuple[str, list[Path], str]]:
    o3d = _open3d()
    data = data_dir()
    bunny = data / "stanford-bunny-scans"
    scans = [bunny / f"bun{angle}.ply" for angle in ("000", "045", "090", "180", "270", "315")]
    office = data / "pcl-test" / "office1.pcd"

    binary_ply = tmp / "bun000_binary.ply"
    o3d.io.write_point_cloud(str(binary_ply), o3d.io.read_point_cloud(str(scans[0])),
                             write_ascii=False)
    binary_pcd = tmp / "office1_binary.pcd"
    o3d.io.write_point_cloud(str(binary_pcd), o3d.io.read_point_cloud(str(office)),
                             write_ascii=False, compressed=False)
    rng = np.random.default_rng(1)
    million = o3d.geometry.PointCloud()
    n = 200_000 if quick else 1_000_000
    million.points = o3d.utility.Vector3dVector(rng.uniform(-50, 50, (n, 3)))
    million.colors = o3d.utility.Vector3dVector(rng.uniform(0, 1, (n, 3)))
    large = tmp / f"random_{n // 1000}k_binary.ply"
    o3d.io.write_point_cloud(str(large), million, write_ascii=False)

    cases = [
        ("bun000.ply (ASCII PLY)", [scans[0]], "40,256 points, range_grid element"),
        ("six bunny scans (ASCII PLY)", scans, "the six scans read one after another"),
        ("bun000 as binary PLY (Open3D)", [binary_ply], "written by Open3D for this run"),
        (f"{n // 1000}k coloured points (binary PLY)", [large], "random, written by Open3D"),
        ("office1.pcd (binary_compressed)", [office], "organized 640x480 Kinect frame, LZF"),
        ("office1 as binary PCD (Open3D)", [binary_pcd], "written by Open3D for this run"),
        ("bun0.pcd (ascii PCD)", [data / "pcl-test" / "bun0.pcd"], "397 points with normals"),
    ]
    # A smoke run keeps one ASCII PLY, the large binary PLY and the compressed PCD.
    return [cases[0], cases[3], cases[4]] if quick else cases


def _las_cases() -> list[tuple[str, list[Path], str]]:
    data = data_dir()
    return [
        ("autzen_trim.las (LAS 1.2, format 3)", [data / "pdal-autzen" / "autzen_trim.las"],
         "110,000 points with colour; no peer reads LAS"),
        ("Topography.las (LAS 1.2, format 1)", [data / "lidr-extdata" / "Topography.las"],
         "73,403 points; no peer reads LAS"),
    ]


def _million_points(tmp: Path, quick: bool) -> list[tuple[str, Path]]:
    """The demo park's drone survey at 500 points/m2 (about a million points), in the order a
    LiDAR file lists them, and the same points shuffled (the worst case for memory access)."""
    from verdant import _native
    from verdant.core import demo_site

    density = 100.0 if quick else 500.0
    survey = demo_site.generate(tmp / "million", seed=11, density_per_m2=density)
    cloud, _ = _native.read_cloud(survey["lidar"])
    order = np.random.default_rng(3).permutation(len(cloud))
    shuffled = _native.PointCloud(cloud.points[order], colors=cloud.colors[order],
                                  origin=cloud.origin)
    path = tmp / "million_shuffled.ply"
    _native.write_ply(shuffled, str(path))
    n = len(cloud) // 1000
    # A terrestrial scan's density falls with the square of the range: no single grid cell suits
    # it (the neighbour search then takes its KD-tree path). Ground from 0.5 to 30 m round a
    # tripod and a 3 m wall 10 m away, in random order as a registered scan is stored.
    rng = np.random.default_rng(5)
    m = 200_000 if quick else 1_000_000
    r, a = 0.5 * 60.0 ** rng.random(m), 2 * np.pi * rng.random(m)
    tls = np.c_[r * np.cos(a), r * np.sin(a), 0.003 * rng.random(m)]
    wall = rng.random(m) < 0.2
    tls[wall, 0] = 10.0 + 0.003 * rng.random(wall.sum())
    tls[wall, 2] = 3.0 * rng.random(wall.sum())
    tls_path = tmp / "terrestrial_like.ply"
    _native.write_ply(_native.PointCloud(tls.astype(np.float32),
                                         colors=np.full((m, 3), 128, dtype=np.uint8)), str(tls_path))
    return [(f"demo survey {n}k points, scan order", Path(survey["lidar"])),
            (f"demo survey {n}k points, shuffled", path),
            (f"terrestrial-like scan {m // 1000}k points, density 1/r^2", tls_path)]


def _preprocess(bench: Bench, tmp: Path) -> None:
    from verdant import _native

    o3d = _open3d()
    program = peer_program("verdant_bench_preprocess")
    for label, path in _million_points(tmp, bench.quick):
        cloud, _ = _native.read_cloud(str(path))
        peer = o3d.geometry.PointCloud()
        peer.points = o3d.utility.Vector3dVector(cloud.points.astype(np.float64))
        peer.colors = o3d.utility.Vector3dVector(cloud.colors / 255.0)
        for task, param in (("voxel", 0.05), ("normals", 16)):
            case = f"{'voxel grid 5 cm' if task == 'voxel' else 'normals k=16'}: {label}"
            bench.describe_case(case, files=[str(path)], note=f"{task} on {len(cloud):,} points")
            if task == "voxel":
                options = _native.VoxelGridOptions()
                options.voxel_size_m = param

                def ours():
                    return len(_native.voxel_grid(cloud, options)[0])

                def open3d():
                    return len(peer.voxel_down_sample(param).points)
            else:
                options = _native.NormalOptions()
                options.k_neighbours = param
                options.orientation = _native.NormalOrientation.none

                def ours():
                    return _native.estimate_normals(cloud, options)["estimated"]

                def open3d():
                    peer.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(param))
                    return len(peer.normals)

            repeat = max(2, bench.repeat // (3 if task == "normals" else 1))
            bench.add(case, BASELINE, len(cloud), time_python(ours, repeat), f"{ours():,} out")
            for impl, name in (("verdant", "Verdant (C++)"), ("pcl", "PCL 1.13 (C++)")):
                timed = time_program([program, task, impl, path, param, repeat])
                bench.add(case, name, timed["input"], timed["samples_ms"], f"{timed['output']:,} out")
            bench.add(case, f"Open3D {o3d.__version__} (Python)", len(cloud),
                      time_python(open3d, repeat), f"{open3d():,} out")


def _height_ceiling(points: np.ndarray, truth: np.ndarray) -> dict:
    """The best balanced accuracy that any height band round the file's *own* ground can reach:
    each point's height above a plane fitted to its 10 nearest class-2 neighbours in plan (itself
    left out), and the band [lo, hi] that best separates class 2 from the rest. A filter that
    labels ground by height above a terrain model cannot beat a terrain model made from the
    answer, so this bounds every such filter (SMRF, PMF, CSF, TIN densification) on the file."""
    o3d = _open3d()
    ground = points[truth]
    flat = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(
        np.c_[ground[:, :2], np.zeros(len(ground))]))
    tree = o3d.geometry.KDTreeFlann(flat)
    neighbours = np.empty((len(points), 10), dtype=np.int64)
    for i, p in enumerate(points):
        _, idx, _ = tree.search_knn_vector_3d((p[0], p[1], 0.0), 11)
        idx = np.asarray(idx)
        neighbours[i] = idx[1:11] if truth[i] else idx[:10]
    q = ground[neighbours]  # (n, 10, 3)
    a = np.concatenate([np.ones(q.shape[:2] + (1,)), q[:, :, :2] - points[:, None, :2]], axis=2)
    ata = np.einsum("nki,nkj->nij", a, a) + 1e-9 * np.eye(3)
    atb = np.einsum("nki,nk->ni", a, q[:, :, 2])
    height = points[:, 2] - np.linalg.solve(ata, atb[..., None])[:, 0, 0]
    on, off = np.sort(height[truth]), np.sort(height[~truth])
    best = (0.0, 0.0, 0.0)
    for lo in np.arange(-0.5, 0.001, 0.02):
        for hi in np.arange(0.0, 0.501, 0.005):
            recall = (np.searchsorted(on, hi, "right") - np.searchsorted(on, lo)) / len(on)
            wrong = (np.searchsorted(off, hi, "right") - np.searchsorted(off, lo)) / len(off)
            score = (recall + 1 - wrong) / 2
            if score > best[0]:
                best = (float(score), float(lo), float(hi))
    return {"balanced_accuracy": best[0], "band_m": [best[1], best[2]]}


def ground_agreement() -> list[dict]:
    """SMRF with default options on real LiDAR, against each file's ground class (2)."""
    from verdant import _native

    rows = []
    data = data_dir()
    for name, path, to_metres in (("autzen_trim.las", data / "pdal-autzen" / "autzen_trim.las", 0.3048),
                                  ("Topography.las", data / "lidr-extdata" / "Topography.las", 1.0)):
        cloud, _ = _native.read_cloud(str(path))
        _native.scale_coordinates(cloud, (to_metres,) * 3)
        result = _native.ground_filter(cloud)
        predicted = result["ground"].astype(bool)
        truth = cloud.classification == 2
        # Points more than 0.5 m above the file's own ground (the highest class-2 point of their
        # 2 m cell): objects whatever the file calls them.
        points = cloud.points.astype(np.float64)
        cells = np.floor(points[:, :2] / 2.0).astype(np.int64)
        keys = cells[:, 0] * 1_000_003 + cells[:, 1]
        top: dict[int, float] = {}
        for k, z in zip(keys[truth], points[truth, 2]):
            top[k] = max(top.get(k, -np.inf), z)
        ground_top = np.array([top.get(k, np.nan) for k in keys])
        objects = ~truth & (points[:, 2] > ground_top + 0.5)
        ground_recall = float((predicted & truth).sum() / truth.sum())
        non_ground_recall = float((~predicted & ~truth).sum() / (~truth).sum())
        rows.append({
            "file": name,
            "points": len(cloud),
            "ms": result["elapsed_ms"],
            "ground_recall": ground_recall,
            "non_ground_recall": non_ground_recall,
            "balanced_accuracy": (ground_recall + non_ground_recall) / 2,
            "objects": int(objects.sum()),
            "object_recall": float((~predicted & objects).sum() / objects.sum()),
            "class1_within_0.5m_of_file_ground": float(
                (~truth & (np.abs(points[:, 2] - ground_top) <= 0.5)).sum() / (~truth).sum()),
            "ceiling_from_file_ground": _height_ceiling(points, truth),
        })
    return rows


def ground_table(rows: list[dict]) -> str:
    lines = ["| file | points | ms | ground recall | non-ground recall | balanced | object recall "
             "(> 0.5 m above file ground) | class 1 within 0.5 m of file ground | "
             "ceiling: best height band round the file's own ground |",
             "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for r in rows:
        lines.append(f"| {r['file']} | {r['points']:,} | {r['ms']:.0f} | {r['ground_recall']:.3f} | "
                     f"{r['non_ground_recall']:.3f} | {r['balanced_accuracy']:.3f} | "
                     f"{r['object_recall']:.3f} ({r['objects']:,}) | "
                     f"{r['class1_within_0.5m_of_file_ground']:.2f} | "
                     f"{r['ceiling_from_file_ground']['balanced_accuracy']:.3f} "
                     f"({r['ceiling_from_file_ground']['band_m'][0]:+.2f} to "
                     f"{r['ceiling_from_file_ground']['band_m'][1]:+.3f} m) |")
    return "\n".join(lines)


def run(bench: Bench) -> None:
    from verdant import _native

    o3d = _open3d()
    program = peer_program("verdant_bench_io")
    with tempfile.TemporaryDirectory(prefix="verdant-bench-") as tmp:
        for case, paths, note in _cases(Path(tmp), bench.quick):
            bench.describe_case(case, files=[str(p) for p in paths], note=note)

            def ours():
                return sum(len(_native.read_cloud(str(p))[0]) for p in paths)

            def open3d():
                return sum(
                    len(o3d.io.read_point_cloud(str(p), remove_nan_points=True,
                                                remove_infinite_points=True).points)
                    for p in paths
                )

            bench.add(case, BASELINE, ours(), time_python(ours, bench.repeat))
            native = time_program([program, "verdant", bench.repeat, *paths])
            bench.add(case, "Verdant (C++)", native["points"], native["samples_ms"])
            pcl = time_program([program, "pcl", bench.repeat, *paths])
            bench.add(case, "PCL 1.13 (C++)", pcl["points"], pcl["samples_ms"],
                      "keeps NaN points" if pcl["points"] != native["points"] else "")
            bench.add(case, f"Open3D {o3d.__version__} (Python)", open3d(),
                      time_python(open3d, bench.repeat))
        for case, paths, note in _las_cases():
            bench.describe_case(case, files=[str(p) for p in paths], note=note)

            def ours():
                return sum(len(_native.read_cloud(str(p))[0]) for p in paths)

            bench.add(case, BASELINE, ours(), time_python(ours, bench.repeat))
            native = time_program([program, "verdant", bench.repeat, *paths])
            bench.add(case, "Verdant (C++)", native["points"], native["samples_ms"])
        _preprocess(bench, Path(tmp))
    rows = ground_agreement()
    bench.extra["ground_filter"] = rows
    bench.log("\nGround filter (SMRF, default options) against the files' ground class:\n")
    bench.log(ground_table(rows))
