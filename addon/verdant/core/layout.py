# SPDX-License-Identifier: GPL-3.0-or-later
"""The planting layout stage: zones + plant knowledge network -> ``layout.json`` and a plan PNG.

The native engine (``_native.plan_layout``) places the planting polygons and the trees and
shrubs in them and runs the PSO; this module chooses the species (the knowledge network's
candidates B_sg, their shares from a mix that meets the diversity rule and native share, their
communities), adds the herbaceous layer last (paper Section II.B), sets plants on the terrain,
and writes what a person and the later stages read.
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

from . import assets
from . import plants as plant_network
from . import site as site_stage
from .errors import UsageError, VerdantError
from .files import atomic_path, write_json
from .native import _native
from .plants import graph as plant_graph
from .plants import selection

TREE_FORMS = ("tree", "palm")
SHRUB_FORMS = ("shrub",)
GROUND_FORMS = ("groundcover", "perennial", "grass")
# Plants the mixes are composed for: large enough that every share is a multiple of 0.1 %.
MIX_SIZE = 1000
DEFAULT_GROUND = {"proportion": 0.4, "spacing_m": 0.3}


def _native_defaults() -> dict[str, Any]:
    o = _native.LayoutOptions()
    return {
        "seed": o.seed, "fill_fraction": o.fill_fraction,
        "mean_polygon_area_m2": o.mean_polygon_area_m2,
        "type_probability": list(o.type_probability), "rotations": o.rotations,
        "weights": list(o.weights), "gap_m": o.gap_m, "score_cell_m": o.score_cell_m,
        "tree_spacing": o.tree_spacing, "shrub_spacing": o.shrub_spacing,
        "optimise": o.optimise, "particles": o.particles, "max_iterations": o.max_iterations,
        "patience": o.patience, "tolerance": o.tolerance, "lambda1": o.lambda1,
        "lambda2": o.lambda2, "priority_range": o.priority_range,
    }


def default_options() -> dict[str, Any]:
    """The layout options, with the native engine's defaults (defined once, there)."""
    return {**_native_defaults(), "plan_png": True}


def _native_options(options: dict[str, Any], communities: int) -> Any:
    o = _native.LayoutOptions()
    for key, value in options.items():
        if key in ("plan_png",):
            continue
        if not hasattr(o, key):
            raise UsageError(f"unknown layout option '{key}'")
        setattr(o, key, value)
    o.communities = communities
    return o


def _symbols(names: list[str]) -> dict[str, str]:
    """Plan symbols as nurseries and CAD schedules use them: 2 letters of the genus and 2 of the
    epithet (USDA PLANTS style), a digit added on a clash."""
    out: dict[str, str] = {}
    used: set[str] = set()
    for name in sorted(names):
        words = name.replace(" x ", " ").split()
        base = (words[0][:2] + (words[1][:2] if len(words) > 1 else "")).upper()
        symbol, n = base, 1
        while symbol in used:
            symbol, n = f"{base}{n}", n + 1
        used.add(symbol)
        out[name] = symbol
    return out


def _layer_shares(ranked: list[dict[str, Any]], forms: tuple[str, ...], by_name, graph,
                  rules: selection.Rules) -> tuple[dict[str, float], dict[str, Any]]:
    layer_rules = selection.Rules(
        plants=MIX_SIZE, mix_forms=forms, max_species_share=rules.max_species_share,
        max_genus_share=rules.max_genus_share, max_family_share=rules.max_family_share,
        native_share=rules.native_share, distribution=rules.distribution, weights=rules.weights)
    mix = selection.mix(ranked, by_name, graph, layer_rules)
    total = sum(x["count"] for x in mix["species"])
    return ({x["botanical_name"]: x["count"] / total for x in mix["species"]} if total else {},
            mix)


