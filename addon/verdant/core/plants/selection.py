# SPDX-License-Identifier: GPL-3.0-or-later
"""Species and community selection by rules (paper Section II.B; business-logic layer).

Site conditions in, a ranked answer out:

1. Every species passes or fails each screen, with the reason (form, hardiness, light, water
   use, soil texture, soil pH, drought, flooding, salt, height limit, invasive risk, and the
   paper's distribution screen: native to the site's region).
2. ``B_s`` is the species that pass every screen. ``G_s`` is the community templates that grow
   in the site's habitat (a walk over the knowledge graph), fit its zone and region and can fill
   every layer; their members that pass the site screens form ``B_g``. The candidates are
   ``B_sg = B_s ∪ B_g`` and the communities ``G_sg`` (paper: the set is not simplified, to keep
   diversity).
3. Candidates are scored on adaptability, cost and environmental impact (the paper's three
   criteria) and ranked, ties by name.
4. On request, a mix ``Q`` of N plants that meets the diversity rule (Santamour's 10-20-30: at
   most 10 % of one species, 20 % of one genus, 30 % of one family), a native share, a budget,
   and never two species in conflict.

Everything is deterministic for the same database and inputs.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

from ..errors import UsageError
from .db import Community, NurserySize, PlantDatabase
from .graph import KnowledgeGraph, from_database
from .records import (FORMS, HABITATS, LIGHTS, SOILS, WUCOLS, RecordError, Species,
                      expand_regions, parse_site_zone)

WATER_WORDS = {"very-low": "VL", "low": "L", "moderate": "M", "medium": "M", "high": "H"}
# Nursery production time: a slow grower stays longer in the field for the same size.
GROWTH_COST_FACTOR = {"slow": 1.5, "moderate": 1.0, "fast": 0.8, None: 1.0}
DEFAULT_WEIGHTS = {"adaptability": 0.5, "cost": 0.2, "environment": 0.3}
HARD_SCREENS = ("form", "hardiness", "light", "water", "soil", "ph", "drought", "flood", "salt",
                "height", "invasive")
SCREENS = HARD_SCREENS + ("distribution",)


@dataclass
class SiteConditions:
    zone: float | None = None
    light: str | None = None
    region: str | None = None
    water: str | None = None
    soil: str | None = None
    ph: float | None = None
    drought: bool = False
    flood: bool = False
    salt: bool = False
    habitat: str | None = None
    forms: list[str] = field(default_factory=list)
    max_height_m: float | None = None

    def __post_init__(self) -> None:
        try:
            if self.zone is not None:
                self.zone = parse_site_zone(self.zone)
            self.regions = expand_regions([self.region]) if self.region else []
        except RecordError as error:
            raise UsageError(str(error)) from None
        if self.light is not None and self.light not in LIGHTS:
            raise UsageError(f"light '{self.light}' is not one of {', '.join(LIGHTS)}")
        if self.water is not None:
            self.water = WATER_WORDS.get(self.water, self.water)
            if self.water not in WUCOLS:
                raise UsageError(f"water '{self.water}' is not a WUCOLS class "
                                 f"({', '.join(WUCOLS)}) or one of {', '.join(WATER_WORDS)}")
        if self.soil is not None and self.soil not in SOILS:
            raise UsageError(f"soil '{self.soil}' is not one of {', '.join(SOILS)}")
        if self.ph is not None and not 2.0 <= float(self.ph) <= 11.0:
            raise UsageError(f"soil pH {self.ph} is outside 2..11")
        if self.habitat is not None and self.habitat not in HABITATS:
            raise UsageError(f"habitat '{self.habitat}' is not one of {', '.join(HABITATS)}")
        bad = [f for f in self.forms if f not in FORMS]
        if bad:
            raise UsageError(f"form {', '.join(bad)} is not one of {', '.join(FORMS)}")
        if self.max_height_m is not None and self.max_height_m <= 0:
            raise UsageError("max height must be positive")

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass
class Rules:
    plants: int | None = None  # size of the mix; None: no mix
    mix_forms: tuple[str, ...] = ("tree", "palm")
    max_species_share: float = 0.10
    max_genus_share: float = 0.20
    max_family_share: float = 0.30
    native_share: float = 0.0
    budget: float | None = None  # in relative-cost units (a 5 cm caliper tree = 1)
    distribution: str = "native"  # "native": the distribution screen applies; "any": off
    weights: dict[str, float] = field(default_factory=lambda: dict(DEFAULT_WEIGHTS))

    def __post_init__(self) -> None:
        shares = (self.max_species_share, self.max_genus_share, self.max_family_share)
        if not all(0 < s <= 1 for s in shares):
            raise UsageError("diversity shares must be in (0, 1], e.g. 10-20-30")
        if not shares[0] <= shares[1] <= shares[2]:
            raise UsageError("diversity shares must grow from species to genus to family, "
                             "e.g. 10-20-30")
        if not 0 <= self.native_share <= 1:
            raise UsageError("native share must be in 0..1")
        if self.plants is not None and self.plants < 1:
            raise UsageError("the mix needs at least one plant")
        if self.budget is not None and self.budget <= 0:
            raise UsageError("budget must be positive")
        if self.distribution not in ("native", "any"):
            raise UsageError("distribution must be 'native' or 'any'")
        bad = [f for f in self.mix_forms if f not in FORMS]
        if bad:
            raise UsageError(f"mix form {', '.join(bad)} is not one of {', '.join(FORMS)}")
        unknown = set(self.weights) - set(DEFAULT_WEIGHTS)
        if unknown or any(w < 0 for w in self.weights.values()) or not sum(
                self.weights.values()) > 0:
            raise UsageError("weights are adaptability, cost and environment, non-negative, "
                             "not all zero")

    @staticmethod
    def parse_diversity(text: str) -> tuple[float, float, float]:
        """'10-20-30' or '5-10-20' (percent) as fractions."""
        parts = text.replace("/", "-").split("-")
        try:
            values = tuple(float(p) / 100.0 for p in parts)
        except ValueError:
            values = ()
        if len(values) != 3:
            raise UsageError(f"diversity '{text}' is not three percentages like 10-20-30")
        return values  # type: ignore[return-value]


def _check(passed: bool | None, why: str) -> dict[str, Any]:
    return {"passed": passed is not False, "known": passed is not None, "why": why}


def screen(s: Species, site: SiteConditions, rules: Rules) -> dict[str, dict[str, Any]]:
    """Every screen's verdict on one species: {screen: {passed, known, why}}."""
    out: dict[str, dict[str, Any]] = {}
    out["form"] = (_check(s.form in site.forms, f"{s.form} {'is' if s.form in site.forms else 'is not'} "
                          f"among the forms asked for ({', '.join(site.forms)})")
                   if site.forms else _check(True, "no form asked for"))
    if site.zone is None:
        out["hardiness"] = _check(True, "no hardiness zone given")
    else:
        zone = math.floor(site.zone)
        ok = s.zone_min <= zone <= s.zone_max
        side = ("" if ok else " (too cold)" if zone < s.zone_min else " (too warm)")
        out["hardiness"] = _check(ok, f"site zone {_zone_text(site.zone)} "
                                      f"{'is within' if ok else 'is outside'} its zones "
                                      f"{s.zone_min}-{s.zone_max}{side}")
    if site.light is None:
        out["light"] = _check(True, "no light condition given")
    else:
        ok = site.light in s.light
        out["light"] = _check(ok, f"{'tolerates' if ok else 'does not tolerate'} {site.light} "
                                  f"(takes {', '.join(s.light)})")
    if site.water is None:
        out["water"] = _check(True, "no water-use zone given")
    else:
        ok = WUCOLS.index(s.wucols) <= WUCOLS.index(site.water)
        out["water"] = _check(ok, f"WUCOLS {s.wucols} {'fits' if ok else 'needs more water than'}"
                                  f" a {site.water} hydrozone")
    if site.soil is None:
        out["soil"] = _check(True, "no soil texture given")
    elif not s.soil:
        out["soil"] = _check(None, f"soil textures not known; {site.soil} not screened")
    else:
        ok = site.soil in s.soil
        out["soil"] = _check(ok, f"{'grows' if ok else 'does not grow'} in {site.soil} "
                                 f"(takes {', '.join(s.soil)})")
    if site.ph is None:
        out["ph"] = _check(True, "no soil pH given")
    elif s.ph_min is None:
        out["ph"] = _check(None, f"pH range not known; pH {site.ph:g} not screened")
    else:
        ok = s.ph_min <= site.ph <= s.ph_max
        out["ph"] = _check(ok, f"pH {site.ph:g} {'is within' if ok else 'is outside'} its "
                               f"{s.ph_min:g}-{s.ph_max:g}")
    for stress, words in (("drought", "drought"), ("flood", "periodic flooding"),
                          ("salt", "salt spray or saline soil")):
        if not getattr(site, stress):
            out[stress] = _check(True, f"no {words} on the site")
            continue
        level = getattr(s, stress)
        if level is None:
            out[stress] = _check(None, f"{stress} tolerance not known")
        else:
            ok = level in ("medium", "high")
            out[stress] = _check(ok, f"{level} tolerance of {words}")
    if site.max_height_m is None:
        out["height"] = _check(True, "no height limit")
    else:
        ok = s.height_m <= site.max_height_m
        out["height"] = _check(ok, f"mature height {s.height_m:g} m "
                                   f"{'within' if ok else 'exceeds'} the {site.max_height_m:g} m "
                                   "limit")
    if not site.regions:
        out["invasive"] = _check(True, "no region given")
    else:
        hits = sorted(set(s.invasive_regions) & set(site.regions))
        out["invasive"] = _check(not hits, f"invasive in {', '.join(hits)}" if hits else
                                 "not listed as invasive in the region")
    if not site.regions:
        out["distribution"] = _check(True, "no region given")
    else:
        native = sorted(set(s.native_regions) & set(site.regions))
        if native:
            out["distribution"] = _check(True, f"native to {', '.join(native)}")
        elif rules.distribution == "any":
            out["distribution"] = _check(True, f"not native to {site.region}; distribution "
                                               "screen off")
        else:
            where = ", ".join(s.native_regions) if s.native_anywhere else "cultivated origin"
            out["distribution"] = _check(False, f"not native to {site.region} (native: {where})")
    return out


