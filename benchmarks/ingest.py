# SPDX-License-Identifier: GPL-3.0-or-later
"""bench ingest: read time of Verdant's PLY and PCD readers against PCL's and Open3D's.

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
