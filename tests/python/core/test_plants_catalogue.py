# SPDX-License-Identifier: GPL-3.0-or-later
"""The built-in catalogue: coverage, required facts, and checks against the real tables.

Tolerances: a catalogue's mature height and crown are reference values for the species, so
they must lie within a factor of two of the 95th percentile of measured urban trees (USFS Urban
Tree Database, species with at least 20 trees) and of the sizes of the Natural Capital and
USDA PLANTS tables (climbers excluded: their height there is the plant's, ours the climb).
Hardiness ranges must overlap the Natural Capital range, with the cold limits within two zones
(heat limits are poorly documented and differ most between references).
"""

from __future__ import annotations

import csv
from collections import defaultdict

import numpy as np
import pytest

from datasets import shared_file
from verdant.core.plants import catalogue
from verdant.core.plants.records import REQUIRED, parse_zone_range

FT = 0.3048


@pytest.fixture(scope="module")
def species():
    return catalogue.load().species


@pytest.fixture(scope="module")
def by_name(species):
    out = {}
    for s in species:
        out[s.botanical_name] = s
        for synonym in s.synonyms:
            out[synonym] = s
    return out


def test_at_least_150_species_with_every_required_fact(species):
    assert len(species) >= 150
    for s in species:
        for key in REQUIRED:
            value = getattr(s, key)
            assert value not in (None, "", []), f"{s.botanical_name}: {key}"


def test_covers_the_papers_setting_and_every_form(species):
    names = {s.botanical_name for s in species}
    for name in ("Cinnamomum camphora", "Osmanthus fragrans", "Ginkgo biloba",
                 "Metasequoia glyptostroboides", "Magnolia grandiflora", "Lagerstroemia indica",
                 "Loropetalum chinense", "Pittosporum tobira", "Nandina domestica"):
        assert name in names
    assert {s.form for s in species} == {"tree", "palm", "shrub", "groundcover", "grass",
                                         "perennial", "climber"}
    regions = {r for s in species for r in s.native_regions}
    assert {"china-east", "europe-west", "north-america-east"} <= regions


def test_every_community_layer_is_made_of_catalogue_species():
    c = catalogue.load()
    names = {s.botanical_name for s in c.species}
    for community in c.communities:
        for layer in community.layers:
            assert set(layer.members) <= names
            assert 0 < layer.proportion <= 1 and layer.spacing_m > 0


def test_heights_and_crowns_against_the_urban_tree_database(by_name):
    path = shared_file("urban-tree-database/TS3_Raw_tree_data.csv")
    trees = defaultdict(list)
    with open(path, encoding="latin-1", newline="") as stream:
        for row in csv.DictReader(stream):
            s = by_name.get(row["ScientificName"])
            if s and row["TreeHt (m)"] and row["AvgCdia (m)"]:
                trees[s.botanical_name].append((float(row["TreeHt (m)"]),
                                                float(row["AvgCdia (m)"])))
    checked, failures = 0, []
    for name, rows in sorted(trees.items()):
        if len(rows) < 20:
            continue
        data = np.array(rows)
        h95, c95 = np.percentile(data[:, 0], 95), np.percentile(data[:, 1], 95)
        s = by_name[name]
        checked += 1
        if not (0.5 <= s.height_m / h95 <= 2 and 0.5 <= s.crown_m / c95 <= 2):
            failures.append(f"{name}: catalogue {s.height_m}/{s.crown_m} m, measured p95 "
                            f"{h95:.1f}/{c95:.1f} m")
    assert checked >= 60, checked
    assert not failures, failures


def _matches(by_name, relative):
    """(catalogue species, table row) for every row of a real table naming a catalogue species."""
    with open(shared_file(relative), encoding="utf-8", newline="") as stream:
        for row in csv.DictReader(stream):
            s = by_name.get(row["Scientific Name"])
            if s is not None:
                yield s, row


def test_sizes_and_zones_against_the_natural_capital_table(by_name):
    checked, failures = 0, []
    for s, row in _matches(by_name, "plants-sage-usda-natcap/plantdb_export_zone10.csv"):
        checked += 1
        lo, hi = parse_zone_range(row["Hardiness Zone"])
        height, spread = float(row["Height"]) * FT, float(row["Spread"]) * FT
        if not (0.5 <= s.height_m / height <= 2 and 0.5 <= s.crown_m / spread <= 2):
            failures.append(f"{s.botanical_name}: size {s.height_m}/{s.crown_m} m vs "
                            f"{height:.1f}/{spread:.1f} m")
        if s.zone_max < lo or s.zone_min > hi or abs(s.zone_min - lo) > 2:
            failures.append(f"{s.botanical_name}: zones {s.zone_min}-{s.zone_max} vs {lo}-{hi}")
    assert checked >= 10, checked
    assert not failures, failures


def test_heights_against_usda_plants(by_name):
    checked, failures = 0, []
    for s, row in _matches(by_name, "plants-sage-usda-natcap/usda.orange.for_import.csv"):
        if not row["Height, Mature (feet)"] or s.form == "climber":
            continue
        checked += 1
        height = float(row["Height, Mature (feet)"]) * FT
        if not 0.5 <= s.height_m / height <= 2:
            failures.append(f"{s.botanical_name}: {s.height_m} m vs {height:.1f} m")
    assert checked >= 5, checked
    assert not failures, failures
