# SPDX-License-Identifier: GPL-3.0-or-later
"""verdant.core.plants.importer: the real tables, allometry fits, bad rows by line, and imports
that fail leaving the database as it was."""

from __future__ import annotations

import math

import pytest

from datasets import shared_file
from verdant.core import plants
from verdant.core.errors import FormatError, UsageError
from verdant.core.plants import importer
from verdant.core.plants.importer import ImportAborted, Mapping

NATCAP = "plants-sage-usda-natcap/plantdb_export_zone10.csv"
USDA = "plants-sage-usda-natcap/usda.orange.for_import.csv"
UTD = "urban-tree-database/TS3_Raw_tree_data.csv"


def test_natural_capital_table_merges_and_undoes_spreadsheet_dates(plant_db):
    report = plants.import_table(plant_db, shared_file(NATCAP), "natcap")
    assert report["rows"] == 356
    assert report["accepted"] == len(report["merged"]) >= 10
    assert report["rows"] == report["accepted"] + report["rejected_rows"]
    assert all(isinstance(r["line"], int) and r["line"] >= 2 and r["reason"]
               for r in report["rejected"])
    # "10-May" is zones 5-10: the disagreement with the catalogue's 3-7 is reported, not applied
    notes = [n["note"] for n in report["notes"] if n["species"] == "Elaeagnus umbellata"]
    assert any("zones 5-10 differ" in n for n in notes)
    assert plant_db.get_species("Elaeagnus umbellata").zone_min == 3
    acca = plant_db.get_species("Acca sellowiana")  # pH unknown in the catalogue: filled
    assert (acca.ph_min, acca.ph_max) == (5.5, 7.0) and "NatCap" in acca.sources
    # rows whose pH is the "0.0 - 0.0" placeholder are noted, never read as pH 0
    assert all(s.ph_min is None or s.ph_min > 0 for s in plant_db.all_species())


def test_natural_capital_table_cannot_add_incomplete_species(plant_db):
    before = len(plant_db.all_species())
    report = plants.import_table(plant_db, shared_file(NATCAP), "natcap", mode="add")
    assert len(plant_db.all_species()) == before  # no row has Chinese names or WUCOLS
    reasons = {r["kind"] for r in report["rejected"]}
    assert "incomplete or bad record" in reasons
    assert any("is missing" in r["reason"] for r in report["rejected"])


def test_usda_plants_table(plant_db):
    report = plants.import_table(plant_db, shared_file(USDA), "usda-plants")
    assert report["rows"] == 3912  # the file has no newline after its last row
    assert len(report["merged"]) >= 10
    assert report["rejections_by_reason"]["duplicate"] > 0


def test_urban_tree_database_allometry(plant_db):
    report = plants.import_table(plant_db, shared_file(UTD), "urban-tree-database")
    assert report["rows"] == 14487
    fitted = {f["species"] for f in report["fits"]}
    assert len(fitted) >= 60
    assert report["rejections_by_reason"].get("missing measurement", 0) > 0
    ginkgo = {a.model: a for a in plant_db.allometry("Ginkgo biloba")}
    fit = ginkgo["crown_m_from_height_m"]
    assert 0.5 < fit.b < 1.6 and fit.r2 > 0.5 and fit.n >= 100 and fit.source == "UTD"
    # the fit predicts the measured crowns' scale: a 20 m ginkgo has a crown of several metres
    assert 5 < fit.a * 20 ** fit.b < 20


def _write(path, text):
    path.write_text(text, encoding="utf-8")
    return path


MEASURE_MAP = """
[import]
target = "measurements"
reference = { key = "T", title = "test trees" }
[columns]
botanical_name = "name"
height_m = "h"
crown_m = "c"
dbh_cm = "d"
"""


def test_allometry_known_answer_and_too_few_trees(plant_db, tmp_path):
    lines = ["name,h,c,d"]
    for i in range(12):
        h = 2.0 + i
        lines.append(f"Ginkgo biloba,{h},{0.5 * h ** 1.2},{3.0 * h ** 1.5}")
    for i in range(4):
        lines.append(f"Zelkova serrata,{3 + i},{2 + i},{10 + i}")
    lines.append("Zelkova serrata,,3,10")
    table = _write(tmp_path / "t.csv", "\n".join(lines) + "\n")
    mapping = _write(tmp_path / "m.toml", MEASURE_MAP)
    report = plants.import_table(plant_db, table, mapping)
    fit = {a.model: a for a in plant_db.allometry("Ginkgo biloba")}["crown_m_from_height_m"]
    assert math.isclose(fit.a, 0.5, rel_tol=1e-9) and math.isclose(fit.b, 1.2, rel_tol=1e-9)
    assert math.isclose(fit.r2, 1.0, abs_tol=1e-12)
    assert plant_db.allometry("Zelkova serrata") == []
    assert any("only 4 trees" in n["note"] for n in report["notes"])
    assert report["rejected"] == [{"line": 18, "kind": "missing measurement",
                                   "reason": "Zelkova serrata: height missing or not positive"}]


