# SPDX-License-Identifier: GPL-3.0-or-later
"""CAD site plans (DXF) as zones: verdant.core.site.zones_from_dxf and the native reader. The
drawings are written by ezdxf (Debian's python3-ezdxf), independently of Verdant."""

from __future__ import annotations

import json
import math

import ezdxf
import numpy as np
import pytest

from verdant.core import site
from verdant.core.errors import FormatError, UsageError
from verdant.core.native import _native


def square(x0, y0, w, h):
    return [(x0, y0), (x0 + w, y0), (x0 + w, y0 + h), (x0, y0 + h)]


def drawing(path, scale=1.0, insunits=6, lawn_layer="L-SITE-LAWN", extra=None):
    doc = ezdxf.new("R2010")
    doc.header["$INSUNITS"] = insunits
    msp = doc.modelspace()

    def ring(points, layer):
        msp.add_lwpolyline([(x * scale, y * scale) for x, y in points], close=True,
                           dxfattribs={"layer": layer})

    ring(square(0, 0, 40, 30), lawn_layer)
    ring(square(0, 14, 40, 2), "Paths")            # a zone word, plural
    ring(square(10, 20, 6, 4), "A-BLDG-OUTL")       # a CAD-standard code
    ring(square(28, 2, 8, 5), "Water features")
    msp.add_circle((30 * scale, 22 * scale), 3 * scale, dxfattribs={"layer": "TREES"})
    msp.add_text("Site plan", dxfattribs={"layer": "TEXT"})
    msp.add_lwpolyline([(0, 0), (5 * scale, 5 * scale)], dxfattribs={"layer": "L-SITE-LAWN"})
    if extra:
        extra(doc, msp)
    doc.saveas(path)
    return path


def areas(doc):
    cells = np.array(doc["cells"]).reshape(doc["height"], doc["width"])
    a = doc["cell_size"] ** 2
    return {name: (cells == i).sum() * a for i, name in enumerate(doc["labels"])}


def test_layers_name_the_zones_and_circles_the_trees(tmp_path):
    path = drawing(tmp_path / "plan.dxf")
    doc = site.zones_from_dxf(path, {**site.default_options(), "cell_size_m": 0.5})
    a = areas(doc)
    assert doc["units"] == "m" and doc["source_units"] == "m"
    assert a["path"] == pytest.approx(80, abs=1) and a["building"] == pytest.approx(24, abs=1)
    assert a["water"] == pytest.approx(40, abs=1)
    (tree,) = doc["trees"]
    assert (tree["x"], tree["y"], tree["crown_diameter_m"]) == pytest.approx((30, 22, 6))
    assert "_drawing_units" not in tree
    # The lawn less what is drawn on it, and less the tree's root protection zone.
    assert a["lawn"] == pytest.approx(1200 - 80 - 24 - 40 - math.pi * 9, abs=6)
    # TEXT holds no outline, so only layers with outlines are named as left out: none here.
    assert not doc.get("warnings")
    # The text layer names no zone; the open polyline is no outline.
    raw = _native.read_dxf_plan(str(path))
    assert raw["open_polylines"] == 1 and len(raw["rings"]) == 4


def test_drawing_units_are_converted_to_metres(tmp_path):
    metres = site.zones_from_dxf(drawing(tmp_path / "m.dxf"), site.default_options())
    millimetres = site.zones_from_dxf(drawing(tmp_path / "mm.dxf", scale=1000.0, insunits=4),
                                      site.default_options())
    assert millimetres["source_units"] == "mm" and millimetres["units"] == "m"
    assert areas(millimetres) == pytest.approx(areas(metres), abs=0.5)
    assert millimetres["trees"][0]["crown_diameter_m"] == pytest.approx(6.0)
    unitless = site.zones_from_dxf(drawing(tmp_path / "u.dxf", insunits=0), site.default_options())
    assert unitless["units"] == "unknown"
    feet = site.zones_from_dxf(drawing(tmp_path / "u.dxf", insunits=0),
                               {**site.default_options(), "units": "ft", "cell_size_m": 0.05})
    assert areas(feet)["path"] == pytest.approx(80 * 0.3048 ** 2, rel=0.1)  # 12 rows of cells


def test_bulged_segments_are_followed_as_arcs(tmp_path):
    def stadium(doc, msp):
        # A 20 x 10 rectangle with a half disc of radius 5 on its right side (bulge 1 = 180 deg).
        msp.add_lwpolyline([(60, 0, 0, 0, 0), (80, 0, 0, 0, 1), (80, 10, 0, 0, 0), (60, 10, 0, 0, 0)],
                           format="xyseb", close=True, dxfattribs={"layer": "Pond"})

    path = drawing(tmp_path / "plan.dxf", extra=stadium)
    doc = site.zones_from_dxf(path, {**site.default_options(), "cell_size_m": 0.25})
    assert areas(doc)["water"] == pytest.approx(40 + 200 + math.pi * 25 / 2, rel=0.02)


def test_blocks_are_templates_not_the_plan(tmp_path):
    def block(doc, msp):
        symbol = doc.blocks.new("BED")
        symbol.add_lwpolyline(square(0, 0, 100, 100), close=True, dxfattribs={"layer": "Lawn"})

    raw = _native.read_dxf_plan(str(drawing(tmp_path / "plan.dxf", extra=block)))
    assert len(raw["rings"]) == 4  # the block's square is not among them


def test_unnamed_layers_need_a_layer_map(tmp_path):
    path = drawing(tmp_path / "plan.dxf", lawn_layer="ZONE-01")
    doc = site.zones_from_dxf(path, site.default_options())
    assert areas(doc)["lawn"] == 0 and "ZONE-01" in doc["warnings"][0]
    mapped = site.zones_from_dxf(path, {**site.default_options(), "layer_map": "zone-01=lawn"})
    assert areas(mapped)["lawn"] > 1000
    with pytest.raises(UsageError, match="LAYER=zone"):
        site.zones_from_dxf(path, {**site.default_options(), "layer_map": "ZONE-01=meadowland"})
    empty = tmp_path / "nothing.dxf"
    d = ezdxf.new()
    d.modelspace().add_lwpolyline(square(0, 0, 5, 5), close=True, dxfattribs={"layer": "X1"})
    d.saveas(empty)
    with pytest.raises(FormatError, match="no closed polyline on a layer that names a zone.*X1"):
        site.zones_from_dxf(empty, site.default_options())


def test_site_command_reads_dxf_and_bad_files_are_refused(tmp_path):
    out = tmp_path / "zones.json"
    report = site.site_file(drawing(tmp_path / "plan.dxf"), out, site.default_options())
    assert json.loads(out.read_text())["width"] == report["width"] > 0
    (tmp_path / "bad.dxf").write_text("this is not a drawing\n")
    with pytest.raises(FormatError, match="not a DXF drawing"):
        site.site_file(tmp_path / "bad.dxf", out, site.default_options())
    (tmp_path / "binary.dxf").write_bytes(b"AutoCAD Binary DXF\r\n\x1a\x00")
    with pytest.raises(FormatError, match="binary DXF"):
        site.site_file(tmp_path / "binary.dxf", out, site.default_options())


@pytest.mark.parametrize("layer, zone", [
    ("L-SITE-LAWN", "lawn"), ("C-ROAD", "road"), ("Lawn areas", "lawn"), ("footpaths", "path"),
    ("L-SITE-WATR", "water"), ("A-BLDG-OUTL", "building"), ("0", None), ("DIMENSIONS", None),
    ("Existing trees", "tree"), ("car park", "road"),
])
def test_layer_names(layer, zone):
    assert site.layer_zone(layer, {}) == zone
