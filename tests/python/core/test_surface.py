# SPDX-License-Identifier: GPL-3.0-or-later
"""verdant.core.surface and `bin/verdant mesh`: options, the terrain on known ground, the report
and its quality figures, bad input, and real airborne LiDAR."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

from datasets import shared_file
from verdant.core import surface
from verdant.core.errors import UsageError
from verdant.core.native import _native

ROOT = Path(__file__).resolve().parents[3]
VERDANT = ROOT / "bin" / "verdant"


def verdant(*args) -> subprocess.CompletedProcess:
    return subprocess.run([str(VERDANT), *map(str, args)], capture_output=True, text=True, encoding="utf-8",
                          timeout=600)


def hill(n: int = 40000, seed: int = 2) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x, y = rng.uniform(0, 30, n), rng.uniform(0, 20, n)
    return np.column_stack([x, y, height(x, y)])


def height(x, y):
    return 2.0 * np.exp(-((x - 15) ** 2 + (y - 10) ** 2) / 40.0) + 0.05 * x


def write_cloud(path: Path, points: np.ndarray, colours=None, origin=(0.0, 0.0, 0.0)) -> Path:
    cloud = _native.PointCloud(points - np.asarray(origin), colors=colours, origin=origin)
    _native.write_ply(cloud, str(path), _native.PlyWriteOptions())
    return path


@pytest.mark.parametrize("key, value, words", [
    ("method", "marching-cubes", "not one of"),
    ("ground", "soil", "not one of"),
    ("resolution_m", -1.0, "at least 0"),
    ("smoothing", float("inf"), "smoothing must be"),
    ("colour_neighbours", 0, "at least 1"),
    ("depth", 13, "depth must be an integer from 2 to 12"),
    ("depth", 7.5, "depth must be an integer"),
    ("trim", "tidy", "not one of"),
    ("boundary", "periodic", "not one of"),
    ("samples_per_node", 0, "above 0"),
    ("screening", -1.0, "at least 0"),
    ("iso", 0.5, "unknown mesh option"),
])
def test_bad_options_name_the_key(key, value, words):
    with pytest.raises(UsageError, match=words):
        surface.check_options({key: value})


def test_terrain_follows_a_known_hill_and_keeps_the_origin():
    origin = (400000.0, 5000000.0, 200.0)
    points = hill() + origin
    cloud = _native.PointCloud(points - origin, origin=origin)
    mesh, report, ground = surface.terrain(cloud, {"ground": "all", "resolution_m": 0.5})
    assert report["ground_source"] == "all points" and len(ground) == len(cloud)
    assert tuple(mesh.origin) == origin
    v = mesh.vertices.astype(float) + origin
    error = v[:, 2] - origin[2] - height(v[:, 0] - origin[0], v[:, 1] - origin[1])
    # Bilinear over 0.5 m cells of a 2 m hill: the curvature costs a few millimetres.
    assert np.sqrt(np.mean(error ** 2)) < 0.01
    q = surface.quality(mesh, cloud)
    assert q["mean_distance_m"] < 0.01 and q["manifold"] and not q["watertight"]
    assert q["fraction_outside_support"] < 0.01


def test_height_error_against_the_true_surface():
    origin = (400000.0, 5000000.0, 200.0)
    cloud = _native.PointCloud(hill(), origin=origin)
    mesh, _, _ = surface.terrain(cloud, {"ground": "all", "resolution_m": 0.5})
    rng = np.random.default_rng(4)
    x, y = rng.uniform(1, 29, 500), rng.uniform(1, 19, 500)
    truth = np.column_stack([x, y, height(x, y)])
    # Known answer: the hill's own heights, then the same raised 0.1 m (the mesh 0.1 m low).
    exact = surface.height_error(mesh, _native.PointCloud(truth, origin=origin))
    assert exact["covered"] == 500 and exact["mean_abs_error_m"] < 0.01
    raised = truth + [0.0, 0.0, 0.1]
    low = surface.height_error(mesh, _native.PointCloud(raised, origin=origin))
    assert low["mean_error_m"] == pytest.approx(-0.1, abs=0.01)
    assert low["rmse_m"] == pytest.approx(0.1, abs=0.01)
    # Points beyond the mesh are counted, not scored; a reference elsewhere is refused.
    beyond = np.vstack([truth, [[100.0, 100.0, 0.0]]])
    assert surface.height_error(mesh, _native.PointCloud(beyond, origin=origin))["covered"] == 500
    with pytest.raises(UsageError, match="nowhere under the mesh"):
        surface.height_error(mesh, _native.PointCloud(truth + [1000.0, 0.0, 0.0], origin=origin))


def test_cli_mesh_writes_ply_and_obj_with_the_report(tmp_path):
    rng = np.random.default_rng(4)
    points = hill(20000)
    colours = rng.integers(0, 255, (len(points), 3), dtype=np.uint8)
    cloud = write_cloud(tmp_path / "site.ply", points, colours)
    result = verdant("mesh", cloud, "--method", "terrain", "--ground", "all", "--units", "m",
                     "--out", tmp_path / "terrain.ply", "--json", tmp_path / "r.json")
    assert result.returncode == 0, result.stderr
    report = json.loads((tmp_path / "r.json").read_text())
    for key in ("vertices", "triangles", "has_color", "quality", "terrain", "timings_ms", "outputs"):
        assert key in report, key
    for key in ("mean_distance_m", "max_distance_m", "area_outside_support_m2", "boundary_length_m",
                "manifold", "watertight", "triangles"):
        assert key in report["quality"], key
    assert report["has_color"] and report["units"] == "m"
    header = (tmp_path / "terrain.ply").read_bytes()[:600].decode("latin-1")
    assert "element face" in header and "property uchar red" in header
    assert "property float confidence" in header
    obj = verdant("mesh", cloud, "--method", "terrain", "--ground", "all", "--out", tmp_path / "terrain.obj")
    assert obj.returncode == 0, obj.stderr
    text = (tmp_path / "terrain.obj").read_text()
    assert "# verdant_origin" in text and text.count("\nf ") == report["triangles"]


@pytest.mark.parametrize("args, status, words", [
    (["--out", "x.stl"], 2, "give a .ply or .obj file name"),
    (["--out", "x.ply", "--method", "marching-cubes"], 2, "invalid choice"),
    (["--out", "x.ply", "--resolution", "-2"], 2, "resolution_m must be"),
    (["--out", "x.ply", "--method", "terrain", "--ground", "classified"], 1,
     "no point is classified as ground"),
    (["--out", "x.ply", "--method", "terrain", "--resolution", "0.00001", "--ground", "all"], 1,
     "use a resolution of at least"),
    (["--out", "x.ply", "--depth", "1"], 2, "depth must be an integer from 2 to 12"),
    (["--out", "x.ply", "--trim", "tidy"], 2, "invalid choice"),
])
def test_cli_mesh_bad_input(tmp_path, args, status, words):
    cloud = write_cloud(tmp_path / "site.ply", hill(3000))
    result = verdant("mesh", cloud, *[str(tmp_path / a) if a.startswith("x.") else a for a in args])
    assert result.returncode == status, result.stderr
    assert words in result.stderr and "Traceback" not in result.stderr
    assert not list(tmp_path.glob("x.*"))


def test_too_few_points_is_a_clear_error(tmp_path):
    cloud = write_cloud(tmp_path / "two.ply", np.array([[0.0, 0, 0], [1, 1, 0]]))
    result = verdant("mesh", cloud, "--method", "terrain", "--ground", "all", "--out", tmp_path / "m.ply")
    assert result.returncode == 1 and "a terrain needs at least 3" in result.stderr
    result = verdant("mesh", cloud, "--out", tmp_path / "m.ply")
    assert result.returncode == 1 and "screened Poisson needs at least 32 points" in result.stderr
    assert not (tmp_path / "m.ply").exists()


def test_autzen_terrain_from_its_ground_class(tmp_path):
    report = surface.mesh_file(shared_file("pdal-autzen/autzen_trim.las"), tmp_path / "a.ply",
                               {"method": "terrain"})
    assert report["units"] == "m"  # converted from the file's feet
    assert report["terrain"]["ground_source"] == "classification"
    q = report["quality"]
    assert q["mean_distance_m"] < 0.1 and q["manifold"]  # corners split, see split_vertices
    assert report["has_color"]  # the LAS carries RGB: the terrain takes the ground's colours
    assert (tmp_path / "a.ply").is_file()


def test_autzen_with_default_options_stays_on_its_data(tmp_path):
    # The target: the whole park (ground, trees, roofs) by the default method, screened
    # Poisson trimmed automatically, keeps under 1 % of its area outside the data's support.
    report = surface.mesh_file(shared_file("pdal-autzen/autzen_trim.las"), tmp_path / "a.ply")
    assert report["method"] == "screened-poisson" and report["options"]["trim"] == "auto"
    mesher, q = report["mesher"], report["quality"]
    assert mesher["solver_converged"] and mesher["normals_estimated"]
    assert mesher["triangles_trimmed"] > 0
    assert q["fraction_outside_support"] < 0.01 and q["manifold"]
    assert report["has_color"]


def test_read_mesh_round_trips_what_mesh_writes(tmp_path):
    origin = (600000.0, 3000000.0, 5.0)
    cloud = write_cloud(tmp_path / "site.ply", hill(5000) + origin,
                        np.full((5000, 3), 90, dtype=np.uint8), origin=origin)
    surface.mesh_file(cloud, tmp_path / "m.ply", {"method": "terrain", "ground": "all"})
    mesh = surface.read_mesh(tmp_path / "m.ply")
    assert mesh["origin"] == list(origin)
    assert mesh["triangles"].dtype == np.uint32 and mesh["triangles"].shape[1] == 3
    assert (mesh["colors"] == 90).all() and mesh["confidence"].max() <= 1.0
    truncated = tmp_path / "cut.ply"
    truncated.write_bytes((tmp_path / "m.ply").read_bytes()[:-7])
    with pytest.raises(ValueError, match="ends inside the faces"):
        surface.read_mesh(truncated)


def test_scene_mesh_stage_meshes_the_ingested_clouds(tmp_path):
    from verdant.core import pipeline
    from verdant.core.errors import SceneError
    from verdant.core.scene import load_scene

    write_cloud(tmp_path / "a.ply", hill(6000, seed=5))
    write_cloud(tmp_path / "b.ply", hill(6000, seed=6))
    scene_file = tmp_path / "s.toml"
    scene_file.write_text('[ingest]\ninputs = ["a.ply", "b.ply"]\nunits = "m"\n'
                          '[mesh]\nground = "all"\nresolution_m = 0.5\n')
    report = pipeline.run(load_scene(scene_file), tmp_path / "out")
    mesh = report["stages"]["mesh"]
    assert mesh["terrain"]["ground_points"] == 12000  # both clouds, merged
    assert (tmp_path / "out" / "mesh" / "terrain.ply").is_file()
    assert (tmp_path / "out" / "mesh" / "options.json").is_file()
    lonely = tmp_path / "m.toml"
    lonely.write_text('[mesh]\nground = "all"\n')
    with pytest.raises(SceneError, match=r"needs clouds: add an \[ingest\] section"):
        pipeline.run(load_scene(lonely), tmp_path / "out2")
    bad = tmp_path / "bad.toml"
    bad.write_text('[ingest]\ninputs = ["a.ply"]\n[mesh]\nresolution_m = -3\n')
    with pytest.raises(SceneError, match="resolution_m"):
        load_scene(bad)


def test_scene_mesh_stage_takes_screened_poissons_options(tmp_path):
    from verdant.core import pipeline
    from verdant.core.errors import SceneError
    from verdant.core.scene import load_scene

    write_cloud(tmp_path / "a.ply", hill(8000, seed=5))
    scene_file = tmp_path / "s.toml"
    scene_file.write_text('[ingest]\ninputs = ["a.ply"]\nunits = "m"\n'
                          '[mesh]\nmethod = "screened-poisson"\ndepth = 6\nboundary = "dirichlet"\n'
                          'samples_per_node = 3.0\nscreening = 8.0\n')
    report = pipeline.run(load_scene(scene_file), tmp_path / "out")["stages"]["mesh"]
    assert report["method"] == "screened-poisson"
    assert [d["depth"] for d in report["mesher"]["depths"]] == [5, 6]
    assert report["options"]["boundary"] == "dirichlet" and report["options"]["screening"] == 8.0
    assert report["options"]["samples_per_node"] == 3.0
    assert report["quality"]["fraction_outside_support"] < 0.01  # trimmed by default
    bad = tmp_path / "bad.toml"
    bad.write_text('[ingest]\ninputs = ["a.ply"]\n[mesh]\nmethod = "screened-poisson"\ndepth = 13\n')
    with pytest.raises(SceneError, match="depth"):
        load_scene(bad)


def sphere_points(n: int = 2000) -> np.ndarray:
    i = np.arange(n) + 0.5
    z = 1 - 2 * i / n
    r = np.sqrt(1 - z * z)
    a = np.pi * (3 - np.sqrt(5)) * i
    return np.column_stack([r * np.cos(a), r * np.sin(a), z])


@pytest.mark.parametrize("method", ["poisson", "gpt", "ball-pivoting"])
def test_cli_comparison_methods_mesh_a_sphere(tmp_path, method):
    cloud = write_cloud(tmp_path / "ball.ply", sphere_points(), np.full((2000, 3), 200, np.uint8))
    result = verdant("mesh", cloud, "--method", method, "--units", "m",
                     "--out", tmp_path / "ball_mesh.ply", "--json", tmp_path / "r.json")
    assert result.returncode == 0, result.stderr
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["method"] == method and report["triangles"] > 200
    # Poisson and greedy projection need normals, and the cloud had none; the rolling ball not.
    needs_normals = method != "ball-pivoting"
    assert report["mesher"]["normals_estimated"] is needs_normals
    assert ("no normals" in result.stderr) is needs_normals
    assert report["quality"]["mean_distance_m"] < 0.02
    mesh = surface.read_mesh(tmp_path / "ball_mesh.ply")
    assert (mesh["colors"] == 200).all()


def test_cli_screened_poisson_closes_a_sphere_or_trims_it(tmp_path):
    cloud = write_cloud(tmp_path / "ball.ply", sphere_points(4000), np.full((4000, 3), 120, np.uint8))
    result = verdant("mesh", cloud, "--units", "m", "--depth", "6", "--trim", "none",
                     "--out", tmp_path / "closed.ply", "--json", tmp_path / "closed.json")
    assert result.returncode == 0, result.stderr
    assert "screened Poisson, depth 6" in result.stdout and "no normals" in result.stderr
    closed = json.loads((tmp_path / "closed.json").read_text())
    assert closed["method"] == "screened-poisson" and closed["quality"]["watertight"]
    assert [d["depth"] for d in closed["mesher"]["depths"]] == [5, 6]
    assert all(d["converged"] for d in closed["mesher"]["depths"])
    assert closed["mesher"]["triangles_trimmed"] == 0
    mesh = surface.read_mesh(tmp_path / "closed.ply")
    radius = np.linalg.norm(mesh["vertices"].astype(float), axis=1)
    assert np.abs(radius - 1).max() < 0.01 and (mesh["colors"] == 120).all()
    # The sphere is all data: trimming takes almost nothing from it.
    result = verdant("mesh", cloud, "--units", "m", "--depth", "6", "--boundary", "dirichlet",
                     "--out", tmp_path / "trimmed.ply", "--json", tmp_path / "trimmed.json")
    assert result.returncode == 0, result.stderr
    trimmed = json.loads((tmp_path / "trimmed.json").read_text())
    assert trimmed["triangles"] > 0.99 * closed["triangles"]


def test_normals_that_disagree_or_point_inward_are_said_so(tmp_path):
    points = sphere_points(4000)
    rng = np.random.default_rng(3)
    signs = np.where(rng.random(len(points)) < 0.5, -1.0, 1.0)[:, None]
    for name, normals, words in (("mixed", points * signs, "pointed against their neighbours'"),
                                 ("inward", -points, "all point inward")):
        cloud = tmp_path / f"{name}.ply"
        _native.write_ply(_native.PointCloud(points, normals=normals), str(cloud), _native.PlyWriteOptions())
        result = verdant("mesh", cloud, "--units", "m", "--depth", "6", "--trim", "none",
                         "--out", tmp_path / f"{name}_mesh.ply", "--json", tmp_path / f"{name}.json")
        assert result.returncode == 0, result.stderr
        assert words in result.stderr and "had no normals" not in result.stderr
        report = json.loads((tmp_path / f"{name}.json").read_text())
        assert report["quality"]["watertight"]
        mesh = surface.read_mesh(tmp_path / f"{name}_mesh.ply")
        assert np.abs(np.linalg.norm(mesh["vertices"].astype(float), axis=1) - 1).max() < 0.01


def test_screened_poisson_of_open_ground_is_trimmed_to_it(tmp_path):
    # A one-sided hill: Poisson closes it into a slab; --trim auto keeps the hill alone.
    cloud = write_cloud(tmp_path / "hill.ply", hill(20000))
    report = surface.mesh_file(cloud, tmp_path / "m.ply", {"depth": 7}, units="m")
    q = report["quality"]
    assert q["fraction_outside_support"] < 0.01 and q["manifold"] and not q["watertight"]
    assert q["area_m2"] == pytest.approx(600, rel=0.08)  # 30 m x 20 m, a gentle hill
    assert q["mean_distance_m"] < 0.05


def test_poisson_refuses_an_open_one_sided_cloud(tmp_path):
    # CGAL's surface mesher never finishes (or asserts) on open ground: refused up front, with
    # the way out, and no mesh written.
    from verdant.core.errors import VerdantError

    rng = np.random.default_rng(1)
    flat = np.column_stack([rng.uniform(0, 10, 2000), rng.uniform(0, 10, 2000),
                            0.01 * rng.normal(size=2000)])
    cloud = write_cloud(tmp_path / "flat.ply", flat)
    with pytest.raises(VerdantError, match="open, one-sided surface.*suit --method terrain"):
        surface.mesh_file(cloud, tmp_path / "poisson.ply", {"method": "poisson"}, units="m")
    assert not (tmp_path / "poisson.ply").exists()
