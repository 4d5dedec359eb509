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
    inserts = doc.modelspace().query("INSERT")
    assert collections.Counter(i.dxf.name for i in inserts) == expected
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
            "L-ANNO-SCHD", "L-ANNO-NARW", "L-ANNO-SCAL", "L-ANNO-TTLB"} <= layers
    # Survey coordinates: the inserts sit where the layout's origin puts them.
    x0, y0 = layout_doc["origin"][:2]
    drawn = sorted((round(i.dxf.insert.x, 3), round(i.dxf.insert.y, 3)) for i in inserts)
    assert drawn == sorted((round(x0 + p["x"], 3), round(y0 + p["y"], 3)) for p in layout_doc["plants"])
    assert len(doc.modelspace().query("HATCH")) == len(layout_doc["polygons"])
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
                          "--json", str(tmp_path / "r.json")], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert json.loads((tmp_path / "r.json").read_text())["inserts"] > 0
    bad = subprocess.run([str(VERDANT), "export-dxf", str(tmp_path / "nope.json"), "--out",
                          str(tmp_path / "q.dxf")], capture_output=True, text=True)
    assert bad.returncode == 1 and "does not exist" in bad.stderr
