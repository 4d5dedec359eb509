# SPDX-License-Identifier: GPL-3.0-or-later
"""Site zones: the scene matrix M = (X, Y) of the paper, as ``zones.json`` (DESIGN.md).

Built from a site plan (GeoJSON polygons whose property names the zone; existing trees as
points with their sizes) or read back from a ``zones.json``. Existing trees are kept with a root
protection zone that nothing is planted in: a radius of 12 x the trunk diameter where it is
known (BS 5837:2012, section 4.6), else the crown's drip line.
"""

from __future__ import annotations

import json
import math
import os
import re
from pathlib import Path
from typing import Any

import numpy as np

from .errors import FormatError, UsageError
from .files import write_json
from .ingest import UNITS_TO_METRES
from .native import _native

LABELS: tuple[str, ...] = tuple(_native.ZONE_LABELS)
LAWN = LABELS.index("lawn")
# What site plans call their zones, and the zone each becomes.
ALIASES = {
    "lawn": "lawn", "grass": "lawn", "grassland": "lawn", "park": "lawn", "meadow": "lawn",
    "garden": "lawn", "planting": "lawn", "green": "lawn",
    "building": "building", "house": "building", "roof": "building",
    "water": "water", "pond": "water", "lake": "water", "river": "water", "stream": "water",
    "road": "road", "highway": "road", "street": "road", "parking": "road", "car park": "road",
    "path": "path", "footway": "path", "footpath": "path", "cycleway": "path", "track": "path",
    "paving": "paving", "plaza": "paving", "pavement": "paving", "square": "paving",
    "terrace": "paving", "tree": "tree", "steep": "steep", "outside": "outside",
}
LABEL_PROPERTIES = ("zone", "label", "type", "class", "landuse", "category", "layer")
# A raster beyond this many cells is refused: a unit mistake (feet read as millimetres).
MAX_CELLS = 200_000_000


def default_options() -> dict[str, Any]:
    return {"cell_size_m": 0.5, "scan_cell_m": 0.0, "label_property": "", "layer_map": "",
            "units": "auto", "background": "outside"}


def _label_of(properties: dict[str, Any], chosen: str, where: str) -> str:
    keys = [chosen] if chosen else [k for k in LABEL_PROPERTIES if k in properties]
    if not keys or keys[0] not in properties:
        raise FormatError(f"{where} has no zone property (looked for "
                          f"{chosen or ', '.join(LABEL_PROPERTIES)}); name it with "
                          "--label-property")
    raw = str(properties[keys[0]]).strip().lower()
    if raw not in ALIASES:
        raise FormatError(f"{where}: zone '{properties[keys[0]]}' is not one Verdant knows; use "
                          f"one of {', '.join(LABELS)} (or {', '.join(sorted(set(ALIASES) - set(LABELS)))})")
    return ALIASES[raw]


def _rings(geometry: dict[str, Any], where: str) -> list[tuple[np.ndarray, list[np.ndarray]]]:
    kind = geometry.get("type")
    coordinates = geometry.get("coordinates")
    if kind == "Polygon":
        polygons = [coordinates]
    elif kind == "MultiPolygon":
        polygons = coordinates
    else:
        raise FormatError(f"{where}: geometry {kind} is not a Polygon or MultiPolygon")
    out = []
    for polygon in polygons:
        rings = []
        for ring in polygon:
            a = np.asarray(ring, dtype=np.float64)
            if a.ndim != 2 or a.shape[1] < 2 or len(a) < 4:
                raise FormatError(f"{where}: a ring needs at least 4 positions (closed)")
            a = a[:, :2]
            if np.allclose(a[0], a[-1]):
                a = a[:-1]
            rings.append(a)
        out.append((rings[0], rings[1:]))
    return out


def _crs_of(doc: dict[str, Any]) -> str | None:
    crs = doc.get("crs")
    if isinstance(crs, dict):
        name = crs.get("properties", {}).get("name", "")
        if "EPSG" in name.upper():
            code = name.upper().split("EPSG")[-1].strip(":").split(":")[-1]
            if code.isdigit():
                return f"EPSG:{code}"
        return name or None
    return None


