# SPDX-License-Identifier: GPL-3.0-or-later
"""verdant.core.layout and `bin/verdant layout`: layout.json read back and its canopy rules
recounted from the file alone, same seed same bytes, terrain heights, and bad input."""

from __future__ import annotations

import json
import math
import subprocess
from pathlib import Path

import numpy as np
import pytest

from verdant.core import demo_site, layout, plants, site, surface
from verdant.core.errors import VerdantError

ROOT = Path(__file__).resolve().parents[3]
VERDANT = ROOT / "bin" / "verdant"
CONDITIONS = {"zone": "9a", "light": "full-sun", "region": "yangtze-delta", "habitat": "park",
              "native_share": 0.5}


def park_zones(tmp_path, side=90.0):
    """A square lawn with a building and a path through it, as a site plan."""
    def square(x0, y0, w, h):
        return [[x0, y0], [x0 + w, y0], [x0 + w, y0 + h], [x0, y0 + h], [x0, y0]]

    features = [
        {"type": "Feature", "properties": {"zone": "lawn"},
         "geometry": {"type": "Polygon", "coordinates": [square(0, 0, side, side)]}},
        {"type": "Feature", "properties": {"zone": "path"},
         "geometry": {"type": "Polygon", "coordinates": [square(0, side / 2 - 1.5, side, 3)]}},
        {"type": "Feature", "properties": {"zone": "building"},
         "geometry": {"type": "Polygon", "coordinates": [square(10, 10, 15, 12)]}},
    ]
    path = tmp_path / "plan.geojson"
    path.write_text(json.dumps({"type": "FeatureCollection", "features": features}))
    site.site_file(path, tmp_path / "zones.json", {**site.default_options(), "units": "m"})
    return tmp_path / "zones.json"


def run_layout(tmp_path, zones, seed=1, **options):
    out = tmp_path / f"layout_{seed}.json"
    doc = layout.layout_file(zones, out, CONDITIONS, {"seed": seed, **options},
                             database=tmp_path / "plants.sqlite")
    return out, doc


def test_layout_json_contract_and_rules_recounted_from_the_file(tmp_path):
    zones = park_zones(tmp_path)
    out, _ = run_layout(tmp_path, zones)
    doc = json.loads(out.read_text())
    for key in ("units", "crs", "origin", "plants", "polygons", "metrics"):
        assert key in doc
    assert doc["plants"], "a 0.8 ha lawn must get plants"
    for p in doc["plants"]:
        for key in ("species", "common_name", "symbol", "form", "x", "y", "z", "crown_diameter_m",
                    "height_m", "planting_size"):
            assert key in p
    # Canopy rules, from the JSON alone: no two tree or shrub crowns overlap (shrubs never
    # under trees), every crown inside its polygon, polygons apart and on lawn only.
    xy = np.array([[p["x"], p["y"]] for p in doc["plants"]])
    r = np.array([p["crown_diameter_m"] / 2 for p in doc["plants"]])
    d = np.hypot(xy[:, None, 0] - xy[None, :, 0], xy[:, None, 1] - xy[None, :, 1])
    np.fill_diagonal(d, np.inf)
    assert (d >= r[:, None] + r[None, :] - 1e-6).all()
    zones_doc = site.read_zones(zones)
    grid, cell = zones_doc["_grid"], zones_doc["cell_size"]
    ox, oy = zones_doc["origin"][0] - doc["origin"][0], zones_doc["origin"][1] - doc["origin"][1]
    owner = np.full(grid.shape, -1)
    rows, cols = np.mgrid[0:grid.shape[0], 0:grid.shape[1]]
    centres = np.column_stack([(ox + (cols.ravel() + 0.5) * cell), (oy + (rows.ravel() + 0.5) * cell)])
    for poly in doc["polygons"]:
        ring = np.asarray(poly["vertices"])
        inside = inside_ring(ring, centres).reshape(grid.shape)
        assert (grid[inside] == site.LAWN).all(), f"polygon {poly['id']} covers non-lawn cells"
        assert (owner[inside] < 0).all(), f"polygon {poly['id']} overlaps another"
        owner[inside] = poly["id"]
        mine = np.array([p["polygon"] == poly["id"] for p in doc["plants"]])
        if mine.any():
            assert inside_ring(ring, xy[mine]).all()
            assert (edge_distance(ring, xy[mine]) >= r[mine] - 1e-6).all()
    m = doc["metrics"]
    assert m["violations"]["total"] == 0
    assert m["trees"] == sum(1 for p in doc["plants"] if p["form"] in ("tree", "palm"))
    assert sum(m["trees_per_species"].values()) == m["trees"]
    assert m["rules_met"]
    assert m["objective"]["final"]["objective"] <= m["objective"]["heuristic"]["objective"]
    assert doc["pso"]["history"] == sorted(doc["pso"]["history"], reverse=True)
    png = out.with_suffix(".png").read_bytes()
    assert png.startswith(b"\x89PNG")