def _zone_text(zone: float) -> str:
    whole = math.floor(zone)
    return f"{whole}b" if zone - whole >= 0.5 else f"{whole}"


def plant_cost(s: Species, sizes: dict[str, NurserySize]) -> tuple[str, float]:
    """(planting size code, relative cost) of the default nursery size for the species."""
    size = sizes[s.form]
    return size.code, round(size.relative_cost * GROWTH_COST_FACTOR[s.growth_rate], 4)


_LEVEL = {"high": 1.0, "medium": 0.7, "low": 0.4, None: 0.5}


def score(s: Species, verdicts: dict[str, dict[str, Any]], site: SiteConditions,
          rules: Rules) -> dict[str, float]:
    """Adaptability, cost and environmental-impact scores in 0..1 and their weighted total."""
    adapt = []
    if site.zone is not None:
        zone = site.zone
        margin = min(zone - s.zone_min, s.zone_max + 1 - zone)
        adapt.append(max(0.0, min(1.0, margin / 2.0)))  # two zones of margin: full marks
    if site.water is not None:
        gap = WUCOLS.index(site.water) - WUCOLS.index(s.wucols)
        adapt.append(max(0.0, 1.0 - 0.15 * gap))  # WUCOLS: group plants of one class
    for stress in ("drought", "flood", "salt"):
        if getattr(site, stress):
            adapt.append({"high": 1.0, "medium": 0.7, None: 0.4}.get(getattr(s, stress), 0.0))
    for key in ("soil", "ph"):
        if not verdicts[key]["known"]:
            adapt.append(0.7)
    adaptability = sum(adapt) / len(adapt) if adapt else 1.0
    cost = 0.8 / GROWTH_COST_FACTOR[s.growth_rate]
    env = []
    if site.regions:
        env.append(1.0 if set(s.native_regions) & set(site.regions) else 0.3)
    env.append(_LEVEL[s.pollinator])
    env.append({"low": 1.0, "medium": 0.6, "high": 0.2, None: 0.6}[s.allergenicity])
    env.append({"VL": 1.0, "L": 0.85, "M": 0.6, "H": 0.3}[s.wucols])
    env.append(0.4 if s.invasive_regions else 1.0)
    environment = sum(env) / len(env)
    w = {**DEFAULT_WEIGHTS, **rules.weights}
    total = (w["adaptability"] * adaptability + w["cost"] * cost
             + w["environment"] * environment) / sum(w.values())
    return {"adaptability": round(adaptability, 4), "cost": round(cost, 4),
            "environment": round(environment, 4), "total": round(total, 4)}


