# SPDX-License-Identifier: GPL-3.0-or-later
"""verdant.core.site and `bin/verdant site`: site plans into zones, root protection zones,
projection of longitude/latitude plans, and bad plans."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from verdant.core import demo_site, site
from verdant.core.errors import FormatError
from verdant.core.native import _native


def square(x0, y0, side):
    return [[x0, y0], [x0 + side, y0], [x0 + side, y0 + side], [x0, y0 + side], [x0, y0]]


def plan(tmp_path, features, crs="EPSG:32651", name="plan.geojson"):
    doc = {"type": "FeatureCollection", "features": features}
    if crs:
        doc["crs"] = {"type": "name", "properties": {"name": f"urn:ogc:def:crs:{crs.replace(':', '::')}"}}
    path = tmp_path / name
    path.write_text(json.dumps(doc))
    return path


def polygon(zone, ring, key="zone"):
    return {"type": "Feature", "properties": {key: zone},
            "geometry": {"type": "Polygon", "coordinates": [ring]}}


def test_known_areas_and_labels(tmp_path):
    path = plan(tmp_path, [polygon("grass", square(500000, 3500000, 20)),
                           polygon("building", square(500000, 3500000, 5)),
                           polygon("pond", square(500010, 3500010, 4))])
    report = site.site_file(path, tmp_path / "zones.json", site.default_options())
    assert report["area_m2"]["lawn"] == pytest.approx(400 - 25 - 16)
    assert report["area_m2"]["building"] == 25 and report["area_m2"]["water"] == 16
    zones = site.read_zones(tmp_path / "zones.json")
    assert zones["units"] == "m" and zones["crs"] == "EPSG:32651"
    assert zones["origin"] == [500000.0, 3500000.0]
    assert zones["_grid"].shape == (40, 40)


def test_existing_tree_gets_its_root_protection_zone(tmp_path):
    tree = {"type": "Feature", "properties": {"zone": "tree", "trunk_diameter_m": 0.25,
                                              "crown_diameter_m": 6},
            "geometry": {"type": "Point", "coordinates": [500010, 3500010]}}
    path = plan(tmp_path, [polygon("lawn", square(500000, 3500000, 20)), tree])
    report = site.site_file(path, tmp_path / "zones.json", {**site.default_options(),
                                                              "cell_size_m": 0.25})
    # BS 5837: radius 12 x trunk diameter = 3 m, so pi 3^2 m2 of the lawn is protected.
    assert report["area_m2"]["tree"] == pytest.approx(math.pi * 9, rel=0.03)
    zones = json.loads((tmp_path / "zones.json").read_text())
    assert zones["trees"][0]["protection_radius_m"] == pytest.approx(3.0)


def test_longitude_latitude_plan_is_projected_to_utm(tmp_path):
    # About 100 m x 100 m near Wuxi (UTM zone 51N).
    lon, lat = 120.3, 31.57
    dlon = 100 / (111320 * math.cos(math.radians(lat)))
    dlat = 100 / 110574
    ring = [[lon, lat], [lon + dlon, lat], [lon + dlon, lat + dlat], [lon, lat + dlat], [lon, lat]]
    path = plan(tmp_path, [polygon("lawn", ring)], crs=None)
    report = site.site_file(path, tmp_path / "zones.json", {**site.default_options(),
                                                              "cell_size_m": 1.0})
    assert report["crs"] == "EPSG:32651" and report["units"] == "m"
    assert report["area_m2"]["lawn"] == pytest.approx(10000, rel=0.02)


def test_demo_site_plan(tmp_path):
    demo_site.generate(tmp_path, seed=7, density_per_m2=2.0)
    report = site.site_file(tmp_path / "site_plan.geojson", tmp_path / "zones.json",
                            site.default_options())
    truth = json.loads((tmp_path / "site_truth.json").read_text())
    x0, y0, x1, y1 = (*truth["building"]["polygon"][0], *truth["building"]["polygon"][2])
    assert report["area_m2"]["building"] == pytest.approx((x1 - x0) * (y1 - y0), rel=0.02)
    rx, ry = truth["pond"]["radii"]
    assert report["area_m2"]["water"] == pytest.approx(math.pi * rx * ry, rel=0.03)
    assert report["trees"] == 4


@pytest.mark.parametrize("features, message", [
    ([polygon("lava", square(0, 0, 10))], "zone 'lava' is not one Verdant knows"),
    ([polygon("lawn", square(0, 0, 10), key="colour")], "no zone property"),
    ([], "holds no polygons"),
    ([{"type": "Feature", "properties": {"zone": "building"},
       "geometry": {"type": "Point", "coordinates": [1, 1]}}], "a point is an existing tree"),
    ([polygon("lawn", square(0, 0, 10)),
      {"type": "Feature", "properties": {"zone": "tree"},
       "geometry": {"type": "Point", "coordinates": [1, 1]}}], "needs crown_diameter_m"),
])
def test_bad_plans_are_refused(tmp_path, features, message):
    path = plan(tmp_path, features)
    with pytest.raises(FormatError, match=message):
        site.site_file(path, tmp_path / "zones.json", site.default_options())
    assert not (tmp_path / "zones.json").exists()


def test_self_intersecting_polygon_is_refused(tmp_path):
    bowtie = [[0, 0], [10, 10], [10, 0], [0, 10], [0, 0]]
    path = plan(tmp_path, [polygon("lawn", bowtie)])
    with pytest.raises(ValueError, match="crosses itself"):
        site.site_file(path, tmp_path / "zones.json", site.default_options())


def test_zones_json_with_unknown_labels_or_wrong_size(tmp_path):
    good = {"units": "m", "crs": None, "origin": [0, 0], "cell_size": 1.0, "width": 2,
            "height": 2, "labels": ["lawn", "building"], "cells": [0, 1, 0, 0]}
    path = tmp_path / "z.json"
    path.write_text(json.dumps({**good, "labels": ["lawn", "volcano"]}))
    with pytest.raises(FormatError, match="unknown zone labels volcano"):
        site.read_zones(path)
    path.write_text(json.dumps({**good, "cells": [0, 1, 0]}))
    with pytest.raises(FormatError, match="not width x height"):
        site.read_zones(path)
    path.write_text(json.dumps(good))
    zones = site.read_zones(path)
    assert np.array_equal(zones["_grid"], [[0, 1], [0, 0]])


def recall(zones, truth, name, also=()):
    wanted = truth == site.LABELS.index(name)
    got = np.isin(zones["_grid"][wanted], [site.LABELS.index(n) for n in (name, *also)])
    return float(got.mean())


def test_classified_demo_scan_against_its_truth(tmp_path):
    demo_site.generate(tmp_path, seed=7, density_per_m2=40.0)
    report = site.site_file(tmp_path / "drone_lidar.ply", tmp_path / "zones.json",
                            site.default_options())
    zones = site.read_zones(tmp_path / "zones.json")
    truth_doc = json.loads((tmp_path / "site_truth.json").read_text())
    truth = demo_site.truth_labels(zones, truth_doc)
    # Lawn under an existing tree is protected (zone tree), not lost.
    assert recall(zones, truth, "lawn", also=("tree",)) >= 0.95
    assert recall(zones, truth, "building") >= 0.9
    assert recall(zones, truth, "path") >= 0.6
    assert recall(zones, truth, "water") >= 0.5
    assert report["trees"] == 4
    found = zones["trees"]
    for t in truth_doc["trees"]:
        x, y = t["x"] + truth_doc["origin"][0], t["y"] + truth_doc["origin"][1]
        near = min(found, key=lambda f: math.hypot(f["x"] - x, f["y"] - y))
        assert math.hypot(near["x"] - x, near["y"] - y) < 1.0
        assert near["crown_diameter_m"] == pytest.approx(2 * t["crown_radius_m"], rel=0.25)


def test_classified_airborne_lidar_ground_against_the_files_classes(tmp_path):
    from datasets import shared_file
    from verdant.core.native import _native

    cloud, _ = _native.read_cloud(str(shared_file("pdal-autzen/autzen_trim.las")))
    classes = np.asarray(cloud.classification)
    # Hide the file's classes so the ground filter decides; score it against them.
    stripped = _native.PointCloud(np.asarray(cloud.points), colors=np.asarray(cloud.colors),
                                  origin=tuple(cloud.origin))
    path = tmp_path / "autzen.ply"
    _native.write_ply(stripped, str(path), _native.PlyWriteOptions())
    site.site_file(path, tmp_path / "zones.json", {**site.default_options(), "units": "ft"})
    zones = site.read_zones(tmp_path / "zones.json")
    xy = (np.asarray(cloud.points)[:, :2] + np.asarray(cloud.origin)[:2]) * 0.3048
    cell = zones["cell_size"]
    c = np.clip(((xy[:, 0] - zones["origin"][0]) / cell).astype(int), 0, zones["width"] - 1)
    r = np.clip(((xy[:, 1] - zones["origin"][1]) / cell).astype(int), 0, zones["height"] - 1)
    labels = zones["_grid"][r, c]
    ground_labels = [site.LABELS.index(n) for n in ("lawn", "path", "paving", "road", "water",
                                                   "steep", "tree")]
    ground_points = classes == 2
    assert np.isin(labels[ground_points], ground_labels).mean() >= 0.9
    assert len(zones["trees"]) > 20


def test_river_with_returns_is_zoned_water_in_colourless_lidar(tmp_path):
    # Real data: Topography.las (lidR) has a river whose surface returned the beam (class 9) and
    # no colour, so only its level, smooth surface tells it from the ground round it.
    from datasets import shared_file
    from verdant.core.native import _native

    cloud, _ = _native.read_cloud(str(shared_file("lidr-extdata/Topography.las")))
    classes = np.asarray(cloud.classification)
    stripped = _native.PointCloud(np.asarray(cloud.points), origin=tuple(cloud.origin))
    path = tmp_path / "topography.ply"
    _native.write_ply(stripped, str(path), _native.PlyWriteOptions())
    site.site_file(path, tmp_path / "zones.json", site.default_options())
    zones = site.read_zones(tmp_path / "zones.json")
    xy = np.asarray(cloud.points)[:, :2] + np.asarray(cloud.origin)[:2]
    cell = zones["cell_size"]
    c = np.clip(((xy[:, 0] - zones["origin"][0]) / cell).astype(int), 0, zones["width"] - 1)
    r = np.clip(((xy[:, 1] - zones["origin"][1]) / cell).astype(int), 0, zones["height"] - 1)
    zoned_water = zones["_grid"][r, c] == site.LABELS.index("water")
    water = classes == 9
    assert zoned_water[water].mean() >= 0.8  # recall
    assert water[zoned_water].mean() >= 0.95  # precision: the banks stay ground


def test_buildings_stand_on_their_footprints_at_the_surveyed_height():
    # Known answer: a 10 x 8 m footprint whose roof points are 6 m above ground at 100 m.
    plan = [([[0, 0], [30, 0], [30, 30], [0, 30]], [], site.LABELS.index("lawn")),
            ([[10, 10], [20, 10], [20, 18], [10, 18]], [], site.LABELS.index("building"))]
    grid = _native.rasterize_zones([(np.array(o, float), h, k) for o, h, k in plan], 0.5,
                                   site.LABELS.index("outside"))
    doc = {"_grid": np.asarray(grid.cells).reshape(grid.height, grid.width),
           "origin": [grid.origin_x, grid.origin_y], "cell_size": 0.5}
    rng = np.random.default_rng(1)
    xy = rng.uniform(0, 30, (20000, 2))
    roof = (xy[:, 0] > 10) & (xy[:, 0] < 20) & (xy[:, 1] > 10) & (xy[:, 1] < 18)
    z = np.where(roof, 106.0, 100.0) + rng.normal(0, 0.02, len(xy))
    cloud = _native.PointCloud(np.column_stack([xy, z - 100.0]).astype(np.float32),
                               origin=(500000.0, 4000000.0, 100.0))
    doc["origin"] = [doc["origin"][0] + 500000.0, doc["origin"][1] + 4000000.0]
    blocks = site.buildings(doc, [cloud])
    assert len(blocks) == 1
    b = blocks[0]
    assert b["top_z"] == pytest.approx(106.0, abs=0.1) and b["base_z"] == pytest.approx(100.0, abs=0.1)
    ring = np.asarray(b["outline"]) - [500000.0, 4000000.0]
    assert ring.min(axis=0) == pytest.approx([10, 10], abs=0.3)
    assert ring.max(axis=0) == pytest.approx([20, 18], abs=0.3)
    # No survey point on it: its height is unknown and it is left out.
    bare = _native.PointCloud(np.column_stack([xy[~roof], z[~roof] - 100.0]).astype(np.float32),
                              origin=(500000.0, 4000000.0, 100.0))
    assert site.buildings(doc, [bare]) == []
