# SPDX-License-Identifier: GPL-3.0-or-later
"""bench surface: Verdant's surfaces against their peers, in one run on the same points.

Verdant's screened Poisson on the merged bunny against Open3D's (the issue's targets: distance
to bun_zipper.ply and the time of the whole command), the paper's Fig. 9 comparison, and the
terrain mesher on the ground points of airborne LiDAR (pdal-autzen, its ASPRS
ground class, in metres) and of the built-in demo park, against Open3D's screened Poisson on
the same points (normals from 16 neighbours oriented by its consistent tangent plane, depth 8,
the vertices of lowest 2 % density removed: the issue's recipe), timed from the points to the
mesh. Every mesh is measured the same way: 200,000 points sampled uniformly on it, the mean
nearest-point distance from the samples to the ground points and from the ground points to the
samples, and their average (the issue's surface distance); and by Verdant's quality measure,
the points' point-to-triangle distance and the share of the area farther than two local point
spacings from every point.
"""

from __future__ import annotations

import json
import subprocess
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.driver import Bench, data_dir, time_python

BASELINE = "Verdant terrain (Python)"
VERDANT = Path(__file__).resolve().parents[1] / "bin" / "verdant"
SAMPLES = 200000


def _open3d():
    import open3d

    open3d.utility.set_verbosity_level(open3d.utility.VerbosityLevel.Error)
    return open3d


def _ground_cases(tmp: Path) -> list[tuple[str, Any]]:
    from verdant import _native
    from verdant.core import demo_site, ingest, surface

    cases = []
    autzen = data_dir() / "pdal-autzen" / "autzen_trim.las"
    cloud, report = ingest.read_cloud(autzen)
    ingest.place_in_metres(cloud, report, "auto")
    _, _, ground = surface.terrain(cloud, {"ground": "classified"})
    cases.append(("autzen ground (ASPRS class 2), m", ground))
    demo_site.generate(tmp / "site", seed=7)
    demo, _ = _native.read_cloud(str(tmp / "site" / "drone_lidar.ply"))
    _, _, demo_ground = surface.terrain(demo, {"ground": "filter"})
    cases.append(("demo park ground (SMRF)", demo_ground))
    return cases


def _o3d_points(o3d, cloud) -> Any:
    pcd = o3d.geometry.PointCloud()
    pcd.points = o3d.utility.Vector3dVector(np.asarray(cloud.points, dtype=float))
    return pcd


def _o3d_mesh(o3d, vertices: np.ndarray, triangles: np.ndarray) -> Any:
    return o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(np.asarray(vertices, dtype=float)),
                                     o3d.utility.Vector3iVector(np.asarray(triangles, dtype=np.int32)))


def _open3d_poisson(o3d, cloud) -> Any:
    """The issue's Open3D recipe: normals from 16 neighbours oriented by the consistent tangent
    plane, screened Poisson at depth 8, the vertices of lowest 2 % density removed."""
    pcd = _o3d_points(o3d, cloud)
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(16))
    pcd.orient_normals_consistent_tangent_plane(16)
    poisson, density = o3d.geometry.TriangleMesh.create_from_point_cloud_poisson(pcd, depth=8)
    density = np.asarray(density)
    poisson.remove_vertices_by_mask(density < np.quantile(density, 0.02))
    return poisson


def _distances(o3d, mesh, points, ground) -> dict[str, float]:
    """The issue's surface distance against the points (Open3D's uniform samples both ways) and
    Verdant's quality measure of the same mesh (point-to-triangle distance, area outside the
    support of local spacing), the same for every contender."""
    from verdant import _native

    samples = mesh.sample_points_uniformly(number_of_points=SAMPLES)
    to_points = np.asarray(samples.compute_point_cloud_distance(points))
    to_mesh = np.asarray(points.compute_point_cloud_distance(samples))
    ours = _native.TriangleMesh(np.asarray(mesh.vertices, dtype=np.float32),
                                np.asarray(mesh.triangles, dtype=np.int64), origin=ground.origin)
    q = _native.mesh_quality(ours, ground)
    return {"mesh_to_points_mm": float(to_points.mean() * 1e3),
            "points_to_mesh_mm": float(to_mesh.mean() * 1e3),
            "distance_mm": float((to_points.mean() + to_mesh.mean()) / 2 * 1e3),
            "point_to_triangle_mm": q["mean_distance_m"] * 1e3,
            "fraction_outside_support": q["fraction_outside_support"],
            "manifold": q["manifold"],
            "triangles": int(len(mesh.triangles))}