ADD_MAP = """
[import]
target = "species"
reference = { key = "MBG", title = "Missouri Botanical Garden Plant Finder" }
[columns]
botanical_name = "name"
common_en = "en"
common_zh = "zh"
form = "form"
foliage = "leaf"
height_m = "h"
crown_m = "w"
zones = "zones"
light = "light"
wucols = "water"
native_regions = "native"
"""
ADD_TABLE = """name,en,zh,form,leaf,h,w,zones,light,water,native
Acer griseum,paperbark maple,血皮槭,tree,deciduous,9,6,4-8,full-sun;part-shade,M,china-central
Acer pictum,painted maple,色木槭,tree,deciduous,tall,10,4-8,full-sun,M,china-north
"Acer pensylvanicum",striped maple,,tree,deciduous,8,6,3-7,part-shade,M,north-america-east
Acer griseum,paperbark maple,血皮槭,tree,deciduous,9,6,4-8,full-sun,M,china-central
"""


def test_add_mode_adds_complete_rows_and_reports_the_rest_by_line(plant_db, tmp_path):
    table = _write(tmp_path / "t.csv", ADD_TABLE)
    mapping = _write(tmp_path / "m.toml", ADD_MAP)
    report = plants.import_table(plant_db, table, mapping, mode="add")
    assert report["added"] == ["Acer griseum"]
    griseum = plant_db.get_species("Acer griseum")
    assert griseum.family == "Sapindaceae"  # the genus Acer's family, a fact the database holds
    lines = {r["line"]: r["reason"] for r in report["rejected"]}
    assert "h 'tall' is not a number" in lines[3]
    assert "common_zh is missing" in lines[4]
    assert "already on line 2" in lines[5]


def test_strict_import_aborts_and_changes_nothing(plant_db, tmp_path):
    table = _write(tmp_path / "t.csv", ADD_TABLE)
    mapping = _write(tmp_path / "m.toml", ADD_MAP)
    before = plant_db.fingerprint()
    with pytest.raises(ImportAborted, match="line 3"):
        plants.import_table(plant_db, table, mapping, mode="add", strict=True)
    assert plant_db.fingerprint() == before
    assert plant_db.get_species("Acer griseum") is None


def test_interrupted_import_changes_nothing(plant_db, monkeypatch):
    before = plant_db.fingerprint()
    calls = []
    real = importer._merge

    def interrupted(*args, **kwargs):
        calls.append(1)
        if len(calls) == 5:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(importer, "_merge", interrupted)
    with pytest.raises(KeyboardInterrupt):
        plants.import_table(plant_db, shared_file(NATCAP), "natcap")
    assert len(calls) == 5
    assert plant_db.fingerprint() == before


def test_dry_run_changes_nothing(plant_db):
    before = plant_db.fingerprint()
    report = plants.import_table(plant_db, shared_file(NATCAP), "natcap", dry_run=True)
    assert report["dry_run"] and report["merged"]
    assert plant_db.fingerprint() == before


def test_mapping_and_table_mistakes(plant_db, tmp_path):
    table = _write(tmp_path / "t.csv", ADD_TABLE)
    before = plant_db.fingerprint()
    bad_column = _write(tmp_path / "m1.toml", ADD_MAP.replace('"zones"', '"Zone"'))
    with pytest.raises(FormatError, match="'Zone' that the table does not have"):
        plants.import_table(plant_db, table, bad_column, mode="add")
    unknown_field = _write(tmp_path / "m2.toml", ADD_MAP + 'colour = "c"\n')
    with pytest.raises(UsageError, match="unknown field"):
        Mapping.load(unknown_field)
    bad_value = _write(tmp_path / "m3.toml", ADD_MAP + '[values.form]\n"Tree" = "bush"\n')
    with pytest.raises(UsageError, match="not one of"):
        Mapping.load(bad_value)
    latin1 = tmp_path / "latin1.csv"
    latin1.write_bytes("name,h,c,d\nPlatanus × acerifolia,1,1,1\n".encode("latin-1"))
    with pytest.raises(FormatError, match="not utf-8 text.*latin-1"):
        plants.import_table(plant_db, latin1, _write(tmp_path / "m4.toml", MEASURE_MAP))
    assert plant_db.fingerprint() == before
