# SPDX-License-Identifier: GPL-3.0-or-later
"""verdant.core.plants.db: schema migrations, transactions, round trips, refusals."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pytest

from verdant.core import plants
from verdant.core.plants import catalogue, db as plant_db
from verdant.core.plants.db import DatabaseError, PlantDatabase

ROOT = Path(__file__).resolve().parents[3]


def test_new_database_has_current_schema_and_the_catalogue(tmp_path):
    with plants.open_database(tmp_path / "p.sqlite") as db:
        assert db.schema_version == plant_db.SCHEMA_VERSION
        counts = db.counts()
        assert counts["species"] >= 150 and counts["community"] >= 5
        assert db.meta("catalogue_sha256") == catalogue.digest()


def test_version_1_database_is_migrated_keeping_its_rows(tmp_path):
    path = tmp_path / "old.sqlite"
    con = sqlite3.connect(path)
    for statement in plant_db._statements(plant_db.MIGRATIONS[0]):
        con.execute(statement)
    con.execute("INSERT INTO reference (key, title) VALUES ('X', 'a reference')")
    con.execute("PRAGMA user_version = 1")
    con.commit()
    con.close()
    with PlantDatabase(path) as db:
        assert db.schema_version == plant_db.SCHEMA_VERSION
        assert "X" in db.references()
        assert db.allometry() == []  # the table migration 2 adds


def test_newer_schema_is_refused(tmp_path):
    path = tmp_path / "future.sqlite"
    con = sqlite3.connect(path)
    con.execute(f"PRAGMA user_version = {plant_db.SCHEMA_VERSION + 1}")
    con.close()
    with pytest.raises(DatabaseError, match="newer than this Verdant"):
        PlantDatabase(path)


def test_not_a_database_is_refused(tmp_path):
    path = tmp_path / "junk.sqlite"
    path.write_bytes(b"this is not sqlite at all" * 100)
    with pytest.raises(DatabaseError, match="not a plant database"):
        PlantDatabase(path)


def test_species_round_trip_is_exact(tmp_path):
    loaded = {s.botanical_name: s for s in catalogue.load().species}
    with plants.open_database(tmp_path / "p.sqlite") as db:
        stored = {s.botanical_name: s for s in db.all_species()}
    assert stored.keys() == loaded.keys()
    for name, s in loaded.items():
        assert stored[name].as_dict() == s.as_dict(), name


def test_failed_transaction_leaves_database_unchanged(tmp_path):
    with plants.open_database(tmp_path / "p.sqlite") as db:
        before = db.fingerprint()
        with pytest.raises(KeyboardInterrupt):
            with db.transaction():
                db.delete_species("Ginkgo biloba")
                db.set_meta("half", "written")
                raise KeyboardInterrupt
        assert db.fingerprint() == before
        assert db.get_species("Ginkgo biloba") is not None


def test_reseed_after_catalogue_change_keeps_imported_species(tmp_path):
    path = tmp_path / "p.sqlite"
    with plants.open_database(path) as db:
        ginkgo = db.get_species("Ginkgo biloba")
        ginkgo.botanical_name, ginkgo.synonyms = "Ginkgo imported", []
        with db.transaction():
            db.upsert_species(ginkgo, "import:test")
        db.set_meta("catalogue_sha256", "stale")
    with plants.open_database(path) as db:
        assert db.meta("catalogue_sha256") == catalogue.digest()
        assert db.get_species("Ginkgo imported") is not None


def test_synonyms_find_the_accepted_name(plant_db):
    assert plant_db.get_species("Sophora japonica").botanical_name == "Styphnolobium japonicum"


def test_only_the_data_access_layer_opens_sqlite():
    core = ROOT / "addon" / "verdant"
    users = sorted(str(p.relative_to(core)) for p in core.rglob("*.py")
                   if "import sqlite3" in p.read_text(encoding="utf-8"))
    assert users == ["core/plants/db.py"]