def _merged_bunny(o3d) -> tuple[Any, Any]:
    """The six scans moved by their ground-truth poses, on a 1 mm voxel grid, no normals; and
    the reference surface bun_zipper.ply."""
    from benchmarks.registration import bunny_truth
    from verdant import _native

    folder = data_dir() / "stanford-bunny-scans"
    clouds = []
    for name in ("bun000.ply", "bun045.ply", "bun090.ply", "bun180.ply", "bun270.ply", "bun315.ply"):
        cloud, _ = _native.read_cloud(str(folder / name))
        _native.transform_cloud(cloud, bunny_truth(name))
        clouds.append(cloud)
    merged, _ = _native.merge_clouds(clouds)
    grid = _native.VoxelGridOptions()
    grid.voxel_size_m = 0.001
    merged, _ = _native.voxel_grid(merged, grid)
    reference = o3d.io.read_triangle_mesh(str(folder / "bun_zipper.ply"))
    return merged, reference


def _surface_distance(o3d, mesh, reference) -> float:
    """The issue's distance between two surfaces: 200,000 uniform samples on each, the mean
    nearest-point distance both ways, averaged."""
    a = mesh.sample_points_uniformly(number_of_points=SAMPLES)
    b = reference.sample_points_uniformly(number_of_points=SAMPLES)
    return float((np.mean(a.compute_point_cloud_distance(b)) + np.mean(b.compute_point_cloud_distance(a))) / 2)


def _figure9(bench: Bench, o3d, scenes: list[tuple[str, Any, Any]]) -> list[dict[str, Any]]:
    """The paper's Fig. 9: every method on the same points, timed and measured alike."""
    from verdant import _native
    from verdant.core.errors import VerdantError

    from verdant.core import surface

    methods = [("screened poisson (Verdant), depth 8", lambda c: surface.screened_poisson(c, {"depth": 8})),
               ("gpt (PCL)", _native.greedy_projection_pcl),
               ("ball-pivoting (CGAL advancing front)", _native.advancing_front_cgal),
               ("poisson (CGAL)", _native.poisson_cgal)]
    rows = []
    for case, cloud, reference in scenes:
        bench.describe_case(case, points=len(cloud))

        def row(name: str, samples: list[float], mesh: Any) -> dict[str, Any]:
            """One evaluation for every method: Verdant's quality measure of the mesh against
            the points, and the distance to the reference surface where there is one."""
            measured = _native.TriangleMesh(np.asarray(mesh.vertices, dtype=np.float32),
                                            np.asarray(mesh.triangles, dtype=np.int64),
                                            origin=cloud.origin)
            q = _native.mesh_quality(measured, cloud)
            out = {"case": case, "method": name, "ms": float(np.median(samples)),
                   "triangles": len(mesh.triangles), "mean_distance_mm": q["mean_distance_m"] * 1e3,
                   "max_distance_mm": q["max_distance_m"] * 1e3,
                   "fraction_outside_support": q["fraction_outside_support"],
                   "manifold": q["manifold"], "watertight": q["watertight"]}
            if reference is not None:
                out["distance_to_reference_mm"] = _surface_distance(o3d, mesh, reference) * 1e3
            return out

        for name, method in methods:
            held: dict[str, Any] = {}

            def ours():
                held["mesh"] = method(cloud)[0]

            try:
                samples = time_python(ours, 1)
            except VerdantError as error:
                rows.append({"case": case, "method": name, "failed": str(error)})
                bench.log(f"  {case:<34} {name:<20} failed: {error}")
                continue
            bench.add(case, name, len(cloud), samples)
            mesh = held["mesh"]
            rows.append(row(name, samples, _o3d_mesh(o3d, mesh.vertices, mesh.triangles)))

        def open3d():
            held["o3d"] = _open3d_poisson(o3d, cloud)

        name = f"Open3D {o3d.__version__} screened Poisson, depth 8"
        samples = time_python(open3d, 1)
        bench.add(case, name, len(cloud), samples)
        rows.append(row(name, samples, held["o3d"]))
    return rows


