# SPDX-License-Identifier: GPL-3.0-or-later
"""``bin/verdant export-dxf``: a layout.json as a DXF planting plan and a CSV plant schedule.

The drawing is written by the native library (dxflib, with what it lacks written by hand): see
``native/src/cad/plan.cpp``. Coordinates are absolute survey coordinates in metres, so the plan
overlays the survey; the schedule counts every plant of the layout and the herbaceous masses.
"""

from __future__ import annotations

import csv
import datetime
import io
import json
import os
from pathlib import Path
from typing import Any

from .errors import FormatError, UsageError
from .files import write_text
from . import site
from .native import _native

SCHEDULE_COLUMNS = ("symbol", "botanical_name", "common_name", "quantity", "planting_size",
                    "spacing_m", "remarks", "polygon")


def _read_layout(path: str | os.PathLike[str]) -> dict[str, Any]:
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise FileNotFoundError(f"{path} does not exist") from None
    except json.JSONDecodeError as error:
        raise FormatError(f"{path} is not valid JSON: {error}") from None
    for key in ("origin", "plants"):
        if key not in doc:
            raise FormatError(f"{path} lacks '{key}': it is not a layout.json")
    if not doc["plants"] and not doc.get("plantings"):
        raise UsageError(f"{path} holds no plants and no plantings: nothing to draw")
    return doc


def schedule(doc: dict[str, Any], per_area: bool = False) -> list[dict[str, Any]]:
    """Rows of the plant schedule: one per species (per planting area when asked)."""
    rows: dict[tuple, dict[str, Any]] = {}
    for p in doc["plants"]:
        key = (p["symbol"], p["polygon"] if per_area else None)
        row = rows.setdefault(key, {
            "symbol": p["symbol"], "botanical_name": p["species"], "common_name": p["common_name"],
            "quantity": 0, "planting_size": p["planting_size"], "spacing_m": "",
            "remarks": f"{p['form']}, {p['height_m']:g} m tall, {p['crown_diameter_m']:g} m crown",
            "polygon": p["polygon"] if per_area else "", "form": p["form"],
            "crown_diameter_m": p["crown_diameter_m"], "height_m": p["height_m"]})
        row["quantity"] += 1
    for m in doc.get("plantings", []):
        key = (m["symbol"], m["polygon"] if per_area else None)
        row = rows.setdefault(key, {
            "symbol": m["symbol"], "botanical_name": m["species"], "common_name": m["common_name"],
            "quantity": 0, "planting_size": m["planting_size"], "spacing_m": m["spacing_m"],
            "remarks": f"{m['form']}, mass planting", "polygon": m["polygon"] if per_area else "",
            "form": m["form"], "crown_diameter_m": m["spacing_m"], "height_m": 0.0})
        row["quantity"] += m["count"]
    return sorted(rows.values(), key=lambda r: (r["polygon"] if per_area else 0, r["symbol"]))


def write_schedule_csv(rows: list[dict[str, Any]], path: str | os.PathLike[str]) -> None:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=SCHEDULE_COLUMNS, extrasaction="ignore",
                            lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    write_text(path, buffer.getvalue())


def zone_outlines(zones_doc: dict[str, Any]) -> list[tuple[str, list[Any]]]:
    """The zones of a read zones.json as (kind, [outline, *holes]) for the plan.

    Outlines follow the cell edges simplified within half a cell, which is below a pen's width
    at plan scales for survey cells of 0.5 m; root protection zones are drawn as circles with
    their trees, and cells outside the site not at all.
    """
    skip = [site.LABELS.index("tree"), site.LABELS.index("outside")]
    outlines = _native.vectorize_zones(site.raster(zones_doc), 0.5 * float(zones_doc["cell_size"]),
                                       skip)
    return [(site.LABELS[label], [outer, *holes]) for outer, holes, label in outlines]


def export(layout_path: str | os.PathLike[str], out: str | os.PathLike[str],
           schedule_path: str | os.PathLike[str] | None = None, per_area: bool = False,
           project: str | None = None, scale: float = 500.0,
           zones_path: str | os.PathLike[str] | None = None) -> dict[str, Any]:
    doc = _read_layout(layout_path)
    if not scale > 0:
        raise UsageError("the sheet scale must be positive (500 for 1:500)")
    ox, oy = float(doc["origin"][0]), float(doc["origin"][1])
    rows = schedule(doc)
    index = {r["symbol"]: k for k, r in enumerate(rows)}
    species = [{**r, "spacing_m": float(r["spacing_m"] or 0.0)} for r in rows]
    plants = [(index[p["symbol"]], ox + p["x"], oy + p["y"], float(p.get("rotation_deg", 0.0)))
              for p in doc["plants"]]
    beds = [[[ox + x, oy + y] for x, y in poly["vertices"]] for poly in doc.get("polygons", [])]
    existing: list[tuple[float, float, float, float]] = []
    zones: list[tuple[str, list[Any]]] = []
    if zones_path is not None:
        zones_doc = site.read_zones(zones_path)
        existing = [(t["x"], t["y"], float(t.get("crown_diameter_m") or 0.0),
                     float(t.get("protection_radius_m") or 0.0))
                    for t in zones_doc.get("trees", [])]
        zones = zone_outlines(zones_doc)
    plan = {"species": species, "plants": plants, "beds": beds, "zones": zones,
            "existing": existing,
            "project": project or f"Planting plan: {Path(layout_path).stem}",
            "date": datetime.date.today().isoformat(), "scale": scale}
    report = _native.write_plan_dxf(plan, os.fspath(out))
    if schedule_path is not None:
        write_schedule_csv(schedule(doc, per_area), schedule_path)
        report["schedule"] = str(schedule_path)
    report["dxf"] = str(out)
    report["species"] = len(rows)
    report["plants"] = len(plants)
    return report