def _species_entry(s: Species, verdicts, parts, sets, size, native: bool) -> dict[str, Any]:
    return {
        "botanical_name": s.botanical_name, "common_name": s.common_en,
        "common_name_zh": s.common_zh, "family": s.family, "genus": s.genus, "form": s.form,
        "foliage": s.foliage, "height_m": s.height_m, "crown_diameter_m": s.crown_m,
        "zones": [s.zone_min, s.zone_max], "wucols": s.wucols, "score": parts["total"],
        "scores": parts, "sets": sets, "planting_size": size[0], "unit_cost": size[1],
        "native": native,
        "sources": s.sources,
        "reasons": [{"screen": k, **v} for k, v in verdicts.items()],
    }


def query(db: PlantDatabase, site: SiteConditions, rules: Rules | None = None,
          graph: KnowledgeGraph | None = None) -> dict[str, Any]:
    """The answer of ``plants query``: ranked species and communities, rejections, a mix."""
    rules = rules or Rules()
    graph = graph or from_database(db)
    species = db.all_species()
    by_name = {s.botanical_name: s for s in species}
    sizes = {s.form: s for s in db.sizes() if s.default}
    verdicts = {s.botanical_name: screen(s, site, rules) for s in species}
    hard_ok = {n for n, v in verdicts.items() if all(v[k]["passed"] for k in HARD_SCREENS)}
    b_s = {n for n in hard_ok if verdicts[n]["distribution"]["passed"]}

    communities = {c.key: c for c in db.communities()}
    chosen, rejected_communities = [], []
    for key in graph.communities_in([site.habitat] if site.habitat else None):
        c = communities[key]
        why = _community_misfit(c, site, hard_ok, verdicts)
        if why:
            rejected_communities.append({"key": key, "name": c.name, "why": why})
        else:
            chosen.append(c)
    b_g = {name for c in chosen for layer in c.layers for name in layer.members
           if name in hard_ok}
    b_sg = b_s | b_g

    ranked, rejected = [], []
    for name in sorted(by_name):
        s = by_name[name]
        parts = score(s, verdicts[name], site, rules)
        sets = [label for label, members in (("B_s", b_s), ("B_g", b_g)) if name in members]
        native = bool(set(s.native_regions) & set(site.regions))
        entry = _species_entry(s, verdicts[name], parts, sets, plant_cost(s, sizes), native)
        (ranked if name in b_sg else rejected).append(entry)
    ranked.sort(key=lambda e: (-e["score"], e["botanical_name"]))
    for rank, entry in enumerate(ranked, 1):
        entry["rank"] = rank
    score_of = {e["botanical_name"]: e["score"] for e in ranked}

    community_entries = []
    for c in chosen:
        layers, total, weight_sum = [], 0.0, 0.0
        for layer in c.layers:
            members = [{"botanical_name": n, "weight": w, "score": score_of[n]}
                       for n, w in layer.members.items() if n in b_sg]
            members.sort(key=lambda m: (-m["score"], m["botanical_name"]))
            layers.append({"layer": layer.layer, "proportion": layer.proportion,
                           "spacing_m": layer.spacing_m, "members": members})
            for m in members:
                total += m["weight"] * layer.proportion * m["score"]
                weight_sum += m["weight"] * layer.proportion
        community_entries.append({"key": c.key, "name": c.name,
                                  "score": round(total / weight_sum, 4), "layers": layers,
                                  "habitats": c.habitats, "zones": [c.zone_min, c.zone_max]})
    community_entries.sort(key=lambda e: (-e["score"], e["key"]))

    answer: dict[str, Any] = {
        "conditions": site.as_dict(),
        "rules": asdict(rules),
        "species": ranked,
        "communities": community_entries,
        "rejected": rejected,
        "rejected_communities": rejected_communities,
        "counts": {"species": len(species), "B_s": len(b_s), "B_g": len(b_g),
                   "B_sg": len(b_sg), "G_sg": len(community_entries)},
        "screen_counts": _sequential_counts(verdicts, b_g),
    }
    if not ranked:
        answer["eliminated_by"] = _elimination(verdicts, b_g)
    if rules.plants is not None:
        answer["mix"] = mix(ranked, by_name, graph, rules)
    return answer


