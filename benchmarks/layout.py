# SPDX-License-Identifier: GPL-3.0-or-later
"""``bench layout``: the planting layout on generated parks of 1, 10 and 100 ha at real crown
sizes (species and crowns from the plant knowledge network for a Yangtze-delta park).

No peer lays out planting polygons and plants by the paper's rules, so the targets are budgets
on this machine: the heuristic layout of 10 ha in at most 1 s, the PSO to its convergence
criterion in at most 30 s, time growing no worse than n log n in the number of plants, and a
PSO improvement of at least 5 % over the heuristic on three different sites.
"""

from __future__ import annotations

import math
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.driver import Bench

BASELINE = "Verdant layout"
CONDITIONS = {"zone": "9a", "light": "full-sun", "region": "yangtze-delta", "habitat": "park",
              "native_share": 0.5}


def park(area_ha: float, seed: int, cell: float = 0.5) -> dict[str, Any]:
    """A generated urban park: a perimeter road, curving paths, ponds, pavilions and plazas."""
    from verdant.core import site

    side = math.sqrt(area_ha * 1e4)
    n = int(side / cell)
    rng = np.random.default_rng(seed)
    label = {name: i for i, name in enumerate(site.LABELS)}
    z = np.full((n, n), label["lawn"], dtype=np.uint8)
    yy, xx = np.mgrid[0:n, 0:n]
    x, y = (xx + 0.5) * cell, (yy + 0.5) * cell
    road = 8.0
    z[(x < road) | (y < road) | (x > side - road) | (y > side - road)] = label["road"]
    spacing = 110.0
    for k in range(1, int(side // spacing) + 1):
        phase, amp = rng.uniform(0, 2 * math.pi), rng.uniform(4, 12)
        z[np.abs(y - (k * spacing + amp * np.sin(x / 60 + phase))) < 1.6] = label["path"]
        z[np.abs(x - (k * spacing + amp * np.sin(y / 60 + phase))) < 1.6] = label["path"]
    for _ in range(max(1, int(area_ha * 0.25))):
        cx, cy = rng.uniform(0.1, 0.9, 2) * side
        rx, ry = rng.uniform(8, 25), rng.uniform(6, 18)
        z[((x - cx) / rx) ** 2 + ((y - cy) / ry) ** 2 < 1] = label["water"]
    for _ in range(max(1, int(area_ha * 0.3))):
        cx, cy = rng.uniform(0.1, 0.9, 2) * side
        w, h = rng.uniform(10, 30), rng.uniform(8, 20)
        z[(np.abs(x - cx) < w / 2) & (np.abs(y - cy) < h / 2)] = label["building"]
    for _ in range(max(1, int(area_ha * 0.2))):
        cx, cy = rng.uniform(0.1, 0.9, 2) * side
        z[(x - cx) ** 2 + (y - cy) ** 2 < rng.uniform(8, 18) ** 2] = label["paving"]
    return {"units": "m", "source_units": "m", "crs": None, "origin": [0.0, 0.0],
            "cell_size": cell, "width": n, "height": n, "labels": list(site.LABELS),
            "_grid": z, "trees": []}


def _plan(db, zones, seed: int, optimise: bool) -> tuple[dict[str, Any], float]:
    from verdant.core import layout, plants

    site, rules = plants.conditions_from(CONDITIONS)
    started = time.perf_counter()
    doc = layout.plan(db, zones, site, rules, {"seed": seed, "optimise": optimise})
    return doc, (time.perf_counter() - started) * 1e3


GROUND = ("lawn", "path", "paving", "road", "water", "steep", "tree")


def _stripped_recall(cloud_path: Path, units: str, tmp: Path) -> dict[str, Any]:
    """Classify a real scan with its classes hidden, and score the zones against them: ground
    (class 2) should land in ground zones, water (class 9) in water."""
    from verdant.core import site
    from verdant.core.native import _native

    cloud, _ = _native.read_cloud(str(cloud_path))
    classes = np.asarray(cloud.classification)
    colours = np.asarray(cloud.colors) if cloud.colors is not None else None
    stripped = _native.PointCloud(np.asarray(cloud.points), colors=colours, origin=tuple(cloud.origin))
    path = tmp / f"{cloud_path.stem}.ply"
    _native.write_ply(stripped, str(path), _native.PlyWriteOptions())
    started = time.perf_counter()
    report = site.site_file(path, tmp / f"{cloud_path.stem}.zones.json",
                            {**site.default_options(), "units": units})
    ms = (time.perf_counter() - started) * 1e3
    zones = site.read_zones(tmp / f"{cloud_path.stem}.zones.json")
    scale = 0.3048 if units == "ft" else 1.0
    xy = (np.asarray(cloud.points)[:, :2] + np.asarray(cloud.origin)[:2]) * scale
    cell = zones["cell_size"]
    c = np.clip(((xy[:, 0] - zones["origin"][0]) / cell).astype(int), 0, zones["width"] - 1)
    r = np.clip(((xy[:, 1] - zones["origin"][1]) / cell).astype(int), 0, zones["height"] - 1)
    labels = zones["_grid"][r, c]
    out = {"points": len(classes), "cell_m": round(cell, 3), "ms": round(ms, 1),
           "trees_found": report["trees"], "area_m2": report["area_m2"]}
    ground = classes == 2
    out["ground_recall"] = round(float(np.isin(labels[ground], [site.LABELS.index(n) for n in GROUND]).mean()), 4)
    water = classes == 9
    if water.any():
        out["water_recall"] = round(float((labels[water] == site.LABELS.index("water")).mean()), 4)
        # Of the returns in cells zoned water, the share the file calls water.
        zoned = labels == site.LABELS.index("water")
        out["water_precision"] = round(float(water[zoned].mean()), 4) if zoned.any() else None
    return out


def _site_recall(bench: Bench, tmp: Path) -> None:
    from benchmarks.driver import data_dir
    from verdant.core import demo_site, site

    demo = tmp / "demo"
    demo_site.generate(demo, seed=7)
    started = time.perf_counter()
    report = site.site_file(demo / "drone_lidar.ply", demo / "zones.json", site.default_options())
    ms = (time.perf_counter() - started) * 1e3
    zones = site.read_zones(demo / "zones.json")
    truth = demo_site.truth_labels(zones, __import__("json").loads((demo / "site_truth.json").read_text()))
    rows = []
    recall = {}
    for name, also in (("lawn", ("tree",)), ("path", ()), ("water", ()), ("building", ())):
        wanted = truth == site.LABELS.index(name)
        recall[name] = round(float(np.isin(zones["_grid"][wanted],
                                           [site.LABELS.index(n) for n in (name, *also)]).mean()), 4)
    rows.append({"site": "demo park (simulated drone LiDAR, true zones)", "ms": round(ms, 1),
                 "recall": recall, "trees_found": report["trees"], "trees_true": 4})
    for relative, units in (("pdal-autzen/autzen_trim.las", "ft"), ("lidr-extdata/Topography.las", "auto")):
        r = _stripped_recall(data_dir() / relative, units, tmp)
        recall = {"ground (class 2)": r["ground_recall"]}
        if "water_recall" in r:
            recall["water (class 9)"] = r["water_recall"]
            if r.get("water_precision") is not None:
                recall["precision of water"] = r["water_precision"]
        rows.append({"site": f"{relative} (its classes hidden)", "ms": r["ms"], "recall": recall,
                     "trees_found": r["trees_found"], "trees_true": None})
    lines = ["| scan | recall per class | existing trees found | ms |", "| --- | --- | ---: | ---: |"]
    for r in rows:
        rec = ", ".join(f"{k} {v * 100:.1f} %" for k, v in r["recall"].items())
        found = f"{r['trees_found']}" + (f" of {r['trees_true']}" if r["trees_true"] else "")
        lines.append(f"| {r['site']} | {rec} | {found} | {r['ms']:.0f} |")
    bench.extra["site"] = rows
    bench.extra["site_markdown"] = "\n".join(lines)
    bench.log("\nSite zones from scans:\n")
    bench.log(bench.extra["site_markdown"])


def run(bench: Bench) -> None:
    from verdant.core import plants

    with tempfile.TemporaryDirectory(prefix="verdant-bench-") as tmp:
        _site_recall(bench, Path(tmp))

    sizes = (1.0, 10.0) if bench.quick else (1.0, 10.0, 100.0)
    scaling, pso_rows = [], []
    with tempfile.TemporaryDirectory(prefix="verdant-bench-") as tmp:
        with plants.open_database(Path(tmp) / "plants.sqlite") as db:
            for area in sizes:
                zones = park(area, seed=1)
                case = f"park {area:g} ha, heuristic + plants"
                repeat = 1 if area >= 100 else bench.repeat
                samples, native, held = [], [], {}
                for _ in range(repeat + (0 if area >= 100 else 1)):
                    doc, ms = _plan(db, zones, seed=1, optimise=False)
                    samples.append(ms)
                    native.append(doc["timings_ms"]["heuristic"] + doc["timings_ms"]["plants"])
                    held["doc"] = doc
                if area < 100:
                    samples, native = samples[1:], native[1:]  # the first was the warm-up
                m = held["doc"]["metrics"]
                n = m["trees"] + m["shrubs"]
                bench.add(case, BASELINE, n, samples,
                          note=f"{m['trees']} trees, {m['shrubs']} shrubs, "
                               f"{m['polygons']['placed']} polygons")
                bench.describe_case(case, area_ha=area, trees=m["trees"], shrubs=m["shrubs"],
                                    polygons=m["polygons"]["placed"],
                                    violations=m["violations"]["total"])
                scaling.append({"area_ha": area, "plants": n, "trees": m["trees"],
                                "shrubs": m["shrubs"], "polygons": m["polygons"]["placed"],
                                "native_ms": float(np.median(native)),
                                "stage_ms": float(np.median(samples)),
                                "violations": m["violations"]["total"]})
            for seed in ((1, 2) if bench.quick else (1, 2, 3)):
                zones = park(10.0, seed=seed)
                doc, ms = _plan(db, zones, seed=seed, optimise=True)
                m = doc["metrics"]
                o = m["objective"]
                pso_rows.append({
                    "site": f"park 10 ha, site seed {seed}", "seed": seed,
                    "heuristic_objective": o["heuristic"]["objective"],
                    "final_objective": o["final"]["objective"], "improvement": o["improvement"],
                    "iterations": doc["pso"]["iterations"], "converged": doc["pso"]["converged"],
                    "stop_reason": doc["pso"]["stop_reason"],
                    "pso_ms": doc["timings_ms"]["pso"], "heuristic_ms": doc["timings_ms"]["heuristic"],
                    "trees": m["trees"], "shrubs": m["shrubs"],
                    "violations": m["violations"]["total"], "rules_met": m["rules_met"]})
                bench.log(f"  PSO on site {seed}: {o['heuristic']['objective']:.4f} -> "
                          f"{o['final']['objective']:.4f} ({o['improvement'] * 100:.1f} %), "
                          f"{doc['pso']['iterations']} iterations, {doc['timings_ms']['pso']:.0f} ms")
    # Growth exponent between consecutive sizes: time ~ n^k (n log n gives k a little above 1).
    for a, b in zip(scaling, scaling[1:]):
        b["exponent_vs_previous"] = round(math.log(b["native_ms"] / a["native_ms"]) /
                                          math.log(b["plants"] / a["plants"]), 3)
    lines = ["| site | plants (trees + shrubs) | polygons | heuristic + plants ms (native) | "
             "whole stage ms | growth exponent k (t ~ n^k) | canopy-rule violations |",
             "| --- | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for r in scaling:
        lines.append(f"| {r['area_ha']:g} ha | {r['plants']:,} ({r['trees']:,} + {r['shrubs']:,}) | "
                     f"{r['polygons']} | {r['native_ms']:.0f} | {r['stage_ms']:.0f} | "
                     f"{r.get('exponent_vs_previous', '-')} | {r['violations']} |")
    bench.extra["scaling"] = scaling
    bench.extra["scaling_markdown"] = "\n".join(lines)
    lines = ["| site | objective: heuristic | after PSO | improvement | iterations | stop | PSO ms | "
             "trees | shrubs | violations | 10-20-30 and native share |",
             "| --- | ---: | ---: | ---: | ---: | --- | ---: | ---: | ---: | ---: | --- |"]
    for r in pso_rows:
        lines.append(f"| {r['site']} | {r['heuristic_objective']:.4f} | {r['final_objective']:.4f} | "
                     f"{r['improvement'] * 100:.1f} % | {r['iterations']} | "
                     f"{'converged' if r['converged'] else 'cap'} | {r['pso_ms']:.0f} | {r['trees']:,} | "
                     f"{r['shrubs']:,} | {r['violations']} | "
                     f"{'met' if r['rules_met'] else 'NOT met'} |")
    bench.extra["pso"] = pso_rows
    bench.extra["pso_markdown"] = "\n".join(lines)
    bench.log("\nScaling (heuristic and plant placement, PSO off):\n")
    bench.log(bench.extra["scaling_markdown"])
    bench.log("\nPSO over the heuristic (objective J, lower is better):\n")
    bench.log(bench.extra["pso_markdown"])