def test_no_tree_species_takes_more_than_its_cap(tmp_path):
    # 4 ha: the narrowest tree crowns of this mix fill the gaps the broad crowns leave, and
    # took more than a tenth of the trees here before the cap trimmed them (5 of 47).
    out, _ = run_layout(tmp_path, park_zones(tmp_path, side=200.0), optimise=False)
    doc = json.loads(out.read_text())
    trees = [p["species"] for p in doc["plants"] if p["form"] in ("tree", "palm")]
    assert len(trees) > 30
    counts = {name: trees.count(name) for name in set(trees)}
    assert max(counts.values()) <= 0.10 * len(trees), counts
    assert doc["metrics"]["rules_met"]


def inside_ring(ring, points):
    x, y = points[:, 0], points[:, 1]
    inside = np.zeros(len(points), dtype=bool)
    for (ax, ay), (bx, by) in zip(ring, np.roll(ring, 1, axis=0)):
        crosses = (ay > y) != (by > y)
        with np.errstate(divide="ignore", invalid="ignore"):
            xi = (bx - ax) * (y - ay) / (by - ay) + ax
        inside ^= crosses & (x < xi)
    return inside


def edge_distance(ring, points):
    best = np.full(len(points), np.inf)
    for a, b in zip(np.roll(ring, 1, axis=0), ring):
        e = b - a
        t = np.clip(((points - a) @ e) / max(e @ e, 1e-12), 0, 1)
        best = np.minimum(best, np.hypot(*(points - (a + t[:, None] * e)).T))
    return best


def read_png(path):
    """RGB rows of a PNG written with filter 0 (as write_png does), top row first."""
    import struct
    import zlib
    data = Path(path).read_bytes()
    pos, idat, size = 8, b"", None
    while pos < len(data):
        n, kind = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + n]
        if kind == b"IHDR":
            size = struct.unpack(">II", body[:8])
        elif kind == b"IDAT":
            idat += body
        pos += 12 + n
    w, h = size
    raw = np.frombuffer(zlib.decompress(idat), dtype=np.uint8).reshape(h, 1 + 3 * w)
    assert (raw[:, 0] == 0).all()
    return raw[:, 1:].reshape(h, w, 3)


def test_plan_png_shows_beds_and_crowns(tmp_path):
    zones = park_zones(tmp_path)
    out, doc = run_layout(tmp_path, zones)
    image = read_png(out.with_suffix(".png"))
    zones_doc = site.read_zones(zones)
    ox = zones_doc["origin"][0] - doc["origin"][0]
    oy = zones_doc["origin"][1] - doc["origin"][1]
    k = doc["plan_png"]["pixels_per_m"]

    def pixel(x, y):
        return tuple(image[image.shape[0] - 1 - int((y - oy) * k), int((x - ox) * k)])

    xy = np.array([[p["x"], p["y"]] for p in doc["plants"]])
    r = np.array([p["crown_diameter_m"] / 2 for p in doc["plants"]])
    herbaceous = {m["polygon"] for m in doc["plantings"]}
    checked = 0
    for poly in doc["polygons"]:
        ring = np.asarray(poly["vertices"])
        lo, hi = ring.min(axis=0), ring.max(axis=0)
        grid = np.mgrid[lo[0]:hi[0]:0.5, lo[1]:hi[1]:0.5].reshape(2, -1).T
        grid = grid[inside_ring(ring, grid) & (edge_distance(ring, grid) > 0.5)]
        if len(xy):
            clear = (np.hypot(grid[:, None, 0] - xy[None, :, 0], grid[:, None, 1] - xy[None, :, 1])
                     > r[None, :] + 0.5).all(axis=1)
            grid = grid[clear]
        if len(grid):  # bare ground of the bed, between the crowns
            kind = "herbaceous" if poly["id"] in herbaceous else "mulch"
            assert pixel(*grid[0]) == layout.BED_COLOURS[kind], poly["id"]
            checked += 1
    assert checked >= len(doc["polygons"]) // 2
    for p in doc["plants"]:
        colour = pixel(p["x"], p["y"])
        assert colour in ((60, 130, 60), (120, 175, 90)), (p, colour)
    lawn = [(x, y) for x in np.arange(1, 89, 2.0) for y in np.arange(1, 89, 2.0)
            if pixel(x, y) == layout.ZONE_COLOURS["lawn"]]
    assert lawn, "open lawn stays lawn-coloured"