def _community_misfit(c: Community, site: SiteConditions, hard_ok: set[str],
                      verdicts) -> str | None:
    if site.zone is not None and not c.zone_min <= math.floor(site.zone) <= c.zone_max:
        return f"site zone {_zone_text(site.zone)} is outside its zones {c.zone_min}-{c.zone_max}"
    if site.regions and not set(c.regions) & set(site.regions):
        return f"not a community of {site.region} (it is of {', '.join(c.regions)})"
    for layer in c.layers:
        if not any(name in hard_ok for name in layer.members):
            failures = []
            for name in layer.members:
                failed = [v["why"] for k, v in verdicts[name].items()
                          if k in HARD_SCREENS and not v["passed"]]
                failures.append(f"{name}: {failed[0]}")
            return f"no member of its {layer.layer} layer suits the site ({'; '.join(failures)})"
    return None


def _sequential_counts(verdicts, b_g: set[str]) -> list[dict[str, Any]]:
    remaining = set(verdicts)
    counts = []
    for key in SCREENS:
        if key == "distribution":
            remaining = {n for n in remaining if verdicts[n][key]["passed"] or n in b_g}
        else:
            remaining = {n for n in remaining if verdicts[n][key]["passed"]}
        counts.append({"screen": key, "remaining": len(remaining)})
    return counts