def _bunny_target(bench: Bench, o3d, merged, reference, tmp: Path) -> dict[str, Any]:
    """The issue's bunny targets: at depth 8, a distance to bun_zipper.ply no worse than
    Open3D's, and the whole command (``bin/verdant mesh``: read, normals, solve, trim, colour,
    measure, write) no slower than Open3D's normals + Poisson from points in memory."""
    from verdant import _native
    from verdant.core import surface

    case = "merged bunny, 1 mm, no normals, depth 8"
    bench.describe_case(case, points=len(merged))
    cloud_file, mesh_file, report_file = tmp / "merged.ply", tmp / "ours.ply", tmp / "ours.json"
    _native.write_ply(merged, str(cloud_file), _native.PlyWriteOptions())
    held: dict[str, Any] = {}

    def command():
        result = subprocess.run([str(VERDANT), "mesh", str(cloud_file), "--out", str(mesh_file), "--depth", "8",
                                 "--units", "m", "--json", str(report_file)],
                                capture_output=True, text=True, encoding="utf-8", check=False)
        if result.returncode != 0:
            raise RuntimeError(f"bin/verdant mesh failed: {result.stderr.strip()}")

    def in_process():
        held["ours"] = surface.screened_poisson(merged, {"depth": 8})

    def open3d():
        held["o3d"] = _open3d_poisson(o3d, merged)

    repeat = max(1, min(bench.repeat, 5))
    rows = {"command": time_python(command, repeat), "in_process": time_python(in_process, repeat),
            "open3d": time_python(open3d, max(1, min(bench.repeat, 3)))}
    bench.add(case, "bin/verdant mesh --depth 8 (whole command)", len(merged), rows["command"])
    bench.add(case, "Verdant screened Poisson (Python, points in memory)", len(merged), rows["in_process"])
    bench.add(case, f"Open3D {o3d.__version__} normals + screened Poisson", len(merged), rows["open3d"])
    mesh, report = held["ours"]
    ours = _o3d_mesh(o3d, mesh.vertices, mesh.triangles)
    out = {
        "case": case,
        "command_ms": float(np.median(rows["command"])),
        "in_process_ms": float(np.median(rows["in_process"])),
        "open3d_ms": float(np.median(rows["open3d"])),
        "distance_mm": _surface_distance(o3d, ours, reference) * 1e3,
        "open3d_distance_mm": _surface_distance(o3d, held["o3d"], reference) * 1e3,
        "triangles": mesh.triangle_count, "open3d_triangles": len(held["o3d"].triangles),
        "phase_ms": report["phase_ms"], "depths": report["depths"],
        "command_report": json.loads(report_file.read_text())["timings_ms"],
    }
    lines = ["| | Verdant | Open3D | target | met |", "| --- | ---: | ---: | --- | --- |",
             f"| distance to bun_zipper.ply, mm | {out['distance_mm']:.3f} | {out['open3d_distance_mm']:.3f} | "
             f"no worse than Open3D | {'yes' if out['distance_mm'] <= out['open3d_distance_mm'] else 'no'} |",
             f"| time, ms (Verdant: the whole command) | {out['command_ms']:.0f} | {out['open3d_ms']:.0f} | "
             f"no slower than Open3D | {'yes' if out['command_ms'] <= out['open3d_ms'] else 'no'} |",
             f"| time, ms (Verdant: points in memory) | {out['in_process_ms']:.0f} | {out['open3d_ms']:.0f} | - | - |",
             f"| triangles | {out['triangles']:,} | {out['open3d_triangles']:,} | - | - |"]
    out["markdown"] = "\n".join(lines)
    bench.log("\nScreened Poisson on the merged bunny, depth 8:\n")
    bench.log(out["markdown"])
    bench.log("phases (ms): " + ", ".join(f"{k} {v:.0f}" for k, v in report["phase_ms"].items()))
    return out


def _autzen_default(bench: Bench) -> dict[str, Any]:
    """The issue's autzen target: `bin/verdant mesh` with default options (screened Poisson,
    depth 8, --trim auto) on the whole park keeps under 1 % of its area outside the support."""
    from verdant.core import surface

    with tempfile.TemporaryDirectory(prefix="verdant-bench-") as tmp:
        held: dict[str, Any] = {}

        def ours():
            held["report"] = surface.mesh_file(data_dir() / "pdal-autzen" / "autzen_trim.las",
                                               Path(tmp) / "autzen.ply")

        samples = time_python(ours, 1)
    report = held["report"]
    case = "autzen, every point, default options"
    bench.describe_case(case, points=report["mesher"]["points_used"])
    bench.add(case, "bin/verdant mesh defaults (Python)", report["mesher"]["points_used"], samples)
    q = report["quality"]
    out = {"case": case, "ms": float(np.median(samples)), "triangles": report["triangles"],
           "triangles_trimmed": report["mesher"]["triangles_trimmed"],
           "fraction_outside_support": q["fraction_outside_support"], "manifold": q["manifold"],
           "mean_distance_m": q["mean_distance_m"]}
    bench.log(f"\nautzen with default options: {out['triangles']:,} triangles "
              f"({out['triangles_trimmed']:,} trimmed), {out['fraction_outside_support'] * 100:.2f} % of the "
              f"area outside the support (target < 1 %), mean distance {out['mean_distance_m'] * 1e3:.0f} mm, "
              f"{out['ms']:.0f} ms")
    return out


