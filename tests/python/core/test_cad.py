# SPDX-License-Identifier: GPL-3.0-or-later
"""verdant.core.cad and `bin/verdant export-dxf`: the DXF read back by ezdxf (audit clean,
inserts per species equal to the layout's counts, blocks and layers present), the CSV
schedule, and bad input that leaves no file behind."""

from __future__ import annotations

import collections
import csv
import json
import subprocess
from pathlib import Path

import ezdxf
import pytest

from verdant.core import cad, layout, site

ROOT = Path(__file__).resolve().parents[3]
VERDANT = ROOT / "bin" / "verdant"


@pytest.fixture(scope="module")
def planted(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("cad")
    ring = [[500000, 3500000], [500080, 3500000], [500080, 3500060], [500000, 3500060],
            [500000, 3500000]]
    plan = {"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"zone": "lawn"},
         "geometry": {"type": "Polygon", "coordinates": [ring]}},
        {"type": "Feature", "properties": {"zone": "water"},
         "geometry": {"type": "Polygon", "coordinates": [[
             [500005, 3500005], [500025, 3500005], [500025, 3500017], [500005, 3500017],
             [500005, 3500005]]]}},
        {"type": "Feature", "properties": {"zone": "building"},
         "geometry": {"type": "Polygon", "coordinates": [[
             [500060, 3500044], [500076, 3500044], [500076, 3500056], [500060, 3500056],
             [500060, 3500044]]]}},
        {"type": "Feature", "properties": {"zone": "tree", "trunk_diameter_m": 0.3,
                                           "crown_diameter_m": 7},
         "geometry": {"type": "Point", "coordinates": [500040, 3500030]}}]}
    (tmp / "plan.geojson").write_text(json.dumps(plan))
    site.site_file(tmp / "plan.geojson", tmp / "zones.json", {**site.default_options(), "units": "m"})
    layout.layout_file(tmp / "zones.json", tmp / "layout.json",
                       {"zone": "9a", "light": "full-sun", "region": "yangtze-delta"}, {"seed": 2},
                       database=tmp / "plants.sqlite")
    return tmp


