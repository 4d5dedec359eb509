# SPDX-License-Identifier: GPL-3.0-or-later
"""Inside Blender, for ``bench blender``: N plants on a terrain, built three ways and timed to
an evaluated dependency graph.

    blender -b --factory-startup --python-exit-code 1 --python benchmarks/blender_scene.py -- \
        --plants N --contender verdant|objects|scatter --repeat R --json OUT

- verdant: the layout's plants, in the columns the native layout returns, as Verdant instances
  them (planting.instance_plants: one point mesh, a geometry-nodes Instance on Points of the
  asset collection), their heights sampled on the terrain object in the same timing
  (planting.terrain_heights, native);
- verdant-json: the same from layout.json as the layout stage writes it (heights in it): the
  file read and parsed, a record per plant, in the timing;
- objects: one object per plant, each a linked duplicate of its asset's mesh, placed, turned
  and scaled (what a script without instancing does);
- scatter: Blender's own scattering, a geometry-nodes Distribute Points on Faces on the terrain
  at the density that gives N points, and Instance on Points of one asset.

Each timing runs from an empty scene with the terrain to the evaluated dependency graph
(``evaluated_depsgraph_get``, then the plants object's evaluated geometry); the instances are
counted afterwards, outside the timing. Prints one JSON line and writes it to OUT.
"""

from __future__ import annotations

import argparse
import json
import math
import resource
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "addon"))

import bpy  # noqa: E402
import numpy as np  # noqa: E402

import verdant  # noqa: E402
from verdant import planting, scan_objects  # noqa: E402
from verdant.core import assets, surface  # noqa: E402
from verdant.core import layout as core_layout  # noqa: E402
from verdant.core.native import _native  # noqa: E402

ORIGIN = (512000.0, 3500000.0, 0.0)
FORMS = (("tree", "Cinnamomum camphora"), ("tree", "Ginkgo biloba"), ("palm", "Trachycarpus fortunei"),
         ("shrub", "Pittosporum tobira"), ("shrub", "Loropetalum chinense"))


def rss_mb() -> float:
    with open("/proc/self/statm") as stream:
        return int(stream.read().split()[1]) * resource.getpagesize() / 1e6


def terrain(tmp: Path, side: float) -> Path:
    """A rolling terrain mesh of 400 x 400 cells, whatever the site's size (a survey's terrain
    is meshed to what Blender holds, not to the plant count), written as terrain.ply."""
    n = 401
    x, y = np.meshgrid(np.linspace(0, side, n), np.linspace(0, side, n))
    z = 2.0 * np.sin(x / 40.0) + 1.5 * np.cos(y / 55.0)
    points = np.column_stack([x.ravel(), y.ravel(), z.ravel()])
    cloud = _native.PointCloud(points, origin=ORIGIN)
    ply = tmp / "ground.ply"
    _native.write_ply(cloud, str(ply), _native.PlyWriteOptions())
    surface.mesh_file(ply, tmp / "terrain.ply", {"ground": "all", "resolution_m": side / (n - 1)})
    return tmp / "terrain.ply"


def layout_doc(count: int, side: float, seed: int = 1) -> dict:
    rng = np.random.default_rng(seed)
    xy = rng.uniform(0, side, (count, 2))
    kinds = rng.integers(0, len(FORMS), count)
    plants = []
    for (x, y), k, turn in zip(xy, kinds, rng.uniform(0, 360, count)):
        form, name = FORMS[int(k)]
        tree = form in ("tree", "palm")
        crown, height = (8.0, 12.0) if tree else (2.0, 1.5)
        plants.append({"species": name, "form": form, "genus": name.split()[0], "x": float(x),
                       "y": float(y), "z": 0.0, "crown_diameter_m": crown, "height_m": height,
                       "rotation_deg": float(turn), "foliage": "deciduous",
                       "asset": assets.asset_kind(name, form, name.split()[0], "deciduous",
                                                  height, crown)})
    return {"origin": list(ORIGIN), "plants": plants, "existing_trees": []}


