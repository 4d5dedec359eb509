# SPDX-License-Identifier: GPL-3.0-or-later
"""The plant knowledge network: a SQLite database of landscape plants and selection by rules.

Three layers, as the paper's Fig. 5 draws them: the command line, the scene stage and the
add-on present (``cli.py``, ``pipeline.py``, the Blender panels); :mod:`.selection` and
:mod:`.graph` hold the business logic; :mod:`.db` is the only code that touches SQLite.
This module is the API the presentation layer calls.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from ..errors import UsageError
from . import catalogue, graph, importer, selection
from .db import DatabaseError, PlantDatabase, default_path
from .records import FORMS, HABITATS, LIGHTS, REGION_GROUPS, REGIONS, SOILS, WUCOLS
from .selection import Rules, SiteConditions

__all__ = ["open_database", "list_species", "query", "import_table", "export_graph",
           "conditions_from", "CONDITION_KEYS", "PlantDatabase", "DatabaseError",
           "SiteConditions", "Rules", "FORMS", "LIGHTS", "SOILS", "WUCOLS", "HABITATS",
           "REGIONS", "REGION_GROUPS", "default_path"]

MAPPINGS_DIR = Path(__file__).resolve().parent / "mappings"


def open_database(path: str | os.PathLike[str] | None = None) -> PlantDatabase:
    """Open (creating and seeding when needed) the plant database at ``path`` or the default."""
    db = PlantDatabase(path if path is not None else default_path())
    try:
        catalogue.seed(db)
    except BaseException:
        db.close()
        raise
    return db


def species_summary(s) -> dict[str, Any]:
    return {"botanical_name": s.botanical_name, "common_name": s.common_en,
            "common_name_zh": s.common_zh, "family": s.family, "genus": s.genus,
            "form": s.form, "foliage": s.foliage, "height_m": s.height_m,
            "crown_diameter_m": s.crown_m, "zones": [s.zone_min, s.zone_max],
            "light": s.light, "wucols": s.wucols, "native_regions": s.native_regions,
            "sources": s.sources}


def list_species(db: PlantDatabase, forms: list[str] | None = None) -> dict[str, Any]:
    """Every species (optionally of some forms), alphabetical: the JSON of ``plants list``."""
    chosen = [s for s in db.all_species() if not forms or s.form in forms]
    entries = []
    for s in chosen:
        entry = species_summary(s)
        entry.update({"score": None, "reasons": []})
        entries.append(entry)
    return {"database": str(db.path), "species": entries, "count": len(entries)}


def query(db: PlantDatabase, site: SiteConditions, rules: Rules | None = None) -> dict[str, Any]:
    answer = selection.query(db, site, rules)
    answer["database"] = str(db.path)
    return answer


def import_table(db: PlantDatabase, table: str | os.PathLike[str],
                 mapping: str | os.PathLike[str], *, mode: str = "merge", strict: bool = False,
                 dry_run: bool = False) -> dict[str, Any]:
    """Import a CSV table; ``mapping`` is a TOML file or the name of a shipped mapping."""
    path = Path(mapping)
    if not path.exists() and (MAPPINGS_DIR / f"{mapping}.toml").exists():
        path = MAPPINGS_DIR / f"{mapping}.toml"
    return importer.run(db, table, importer.Mapping.load(path), mode=mode, strict=strict,
                        dry_run=dry_run).as_dict()


def export_graph(db: PlantDatabase, out: str | os.PathLike[str]) -> dict[str, Any]:
    g = graph.from_database(db)
    g.write_graphml(str(out))
    return {"graphml": str(out), **g.summary()}


# Site conditions and rules as a scene's [plants] section or a --conditions file gives them;
# the empty string, 0 or false mean "not given".
CONDITION_KEYS = {
    "zone": "USDA hardiness zone of the site, e.g. 9, 8b",
    "light": "light on the planting: full-sun, part-shade or shade",
    "region": "the site's region or group (for native and invasive status), e.g. yangtze-delta",
    "water": "water-use hydrozone: VL, L, M, H (WUCOLS) or very-low, low, moderate, high",
    "soil": "soil texture: clay, loam or sand",
    "ph": "soil pH",
    "drought": "the site is droughty (no irrigation after establishment)",
    "flood": "the site floods from time to time",
    "salt": "salt spray or saline soil",
    "habitat": "kind of planting, which picks community templates: "
               + ", ".join(HABITATS),
    "forms": "growth forms to consider, comma-separated; empty: every form",
    "max_height_m": "mature height limit (under wires, beside buildings)",
    "plants": "size of the planting mix to compose; 0: no mix",
    "mix_forms": "growth forms the mix and its diversity rule count, comma-separated",
    "diversity": "largest shares of one species, genus and family in the mix, in percent",
    "native_share": "smallest share of the mix's plants native to the region (0..1)",
    "budget": "largest total cost of the mix, in relative units (a 5 cm caliper tree = 1)",
    "distribution": "native: only species native to the region, besides members of fitting "
                    "community templates; any: no distribution screen",
}


def conditions_from(values: dict[str, Any]) -> tuple[SiteConditions, Rules]:
    """(SiteConditions, Rules) from a dict of CONDITION_KEYS; raises UsageError on a bad one."""
    unknown = set(values) - set(CONDITION_KEYS)
    if unknown:
        raise UsageError(f"unknown plant condition(s) {', '.join(sorted(unknown))}; known: "
                         + ", ".join(CONDITION_KEYS))

    def given(key: str) -> Any:
        value = values.get(key)
        return None if value in (None, "", 0, 0.0, False) else value

    def names(key: str) -> list[str]:
        value = values.get(key) or []
        items = value if isinstance(value, list) else str(value).split(",")
        return [str(v).strip() for v in items if str(v).strip()]

    site = SiteConditions(
        zone=given("zone"), light=given("light"), region=given("region"),
        water=given("water"), soil=given("soil"),
        ph=float(values["ph"]) if given("ph") is not None else None,
        drought=bool(values.get("drought")), flood=bool(values.get("flood")),
        salt=bool(values.get("salt")), habitat=given("habitat"), forms=names("forms"),
        max_height_m=float(values["max_height_m"]) if given("max_height_m") else None)
    defaults = Rules()
    shares = (Rules.parse_diversity(str(values["diversity"])) if given("diversity") else
              (defaults.max_species_share, defaults.max_genus_share, defaults.max_family_share))
    rules = Rules(plants=int(values["plants"]) if given("plants") else None,
                  mix_forms=tuple(names("mix_forms")) or defaults.mix_forms,
                  max_species_share=shares[0], max_genus_share=shares[1],
                  max_family_share=shares[2],
                  native_share=float(values.get("native_share") or defaults.native_share),
                  budget=float(values["budget"]) if given("budget") else None,
                  distribution=str(values.get("distribution") or defaults.distribution))
    return site, rules