def test_same_seed_same_bytes_other_seed_other_layout(tmp_path):
    zones = park_zones(tmp_path)
    a, _ = run_layout(tmp_path, zones, seed=4)
    first = a.read_bytes()
    first_png = a.with_suffix(".png").read_bytes()
    b, _ = run_layout(tmp_path, zones, seed=4)
    assert b.read_bytes() == first and b.with_suffix(".png").read_bytes() == first_png
    c, _ = run_layout(tmp_path, zones, seed=5)
    assert json.loads(c.read_text())["plants"] != json.loads(first)["plants"]


def test_plants_stand_on_the_terrain(tmp_path):
    demo_site.generate(tmp_path, seed=7, density_per_m2=20.0)
    site.site_file(tmp_path / "site_plan.geojson", tmp_path / "zones.json", site.default_options())
    surface.mesh_file(tmp_path / "drone_lidar.ply", tmp_path / "terrain.ply", {})
    doc = layout.layout_file(tmp_path / "zones.json", tmp_path / "layout.json", CONDITIONS,
                             {"seed": 2}, terrain=tmp_path / "terrain.ply",
                             database=tmp_path / "plants.sqlite")
    mesh = surface.read_mesh(tmp_path / "terrain.ply")
    z = mesh["vertices"][:, 2] + mesh["origin"][2]
    heights = [p["z"] for p in doc["plants"]] + [0]
    assert doc["plants"] and min(heights[:-1]) >= z.min() - 0.01 and max(heights) <= z.max() + 0.01
    assert doc["terrain"]["plants_beyond_the_mesh"] == 0


def test_site_without_lawn_and_contradictory_budget(tmp_path):
    zones = json.loads(park_zones(tmp_path).read_text())
    zones["cells"] = [zones["labels"].index("paving")] * len(zones["cells"])
    (tmp_path / "paved.json").write_text(json.dumps(zones))
    with pytest.raises(VerdantError, match="no lawn"):
        layout.layout_file(tmp_path / "paved.json", tmp_path / "l.json", CONDITIONS, {},
                           database=tmp_path / "plants.sqlite")
    with pytest.raises(VerdantError, match="over the budget"):
        layout.layout_file(park_zones(tmp_path), tmp_path / "l.json", {**CONDITIONS, "budget": 1},
                           {}, database=tmp_path / "plants.sqlite")
    assert not (tmp_path / "l.json").exists()


def test_no_species_suits_the_site(tmp_path):
    with pytest.raises(VerdantError, match="hardiness screen"):
        layout.layout_file(park_zones(tmp_path), tmp_path / "l.json", {"zone": 1, "forms": "palm"},
                           {}, database=tmp_path / "plants.sqlite")


def test_command_line(tmp_path):
    zones = park_zones(tmp_path)
    conditions = tmp_path / "c.toml"
    conditions.write_text('zone = "9a"\nlight = "full-sun"\nregion = "yangtze-delta"\n')
    run = subprocess.run([str(VERDANT), "layout", "--site", str(zones), "--conditions",
                          str(conditions), "--out", str(tmp_path / "l.json"), "--seed", "3",
                          "--db", str(tmp_path / "p.sqlite"), "--json", str(tmp_path / "r.json")],
                         capture_output=True, text=True, encoding="utf-8", timeout=600)
    assert run.returncode == 0, run.stderr
    assert "rule violations 0" in run.stdout
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["metrics"]["violations"]["total"] == 0
    bad = subprocess.run([str(VERDANT), "layout", "--site", str(tmp_path / "missing.json"),
                          "--out", str(tmp_path / "x.json")], capture_output=True, text=True, encoding="utf-8")
    assert bad.returncode == 1 and "Traceback" not in bad.stderr