def reset(terrain_path: Path) -> bpy.types.Object:
    bpy.ops.wm.read_homefile(use_empty=True)
    mesh = surface.read_mesh(terrain_path)
    return scan_objects.mesh_to_object(bpy.context, mesh, "terrain", terrain_path)


def evaluate(obj: bpy.types.Object | None) -> None:
    depsgraph = bpy.context.evaluated_depsgraph_get()
    if obj is not None:
        obj.evaluated_get(depsgraph)


def columns(doc: dict) -> dict:
    """The layout as the native layout engine returns it: columns, species by index."""
    plants = doc["plants"]
    names = doc["_names"]
    return {"xy": np.array([[p["x"], p["y"]] for p in plants]),
            "species": np.array([names.index(p["species"]) for p in plants], dtype=np.int32),
            "turn": np.radians([p["rotation_deg"] for p in plants]).astype(np.float32)}


def run_verdant(doc: dict, terrain_path: Path, tmp: Path) -> tuple[float, int]:
    """From the layout's columns: heights sampled on the terrain object, the plants object,
    the evaluated instances."""
    ground = reset(terrain_path)
    cols = doc["_columns"]
    started = time.perf_counter()
    site = scan_objects.site_origin(bpy.context.scene)
    z = planting.terrain_heights(ground, cols["xy"] + (np.array(ORIGIN[:2]) - site[:2]))
    z = core_layout.fill_missing_heights(cols["xy"], z) + site[2]
    arrays = planting.point_arrays(np.column_stack([cols["xy"], z]), cols["species"],
                                   cols["turn"], doc["_looks"], doc["_names"])
    obj = planting.instance_plants(bpy.context.scene, np.array(ORIGIN), arrays)
    evaluate(obj)
    ms = (time.perf_counter() - started) * 1e3
    return ms, _instances(obj)


def run_verdant_json(doc: dict, terrain_path: Path, tmp: Path) -> tuple[float, int]:
    """From layout.json as the layout stage writes it (heights already in it): read, parse,
    the plants object, the evaluated instances."""
    reset(terrain_path)
    path = tmp / "layout.json"
    if not path.exists():
        xy = np.array([[p["x"], p["y"]] for p in doc["plants"]]) + np.array(ORIGIN[:2])
        z = core_layout.heights(terrain_path, xy)
        plants = [{**p, "z": float(h)} for p, h in zip(doc["plants"], z)]
        path.write_text(json.dumps({**{k: v for k, v in doc.items() if not k.startswith("_")},
                                    "plants": plants}))
    started = time.perf_counter()
    obj = planting.instance_layout(bpy.context.scene, path)
    evaluate(obj)
    ms = (time.perf_counter() - started) * 1e3
    return ms, _instances(obj)


def run_objects(doc: dict, terrain_path: Path, tmp: Path) -> tuple[float, int]:
    reset(terrain_path)
    started = time.perf_counter()
    xy = np.array([[p["x"], p["y"]] for p in doc["plants"]]) + np.array(ORIGIN[:2])
    z = core_layout.heights(terrain_path, xy)
    proxies = planting._version(planting.asset_collection(bpy.context.scene),
                                planting.PROXY_COLLECTION)
    meshes = {obj["verdant_asset"]: obj.data for obj in proxies.objects if not obj["verdant_bare"]}
    site = scan_objects.site_origin(bpy.context.scene)
    target = bpy.data.collections.new("Plants")
    bpy.context.scene.collection.children.link(target)
    for p, h in zip(doc["plants"], z):
        obj = bpy.data.objects.new(p["species"], meshes[p["asset"]])
        obj.location = (p["x"], p["y"], float(h) - site[2])
        obj.rotation_euler = (0.0, 0.0, math.radians(p["rotation_deg"]))
        obj.scale = (p["crown_diameter_m"], p["crown_diameter_m"], p["height_m"])
        target.objects.link(obj)
    evaluate(None)
    ms = (time.perf_counter() - started) * 1e3
    return ms, len(target.objects)