def zones_from_geojson(path: str | os.PathLike[str], options: dict[str, Any]) -> dict[str, Any]:
    """A zones.json document from a GeoJSON site plan."""
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
    except json.JSONDecodeError as error:
        raise FormatError(f"{path} is not valid JSON: {error}") from None
    if doc.get("type") != "FeatureCollection" or not isinstance(doc.get("features"), list):
        raise FormatError(f"{path} is not a GeoJSON FeatureCollection")
    polygons, trees = [], []
    for number, feature in enumerate(doc["features"]):
        where = f"{path} feature {number}"
        geometry = feature.get("geometry") or {}
        properties = feature.get("properties") or {}
        if geometry.get("type") == "Point":
            label = _label_of(properties, options["label_property"], where)
            if label != "tree":
                raise FormatError(f"{where}: a point is an existing tree (zone 'tree'), not "
                                  f"'{label}'; draw zones as polygons")
            trees.append(_tree(properties, geometry["coordinates"], where))
            continue
        label = _label_of(properties, options["label_property"], where)
        for outer, holes in _rings(geometry, where):
            polygons.append((outer, holes, label))
    if not polygons:
        raise FormatError(f"{path} holds no polygons: a site plan needs at least one zone")
    source_crs = _crs_of(doc)
    units = options["units"]
    if units not in UNITS_TO_METRES or units == "unknown":
        raise UsageError(f"units '{units}' are not auto, m, ft or us-ft")
    all_xy = np.concatenate([p[0] for p in polygons])
    info = _native.describe_crs(source_crs) if source_crs else None
    geographic = (info["geographic"] if info else
                  bool(np.all(np.abs(all_xy[:, 0]) <= 180) and np.all(np.abs(all_xy[:, 1]) <= 90)))
    crs = source_crs
    if units == "auto" and geographic:
        # RFC 7946 GeoJSON is longitude and latitude: project to the UTM zone of the site.
        lon, lat = float(all_xy[:, 0].mean()), float(all_xy[:, 1].mean())
        zone = int((lon + 180) // 6) + 1
        crs = f"EPSG:{32600 + zone if lat >= 0 else 32700 + zone}"
        polygons = [(_project(o, crs), [_project(h, crs) for h in hs], lab) for o, hs, lab in polygons]
        for t in trees:
            t["x"], t["y"] = (float(v) for v in _project(np.array([[t["x"], t["y"]]]), crs)[0])
        source_units, units_out, scale = "degree", "m", 1.0
    elif units != "auto":
        source_units, units_out, scale = units, "m", UNITS_TO_METRES[units]
    elif info and info["horizontal_to_metres"]:
        source_units, units_out = info["horizontal_unit"], "m"
        scale = float(info["horizontal_to_metres"])
    else:
        source_units, units_out, scale = "unknown", "unknown", 1.0
    return _rasterise(polygons, trees, crs, source_units, units_out, scale, options)


def _rasterise(polygons: list, trees: list[dict[str, Any]], crs: str | None, source_units: str,
               units_out: str, scale: float, options: dict[str, Any]) -> dict[str, Any]:
    """A zones.json document from labelled polygons (later ones paint over earlier ones) and
    existing trees, in drawing units times ``scale``."""
    if scale != 1.0:
        polygons = [(o * scale, [h * scale for h in hs], lab) for o, hs, lab in polygons]
    for t in trees:
        # Sizes drawn in the plan (a DXF circle) scale with it; sizes given in metres do not.
        drawn = t.pop("_drawing_units", False)
        if scale != 1.0:
            t["x"], t["y"] = t["x"] * scale, t["y"] * scale
            for key in ("crown_diameter_m", "height_m", "trunk_diameter_m", "protection_radius_m"):
                if drawn and t.get(key):
                    t[key] = t[key] * scale
    cell = float(options["cell_size_m"])
    if not cell > 0:
        raise UsageError("cell size must be positive")
    span = np.ptp(np.concatenate([p[0] for p in polygons]), axis=0)
    if (span[0] / cell + 1) * (span[1] / cell + 1) > MAX_CELLS:
        raise UsageError(f"the site plan spans {span[0]:.0f} x {span[1]:.0f} m: at {cell:g} m "
                         "cells that is too many; check its units (--units) or use a coarser "
                         "--cell-size")
    native = [(o, hs, LABELS.index(lab)) for o, hs, lab in polygons]
    raster = _native.rasterize_zones(native, cell, LABELS.index(options["background"]))
    cells = np.array(raster.cells)
    _protect_roots(cells, raster.origin_x, raster.origin_y, cell, trees)
    return {
        "units": units_out, "source_units": source_units, "crs": crs,
        "origin": [raster.origin_x, raster.origin_y], "cell_size": cell,
        "width": raster.width, "height": raster.height, "labels": list(LABELS),
        "cells": cells.ravel().tolist(), "trees": trees,
        "counts": {name: int((cells == i).sum()) for i, name in enumerate(LABELS)},
    }


# National CAD Standard layer codes (L-SITE-BLDG, C-ROAD, ...) and the zone each names.
CAD_CODES = {"bldg": "building", "watr": "water", "pond": "water", "road": "road",
             "pkng": "road", "walk": "path", "path": "path", "pave": "paving", "lawn": "lawn",
             "turf": "lawn", "grss": "lawn", "slop": "steep", "tree": "tree", "trees": "tree"}
# $INSUNITS codes (DXF reference, HEADER section): the unit's name and its length in metres.
INSUNITS = {1: ("in", 0.0254), 2: ("ft", 0.3048), 3: ("mi", 1609.344), 4: ("mm", 0.001),
            5: ("cm", 0.01), 6: ("m", 1.0), 7: ("km", 1000.0), 10: ("yd", 0.9144),
            14: ("dm", 0.1), 21: ("us-ft", 1200.0 / 3937.0)}


def layer_zone(layer: str, mapping: dict[str, str]) -> str | None:
    """The zone a CAD layer stands for: the layer map's choice, else a CAD-standard code or a
    zone word among the parts of its name ("L-SITE-LAWN", "Lawn areas", "C_ROAD"); None when
    the layer names no zone (text, dimensions, a title block)."""
    key = layer.strip().lower()
    if key in mapping:
        return mapping[key]
    words = [w for w in re.split(r"[^a-z0-9]+", key) if w]
    # Two-word names first ("car park"), then single parts, the last first: it is the most
    # specific in CAD layer names.
    for first, second in reversed(list(zip(words, words[1:]))):
        if f"{first} {second}" in ALIASES:
            return ALIASES[f"{first} {second}"]
    for word in reversed(words):
        if word in CAD_CODES:
            return CAD_CODES[word]
        if word in ALIASES:
            return ALIASES[word]
        if word.endswith("s") and word[:-1] in ALIASES:
            return ALIASES[word[:-1]]
    return None


def parse_layer_map(text: str) -> dict[str, str]:
    """``"LAYER=zone,LAYER=zone"`` into {layer (lower case): zone}; raises UsageError."""
    mapping: dict[str, str] = {}
    for item in filter(None, (part.strip() for part in (text or "").split(","))):
        layer, sep, zone = item.partition("=")
        zone = zone.strip().lower()
        if not sep or not layer.strip() or zone not in ALIASES:
            raise UsageError(f"layer map entry '{item}': give LAYER=zone with a zone of "
                             f"{', '.join(LABELS)}")
        mapping[layer.strip().lower()] = ALIASES[zone]
    return mapping


def zones_from_dxf(path: str | os.PathLike[str], options: dict[str, Any]) -> dict[str, Any]:
    """A zones.json document from a CAD site plan (DXF): every closed polyline on a layer that
    names a zone (``layer_zone``) is a polygon of it, larger ones painted first so that the
    small shapes on them (a path across the lawn) win; circles on tree layers are existing
    trees (crown = the circle)."""
    plan = _native.read_dxf_plan(str(path))
    mapping = parse_layer_map(options.get("layer_map", ""))
    polygons, skipped = [], set()
    for layer, ring in plan["rings"]:
        zone = layer_zone(layer, mapping)
        if zone is None:
            skipped.add(layer)
        elif zone == "tree":
            # A drawn crown outline: its centroid and equivalent diameter.
            area = abs(_ring_area(ring))
            if area > 0:
                x, y = ring.mean(axis=0)
                plan["circles"].append((layer, float(x), float(y), math.sqrt(area / math.pi)))
        else:
            polygons.append((ring, [], zone))
    trees = []
    for layer, x, y, radius in plan["circles"]:
        if layer_zone(layer, mapping) == "tree" and radius > 0:
            trees.append({"x": float(x), "y": float(y), "crown_diameter_m": 2.0 * radius,
                          "height_m": None, "trunk_diameter_m": None, "species": None,
                          "protection_radius_m": radius, "_drawing_units": True})
    if not polygons:
        named = sorted({layer for layer, _ in plan["rings"]})
        raise FormatError(
            f"{path}: no closed polyline on a layer that names a zone (closed polylines on "
            f"{', '.join(named) or 'no layer'}; {plan['open_polylines']} open polylines); map "
            "layers to zones with --layer-map LAYER=zone,...")
    polygons.sort(key=lambda p: -abs(_ring_area(p[0])))
    units = options["units"]
    if units not in UNITS_TO_METRES:
        raise UsageError(f"units '{units}' are not auto, m, ft, us-ft or unknown")
    if units == "auto":
        source_units, scale = INSUNITS.get(plan["insunits"], ("unknown", 1.0))
        units_out = "unknown" if source_units == "unknown" else "m"
    elif units == "unknown":
        source_units, units_out, scale = "unknown", "unknown", 1.0
    else:
        source_units, units_out, scale = units, "m", UNITS_TO_METRES[units]
    doc = _rasterise(polygons, trees, None, source_units, units_out, scale, options)
    if skipped:
        doc["warnings"] = [f"layers naming no zone were left out: {', '.join(sorted(skipped))} "
                           "(map them with --layer-map LAYER=zone)"]
    return doc


def _ring_area(ring: np.ndarray) -> float:
    local = ring - ring[0]
    return 0.5 * float(np.dot(local[:, 0], np.roll(local[:, 1], -1))
                       - np.dot(local[:, 1], np.roll(local[:, 0], -1)))


def _project(xy: np.ndarray, crs: str) -> np.ndarray:
    cloud = _native.PointCloud(np.column_stack([xy[:, 0], xy[:, 1], np.zeros(len(xy))]),
                               origin=(0.0, 0.0, 0.0))
    _native.reproject(cloud, "EPSG:4326", crs)
    return np.asarray(cloud.points, dtype=np.float64)[:, :2] + np.asarray(cloud.origin)[:2]


def _tree(properties: dict[str, Any], coordinates: list[float], where: str) -> dict[str, Any]:
    def number(*keys: str, scale: float = 1.0) -> float | None:
        for key in keys:
            if properties.get(key) not in (None, ""):
                try:
                    value = float(properties[key]) * scale
                except (TypeError, ValueError):
                    raise FormatError(f"{where}: {key} '{properties[key]}' is not a number") from None
                if not value > 0:
                    raise FormatError(f"{where}: {key} must be positive")
                return value
        return None

    crown = number("crown_diameter_m", "crown_m", "spread_m")
    trunk = number("trunk_diameter_m") or number("dbh_cm", scale=0.01)
    if crown is None and trunk is None:
        raise FormatError(f"{where}: an existing tree needs crown_diameter_m or a trunk diameter "
                          "(trunk_diameter_m or dbh_cm) for its root protection zone")
    radius = 12.0 * trunk if trunk is not None else crown / 2.0
    return {"x": float(coordinates[0]), "y": float(coordinates[1]), "crown_diameter_m": crown,
            "height_m": number("height_m"), "trunk_diameter_m": trunk,
            "species": properties.get("species"), "protection_radius_m": radius}


def _protect_roots(cells: np.ndarray, x0: float, y0: float, cell: float,
                   trees: list[dict[str, Any]]) -> None:
    tree = LABELS.index("tree")
    h, w = cells.shape
    for t in trees:
        r = t["protection_radius_m"]
        c0, c1 = int((t["x"] - r - x0) // cell), int((t["x"] + r - x0) // cell) + 1
        r0, r1 = int((t["y"] - r - y0) // cell), int((t["y"] + r - y0) // cell) + 1
        c0, r0 = max(c0, 0), max(r0, 0)
        c1, r1 = min(c1, w), min(r1, h)
        if c0 >= c1 or r0 >= r1:
            continue
        yy, xx = np.mgrid[r0:r1, c0:c1]
        inside = (x0 + (xx + 0.5) * cell - t["x"]) ** 2 + (y0 + (yy + 0.5) * cell - t["y"]) ** 2 <= r * r
        block = cells[r0:r1, c0:c1]
        block[inside] = tree


CLOUD_SUFFIXES = (".ply", ".pcd", ".las", ".xyz", ".csv", ".txt", ".pts")


def zones_from_cloud(path: str | os.PathLike[str], options: dict[str, Any]) -> dict[str, Any]:
    """A zones.json document classified from a scan (the file's ground class, else SMRF)."""
    from .ingest import place_in_metres, read_cloud

    cloud, report = read_cloud(path)
    placed = place_in_metres(cloud, report, units=options["units"])
    classify = _native.ClassifyOptions()
    classify.cell_m = float(options.get("scan_cell_m") or 0.0)  # 0: from the point density
    result = _native.classify_site(cloud, classify)
    raster = result["zones"]
    cells = np.array(raster.cells)
    trees = [{"x": t["x"], "y": t["y"], "crown_diameter_m": round(t["crown_diameter_m"], 3),
              "height_m": round(t["height_m"], 3), "trunk_diameter_m": None, "species": None,
              "protection_radius_m": round(t["crown_diameter_m"] / 2, 3)} for t in result["trees"]]
    crs = placed.get("crs")
    crs = crs.get("definition") if isinstance(crs, dict) else crs
    return {
        "units": placed["units"], "source_units": placed.get("source_units", "unknown"),
        "crs": crs or None,
        "origin": [raster.origin_x, raster.origin_y], "cell_size": raster.cell_size_m,
        "width": raster.width, "height": raster.height, "labels": list(LABELS),
        "cells": cells.ravel().tolist(), "trees": trees,
        "counts": {name: int((cells == i).sum()) for i, name in enumerate(LABELS)},
        "classified": {"ground_from_file": result["ground_from_file"],
                       "colour_used": result["colour_used"], "buildings": result["buildings"],
                       "elapsed_ms": round(result["elapsed_ms"], 3)},
    }


def read_zones(path: str | os.PathLike[str]) -> dict[str, Any]:
    """A zones.json, checked: sizes, labels, cell size."""
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
    except json.JSONDecodeError as error:
        raise FormatError(f"{path} is not valid JSON: {error}") from None
    for key in ("origin", "cell_size", "width", "height", "labels", "cells"):
        if key not in doc:
            raise FormatError(f"{path} lacks '{key}': it is not a zones.json")
    unknown = [name for name in doc["labels"] if name not in LABELS]
    if unknown:
        raise FormatError(f"{path}: unknown zone labels {', '.join(map(str, unknown))}; known: "
                          f"{', '.join(LABELS)}")
    width, height = int(doc["width"]), int(doc["height"])
    cells = np.asarray(doc["cells"], dtype=np.int64)
    if cells.size != width * height:
        raise FormatError(f"{path}: {cells.size} cells, not width x height = {width * height}")
    if cells.size and (cells.min() < 0 or cells.max() >= len(doc["labels"])):
        raise FormatError(f"{path}: a cell holds a label index outside 0..{len(doc['labels']) - 1}")
    # The file's own label order, mapped onto the native one.
    remap = np.array([LABELS.index(name) for name in doc["labels"]], dtype=np.uint8)
    doc["_grid"] = remap[cells].reshape(height, width)
    doc.setdefault("trees", [])
    if not float(doc["cell_size"]) > 0:
        raise FormatError(f"{path}: cell_size must be positive")
    return doc


def raster(doc: dict[str, Any]) -> Any:
    return _native.ZoneRaster(doc["_grid"], float(doc["origin"][0]), float(doc["origin"][1]),
                              float(doc["cell_size"]))


def site_file(source: str | os.PathLike[str], out: str | os.PathLike[str],
              options: dict[str, Any]) -> dict[str, Any]:
    """``bin/verdant site``: a site plan (GeoJSON) or zones.json into zones.json."""
    path = Path(source)
    if not path.is_file():
        raise FileNotFoundError(f"{path} does not exist")
    with open(path, "rb") as stream:
        head = stream.read(4096)  # the start tells a GeoJSON plan from a zones.json
    if path.suffix.lower() in (".geojson", ".json") and b'"FeatureCollection"' in head:
        doc = zones_from_geojson(path, options)
    elif path.suffix.lower() == ".json":
        doc = read_zones(path)
        grid = doc.pop("_grid")
        doc["counts"] = {name: int((grid == i).sum()) for i, name in enumerate(LABELS)}
    elif path.suffix.lower() == ".dxf":
        doc = zones_from_dxf(path, options)
    elif path.suffix.lower() in CLOUD_SUFFIXES:
        doc = zones_from_cloud(path, options)
    else:
        raise UsageError(f"{path}: site zones come from a GeoJSON or DXF site plan, a scan "
                         f"({', '.join(CLOUD_SUFFIXES)}) or a zones.json")
    if doc["counts"].get("lawn", 0) == 0:
        doc["warnings"] = doc.get("warnings", []) + ["the site has no lawn: nothing can be planted"]
    write_json(out, {k: v for k, v in doc.items() if not k.startswith("_")})
    area = doc["cell_size"] ** 2
    return {"zones": str(out), "width": doc["width"], "height": doc["height"],
            "cell_size": doc["cell_size"], "units": doc["units"], "crs": doc["crs"],
            "area_m2": {name: round(n * area, 3) for name, n in doc.get("counts", {}).items()},
            "trees": len(doc.get("trees", [])), "warnings": doc.get("warnings", [])}


def lawn_area_m2(doc: dict[str, Any]) -> float:
    grid = doc["_grid"]
    return float((grid == LAWN).sum()) * float(doc["cell_size"]) ** 2


def describe(report: dict[str, Any]) -> str:
    parts = ", ".join(f"{name} {a:.0f} m2" for name, a in report["area_m2"].items() if a > 0)
    return (f"{report['zones']}: {report['width']} x {report['height']} cells of "
            f"{report['cell_size']:g} m ({parts}); {report['trees']} existing trees")



def _inside(ring: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Even-odd test of points (N, 2) against a ring (M, 2), vectorised over the points."""
    inside = np.zeros(len(xy), dtype=bool)
    x, y = xy[:, 0], xy[:, 1]
    for (ax, ay), (bx, by) in zip(ring, np.roll(ring, 1, axis=0)):
        crosses = (ay > y) != (by > y)
        with np.errstate(divide="ignore", invalid="ignore"):
            at = (bx - ax) * (y - ay) / (by - ay) + ax
        inside ^= crosses & (x < at)
    return inside


def buildings(zones_doc: dict[str, Any], clouds: list[Any]) -> list[dict[str, Any]]:
    """The site's buildings as blocks for a 3-D scene: each building zone's outline (absolute,
    simplified within half a cell) with its roof height, the 90th percentile of the survey
    points on it, standing on the 10th percentile of those within 2 m around it. A building no
    point falls on is left out (its height is unknown)."""
    label = LABELS.index("building")
    skip = [k for k in range(len(LABELS)) if k != label]
    outlines = _native.vectorize_zones(raster(zones_doc), 0.5 * float(zones_doc["cell_size"]), skip)
    if not outlines:
        return []
    xyz = np.vstack([np.asarray(c.points, dtype=np.float64) + np.asarray(c.origin) for c in clouds])
    out = []
    for outer, _holes, _label in outlines:
        ring = np.asarray(outer, dtype=np.float64)
        lo, hi = ring.min(axis=0) - 2.0, ring.max(axis=0) + 2.0
        near = xyz[np.all((xyz[:, :2] >= lo) & (xyz[:, :2] <= hi), axis=1)]
        on = _inside(ring, near[:, :2])
        if on.sum() < 3 or (~on).sum() < 3:
            continue
        top = float(np.percentile(near[on, 2], 90))
        base = float(np.percentile(near[~on, 2], 10))
        if top > base:
            out.append({"outline": ring.tolist(), "base_z": base, "top_z": top,
                        "points": int(on.sum())})
    return out