def test_locked_plants_stay_put_through_a_new_layout(tmp_path):
    zones = park_zones(tmp_path)
    out, doc = run_layout(tmp_path, zones, seed=1)
    doc = json.loads(out.read_text())
    chosen = [0, len(doc["plants"]) // 2, len(doc["plants"]) - 1]
    for i in chosen:
        doc["plants"][i]["locked"] = True
    kept = layout.locked_plants(doc)
    assert len(kept) == 3
    new_out = tmp_path / "again.json"
    new = layout.layout_file(zones, new_out, CONDITIONS, {"seed": 2},
                             database=tmp_path / "plants.sqlite", keep=kept)
    locked = [p for p in new["plants"] if p.get("locked")]
    assert len(locked) == 3 and new["metrics"]["locked"] == 3
    for p, i in zip(locked, chosen):
        was = doc["plants"][i]
        assert (p["species"], p["x"], p["y"]) == (was["species"], was["x"], was["y"])
        assert p["polygon"] == -1
    # No crown of the new layout touches a kept one, and no new bed covers one.
    xy = np.array([[p["x"], p["y"]] for p in new["plants"]])
    r = np.array([p["crown_diameter_m"] / 2 for p in new["plants"]])
    d = np.hypot(xy[:, None, 0] - xy[None, :, 0], xy[:, None, 1] - xy[None, :, 1])
    np.fill_diagonal(d, np.inf)
    assert (d >= r[:, None] + r[None, :] - 1e-6).all()
    for poly in new["polygons"]:
        assert not inside_ring(np.asarray(poly["vertices"]), xy[[new["plants"].index(p)
                                                                   for p in locked]]).any()
    assert new["metrics"]["trees"] + new["metrics"]["shrubs"] == len(new["plants"])


def test_designer_edits_move_swap_delete_and_lock(tmp_path):
    zones = park_zones(tmp_path)
    out, _ = run_layout(tmp_path, zones, seed=3)
    doc = json.loads(out.read_text())
    plants = doc["plants"]
    other = next(p["species"] for p in plants if p["species"] != plants[1]["species"]
                 and p["form"] == plants[1]["form"])
    edits = [{"index": i, "x": p["x"], "y": p["y"], "species": p["species"]}
             for i, p in enumerate(plants)]
    edits[0]["x"] += 0.5                              # moved
    edits[1]["species"] = other                       # swapped
    edits[2]["locked"] = True                         # locked where it stands
    del edits[3]                                      # deleted
    edited = layout.edit_layout(doc, edits)
    e = edited["metrics"]["edits"]
    assert (e["moved"], e["swapped"], e["deleted"]) == (1, 1, 1)
    assert [p.get("locked", False) for p in edited["plants"][:3]] == [True, True, True]
    assert edited["plants"][1]["species"] == other
    swapped_from = next(p for p in plants if p["species"] == other)
    assert edited["plants"][1]["symbol"] == swapped_from["symbol"]
    assert edited["plants"][1]["crown_diameter_m"] == swapped_from["crown_diameter_m"]
    assert len(edited["plants"]) == len(plants) - 1
    assert edited["metrics"]["locked"] == 3
    assert sum(edited["metrics"]["trees_per_species"].values()) == edited["metrics"]["trees"]
    # Moving a plant onto another breaks the canopy rule: the count says so.
    onto = [dict(x) for x in edits]
    onto[0]["x"], onto[0]["y"] = plants[4]["x"] + 0.1, plants[4]["y"]
    assert layout.edit_layout(doc, onto)["metrics"]["edits"]["crown_overlaps"] >= 1
    # Unlocking takes the lock off again.
    unlocked = layout.edit_layout(edited, [{"index": i, "x": p["x"], "y": p["y"],
                                            "species": p["species"], "locked": False}
                                           for i, p in enumerate(edited["plants"])])
    assert unlocked["metrics"]["locked"] == 0
    with pytest.raises(VerdantError, match="not among the layout's species"):
        layout.edit_layout(doc, [{**edits[0], "species": "Nonexistent planta"}])
    with pytest.raises(VerdantError, match="not in the layout"):
        layout.edit_layout(doc, [{**edits[0], "index": 10 ** 6}])


def test_points_beyond_the_terrain_take_the_nearest_sampled_height():
    xy = np.array([[0, 0], [10, 0], [0, 10], [11, 0.5], [-1, 10]], dtype=float)
    z = np.array([1.0, 2.0, 3.0, np.nan, np.nan])
    assert layout.fill_missing_heights(xy, z).tolist() == [1.0, 2.0, 3.0, 2.0, 3.0]
    # Many misses among many points: the same answer as a search point by point.
    rng = np.random.default_rng(4)
    xy = rng.uniform(0, 100, (5000, 2))
    z = rng.uniform(0, 5, 5000)
    z[rng.choice(5000, 700, replace=False)] = np.nan
    filled = layout.fill_missing_heights(xy, z)
    good = np.flatnonzero(~np.isnan(z))
    for k in np.flatnonzero(np.isnan(z)):
        assert filled[k] == z[good[np.argmin(((xy[good] - xy[k]) ** 2).sum(axis=1))]]
    assert not np.isnan(filled).any()
    # Misses far beyond the sampled points (a terrain that covers only part of the site).
    far = np.vstack([xy, [[-50.0, 40.0], [300.0, -20.0]]])
    filled = layout.fill_missing_heights(far, np.append(z, [np.nan, np.nan]))
    for k in (5000, 5001):
        assert filled[k] == z[good[np.argmin(((xy[good] - far[k]) ** 2).sum(axis=1))]]
    assert np.isnan(layout.fill_missing_heights(xy[:2], np.array([np.nan, np.nan]))).all()