def run_scatter(doc: dict, terrain_path: Path, tmp: Path) -> tuple[float, int]:
    ground = reset(terrain_path)
    started = time.perf_counter()
    asset = sorted(planting._version(planting.asset_collection(bpy.context.scene),
                                     planting.PROXY_COLLECTION).objects, key=lambda o: o.name)[0]
    group = bpy.data.node_groups.new("Scatter", "GeometryNodeTree")
    scan_objects._new_group_socket(group, "INPUT", "NodeSocketGeometry", "Geometry")
    scan_objects._new_group_socket(group, "OUTPUT", "NodeSocketGeometry", "Geometry")
    nodes, links = group.nodes, group.links
    group_in, group_out = nodes.new("NodeGroupInput"), nodes.new("NodeGroupOutput")
    distribute = nodes.new("GeometryNodeDistributePointsOnFaces")
    area = sum(p.area for p in ground.data.polygons)
    distribute.inputs["Density"].default_value = len(doc["plants"]) / area
    info = nodes.new("GeometryNodeObjectInfo")
    info.inputs["Object"].default_value = asset
    instance = nodes.new("GeometryNodeInstanceOnPoints")
    join = nodes.new("GeometryNodeJoinGeometry")
    links.new(group_in.outputs["Geometry"], distribute.inputs["Mesh"])
    links.new(distribute.outputs["Points"], instance.inputs["Points"])
    links.new(info.outputs["Geometry"], instance.inputs["Instance"])
    links.new(group_in.outputs["Geometry"], join.inputs["Geometry"])
    links.new(instance.outputs["Instances"], join.inputs["Geometry"])
    links.new(join.outputs["Geometry"], group_out.inputs["Geometry"])
    modifier = ground.modifiers.new("Scatter", "NODES")
    modifier.node_group = group
    evaluate(ground)
    ms = (time.perf_counter() - started) * 1e3
    return ms, _instances(ground)


def _instances(obj: bpy.types.Object) -> int:
    """Instances on the evaluated object, from its geometry (not a Python loop per instance)."""
    depsgraph = bpy.context.evaluated_depsgraph_get()
    evaluated = obj.evaluated_get(depsgraph)
    count = 0
    for inst in depsgraph.object_instances:
        if inst.is_instance and inst.parent is not None and inst.parent.original == obj:
            count += 1
    del evaluated
    return count


RUNS = {"verdant": run_verdant, "verdant-json": run_verdant_json, "objects": run_objects,
        "scatter": run_scatter}


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="blender_scene")
    parser.add_argument("--plants", type=int, required=True)
    parser.add_argument("--contender", choices=tuple(RUNS), required=True)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--json", required=True)
    args = parser.parse_args(argv)
    verdant.register()
    side = max(100.0, math.sqrt(args.plants * 40.0))  # 40 m2 of site per plant
    with tempfile.TemporaryDirectory(prefix="verdant-bench-") as folder:
        tmp = Path(folder)
        terrain_path = terrain(tmp, side)
        doc = layout_doc(args.plants, side)
        # The species' looks as the layout stage gives them (once per species, untimed).
        table = assets.layout_looks(doc)
        doc["_looks"], doc["_names"] = table["looks"], table["species_names"]
        doc["_columns"] = columns(doc)
        base = rss_mb()
        samples, count, peak = [], 0, 0.0
        for k in range(args.repeat + 1):  # the first is the warm-up
            ms, count = RUNS[args.contender](doc, terrain_path, tmp)
            peak = max(peak, rss_mb() - base)
            if k:
                samples.append(ms)
    result = {"plants": args.plants, "contender": args.contender, "samples_ms": samples,
              "instances": count, "memory_mb": round(peak, 1), "site_m": round(side, 1)}
    Path(args.json).write_text(json.dumps(result))
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []))