def _elimination(verdicts, b_g: set[str]) -> dict[str, Any]:
    """Which screen removed the last candidates, and why each of them failed it."""
    remaining = set(verdicts)
    for key in SCREENS:
        survivors = {n for n in remaining if verdicts[n][key]["passed"] or
                     (key == "distribution" and n in b_g)}
        if not survivors:
            examples = [{"botanical_name": n, "why": verdicts[n][key]["why"]}
                        for n in sorted(remaining)[:10]]
            return {"screen": key, "candidates_before": len(remaining), "examples": examples}
        remaining = survivors
    return {"screen": None, "candidates_before": len(remaining), "examples": []}


def mix(ranked: list[dict[str, Any]], by_name: dict[str, Species], graph: KnowledgeGraph,
        rules: Rules) -> dict[str, Any]:
    """A mix Q of ``rules.plants`` plants meeting the diversity, native, budget and conflict rules.

    Plants are dealt one per species per round, best score first, so the mix is as even as the
    caps allow; natives are dealt first until their share is met.
    """
    n = int(rules.plants or 0)
    pool = [e for e in ranked if e["form"] in rules.mix_forms]
    caps = {"species": math.floor(rules.max_species_share * n + 1e-9),
            "genus": math.floor(rules.max_genus_share * n + 1e-9),
            "family": math.floor(rules.max_family_share * n + 1e-9)}
    counts: dict[str, int] = {}
    genus_n: dict[str, int] = {}
    family_n: dict[str, int] = {}
    skipped: dict[str, str] = {}
    spent = 0.0
    need_native = math.ceil(rules.native_share * n - 1e-9)

    def conflict(name: str) -> str | None:
        for other, reason in graph.conflicts(name):
            if counts.get(other):
                return f"conflicts with {other}: {reason}"
        return None

    def deal(candidates: list[dict[str, Any]], target: int) -> int:
        nonlocal spent
        dealt = 0
        progress = True
        while dealt < target and progress:
            progress = False
            for e in candidates:
                if dealt >= target:
                    break
                name = e["botanical_name"]
                s = by_name[name]
                if counts.get(name, 0) >= caps["species"] or genus_n.get(
                        s.genus, 0) >= caps["genus"] or family_n.get(s.family, 0) >= caps[
                        "family"]:
                    continue
                if rules.budget is not None and spent + e["unit_cost"] > rules.budget + 1e-9:
                    skipped.setdefault(name, "over the budget")
                    continue
                if not counts.get(name):
                    why = conflict(name)
                    if why:
                        skipped.setdefault(name, why)
                        continue
                counts[name] = counts.get(name, 0) + 1
                genus_n[s.genus] = genus_n.get(s.genus, 0) + 1
                family_n[s.family] = family_n.get(s.family, 0) + 1
                spent += e["unit_cost"]
                dealt += 1
                progress = True
        return dealt

    natives = [e for e in pool if e["native"]]
    dealt = deal(natives, min(need_native, n))
    dealt += deal(pool, n - dealt)
    total = sum(counts.values())
    entries = []
    for e in pool:
        name = e["botanical_name"]
        if counts.get(name):
            entries.append({"botanical_name": name, "common_name": e["common_name"],
                            "genus": e["genus"], "family": e["family"], "form": e["form"],
                            "count": counts[name], "share": round(counts[name] / max(total, 1), 4),
                            "native": e["native"], "planting_size": e["planting_size"],
                            "unit_cost": e["unit_cost"],
                            "cost": round(counts[name] * e["unit_cost"], 4)})
    native_count = sum(x["count"] for x in entries if x["native"])
    checks = []

    def worst(level: str, key: str) -> tuple[str, float]:
        groups: dict[str, int] = {}
        for x in entries:
            groups[x[key]] = groups.get(x[key], 0) + x["count"]
        if not groups:
            return "-", 0.0
        name = max(sorted(groups), key=lambda g: groups[g])
        return name, groups[name] / max(total, 1)

    for level, key, limit in (("species", "botanical_name", rules.max_species_share),
                              ("genus", "genus", rules.max_genus_share),
                              ("family", "family", rules.max_family_share)):
        name, share = worst(level, key)
        checks.append({"rule": f"at most {limit * 100:g} % of one {level}",
                       "met": share <= limit + 1e-9, "largest": name,
                       "share": round(share, 4)})
    checks.append({"rule": f"at least {rules.native_share * 100:g} % native",
                   "met": native_count >= need_native,
                   "share": round(native_count / max(total, 1), 4)})
    if rules.budget is not None:
        checks.append({"rule": f"cost at most {rules.budget:g}", "met": spent <= rules.budget
                       + 1e-9, "cost": round(spent, 4)})
    checks.append({"rule": f"{n} plants", "met": total == n, "allocated": total})
    why_short = None
    if total < n:
        eligible = len(pool)
        why_short = (f"only {total} of {n} plants could be placed: {eligible} eligible "
                     f"{'/'.join(rules.mix_forms)} species under a {rules.max_species_share*100:g}"
                     f" % species cap allow at most {eligible * caps['species']}"
                     + ("; the budget ran out" if rules.budget is not None and any(
                         v == "over the budget" for v in skipped.values()) else "")
                     + "; add species, widen the conditions or relax the rules")
    return {"plants": n, "allocated": total, "met": all(c["met"] for c in checks),
            "species": entries, "checks": checks, "total_cost": round(spent, 4),
            "skipped": [{"botanical_name": k, "why": v} for k, v in sorted(skipped.items())],
            "why_short": why_short}