def run(bench: Bench) -> None:
    from verdant.core import surface

    o3d = _open3d()
    results = []
    with tempfile.TemporaryDirectory(prefix="verdant-bench-") as tmp:
        for case, ground in _ground_cases(Path(tmp)):
            bench.describe_case(case, points=len(ground))
            held: dict[str, Any] = {}

            def ours():
                held["mesh"] = surface.terrain(ground, {"ground": "all"})[0]

            bench.add(case, BASELINE, len(ground), time_python(ours, bench.repeat))
            points = _o3d_points(o3d, ground)
            mesh = held["mesh"]
            row = {"case": case, "contender": BASELINE,
                   **_distances(o3d, _o3d_mesh(o3d, mesh.vertices, mesh.triangles), points, ground)}
            results.append(row)

            def open3d():
                held["o3d"] = _open3d_poisson(o3d, ground)

            name = f"Open3D {o3d.__version__} screened Poisson, depth 8"
            bench.add(case, name, len(ground), time_python(open3d, max(1, min(bench.repeat, 3))))
            results.append({"case": case, "contender": name,
                            **_distances(o3d, held["o3d"], points, ground)})
    bench.extra["quality"] = results
    lines = ["| case | contender | triangles | distance mm (mean of both ways) | mesh to points mm | "
             "points to mesh mm | points to triangles mm | area outside support | manifold |",
             "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | --- |"]
    for r in results:
        lines.append(f"| {r['case']} | {r['contender']} | {r['triangles']:,} | {r['distance_mm']:.1f} | "
                     f"{r['mesh_to_points_mm']:.1f} | {r['points_to_mesh_mm']:.1f} | "
                     f"{r['point_to_triangle_mm']:.1f} | {r['fraction_outside_support'] * 100:.2f} % | "
                     f"{'yes' if r['manifold'] else 'no'} |")
    bench.extra["quality_markdown"] = "\n".join(lines)
    bench.log("\nSurface distance to the ground points (200,000 samples each way):\n")
    bench.log(bench.extra["quality_markdown"])

    merged, reference = _merged_bunny(o3d)
    with tempfile.TemporaryDirectory(prefix="verdant-bench-") as tmp:
        bench.extra["bunny_target"] = _bunny_target(bench, o3d, merged, reference, Path(tmp))
    bench.extra["autzen_default"] = _autzen_default(bench)
    autzen_ground = None
    with tempfile.TemporaryDirectory(prefix="verdant-bench-") as tmp:
        autzen_ground = _ground_cases(Path(tmp))[0][1]
    rows = _figure9(bench, o3d, [("merged bunny, 1 mm, no normals", merged, reference),
                                 ("autzen ground, m", autzen_ground, None)])
    bench.extra["figure9"] = rows
    lines = ["| case | method | ms | triangles | points to surface mm (mean / max) | "
             "distance to bun_zipper mm | area outside support | manifold | watertight |",
             "| --- | --- | ---: | ---: | ---: | ---: | ---: | --- | --- |"]
    for r in rows:
        if "failed" in r:
            lines.append(f"| {r['case']} | {r['method']} | failed: {r['failed']} | | | | | | |")
            continue
        reference_mm = f"{r['distance_to_reference_mm']:.3f}" if "distance_to_reference_mm" in r else "-"
        lines.append(f"| {r['case']} | {r['method']} | {r['ms']:.0f} | {r['triangles']:,} | "
                     f"{r['mean_distance_mm']:.3f} / {r['max_distance_mm']:.1f} | {reference_mm} | "
                     f"{r['fraction_outside_support'] * 100:.2f} % | {'yes' if r['manifold'] else 'no'} | "
                     f"{'yes' if r['watertight'] else 'no'} |")
    bench.extra["figure9_markdown"] = "\n".join(lines)
    bench.log("\nThe paper's Fig. 9 comparison (one run each):\n")
    bench.log(bench.extra["figure9_markdown"])
