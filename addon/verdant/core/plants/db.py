# SPDX-License-Identifier: GPL-3.0-or-later
"""The data-access layer of the plant knowledge network (paper Fig. 5, bottom layer).

This is the only module that opens the SQLite database. The schema is versioned
(``PRAGMA user_version``) and moved forward by the numbered migrations below, each in its own
transaction; a database newer than this code is refused rather than misread. Writers go through
:meth:`PlantDatabase.transaction`, so a failure part-way (a bad file, an interrupt, a full disk)
rolls the database back to what it was.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import sqlite3
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

from ..errors import VerdantError
from .records import Species

# Each migration takes the schema from version i to i + 1. Never edit a released one: add more.
MIGRATIONS: tuple[str, ...] = (
    # 1: species, their names, ranges and tolerances; references; communities; relations; sizes.
    """
    CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
    CREATE TABLE reference (
        id INTEGER PRIMARY KEY, key TEXT NOT NULL UNIQUE, title TEXT NOT NULL, url TEXT);
    CREATE TABLE family (id INTEGER PRIMARY KEY, name TEXT NOT NULL UNIQUE);
    CREATE TABLE genus (
        id INTEGER PRIMARY KEY, name TEXT NOT NULL UNIQUE,
        family_id INTEGER NOT NULL REFERENCES family(id));
    CREATE TABLE species (
        id INTEGER PRIMARY KEY,
        botanical_name TEXT NOT NULL UNIQUE,
        genus_id INTEGER NOT NULL REFERENCES genus(id),
        form TEXT NOT NULL, foliage TEXT NOT NULL,
        height_m REAL NOT NULL CHECK (height_m > 0), crown_m REAL NOT NULL CHECK (crown_m > 0),
        zone_min INTEGER NOT NULL, zone_max INTEGER NOT NULL CHECK (zone_max >= zone_min),
        wucols TEXT NOT NULL CHECK (wucols IN ('VL', 'L', 'M', 'H')),
        growth_rate TEXT, ph_min REAL, ph_max REAL,
        drought TEXT, flood TEXT, salt TEXT,
        flowering TEXT, flower_colour TEXT, autumn_colour TEXT,
        pollinator TEXT, allergenicity TEXT,
        origin TEXT NOT NULL);
    CREATE TABLE common_name (
        species_id INTEGER NOT NULL REFERENCES species(id) ON DELETE CASCADE,
        lang TEXT NOT NULL, name TEXT NOT NULL, rank INTEGER NOT NULL,
        PRIMARY KEY (species_id, lang, name));
    CREATE TABLE synonym (
        name TEXT PRIMARY KEY,
        species_id INTEGER NOT NULL REFERENCES species(id) ON DELETE CASCADE);
    CREATE TABLE species_light (
        species_id INTEGER NOT NULL REFERENCES species(id) ON DELETE CASCADE,
        light TEXT NOT NULL, PRIMARY KEY (species_id, light));
    CREATE TABLE species_region (
        species_id INTEGER NOT NULL REFERENCES species(id) ON DELETE CASCADE,
        region TEXT NOT NULL, status TEXT NOT NULL CHECK (status IN ('native', 'invasive')),
        PRIMARY KEY (species_id, region, status));
    CREATE TABLE species_habitat (
        species_id INTEGER NOT NULL REFERENCES species(id) ON DELETE CASCADE,
        habitat TEXT NOT NULL, PRIMARY KEY (species_id, habitat));
    CREATE TABLE species_soil (
        species_id INTEGER NOT NULL REFERENCES species(id) ON DELETE CASCADE,
        texture TEXT NOT NULL, PRIMARY KEY (species_id, texture));
    CREATE TABLE species_source (
        species_id INTEGER NOT NULL REFERENCES species(id) ON DELETE CASCADE,
        reference_id INTEGER NOT NULL REFERENCES reference(id),
        PRIMARY KEY (species_id, reference_id));
    CREATE TABLE community (
        id INTEGER PRIMARY KEY, key TEXT NOT NULL UNIQUE, name TEXT NOT NULL,
        zone_min INTEGER NOT NULL, zone_max INTEGER NOT NULL);
    CREATE TABLE community_habitat (
        community_id INTEGER NOT NULL REFERENCES community(id) ON DELETE CASCADE,
        habitat TEXT NOT NULL, PRIMARY KEY (community_id, habitat));
    CREATE TABLE community_region (
        community_id INTEGER NOT NULL REFERENCES community(id) ON DELETE CASCADE,
        region TEXT NOT NULL, PRIMARY KEY (community_id, region));
    CREATE TABLE community_layer (
        community_id INTEGER NOT NULL REFERENCES community(id) ON DELETE CASCADE,
        layer TEXT NOT NULL, proportion REAL NOT NULL CHECK (proportion > 0 AND proportion <= 1),
        spacing_m REAL NOT NULL CHECK (spacing_m > 0), rank INTEGER NOT NULL,
        PRIMARY KEY (community_id, layer));
    CREATE TABLE community_member (
        community_id INTEGER NOT NULL, layer TEXT NOT NULL,
        species_id INTEGER NOT NULL REFERENCES species(id) ON DELETE CASCADE,
        weight REAL NOT NULL CHECK (weight > 0),
        PRIMARY KEY (community_id, layer, species_id),
        FOREIGN KEY (community_id, layer) REFERENCES community_layer(community_id, layer)
            ON DELETE CASCADE);
    CREATE TABLE relation (
        species_a INTEGER NOT NULL REFERENCES species(id) ON DELETE CASCADE,
        species_b INTEGER NOT NULL REFERENCES species(id) ON DELETE CASCADE,
        type TEXT NOT NULL CHECK (type IN ('companion', 'conflicts-with')),
        reason TEXT NOT NULL, reference_id INTEGER REFERENCES reference(id),
        PRIMARY KEY (species_a, species_b, type), CHECK (species_a < species_b));
    CREATE TABLE nursery_size (
        form TEXT NOT NULL, code TEXT NOT NULL, kind TEXT NOT NULL, value REAL NOT NULL,
        unit TEXT NOT NULL, height_m REAL NOT NULL, relative_cost REAL NOT NULL,
        is_default INTEGER NOT NULL, PRIMARY KEY (form, code));
    CREATE INDEX genus_family ON genus(family_id);
    CREATE INDEX species_genus ON species(genus_id);
    """,
    # 2: allometry fitted from measured trees, and a log of imports.
    """
    CREATE TABLE allometry (
        species_id INTEGER NOT NULL REFERENCES species(id) ON DELETE CASCADE,
        model TEXT NOT NULL, a REAL NOT NULL, b REAL NOT NULL, r2 REAL NOT NULL,
        n INTEGER NOT NULL, x_min REAL NOT NULL, x_max REAL NOT NULL,
        reference_id INTEGER REFERENCES reference(id),
        PRIMARY KEY (species_id, model));
    CREATE TABLE import_log (
        id INTEGER PRIMARY KEY, file TEXT NOT NULL, sha256 TEXT NOT NULL, target TEXT NOT NULL,
        mode TEXT NOT NULL, rows INTEGER NOT NULL, accepted INTEGER NOT NULL,
        rejected INTEGER NOT NULL);
    """,
)
SCHEMA_VERSION = len(MIGRATIONS)


class DatabaseError(VerdantError):
    """The plant database cannot be opened or is not one this version of Verdant can read."""


@dataclass
class Layer:
    layer: str
    proportion: float
    spacing_m: float
    members: dict[str, float] = field(default_factory=dict)


@dataclass
class Community:
    key: str
    name: str
    zone_min: int
    zone_max: int
    habitats: list[str]
    regions: list[str]
    layers: list[Layer]


@dataclass
class Relation:
    a: str
    b: str
    type: str
    reason: str
    source: str | None


@dataclass
class NurserySize:
    form: str
    code: str
    kind: str
    value: float
    unit: str
    height_m: float
    relative_cost: float
    default: bool


@dataclass
class Allometry:
    species: str
    model: str
    a: float
    b: float
    r2: float
    n: int
    x_min: float
    x_max: float
    source: str | None


def default_path() -> Path:
    """$VERDANT_PLANT_DB, else $XDG_DATA_HOME/verdant/plants.sqlite (~/.local/share/...)."""
    chosen = os.environ.get("VERDANT_PLANT_DB")
    if chosen:
        return Path(chosen)
    base = os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
    return Path(base) / "verdant" / "plants.sqlite"


class PlantDatabase:
    """An open plant database. Use as a context manager, or call :meth:`close`."""

    def __init__(self, path: str | os.PathLike[str], *, create: bool = True):
        self.path = Path(path)
        if self.path.is_dir():
            raise DatabaseError(f"plant database '{self.path}' is a directory; give a file name")
        if not self.path.exists():
            if not create:
                raise DatabaseError(f"plant database '{self.path}' does not exist")
            self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            # Autocommit mode: transactions are opened explicitly by transaction().
            self._db = sqlite3.connect(self.path, timeout=30.0, isolation_level=None)
            self._db.execute("PRAGMA foreign_keys = ON")
            version = self._db.execute("PRAGMA user_version").fetchone()[0]
        except sqlite3.DatabaseError as error:
            raise DatabaseError(f"'{self.path}' is not a plant database Verdant can read "
                                f"({error}); move it away or give another --db") from None
        if version > SCHEMA_VERSION:
            self._db.close()
            raise DatabaseError(f"plant database '{self.path}' has schema version {version}, "
                                f"newer than this Verdant reads ({SCHEMA_VERSION}); upgrade "
                                "Verdant or use another --db")
        self._migrate(version)

    # -- life cycle ---------------------------------------------------------------------------
    def close(self) -> None:
        self._db.close()

    def __enter__(self) -> PlantDatabase:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def _migrate(self, version: int) -> None:
        for number in range(version, SCHEMA_VERSION):
            with self.transaction():
                for statement in _statements(MIGRATIONS[number]):
                    self._db.execute(statement)
                self._db.execute(f"PRAGMA user_version = {number + 1}")

    @property
    def schema_version(self) -> int:
        return self._db.execute("PRAGMA user_version").fetchone()[0]

    @contextlib.contextmanager
    def transaction(self) -> Iterator[None]:
        """All writes inside commit together, or none do (also on KeyboardInterrupt)."""
        if self._db.in_transaction:
            yield  # nested: the outer transaction decides
            return
        try:
            self._db.execute("BEGIN IMMEDIATE")
        except sqlite3.OperationalError as error:
            raise DatabaseError(f"cannot write the plant database '{self.path}': {error} (another "
                                "Verdant may hold it; retry, or give another --db)") from None
        try:
            yield
            self._db.execute("COMMIT")
        except sqlite3.Error as error:
            self._db.execute("ROLLBACK")
            raise DatabaseError(f"plant database '{self.path}': {error}; nothing was "
                                "written") from error
        except BaseException:
            self._db.execute("ROLLBACK")
            raise

    def fingerprint(self) -> str:
        """A digest of every row of every table: equal digests, equal contents."""
        digest = hashlib.sha256()
        tables = [r[0] for r in self._db.execute(
            "SELECT name FROM sqlite_master WHERE type = 'table' ORDER BY name")]
        for table in tables:
            digest.update(table.encode())
            for row in self._db.execute(f"SELECT * FROM {table} ORDER BY 1, 2"):
                digest.update(repr(row).encode())
        return digest.hexdigest()

    # -- meta ---------------------------------------------------------------------------------
    def meta(self, key: str) -> str | None:
        row = self._db.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        return row[0] if row else None

    def set_meta(self, key: str, value: str) -> None:
        self._db.execute("INSERT INTO meta (key, value) VALUES (?, ?) ON CONFLICT(key) DO UPDATE "
                         "SET value = excluded.value", (key, value))

    # -- references ---------------------------------------------------------------------------
    def upsert_reference(self, key: str, title: str, url: str | None) -> None:
        self._db.execute(
            "INSERT INTO reference (key, title, url) VALUES (?, ?, ?) ON CONFLICT(key) DO UPDATE "
            "SET title = excluded.title, url = excluded.url", (key, title, url))

    def references(self) -> dict[str, tuple[str, str | None]]:
        return {k: (t, u) for k, t, u in self._db.execute(
            "SELECT key, title, url FROM reference ORDER BY key")}

    def _reference_id(self, key: str) -> int:
        row = self._db.execute("SELECT id FROM reference WHERE key = ?", (key,)).fetchone()
        if not row:
            raise DatabaseError(f"reference '{key}' is not in the database; add it first")
        return row[0]

    # -- species ------------------------------------------------------------------------------
    def family_of_genus(self, genus: str) -> str | None:
        row = self._db.execute("SELECT f.name FROM genus g JOIN family f ON f.id = g.family_id "
                               "WHERE g.name = ?", (genus,)).fetchone()
        return row[0] if row else None

    def species_id(self, name: str) -> int | None:
        """The id of a species by accepted name or synonym."""
        row = self._db.execute("SELECT id FROM species WHERE botanical_name = ?",
                               (name,)).fetchone()
        if not row:
            row = self._db.execute("SELECT species_id FROM synonym WHERE name = ?",
                                   (name,)).fetchone()
        return row[0] if row else None

    def upsert_species(self, s: Species, origin: str) -> int:
        """Insert or replace one species with all its names, ranges and sources."""
        db = self._db
        db.execute("INSERT INTO family (name) VALUES (?) ON CONFLICT(name) DO NOTHING",
                   (s.family,))
        family_id = db.execute("SELECT id FROM family WHERE name = ?", (s.family,)).fetchone()[0]
        row = db.execute("SELECT family_id FROM genus WHERE name = ?", (s.genus,)).fetchone()
        if row and row[0] != family_id:
            known = db.execute("SELECT name FROM family WHERE id = ?", (row[0],)).fetchone()[0]
            raise DatabaseError(f"{s.botanical_name}: genus {s.genus} is in family {known} in "
                                f"the database, not {s.family}")
        db.execute("INSERT INTO genus (name, family_id) VALUES (?, ?) ON CONFLICT(name) "
                   "DO NOTHING", (s.genus, family_id))
        genus_id = db.execute("SELECT id FROM genus WHERE name = ?", (s.genus,)).fetchone()[0]
        columns = dict(
            botanical_name=s.botanical_name, genus_id=genus_id, form=s.form, foliage=s.foliage,
            height_m=s.height_m, crown_m=s.crown_m, zone_min=s.zone_min, zone_max=s.zone_max,
            wucols=s.wucols, growth_rate=s.growth_rate, ph_min=s.ph_min, ph_max=s.ph_max,
            drought=s.drought, flood=s.flood, salt=s.salt,
            flowering=";".join(map(str, s.flowering)) or None, flower_colour=s.flower_colour,
            autumn_colour=s.autumn_colour, pollinator=s.pollinator,
            allergenicity=s.allergenicity, origin=origin)
        existing = self.species_id(s.botanical_name)
        if existing is None:
            names = ", ".join(columns)
            marks = ", ".join("?" for _ in columns)
            cur = db.execute(f"INSERT INTO species ({names}) VALUES ({marks})",
                             tuple(columns.values()))
            sid = cur.lastrowid
        else:
            sid = existing
            sets = ", ".join(f"{k} = ?" for k in columns)
            db.execute(f"UPDATE species SET {sets} WHERE id = ?", (*columns.values(), sid))
            for table in ("common_name", "synonym", "species_light", "species_region",
                          "species_habitat", "species_soil", "species_source"):
                db.execute(f"DELETE FROM {table} WHERE species_id = ?", (sid,))
        for lang, names in s.common_names.items():
            for rank, name in enumerate(names):
                db.execute("INSERT OR IGNORE INTO common_name VALUES (?, ?, ?, ?)",
                           (sid, lang, name, rank))
        for name in s.synonyms:
            if name != s.botanical_name:
                other = db.execute("SELECT species_id FROM synonym WHERE name = ?",
                                   (name,)).fetchone()
                if other and other[0] != sid:
                    raise DatabaseError(f"{s.botanical_name}: synonym {name} already belongs to "
                                        "another species")
                db.execute("INSERT OR REPLACE INTO synonym VALUES (?, ?)", (name, sid))
        db.executemany("INSERT INTO species_light VALUES (?, ?)", [(sid, x) for x in s.light])
        db.executemany("INSERT INTO species_region VALUES (?, ?, 'native')",
                       [(sid, x) for x in s.native_regions])
        db.executemany("INSERT INTO species_region VALUES (?, ?, 'invasive')",
                       [(sid, x) for x in s.invasive_regions])
        db.executemany("INSERT INTO species_habitat VALUES (?, ?)", [(sid, x) for x in s.habitats])
        db.executemany("INSERT INTO species_soil VALUES (?, ?)", [(sid, x) for x in s.soil])
        db.executemany("INSERT OR IGNORE INTO species_source VALUES (?, ?)",
                       [(sid, self._reference_id(x)) for x in s.sources])
        return sid

    def delete_species(self, name: str) -> None:
        sid = self.species_id(name)
        if sid is not None:
            self._db.execute("DELETE FROM species WHERE id = ?", (sid,))

    def species_names(self, origin: str | None = None) -> list[str]:
        if origin is None:
            rows = self._db.execute("SELECT botanical_name FROM species ORDER BY botanical_name")
        else:
            rows = self._db.execute("SELECT botanical_name FROM species WHERE origin = ? "
                                    "ORDER BY botanical_name", (origin,))
        return [r[0] for r in rows]

    def all_species(self) -> list[Species]:
        """Every species, in botanical-name order (deterministic for the same database)."""
        db = self._db
        multi: dict[str, dict[int, list]] = {}
        queries = {
            "light": "SELECT species_id, light FROM species_light ORDER BY rowid",
            "native": "SELECT species_id, region FROM species_region WHERE status = 'native' "
                      "ORDER BY rowid",
            "invasive": "SELECT species_id, region FROM species_region WHERE status = "
                        "'invasive' ORDER BY rowid",
            "habitat": "SELECT species_id, habitat FROM species_habitat ORDER BY rowid",
            "soil": "SELECT species_id, texture FROM species_soil ORDER BY rowid",
            "synonym": "SELECT species_id, name FROM synonym ORDER BY name",
            "source": "SELECT s.species_id, r.key FROM species_source s JOIN reference r "
                      "ON r.id = s.reference_id ORDER BY s.rowid",
        }
        for key, sql in queries.items():
            table: dict[int, list] = {}
            for sid, value in db.execute(sql):
                table.setdefault(sid, []).append(value)
            multi[key] = table
        names: dict[int, dict[str, list[str]]] = {}
        for sid, lang, name in db.execute(
                "SELECT species_id, lang, name FROM common_name ORDER BY species_id, lang, rank"):
            names.setdefault(sid, {}).setdefault(lang, []).append(name)
        out = []
        for row in db.execute(
                "SELECT s.id, s.botanical_name, f.name, g.name, s.form, s.foliage, s.height_m, "
                "s.crown_m, s.zone_min, s.zone_max, s.wucols, s.growth_rate, s.ph_min, s.ph_max, "
                "s.drought, s.flood, s.salt, s.flowering, s.flower_colour, s.autumn_colour, "
                "s.pollinator, s.allergenicity FROM species s JOIN genus g ON g.id = s.genus_id "
                "JOIN family f ON f.id = g.family_id ORDER BY s.botanical_name"):
            (sid, name, family, genus, form, foliage, height, crown, zmin, zmax, wucols, growth,
             ph_min, ph_max, drought, flood, salt, flowering, fcol, acol, poll, allergy) = row
            common = names.get(sid, {})
            out.append(Species(
                botanical_name=name, common_en=(common.get("en") or [""])[0],
                common_zh=(common.get("zh") or [None])[0], family=family, genus=genus,
                form=form, foliage=foliage, height_m=height, crown_m=crown, zone_min=zmin,
                zone_max=zmax, light=multi["light"].get(sid, []), wucols=wucols,
                native_regions=multi["native"].get(sid, []),
                sources=multi["source"].get(sid, []), synonyms=multi["synonym"].get(sid, []),
                common_names=common, habitats=multi["habitat"].get(sid, []),
                growth_rate=growth, ph_min=ph_min, ph_max=ph_max,
                soil=multi["soil"].get(sid, []), drought=drought, flood=flood, salt=salt,
                flowering=[int(m) for m in flowering.split(";")] if flowering else [],
                flower_colour=fcol, autumn_colour=acol, pollinator=poll, allergenicity=allergy,
                invasive_regions=multi["invasive"].get(sid, [])))
        return out

    def get_species(self, name: str) -> Species | None:
        sid = self.species_id(name)
        if sid is None:
            return None
        accepted = self._db.execute("SELECT botanical_name FROM species WHERE id = ?",
                                    (sid,)).fetchone()[0]
        return next(s for s in self.all_species() if s.botanical_name == accepted)

    def add_source(self, species: str, reference: str) -> None:
        sid = self.species_id(species)
        if sid is None:
            raise DatabaseError(f"species '{species}' is not in the database")
        self._db.execute("INSERT OR IGNORE INTO species_source VALUES (?, ?)",
                         (sid, self._reference_id(reference)))

    def update_fields(self, species: str, values: dict[str, Any]) -> None:
        """Set scalar columns of one species (the names of Species fields)."""
        allowed = {"growth_rate", "ph_min", "ph_max", "drought", "flood", "salt", "flower_colour",
                   "autumn_colour", "pollinator", "allergenicity", "height_m", "crown_m",
                   "zone_min", "zone_max", "foliage", "wucols"}
        unknown = set(values) - allowed
        if unknown:
            raise DatabaseError(f"cannot update {', '.join(sorted(unknown))} this way")
        sid = self.species_id(species)
        if sid is None:
            raise DatabaseError(f"species '{species}' is not in the database")
        if values:
            sets = ", ".join(f"{k} = ?" for k in values)
            self._db.execute(f"UPDATE species SET {sets} WHERE id = ?", (*values.values(), sid))

    def add_soils(self, species: str, textures: list[str]) -> None:
        sid = self.species_id(species)
        self._db.executemany("INSERT OR IGNORE INTO species_soil VALUES (?, ?)",
                             [(sid, t) for t in textures])

    # -- communities --------------------------------------------------------------------------
    def replace_communities(self, communities: list[Community]) -> None:
        db = self._db
        db.execute("DELETE FROM community")
        for c in communities:
            cid = db.execute("INSERT INTO community (key, name, zone_min, zone_max) VALUES "
                             "(?, ?, ?, ?)", (c.key, c.name, c.zone_min, c.zone_max)).lastrowid
            db.executemany("INSERT INTO community_habitat VALUES (?, ?)",
                           [(cid, h) for h in c.habitats])
            db.executemany("INSERT INTO community_region VALUES (?, ?)",
                           [(cid, r) for r in c.regions])
            for rank, layer in enumerate(c.layers):
                db.execute("INSERT INTO community_layer VALUES (?, ?, ?, ?, ?)",
                           (cid, layer.layer, layer.proportion, layer.spacing_m, rank))
                for name, weight in layer.members.items():
                    sid = self.species_id(name)
                    if sid is None:
                        raise DatabaseError(f"community {c.key}: member {name} is not a species "
                                            "of the database")
                    db.execute("INSERT INTO community_member VALUES (?, ?, ?, ?)",
                               (cid, layer.layer, sid, weight))

    def communities(self) -> list[Community]:
        db = self._db
        out = []
        for cid, key, name, zmin, zmax in db.execute(
                "SELECT id, key, name, zone_min, zone_max FROM community ORDER BY key").fetchall():
            habitats = [r[0] for r in db.execute(
                "SELECT habitat FROM community_habitat WHERE community_id = ? ORDER BY rowid",
                (cid,))]
            regions = [r[0] for r in db.execute(
                "SELECT region FROM community_region WHERE community_id = ? ORDER BY rowid",
                (cid,))]
            layers = []
            for layer, proportion, spacing in db.execute(
                    "SELECT layer, proportion, spacing_m FROM community_layer WHERE "
                    "community_id = ? ORDER BY rank", (cid,)).fetchall():
                members = {n: w for n, w in db.execute(
                    "SELECT s.botanical_name, m.weight FROM community_member m JOIN species s "
                    "ON s.id = m.species_id WHERE m.community_id = ? AND m.layer = ? "
                    "ORDER BY m.rowid", (cid, layer))}
                layers.append(Layer(layer, proportion, spacing, members))
            out.append(Community(key, name, zmin, zmax, habitats, regions, layers))
        return out

    # -- relations ----------------------------------------------------------------------------
    def replace_relations(self, relations: list[Relation]) -> None:
        self._db.execute("DELETE FROM relation")
        for r in relations:
            a, b = self.species_id(r.a), self.species_id(r.b)
            if a is None or b is None:
                missing = r.a if a is None else r.b
                raise DatabaseError(f"relation {r.a} {r.type} {r.b}: {missing} is not a species "
                                    "of the database")
            if a == b:
                raise DatabaseError(f"relation {r.a} {r.type} {r.b} relates a species to itself")
            a, b = min(a, b), max(a, b)
            ref = self._reference_id(r.source) if r.source else None
            self._db.execute("INSERT OR REPLACE INTO relation VALUES (?, ?, ?, ?, ?)",
                             (a, b, r.type, r.reason, ref))

    def relations(self) -> list[Relation]:
        return [Relation(a, b, t, why, src) for a, b, t, why, src in self._db.execute(
            "SELECT sa.botanical_name, sb.botanical_name, r.type, r.reason, ref.key FROM "
            "relation r JOIN species sa ON sa.id = r.species_a JOIN species sb ON "
            "sb.id = r.species_b LEFT JOIN reference ref ON ref.id = r.reference_id "
            "ORDER BY sa.botanical_name, sb.botanical_name, r.type")]

    # -- nursery sizes ------------------------------------------------------------------------
    def replace_sizes(self, sizes: list[NurserySize]) -> None:
        self._db.execute("DELETE FROM nursery_size")
        self._db.executemany(
            "INSERT INTO nursery_size VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
            [(s.form, s.code, s.kind, s.value, s.unit, s.height_m, s.relative_cost,
              int(s.default)) for s in sizes])

    def sizes(self) -> list[NurserySize]:
        return [NurserySize(f, c, k, v, u, h, cost, bool(d)) for f, c, k, v, u, h, cost, d in
                self._db.execute("SELECT * FROM nursery_size ORDER BY form, relative_cost")]

    # -- allometry ----------------------------------------------------------------------------
    def set_allometry(self, fit: Allometry) -> None:
        sid = self.species_id(fit.species)
        if sid is None:
            raise DatabaseError(f"species '{fit.species}' is not in the database")
        ref = self._reference_id(fit.source) if fit.source else None
        self._db.execute("INSERT OR REPLACE INTO allometry VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
                         (sid, fit.model, fit.a, fit.b, fit.r2, fit.n, fit.x_min, fit.x_max, ref))

    def allometry(self, species: str | None = None) -> list[Allometry]:
        sql = ("SELECT s.botanical_name, a.model, a.a, a.b, a.r2, a.n, a.x_min, a.x_max, r.key "
               "FROM allometry a JOIN species s ON s.id = a.species_id LEFT JOIN reference r ON "
               "r.id = a.reference_id")
        args: tuple = ()
        if species is not None:
            sid = self.species_id(species)
            sql += " WHERE a.species_id = ?"
            args = (sid,)
        return [Allometry(*row) for row in self._db.execute(sql + " ORDER BY 1, 2", args)]

    def log_import(self, file: str, sha256: str, target: str, mode: str, rows: int,
                   accepted: int, rejected: int) -> None:
        self._db.execute("INSERT INTO import_log (file, sha256, target, mode, rows, accepted, "
                         "rejected) VALUES (?, ?, ?, ?, ?, ?, ?)",
                         (file, sha256, target, mode, rows, accepted, rejected))

    def counts(self) -> dict[str, int]:
        tables = ("species", "family", "genus", "community", "relation", "reference",
                  "allometry", "nursery_size")
        return {t: self._db.execute(f"SELECT count(*) FROM {t}").fetchone()[0] for t in tables}


def _statements(script: str) -> list[str]:
    # sqlite3.executescript would COMMIT the open transaction; run the statements one by one
    # inside it instead, so a failing migration leaves the old schema.
    return [s.strip() for s in script.split(";") if s.strip()]
