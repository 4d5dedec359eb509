# SPDX-License-Identifier: GPL-3.0-or-later
"""The built-in catalogue: the files in plants/data and how they seed a database.

The catalogue is data, not code: ``species.csv`` (one row per species, lists joined with ``;``),
``references.csv`` (the sources the rows cite), ``communities.toml`` (layered community
templates), ``relations.csv`` (typed species relations with their evidence) and ``sizes.toml``
(nursery sizes per growth form). A database remembers the digest of the catalogue it was seeded
from and reseeds itself in one transaction when the files change, keeping imported species.
"""

from __future__ import annotations

import csv
import hashlib
import tomllib
from dataclasses import dataclass
from pathlib import Path

from .db import Community, Layer, NurserySize, PlantDatabase, Relation
from .records import (FORMS, HABITATS, RecordError, Species, build_species, expand_regions,
                      parse_zone_range)

DATA_DIR = Path(__file__).resolve().parent / "data"
FILES = ("references.csv", "species.csv", "communities.toml", "relations.csv", "sizes.toml")
LAYERS = ("canopy", "understory", "shrub", "ground")
ORIGIN = "catalogue"


class CatalogueError(RecordError):
    """A file of the built-in catalogue is malformed (a bug of this installation)."""


@dataclass
class Catalogue:
    references: dict[str, tuple[str, str]]
    species: list[Species]
    communities: list[Community]
    relations: list[Relation]
    sizes: list[NurserySize]


def digest(data_dir: Path = DATA_DIR) -> str:
    h = hashlib.sha256()
    for name in FILES:
        h.update(name.encode())
        h.update((data_dir / name).read_bytes())
    return h.hexdigest()


def _rows(path: Path) -> list[tuple[int, dict[str, str]]]:
    with open(path, newline="", encoding="utf-8") as stream:
        reader = csv.DictReader(stream)
        return [(reader.line_num, row) for row in reader]


def load(data_dir: Path = DATA_DIR) -> Catalogue:
    """Read and check every catalogue file; the first bad line raises CatalogueError."""
    references = {}
    for line, row in _rows(data_dir / "references.csv"):
        if not row["key"] or not row["title"]:
            raise CatalogueError(f"references.csv line {line}: key and title are required")
        references[row["key"]] = (row["title"], row["url"])

    species, seen = [], set()
    for line, row in _rows(data_dir / "species.csv"):
        try:
            record = build_species(row, set(references))
        except RecordError as error:
            raise CatalogueError(f"species.csv line {line}: {error}") from None
        if record.botanical_name in seen:
            raise CatalogueError(f"species.csv line {line}: {record.botanical_name} is listed "
                                 "twice")
        seen.add(record.botanical_name)
        species.append(record)

    with open(data_dir / "communities.toml", "rb") as stream:
        raw = tomllib.load(stream)
    communities = []
    for entry in raw.get("community", []):
        key = entry.get("key", "?")
        try:
            zmin, zmax = parse_zone_range(f"{entry['zone_min']}-{entry['zone_max']}")
            habitats = list(entry["habitats"])
            bad = [h for h in habitats if h not in HABITATS]
            if bad:
                raise RecordError(f"unknown habitats {bad}")
            layers = []
            for layer in entry["layer"]:
                if layer["layer"] not in LAYERS:
                    raise RecordError(f"layer '{layer['layer']}' is not one of {LAYERS}")
                members = {name: float(w) for name, w in layer["members"].items()}
                missing = [m for m in members if m not in seen]
                if missing:
                    raise RecordError(f"layer {layer['layer']} names species not in species.csv:"
                                      f" {', '.join(missing)}")
                layers.append(Layer(layer["layer"], float(layer["proportion"]),
                                    float(layer["spacing_m"]), members))
            communities.append(Community(key, entry["name"], zmin, zmax, habitats,
                                         expand_regions(entry["regions"]), layers))
        except (KeyError, TypeError, ValueError) as error:
            raise CatalogueError(f"communities.toml community {key}: {error}") from None

    relations = []
    for line, row in _rows(data_dir / "relations.csv"):
        for name in (row["species_a"], row["species_b"]):
            if name not in seen:
                raise CatalogueError(f"relations.csv line {line}: {name} is not in species.csv")
        if row["source"] and row["source"] not in references:
            raise CatalogueError(f"relations.csv line {line}: unknown source {row['source']}")
        relations.append(Relation(row["species_a"], row["species_b"], row["type"],
                                  row["reason"], row["source"] or None))

    with open(data_dir / "sizes.toml", "rb") as stream:
        raw_sizes = tomllib.load(stream)
    sizes = []
    for form in FORMS:
        entries = raw_sizes.get(form, {}).get("sizes", [])
        if sum(bool(e.get("default")) for e in entries) != 1:
            raise CatalogueError(f"sizes.toml [{form}]: exactly one size must be the default")
        sizes += [NurserySize(form, e["code"], e["kind"], float(e["value"]), e["unit"],
                              float(e["height_m"]), float(e["relative_cost"]),
                              bool(e.get("default"))) for e in entries]
    return Catalogue(references, species, communities, relations, sizes)


def seed(db: PlantDatabase, data_dir: Path = DATA_DIR) -> bool:
    """Bring the database's catalogue up to date with the files; True when it changed."""
    wanted = digest(data_dir)
    if db.meta("catalogue_sha256") == wanted:
        return False
    catalogue = load(data_dir)  # check everything before touching the database
    with db.transaction():
        if db.meta("catalogue_sha256") == wanted:  # another process seeded it meanwhile
            return False
        for key, (title, url) in catalogue.references.items():
            db.upsert_reference(key, title, url)
        names = {s.botanical_name for s in catalogue.species}
        for old in db.species_names(ORIGIN):
            if old not in names:
                db.delete_species(old)
        for record in catalogue.species:
            db.upsert_species(record, ORIGIN)
        db.replace_communities(catalogue.communities)
        db.replace_relations(catalogue.relations)
        db.replace_sizes(catalogue.sizes)
        db.set_meta("catalogue_sha256", wanted)
    return True
