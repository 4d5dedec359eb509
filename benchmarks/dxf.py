# SPDX-License-Identifier: GPL-3.0-or-later
"""``bench dxf``: the planting plan of 20,000 plants written by Verdant (dxflib, native) and by
python3-ezdxf, the same drawing in the same run: a block per species with its attribute
definitions, an insert with four attributes per plant, planting beds with hatch, the schedule.
Target: Verdant at least 10 times faster."""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np

from benchmarks.driver import Bench, time_python

BASELINE = "Verdant (dxflib + ATTDEF/ATTRIB by hand)"


def _plan(n: int, seed: int = 1) -> dict:
    rng = np.random.default_rng(seed)
    species = [{"symbol": f"SP{k:02d}", "botanical_name": f"Species {k:02d}",
                "common_name": f"plant {k:02d}", "form": "tree" if k < 20 else "shrub",
                "planting_size": "cal-5cm" if k < 20 else "c-10L",
                "crown_diameter_m": float(rng.uniform(4, 12) if k < 20 else rng.uniform(1, 3)),
                "height_m": float(rng.uniform(5, 20) if k < 20 else rng.uniform(1, 3)),
                "quantity": 0, "spacing_m": 0.0, "remarks": ""} for k in range(60)]
    side = math.sqrt(n) * 8.0
    kinds = rng.integers(0, 60, n)
    for k in kinds:
        species[int(k)]["quantity"] += 1
    xy = rng.uniform(0, side, (n, 2)) + [500000.0, 3500000.0]
    plants = [(int(k), float(x), float(y), float(r))
              for k, (x, y), r in zip(kinds, xy, rng.uniform(0, 360, n))]
    beds = []
    for _ in range(n // 100):
        cx, cy = rng.uniform(0, side, 2) + [500000.0, 3500000.0]
        ring = [[cx + 10 * math.cos(t), cy + 7 * math.sin(t)] for t in np.linspace(0, 2 * math.pi, 20, endpoint=False)]
        beds.append(ring)
    return {"species": species, "plants": plants, "beds": beds, "existing": [],
            "project": "bench", "date": "2026-12-13", "scale": 500.0}


def _ezdxf(plan: dict, path: Path) -> None:
    import ezdxf

    doc = ezdxf.new("R2000", setup=False)
    doc.header["$INSUNITS"] = 6
    for name, colour in (("L-PLNT-TREE", 3), ("L-PLNT-SHRB", 82), ("L-PLNT-BEDS", 34),
                         ("L-ANNO-SCHD", 7)):
        doc.layers.add(name, color=colour)
    h = 2.5e-3 * plan["scale"]
    for s in plan["species"]:
        block = doc.blocks.new(f"PLNT-{s['symbol']}")
        r = s["crown_diameter_m"] / 2
        block.add_circle((0, 0), r)
        block.add_line((-0.5, 0), (0.5, 0))
        block.add_line((0, -0.5), (0, 0.5))
        for k, tag in enumerate(("SYMBOL", "SPECIES", "SIZE", "HEIGHT")):
            block.add_attdef(tag, (0, -k * h), dxfattribs={"height": h, "flags": 0 if k == 0 else 1})
    msp = doc.modelspace()
    for k, x, y, rot in plan["plants"]:
        s = plan["species"][k]
        ref = msp.add_blockref(f"PLNT-{s['symbol']}", (x, y), dxfattribs={
            "rotation": rot, "layer": "L-PLNT-TREE" if s["form"] == "tree" else "L-PLNT-SHRB"})
        for j, (tag, value) in enumerate((("SYMBOL", s["symbol"]), ("SPECIES", s["botanical_name"]),
                                          ("SIZE", s["planting_size"]), ("HEIGHT", f"{s['height_m']:.1f}"))):
            ref.add_attrib(tag, value, (x, y - j * h), dxfattribs={"height": h, "flags": 0 if j == 0 else 1})
    for ring in plan["beds"]:
        msp.add_lwpolyline(ring, close=True, dxfattribs={"layer": "L-PLNT-BEDS"})
        hatch = msp.add_hatch(dxfattribs={"layer": "L-PLNT-BEDS"})
        hatch.set_pattern_fill("ANSI31", scale=0.25)
        hatch.paths.add_polyline_path(ring, is_closed=True)
    for i, s in enumerate(plan["species"]):
        for j, value in enumerate((s["symbol"], s["botanical_name"], s["common_name"], str(s["quantity"]))):
            msp.add_text(value, dxfattribs={"height": h, "layer": "L-ANNO-SCHD", "insert": (j * 20, -i * 2 * h)})
    doc.saveas(path)


def run(bench: Bench) -> None:
    import ezdxf

    from verdant.core.native import _native

    sizes = (2000,) if bench.quick else (2000, 20000)
    results = []
    with tempfile.TemporaryDirectory(prefix="verdant-bench-") as tmp:
        for n in sizes:
            plan = _plan(n)
            case = f"{n:,} plants, 60 species, {len(plan['beds'])} beds"
            ours = Path(tmp) / "ours.dxf"
            bench.add(case, BASELINE, n, time_python(lambda: _native.write_plan_dxf(plan, str(ours)), bench.repeat))
            peer = Path(tmp) / "ezdxf.dxf"
            bench.add(case, f"ezdxf {ezdxf.__version__}", n,
                      time_python(lambda: _ezdxf(plan, peer), max(1, min(bench.repeat, 3))))
            doc = ezdxf.readfile(ours)
            auditor = doc.audit()
            results.append({"case": case, "audit_errors": len(auditor.errors), "audit_fixes": len(auditor.fixes),
                            "inserts": len(doc.modelspace().query("INSERT")), "bytes": ours.stat().st_size})
    bench.extra["audit"] = results
    for r in results:
        bench.log(f"  {r['case']}: Verdant's file read back by ezdxf: {r['inserts']} inserts, audit "
                  f"{r['audit_errors']} errors, {r['audit_fixes']} fixes, {r['bytes'] / 1e6:.1f} MB")