def test_dxf_reads_back_clean_with_every_plant(planted):
    out = planted / "plan.dxf"
    report = cad.export(planted / "layout.json", out, planted / "schedule.csv",
                        zones_path=planted / "zones.json")
    doc = ezdxf.readfile(out)
    auditor = doc.audit()
    assert not auditor.errors and not auditor.fixes, [m.message for m in auditor.fixes[:5]]
    assert doc.dxfversion == "AC1015" and doc.header["$INSUNITS"] == 6
    layout_doc = json.loads((planted / "layout.json").read_text())
    expected = collections.Counter(f"PLNT-{p['symbol']}" for p in layout_doc["plants"])
    inserts = doc.modelspace().query('INSERT[layer!="L-ANNO-LGND"]')
    assert collections.Counter(i.dxf.name for i in inserts) == expected
    legend = doc.modelspace().query('INSERT[layer=="L-ANNO-LGND"]')
    assert {i.dxf.name for i in legend} == {f"PLNT-{r['symbol']}" for r in cad.schedule(layout_doc)}
    assert report["inserts"] == len(layout_doc["plants"])
    for name in expected:
        block = doc.blocks.get(name)
        assert block is not None and block.query("CIRCLE")
        assert {a.dxf.tag for a in block.query("ATTDEF")} == {"SYMBOL", "SPECIES", "SIZE", "HEIGHT"}
    first = inserts[0]
    tags = {a.dxf.tag: a.dxf.text for a in first.attribs}
    plant = next(p for p in layout_doc["plants"] if f"PLNT-{p['symbol']}" == first.dxf.name)
    assert tags["SPECIES"] == plant["species"] and tags["SIZE"] == plant["planting_size"]
    layers = {layer.dxf.name for layer in doc.layers}
    assert {"L-PLNT-TREE", "L-PLNT-SHRB", "L-PLNT-BEDS", "L-SITE-TREE", "L-SITE-RPZN",
            "L-ANNO-SCHD", "L-ANNO-NARW", "L-ANNO-SCAL", "L-ANNO-TTLB", "L-ANNO-LGND"} <= layers
    # Survey coordinates: the inserts sit where the layout's origin puts them.
    x0, y0 = layout_doc["origin"][:2]
    drawn = sorted((round(i.dxf.insert.x, 3), round(i.dxf.insert.y, 3)) for i in inserts)
    assert drawn == sorted((round(x0 + p["x"], 3), round(y0 + p["y"], 3)) for p in layout_doc["plants"])
    assert len(doc.modelspace().query('HATCH[layer=="L-PLNT-BEDS"]')) == len(layout_doc["polygons"])
    # The site's zones traced from the raster: the pond and the building as drawn in the site
    # plan (their edges lie on the 0.5 m cells), the lawn around them with both as holes.
    def area(e):
        points = [(p[0], p[1]) for p in e.get_points("xy")]
        return abs(sum(a[0] * b[1] - b[0] * a[1]
                       for a, b in zip(points, points[1:] + points[:1]))) / 2
    water = doc.modelspace().query('LWPOLYLINE[layer=="L-SITE-WATR"]')
    assert len(water) == 1 and area(water[0]) == pytest.approx(240.0) and water[0].closed
    assert len(doc.modelspace().query('HATCH[layer=="L-SITE-WATR"]')) == 1
    building = doc.modelspace().query('LWPOLYLINE[layer=="L-SITE-BLDG"]')
    assert len(building) == 1 and area(building[0]) == pytest.approx(192.0)
    lawn = sorted(area(e) for e in doc.modelspace().query('LWPOLYLINE[layer=="L-SITE-LAWN"]'))
    assert lawn[-1] == pytest.approx(4800.0) and len(lawn) == 4  # outline, pond, building, RPZ
    # The existing tree and its root protection zone (12 x 0.3 m).
    rpz = doc.modelspace().query('CIRCLE[layer=="L-SITE-RPZN"]')
    assert len(rpz) == 1 and rpz[0].dxf.radius == pytest.approx(3.6)


def test_schedule_csv_counts_every_plant(planted):
    out = planted / "plan2.dxf"
    cad.export(planted / "layout.json", out, planted / "area.csv", per_area=True)
    layout_doc = json.loads((planted / "layout.json").read_text())
    rows = list(csv.DictReader((planted / "area.csv").open()))
    herbs = sum(m["count"] for m in layout_doc["plantings"])
    assert sum(int(r["quantity"]) for r in rows) == len(layout_doc["plants"]) + herbs
    assert all(r["polygon"] != "" for r in rows)


def test_bad_input_leaves_nothing_behind(tmp_path, planted):
    empty = tmp_path / "empty.json"
    empty.write_text(json.dumps({"origin": [0, 0, 0], "plants": [], "plantings": []}))
    with pytest.raises(ValueError, match="nothing to draw"):
        cad.export(empty, tmp_path / "x.dxf")
    doc = json.loads((planted / "layout.json").read_text())
    doc["plants"][0]["crown_diameter_m"] = 0.0
    # A species without a size: the schedule row takes the first plant's facts.
    broken = tmp_path / "broken.json"
    broken.write_text(json.dumps({**doc, "plants": [doc["plants"][0]]}))
    with pytest.raises(ValueError, match="has no crown size"):
        cad.export(broken, tmp_path / "y.dxf")
    with pytest.raises(OSError, match="folder does not exist"):
        cad.export(planted / "layout.json", tmp_path / "missing" / "plan.dxf")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["broken.json", "empty.json"]


def test_command_line(planted, tmp_path):
    run = subprocess.run([str(VERDANT), "export-dxf", str(planted / "layout.json"), "--out",
                          str(tmp_path / "p.dxf"), "--schedule", str(tmp_path / "p.csv"),
                          "--json", str(tmp_path / "r.json")], capture_output=True, text=True, encoding="utf-8")
    assert run.returncode == 0, run.stderr
    assert json.loads((tmp_path / "r.json").read_text())["inserts"] > 0
    bad = subprocess.run([str(VERDANT), "export-dxf", str(tmp_path / "nope.json"), "--out",
                          str(tmp_path / "q.dxf")], capture_output=True, text=True, encoding="utf-8")
    assert bad.returncode == 1 and "does not exist" in bad.stderr