def plan(db: plant_network.PlantDatabase, zones: dict[str, Any], site: selection.SiteConditions,
         rules: selection.Rules, options: dict[str, Any], terrain: str | os.PathLike[str] | None = None,
         progress: Callable[[float], Any] | None = None,
         keep: list[dict[str, Any]] | None = None) -> dict[str, Any]:
    """The layout document (layout.json) for a site. ``keep``: plants a designer locked (plant
    records with survey coordinates ``x``, ``y``), which stay where they are, as they are; no
    bed of the new layout covers their crowns."""
    started = time.perf_counter()
    options = {**default_options(), **options}
    keep = list(keep or [])
    graph = plant_graph.from_database(db)  # built once, for the query and the mixes
    answer = selection.query(db, site, rules, graph)
    if not answer["species"]:
        elim = answer["eliminated_by"]
        raise VerdantError(f"no species suits the site: the {elim['screen']} screen eliminated "
                           "the last candidates; widen the conditions")
    ranked = answer["species"]
    by_name = {s.botanical_name: s for s in db.all_species()}
    tree_shares, tree_mix = _layer_shares(ranked, TREE_FORMS, by_name, graph, rules)
    shrub_shares, shrub_mix = _layer_shares(ranked, SHRUB_FORMS, by_name, graph, rules)
    if not tree_shares and not shrub_shares:
        raise VerdantError("no tree or shrub suits the site, so there is nothing to lay out; "
                           "widen the conditions")
    communities = answer["communities"]
    member_of = _affinities(communities, ranked, graph)
    entry = {e["botanical_name"]: e for e in ranked}
    specs, names = [], []
    for layer, shares in ((0, tree_shares), (1, shrub_shares)):
        for name, share in shares.items():
            s = by_name[name]
            specs.append(_native.LayoutSpecies(name, layer, s.crown_m / 2.0, entry[name]["score"],
                                               share, member_of.get(name, [])))
            names.append(name)
    raster = site_stage.raster(_with_kept(zones, keep))
    native_options = _native_options(options, len(communities))
    native_options.max_species_share = rules.max_species_share
    result = _native.plan_layout(raster, specs, native_options, progress)

    # Plants, on the terrain when there is one; the kept ones after the new.
    p = result["plants"]
    xy = np.asarray(p["xy"], dtype=np.float64)
    if keep:
        xy = np.vstack([xy, [[float(k["x"]), float(k["y"])] for k in keep]])
    # The existing trees stand on the terrain too, so that a scene shows the site as it will be.
    existing = zones.get("trees") or []
    existing_xy = np.array([[t["x"], t["y"]] for t in existing], dtype=np.float64).reshape(-1, 2)
    z = np.zeros(len(xy))
    existing_z = np.zeros(len(existing_xy))
    terrain_info = None
    if terrain is not None and len(xy):
        both, terrain_info = _heights(terrain, np.vstack([xy, existing_xy]))
        z, existing_z = both[:len(xy)], both[len(xy):]
    origin = [float(zones["origin"][0]), float(zones["origin"][1]), 0.0]
    symbols = _symbols(list(by_name))
    sizes = {s.form: s for s in db.sizes() if s.default}
    polygons_out = []
    for poly in result["polygons"]:
        polygons_out.append({
            "id": poly["id"], "type": poly["type"],
            "community": communities[poly["community"]]["key"] if poly["community"] >= 0 else None,
            "area_m2": round(poly["area_m2"], 3), "rotation_deg": round(math.degrees(poly["angle_rad"]), 3),
            "centre": [poly["centre"][0] - origin[0], poly["centre"][1] - origin[1]],
            "vertices": (np.asarray(poly["vertices"]) - origin[:2]).round(4).tolist(),
            "score": round(poly["score"], 6)})
    plants_out = []
    looks = {name: assets.species_look(by_name[name], sizes[by_name[name].form].height_m)
             for name in names}
    for k in range(len(p["species"])):
        name = names[int(p["species"][k])]
        s = by_name[name]
        poly = result["polygons"][int(p["polygon"][k])]
        plants_out.append({
            "species": name, "common_name": s.common_en, "common_name_zh": s.common_zh,
            "symbol": symbols[name], "form": s.form, "genus": s.genus, "family": s.family,
            "x": round(float(xy[k, 0] - origin[0]), 4), "y": round(float(xy[k, 1] - origin[1]), 4),
            "z": round(float(z[k]), 4), "crown_diameter_m": s.crown_m, "height_m": s.height_m,
            "planting_size": sizes[s.form].code, **looks[name],
            "rotation_deg": round(math.degrees(float(p["rotation_rad"][k])) % 360, 3),
            "community": communities[poly["community"]]["key"] if poly["community"] >= 0 else None,
            "polygon": int(p["polygon"][k]), "native": entry[name]["native"],
            "score": round(float(p["q"][k]), 6)})
    unsuited = []
    for k, kept in enumerate(keep, start=len(p["species"])):
        if kept["species"] not in by_name:
            raise VerdantError(f"the locked {kept['species']} is not in the plant database; "
                               "unlock it or add the species")
        if kept["species"] not in entry:
            unsuited.append(kept["species"])
        plants_out.append({**{key: v for key, v in kept.items() if key not in ("x", "y", "z")},
                           "x": round(float(xy[k, 0] - origin[0]), 4),
                           "y": round(float(xy[k, 1] - origin[1]), 4),
                           "z": round(float(z[k]), 4), "polygon": -1, "locked": True})
    plantings = _herbaceous(result["polygons"], communities, ranked, by_name, symbols, sizes)
    costs = {name: e["unit_cost"] for name, e in entry.items()}
    for kept in keep:  # a locked species the conditions no longer pick still has its price
        costs.setdefault(kept["species"],
                         selection.plant_cost(by_name[kept["species"]], sizes_all(db))[1])
    metrics = _metrics(plants_out, plantings, result, zones, rules, costs, tree_mix, shrub_mix,
                       polygons_out)
    metrics["locked"] = len(keep)
    if unsuited:
        metrics["locked_unsuited"] = sorted(set(unsuited))
    if rules.budget is not None and metrics["estimated_cost"] > rules.budget:
        raise VerdantError(f"the layout costs {metrics['estimated_cost']:.1f} (relative units), "
                           f"over the budget of {rules.budget:g}; raise the budget, or plant less "
                           "(a lower fill fraction)")
    doc = {
        "units": "m" if zones.get("units") == "m" else zones.get("units", "unknown"),
        "crs": zones.get("crs"), "origin": origin,
        "plants": plants_out, "polygons": polygons_out, "plantings": plantings,
        "existing_trees": [
            {"x": round(float(t["x"] - origin[0]), 4), "y": round(float(t["y"] - origin[1]), 4),
             "z": round(float(existing_z[k]), 4),
             "crown_diameter_m": float(t.get("crown_diameter_m") or 0.0),
             "height_m": float(t.get("height_m") or 0.0), "species": t.get("species")}
            for k, t in enumerate(existing)],
        "metrics": metrics,
        "pso": {"iterations": result["iterations"], "evaluations": result["evaluations"],
                "converged": result["converged"], "stop_reason": result["stop_reason"],
                "history": [round(v, 8) for v in result["history"]]},
        "conditions": site.as_dict(), "options": options,
        "terrain": terrain_info,
        "timings_ms": {**{k: round(v, 3) for k, v in result["timings_ms"].items()},
                       "stage_total": round((time.perf_counter() - started) * 1e3, 3)},
    }
    return doc