def _read_png(path: Path):
    """An 8-bit RGB/RGBA PNG as an (h, w, channels) array (zlib and the five row filters)."""
    import struct
    import zlib

    import numpy as np

    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    pos, idat, width = 8, b"", 0
    while pos < len(data):
        length, kind = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + length]
        if kind == b"IHDR":
            width, height, depth, colour = struct.unpack(">IIBB", body[:10])
            assert depth == 8 and colour in (2, 6)
            channels = 3 if colour == 2 else 4
        elif kind == b"IDAT":
            idat += body
        pos += 12 + length
    raw = zlib.decompress(idat)
    stride = width * channels
    out = np.zeros((height, stride), dtype=np.int32)
    previous = np.zeros(stride, dtype=np.int32)
    for r in range(height):
        kind, line = raw[r * (stride + 1)], np.frombuffer(raw, np.uint8, stride, r * (stride + 1) + 1).astype(np.int32)
        row = np.zeros(stride, dtype=np.int32)
        for i in range(stride):
            left = row[i - channels] if i >= channels else 0
            up, corner = previous[i], previous[i - channels] if i >= channels else 0
            if kind == 0:
                value = line[i]
            elif kind == 1:
                value = line[i] + left
            elif kind == 2:
                value = line[i] + up
            elif kind == 3:
                value = line[i] + (left + up) // 2
            else:
                p = left + up - corner
                pa, pb, pc = abs(p - left), abs(p - up), abs(p - corner)
                value = line[i] + (left if pa <= pb and pa <= pc else up if pb <= pc else corner)
            row[i] = value & 0xFF
        out[r], previous = row, row
    return out.reshape(height, width, channels)


def test_librecad_renders_the_plan(planted, tmp_path):
    import os
    import shutil

    if not (shutil.which("librecad") and shutil.which("pdftoppm")):
        if os.environ.get("CI") == "true":
            pytest.fail("librecad and pdftoppm are needed (scripts/install-deps.sh installs them)")
        pytest.skip("librecad or pdftoppm is not installed (scripts/install-deps.sh)")
    plan = tmp_path / "plan.dxf"
    cad.export(planted / "layout.json", plan, zones_path=planted / "zones.json")
    # LibreCAD 2.2 sizes the paper in drawing units when $INSUNITS says metres (an A4 page
    # 210 m wide), so it prints a copy whose units are unset; the geometry is the same file's.
    text = plan.read_text()
    at = text.index("$INSUNITS")
    head, _, rest = text[at:].partition("\n 70\n")
    copy = tmp_path / "librecad.dxf"
    copy.write_text(text[:at] + head + "\n 70\n0" + rest[rest.index("\n"):])
    env = {**os.environ, "QT_QPA_PLATFORM": "offscreen"}
    run = subprocess.run(["librecad", "dxf2pdf", "-a", str(copy.name)], cwd=tmp_path, env=env,
                         capture_output=True, text=True, encoding="utf-8", timeout=300)
    assert (tmp_path / "librecad.pdf").exists(), run.stdout + run.stderr
    subprocess.run(["pdftoppm", "-png", "-scale-to", "600", "librecad.pdf", "page"], cwd=tmp_path,
                   check=True, timeout=300)
    image = _read_png(next(tmp_path.glob("page*.png")))[:, :, :3]
    ink = (image < 200).any(axis=2).mean()
    green = ((image[:, :, 1] > 120) & (image[:, :, 0] < 100) & (image[:, :, 2] < 100)).sum()
    assert ink > 0.01, "LibreCAD drew a blank page"
    assert green > 20, "no tree canopies (layer L-PLNT-TREE, green) on the page"