def sizes_all(db: plant_network.PlantDatabase) -> dict[str, Any]:
    return {s.form: s for s in db.sizes() if s.default}


def _with_kept(zones: dict[str, Any], keep: list[dict[str, Any]]) -> dict[str, Any]:
    """The zones with the crowns of the kept plants taken out of the lawn (as tree cells), so
    that new beds, and so new crowns, keep clear of them."""
    if not keep:
        return zones
    grid = zones["_grid"].copy()
    cell = float(zones["cell_size"])
    ox, oy = float(zones["origin"][0]), float(zones["origin"][1])
    h, w = grid.shape
    tree = site_stage.LABELS.index("tree")
    for k in keep:
        r = float(k["crown_diameter_m"]) / 2
        c0, c1 = int(max(0, (k["x"] - r - ox) // cell)), int(min(w, (k["x"] + r - ox) // cell + 1))
        r0, r1 = int(max(0, (k["y"] - r - oy) // cell)), int(min(h, (k["y"] + r - oy) // cell + 1))
        if c0 >= c1 or r0 >= r1:
            continue
        cy, cx = np.mgrid[r0:r1, c0:c1]
        # Every cell the crown touches: within the radius plus half a cell diagonal.
        d = np.hypot(ox + (cx + 0.5) * cell - k["x"], oy + (cy + 0.5) * cell - k["y"])
        block = grid[r0:r1, c0:c1]
        block[(d <= r + 0.7072 * cell) & (block == site_stage.LAWN)] = tree
    return {**zones, "_grid": grid}


def locked_plants(doc: dict[str, Any]) -> list[dict[str, Any]]:
    """The plants of a layout.json a designer locked, in survey coordinates (for ``plan``)."""
    ox, oy = float(doc["origin"][0]), float(doc["origin"][1])
    return [{**p, "x": ox + float(p["x"]), "y": oy + float(p["y"])}
            for p in doc.get("plants", []) if p.get("locked")]


def edit_layout(doc: dict[str, Any], plants: list[dict[str, Any]]) -> dict[str, Any]:
    """A layout.json with a designer's edits: ``plants`` lists the plants still there, each
    ``{"index": i, "x", "y", "z", "species", "locked"}`` (layout coordinates; ``species`` one
    of the layout's own). A plant left out is deleted; one moved or given another species is
    locked, so a new layout keeps it. The counts are recounted and crowns that now overlap
    another are counted in ``metrics.edits.crown_overlaps`` (a designer may break the rule;
    the plan says so)."""
    old = doc["plants"]
    records = {p["species"]: p for p in old}
    species_keys = ("species", "common_name", "common_name_zh", "symbol", "form", "genus",
                    "family", "crown_diameter_m", "height_m", "planting_size", "native",
                    *assets.LOOK_KEYS)
    out, moved, swapped, locked = [], 0, 0, 0
    seen = set()
    for edit in plants:
        i = int(edit["index"])
        if not 0 <= i < len(old) or i in seen:
            raise UsageError(f"plant {i} is not in the layout (it has {len(old)} plants), or "
                             "appears twice; generate the planting again")
        seen.add(i)
        plant = dict(old[i])
        swap = bool(edit.get("species")) and edit["species"] != plant["species"]
        if swap:
            if edit["species"] not in records:
                raise UsageError(f"{edit['species']} is not among the layout's species; choose "
                                 "one of " + ", ".join(sorted(records)))
            plant.update({k: records[edit["species"]][k] for k in species_keys
                          if k in records[edit["species"]]})
        move = math.hypot(float(edit["x"]) - plant["x"], float(edit["y"]) - plant["y"]) > 0.01
        moved, swapped = moved + move, swapped + swap
        plant["x"], plant["y"] = round(float(edit["x"]), 4), round(float(edit["y"]), 4)
        if "z" in edit:
            plant["z"] = round(float(edit["z"]), 4)
        # Locked as the designer says; a plant moved or swapped now is locked either way.
        plant.pop("locked", None)
        if edit.get("locked", old[i].get("locked")) or move or swap:
            plant["locked"] = True
            locked += 1
        out.append(plant)
    xy = np.array([[p["x"], p["y"]] for p in out]).reshape(-1, 2)
    r = np.array([p["crown_diameter_m"] / 2 for p in out])
    overlaps = 0
    for k in (k for k, p in enumerate(out) if p.get("locked")):
        d = np.hypot(xy[:, 0] - xy[k, 0], xy[:, 1] - xy[k, 1])
        d[k] = np.inf
        overlaps += int((d < r + r[k] - 1e-6).sum())
    edited = {**doc, "plants": out}
    metrics = dict(doc["metrics"])
    trees = [p for p in out if p["form"] in TREE_FORMS]
    shrubs = [p for p in out if p["form"] in SHRUB_FORMS]
    counts = _counts
    metrics.update({"trees": len(trees), "shrubs": len(shrubs),
                    "trees_per_species": counts(trees, "species"),
                    "trees_per_genus": counts(trees, "genus"),
                    "trees_per_family": counts(trees, "family"),
                    "shrubs_per_species": counts(shrubs, "species"),
                    "locked": locked,
                    "edits": {"moved": moved, "swapped": swapped,
                              "deleted": len(old) - len(out),
                              "crown_overlaps": overlaps // 2 if overlaps else 0}})
    edited["metrics"] = metrics
    return edited


def _affinities(communities, ranked, graph) -> dict[str, list[int]]:
    """Communities each candidate belongs in: those whose template lists it, and those it shares
    a habitat and a native region with (a walk over the knowledge graph: species -grows-in-
    habitat -grows-in- community, and the same through regions)."""
    out: dict[str, set[int]] = {}
    for index, community in enumerate(communities):
        node = ("community", community["key"])
        habitats = {n for n, _ in graph.neighbours(node, "grows-in", "habitat")}
        regions = {n for n, _ in graph.neighbours(node, "grows-in", "region")}
        for layer in community["layers"]:
            for m in layer["members"]:
                out.setdefault(m["botanical_name"], set()).add(index)
        for e in ranked:
            species = ("species", e["botanical_name"])
            grows = {n for n, _ in graph.neighbours(species, "grows-in")}
            if grows & habitats and grows & regions:
                out.setdefault(e["botanical_name"], set()).add(index)
    return {name: sorted(indices) for name, indices in out.items()}


def heights(terrain: str | os.PathLike[str], xy: np.ndarray) -> np.ndarray:
    """Terrain heights under survey-coordinate points (see _heights for points off the mesh)."""
    return _heights(terrain, np.asarray(xy, dtype=np.float64).reshape(-1, 2))[0]


def fill_missing_heights(xy: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Points the terrain does not reach (NaN, just beyond its edge) take the height of the
    nearest sampled point, found through a bucket grid of the sampled points searched in rings
    outward (the misses are few and near the edge; a search of every point would be
    misses x points)."""
    z = np.array(z, dtype=np.float64)
    xy = np.asarray(xy, dtype=np.float64)
    good = np.flatnonzero(~np.isnan(z))
    bad = np.flatnonzero(np.isnan(z))
    if not len(good) or not len(bad):
        return z
    ref = xy[good]
    low = ref.min(axis=0)
    span = np.maximum(ref.max(axis=0) - low, 1e-9)
    cell = max(float(np.sqrt(span[0] * span[1] * 4.0 / len(ref))), float(span.max()) / 4096, 1e-9)
    shape = (np.floor(span / cell).astype(np.int64) + 1)
    cells = np.minimum(np.floor((ref - low) / cell).astype(np.int64), shape - 1)
    keys = cells[:, 1] * shape[0] + cells[:, 0]
    order = np.argsort(keys, kind="stable")
    sorted_keys = keys[order]

    def members(cx0, cx1, cy0, cy1):
        found = []
        for cy in range(max(cy0, 0), min(cy1, shape[1] - 1) + 1):
            lo_key = cy * shape[0] + max(cx0, 0)
            hi_key = cy * shape[0] + min(cx1, shape[0] - 1)
            if lo_key > hi_key:
                continue
            a, b = np.searchsorted(sorted_keys, [lo_key, hi_key + 1])
            if b > a:
                found.append(order[a:b])
        return np.concatenate(found) if found else np.empty(0, dtype=np.int64)

    for k in bad:
        c = np.clip(np.floor((xy[k] - low) / cell).astype(np.int64), 0, shape - 1)
        ring = 0
        while True:
            near = members(c[0] - ring, c[0] + ring, c[1] - ring, c[1] + ring)
            if len(near):
                # The nearest lies within the distance of the best found so far: search every
                # cell that close (distances to a point beyond the grid only grow, so the
                # clipped cell is as good a centre).
                d = float(np.sqrt(((ref[near] - xy[k]) ** 2).sum(axis=1).min()))
                reach = int(np.ceil(d / cell)) + 1
                near = members(c[0] - reach, c[0] + reach, c[1] - reach, c[1] + reach)
                best = near[np.argmin(((ref[near] - xy[k]) ** 2).sum(axis=1))]
                z[k] = z[good[best]]
                break
            ring += 1
    return z


def _heights(terrain: str | os.PathLike[str], xy: np.ndarray) -> tuple[np.ndarray, dict[str, Any]]:
    from .surface import read_mesh

    mesh = read_mesh(terrain)
    native = _native.TriangleMesh(mesh["vertices"], mesh["triangles"], origin=mesh["origin"])
    z = np.asarray(_native.sample_heights(native, xy))
    missing = int(np.isnan(z).sum())
    if missing == len(z):
        raise VerdantError(f"the terrain {terrain} lies under none of the plants: is it the "
                           "same site, in the same coordinates, as the zones?")
    if missing:
        z = fill_missing_heights(xy, z)
    return z, {"file": str(terrain), "plants_beyond_the_mesh": missing}


def _herbaceous(polygons, communities, ranked, by_name, symbols, sizes) -> list[dict[str, Any]]:
    """The ground layer, last (paper Section II.B): a mass planting in each polygon, of the
    community's ground species where it has eligible ones, else the best-ranked herbs."""
    herbs = [e["botanical_name"] for e in ranked if e["form"] in GROUND_FORMS]
    out = []
    for poly in polygons:
        community = communities[poly["community"]] if poly["community"] >= 0 else None
        ground = next((layer for layer in (community or {}).get("layers", [])
                       if layer["layer"] == "ground"), None)
        species = [m["botanical_name"] for m in ground["members"]] if ground and ground["members"] else herbs[:3]
        if not species:
            continue
        proportion = 1.0 if poly["type"] == "blank" else (ground or DEFAULT_GROUND)["proportion"]
        spacing = (ground or DEFAULT_GROUND)["spacing_m"]
        area = poly["area_m2"] * proportion
        share = area / len(species)
        for name in species:
            s = by_name[name]
            out.append({"polygon": poly["id"], "species": name, "common_name": s.common_en,
                        "symbol": symbols[name], "form": s.form, "area_m2": round(share, 3),
                        "spacing_m": spacing, "count": int(round(share / (spacing * spacing))),
                        "planting_size": sizes[s.form].code})
    return out


def _counts(items: list[dict[str, Any]], key: str) -> dict[str, int]:
    """How many items have each value of ``key``, most first (then by name)."""
    out: dict[str, int] = {}
    for x in items:
        out[x[key]] = out.get(x[key], 0) + 1
    return dict(sorted(out.items(), key=lambda kv: (-kv[1], kv[0])))


def _metrics(plants, plantings, result, zones, rules, costs, tree_mix, shrub_mix,
             polygons) -> dict[str, Any]:
    trees = [x for x in plants if x["form"] in TREE_FORMS]
    shrubs = [x for x in plants if x["form"] in SHRUB_FORMS]
    counts = _counts

    def diversity(items):
        n = len(items)
        checks = []
        for level, key, limit in (("species", "species", rules.max_species_share),
                                  ("genus", "genus", rules.max_genus_share),
                                  ("family", "family", rules.max_family_share)):
            c = counts(items, key)
            largest = next(iter(c.items()), ("-", 0))
            share = largest[1] / n if n else 0.0
            # Below 1/limit plants no mix can keep the share: one plant per group is the best.
            checks.append({"rule": f"at most {limit * 100:g} % of one {level}", "largest": largest[0],
                           "share": round(share, 4), "met": share <= limit + 1e-9 or largest[1] <= 1})
        return checks

    lawn = site_stage.lawn_area_m2(zones)
    crown_area = sum(math.pi * (x["crown_diameter_m"] / 2) ** 2 for x in trees)
    cost = sum(costs[x["species"]] for x in plants) + sum(
        m["count"] * costs[m["species"]] for m in plantings if m["species"] in costs)
    native = sum(1 for x in trees if x["native"])
    violations = result["violations"]
    heuristic, final = result["heuristic"], result["final"]
    improvement = ((heuristic["objective"] - final["objective"]) / heuristic["objective"]
                   if heuristic["objective"] else 0.0)
    tree_checks = diversity(trees)
    return {
        "lawn_area_m2": round(lawn, 3),
        "planted_polygon_area_m2": round(sum(p["area_m2"] for p in polygons), 3),
        "canopy_cover": round(crown_area / lawn, 4) if lawn else 0.0,
        "polygons": {"requested": result["polygons_requested"], "placed": len(polygons),
                     "no_room": result["polygons_dropped"],
                     "shrunk_to_fit": result["polygons_shrunk"],
                     "added_to_fill": result["polygons_added"],
                     "by_type": counts(polygons, "type")},
        "trees": len(trees), "shrubs": len(shrubs),
        "herbaceous_plants": sum(m["count"] for m in plantings),
        "trees_per_species": counts(trees, "species"), "trees_per_genus": counts(trees, "genus"),
        "trees_per_family": counts(trees, "family"),
        "shrubs_per_species": counts(shrubs, "species"),
        "tree_diversity": tree_checks, "shrub_diversity": diversity(shrubs),
        "native_share_of_trees": round(native / len(trees), 4) if trees else 0.0,
        "native_share_target": rules.native_share,
        "estimated_cost": round(cost, 3),
        "objective": {"heuristic": heuristic, "final": final,
                      "improvement": round(improvement, 6)},
        "violations": violations,
        "rules_met": (violations["total"] == 0 and all(c["met"] for c in tree_checks)
                      and (not trees or native / len(trees) + 1e-9 >= rules.native_share)),
        "mix": {"trees_met": tree_mix["met"], "shrubs_met": shrub_mix["met"],
                "why_short": [m["why_short"] for m in (tree_mix, shrub_mix) if m["why_short"]]},
        "over_quota": result["over_quota"],
    }


# -- the plan picture ----------------------------------------------------------------------------

ZONE_COLOURS = {
    "lawn": (205, 228, 170), "building": (150, 150, 150), "water": (140, 190, 230),
    "road": (90, 90, 95), "path": (215, 200, 170), "paving": (200, 195, 185),
    "tree": (160, 200, 140), "steep": (190, 170, 140), "outside": (255, 255, 255),
}
BED_COLOURS = {"herbaceous": (222, 214, 150), "mulch": (176, 150, 118)}


def write_png(path: str | os.PathLike[str], rgb: np.ndarray) -> None:
    """An 8-bit RGB PNG (zlib from the standard library), written atomically."""
    import struct
    import zlib

    h, w, _ = rgb.shape
    raw = b"".join(b"\x00" + rgb[r].tobytes() for r in range(h))

    def chunk(kind: bytes, data: bytes) -> bytes:
        return (struct.pack(">I", len(data)) + kind + data +
                struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF))

    png = (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)) +
           chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b""))
    with atomic_path(path) as temp:
        Path(temp).write_bytes(png)


def render_plan(doc: dict[str, Any], zones: dict[str, Any], path: str | os.PathLike[str],
                max_pixels: int = 1600) -> dict[str, Any]:
    """A top view: zones, planting beds (tinted by their herbaceous layer or mulch), the
    existing trees kept, and tree and shrub crowns (north up)."""
    grid = zones["_grid"]
    h, w = grid.shape
    cell = float(zones["cell_size"])
    scale = max(1, min(8, int(max_pixels / max(w, h)))) if max(w, h) < max_pixels else 1
    step = max(1, int(math.ceil(max(w, h) / max_pixels)))
    small = grid[::step, ::step]
    palette = np.array([ZONE_COLOURS[name] for name in site_stage.LABELS], dtype=np.uint8)
    image = palette[small]
    image = np.repeat(np.repeat(image, scale, axis=0), scale, axis=1)
    px_per_m = scale / (cell * step)
    ih, iw, _ = image.shape
    ox, oy = float(zones["origin"][0]) - doc["origin"][0], float(zones["origin"][1]) - doc["origin"][1]

    def to_px(x, y):
        return (x - ox) * px_per_m, (y - oy) * px_per_m

    def disk(x, y, r, colour, edge):
        cx, cy = to_px(x, y)
        rp = max(r * px_per_m, 1.0)
        x0, x1 = int(max(cx - rp, 0)), int(min(cx + rp + 1, iw))
        y0, y1 = int(max(cy - rp, 0)), int(min(cy + rp + 1, ih))
        if x0 >= x1 or y0 >= y1:
            return
        yy, xx = np.mgrid[y0:y1, x0:x1]
        d = np.hypot(xx + 0.5 - cx, yy + 0.5 - cy)
        image[y0:y1, x0:x1][d <= rp] = colour
        image[y0:y1, x0:x1][(d <= rp) & (d > rp - 1.2)] = edge

    def fill(ring, colour):
        # Even-odd rule over the pixels of the ring's box, all crossings at once.
        px = np.array([to_px(x, y) for x, y in ring])
        x0, y0 = np.maximum(np.floor(px.min(axis=0)).astype(int), 0)
        x1, y1 = np.minimum(np.ceil(px.max(axis=0)).astype(int) + 1, (iw, ih))
        if x0 >= x1 or y0 >= y1:
            return
        yy, xx = np.mgrid[y0:y1, x0:x1] + 0.5
        inside = np.zeros(xx.shape, dtype=bool)
        for (ax, ay), (bx, by) in zip(px, np.roll(px, -1, axis=0)):
            if ay == by:
                continue
            crosses = (ay > yy) != (by > yy)
            at = ax + (yy - ay) * (bx - ax) / (by - ay)
            inside ^= crosses & (xx < at)
        image[y0:y1, x0:x1][inside] = colour

    # Beds tinted by what fills them below the crowns: a herbaceous layer, or mulch.
    herbaceous = {m["polygon"] for m in doc.get("plantings", [])}
    for poly in doc["polygons"]:
        fill(poly["vertices"], BED_COLOURS["herbaceous" if poly["id"] in herbaceous else "mulch"])
    for poly in doc["polygons"]:
        ring = np.asarray(poly["vertices"])
        closed = np.vstack([ring, ring[:1]])
        for a, b in zip(closed[:-1], closed[1:]):
            n = int(max(2, np.hypot(*(b - a)) * px_per_m * 2))
            for t in np.linspace(0, 1, n):
                px, py = to_px(*(a + t * (b - a)))
                if 0 <= px < iw and 0 <= py < ih:
                    image[int(py), int(px)] = (120, 90, 40)
    for tree in doc.get("existing_trees", []):  # kept trees: crown in grey-green, trunk dark
        disk(tree["x"], tree["y"], tree["crown_diameter_m"] / 2, (118, 150, 110), (70, 95, 65))
        disk(tree["x"], tree["y"], 0.35, (70, 60, 45), (70, 60, 45))
    for plant in sorted(doc["plants"], key=lambda x: x["form"] in TREE_FORMS):
        tree = plant["form"] in TREE_FORMS
        disk(plant["x"], plant["y"], plant["crown_diameter_m"] / 2,
             (60, 130, 60) if tree else (120, 175, 90), (30, 80, 30) if tree else (70, 120, 50))
    write_png(path, image[::-1].copy())  # rows run south to north; images run top down
    return {"file": str(path), "width": iw, "height": ih, "pixels_per_m": round(px_per_m, 4)}


def layout_file(site_path: str | os.PathLike[str], out: str | os.PathLike[str],
                conditions: dict[str, Any], options: dict[str, Any],
                terrain: str | os.PathLike[str] | None = None,
                database: str | os.PathLike[str] | None = None,
                progress: Callable[[float], Any] | None = None,
                keep: list[dict[str, Any]] | None = None) -> dict[str, Any]:
    """``bin/verdant layout``: zones.json + conditions -> layout.json (+ plan.png beside it).
    ``keep``: locked plants that stay (see :func:`plan`)."""
    zones = site_stage.read_zones(site_path)
    site, rules = plant_network.conditions_from(conditions)
    with plant_network.open_database(database) as db:
        doc = plan(db, zones, site, rules, options, terrain, progress, keep)
    write_layout(doc, zones, out, {**default_options(), **options}.get("plan_png"))
    return doc


def write_layout(doc: dict[str, Any], zones: dict[str, Any] | None, out: str | os.PathLike[str],
                 png: bool = True) -> None:
    """layout.json (and its plan PNG beside it, when the zones are given), each written whole
    or not at all."""
    out = Path(out)
    if png and zones is not None:
        doc["plan_png"] = render_plan(doc, zones, out.with_suffix(".png"))
    # Timings stay out of the file, so that the same seed writes the same bytes.
    write_json(out, {k: v for k, v in doc.items() if k != "timings_ms"})
