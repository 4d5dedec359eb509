# SPDX-License-Identifier: GPL-3.0-or-later
"""verdant.core.plants.selection: every screen, the B_s/B_g/B_sg sets, scores, and the mix rules."""

from __future__ import annotations

import json

import pytest

from verdant.core.errors import UsageError
from verdant.core.plants import Rules, SiteConditions, conditions_from, query
from verdant.core.plants.records import build_species
from verdant.core.plants.selection import screen

GOOD = {  # a complete record without soil, pH or stress facts
    "botanical_name": "Ginkgo biloba", "common_en": "maidenhair tree", "common_zh": "银杏",
    "family": "Ginkgoaceae", "form": "tree", "foliage": "deciduous", "height_m": "22",
    "crown_m": "12", "zone_min": "3", "zone_max": "8", "light": "full-sun", "wucols": "M",
    "native_regions": "china-east", "sources": "FOC",
}


def verdict(plant_db, name, **site):
    rules = Rules(distribution=site.pop("distribution", "native"))
    return screen(plant_db.get_species(name), SiteConditions(**site), rules)


@pytest.mark.parametrize("name, site, key, passed, words", [
    ("Ginkgo biloba", {"zone": 5}, "hardiness", True, "within its zones 3-8"),
    ("Ginkgo biloba", {"zone": 9}, "hardiness", False, "too warm"),
    ("Ginkgo biloba", {"zone": 2}, "hardiness", False, "too cold"),
    ("Ophiopogon japonicus", {"light": "shade"}, "light", True, "tolerates shade"),
    ("Ophiopogon japonicus", {"light": "full-sun"}, "light", False, "does not tolerate"),
    ("Salix babylonica", {"water": "L"}, "water", False, "needs more water"),
    ("Olea europaea", {"water": "low"}, "water", True, "fits"),
    ("Metasequoia glyptostroboides", {"soil": "sand"}, "soil", False, "does not grow in sand"),
    ("Rhododendron simsii", {"ph": 7.5}, "ph", False, "outside its 4.5-6"),
    ("Rhododendron simsii", {"ph": 5.0}, "ph", True, "within"),
    ("Salix babylonica", {"drought": True}, "drought", False, "low tolerance"),
    ("Ginkgo biloba", {"drought": True}, "drought", True, "high tolerance"),
    ("Pittosporum tobira", {"salt": True}, "salt", True, "high tolerance"),
    ("Acer palmatum", {"salt": True}, "salt", False, "low tolerance"),
    ("Taxodium distichum", {"flood": True}, "flood", True, "high tolerance"),
    ("Platanus x acerifolia", {"max_height_m": 10}, "height", False, "exceeds the 10 m"),
    ("Nandina domestica", {"region": "north-america-southeast"}, "invasive", False,
     "invasive in north-america-southeast"),
    ("Ginkgo biloba", {"region": "europe"}, "distribution", False, "not native to europe"),
    ("Ginkgo biloba", {"region": "europe", "distribution": "any"}, "distribution", True,
     "screen off"),
    ("Ginkgo biloba", {"region": "yangtze-delta"}, "distribution", True, "native to china-east"),
    ("Ginkgo biloba", {"forms": ["shrub"]}, "form", False, "is not among"),
])
def test_each_screen(plant_db, name, site, key, passed, words):
    v = verdict(plant_db, name, **site)[key]
    assert v["passed"] is passed and words in v["why"], v


def test_unknown_facts_pass_but_say_so(plant_db):
    v = verdict(plant_db, "Ginkgo biloba", ph=6.0)  # the catalogue gives no pH for Ginkgo
    assert v["ph"]["passed"] and not v["ph"]["known"] and "not known" in v["ph"]["why"]
    no_soil = build_species({k: v for k, v in GOOD.items()}, {"FOC"})
    verdicts = screen(no_soil, SiteConditions(soil="clay", flood=True), Rules())
    assert not verdicts["soil"]["known"] and not verdicts["flood"]["known"]


def test_half_zones_perturb_the_hardiness_screen(plant_db):
    assert not verdict(plant_db, "Cinnamomum camphora", zone="8b")["hardiness"]["passed"]
    assert verdict(plant_db, "Cinnamomum camphora", zone="9a")["hardiness"]["passed"]


def test_narrow_query_known_answer(plant_db):
    answer = query(plant_db, SiteConditions(zone=7, region="china", forms=["palm"]))
    assert [e["botanical_name"] for e in answer["species"]] == ["Trachycarpus fortunei"]
    e = answer["species"][0]
    for key in ("botanical_name", "common_name", "family", "genus", "form", "score", "reasons"):
        assert key in e
    assert {r["screen"] for r in e["reasons"]} >= {"hardiness", "light", "distribution"}


def test_b_s_b_g_union_and_rejections(plant_db):
    site = SiteConditions(zone="9a", light="full-sun", region="yangtze-delta", habitat="park")
    answer = query(plant_db, site)
    sets = {e["botanical_name"]: e["sets"] for e in answer["species"]}
    # Winter jasmine is not native to east China but belongs to a fitting community: B_g only.
    assert sets["Jasminum nudiflorum"] == ["B_g"]
    assert "B_s" in sets["Cinnamomum camphora"]
    rejected = {e["botanical_name"]: e for e in answer["rejected"]}
    why = {r["screen"]: r for r in rejected["Magnolia grandiflora"]["reasons"]}
    assert not why["distribution"]["passed"]
    c = answer["counts"]
    assert c["B_sg"] == len(answer["species"]) and c["B_sg"] <= c["B_s"] + c["B_g"]
    keys = [x["key"] for x in answer["communities"]]
    assert "yangtze-evergreen-broadleaf" in keys
    assert any(r["key"] == "temperate-european-woodland" for r in answer["rejected_communities"])
    scores = [e["score"] for e in answer["species"]]
    assert scores == sorted(scores, reverse=True)


def test_deterministic(plant_db):
    site, rules = conditions_from({"zone": "9a", "region": "yangtze-delta", "plants": 50,
                                   "native_share": 0.5})
    first = json.dumps(query(plant_db, site, rules))
    assert json.dumps(query(plant_db, site, rules)) == first


def test_empty_query_names_the_screen(plant_db):
    answer = query(plant_db, SiteConditions(zone=1, forms=["palm"]))
    assert answer["species"] == []
    elim = answer["eliminated_by"]
    assert elim["screen"] == "hardiness" and elim["candidates_before"] == 10
    assert "too cold" in elim["examples"][0]["why"]


def _shares(mix, key):
    totals = {}
    for x in mix["species"]:
        totals[x[key]] = totals.get(x[key], 0) + x["count"]
    return max(totals.values()) / mix["allocated"]


@pytest.mark.parametrize("diversity", ["10-20-30", "5-10-20"])
def test_mix_meets_the_diversity_rule(plant_db, diversity):
    site, rules = conditions_from({"zone": 6, "light": "full-sun", "plants": 200,
                                   "diversity": diversity, "distribution": "any"})
    mix = query(plant_db, site, rules)["mix"]
    s, g, f = (float(x) / 100 for x in diversity.split("-"))
    assert mix["allocated"] == 200 and mix["met"]
    assert _shares(mix, "botanical_name") <= s
    assert _shares(mix, "genus") <= g
    assert _shares(mix, "family") <= f


def test_mix_native_share(plant_db):
    site, rules = conditions_from({"zone": "9a", "region": "yangtze-delta", "plants": 60,
                                   "native_share": 0.8})
    mix = query(plant_db, site, rules)["mix"]
    natives = sum(x["count"] for x in mix["species"] if x["native"])
    assert mix["met"] and natives >= 48


def test_mix_never_plants_species_in_conflict(plant_db):
    site, rules = conditions_from({"zone": 6, "light": "full-sun", "plants": 2000,
                                   "distribution": "any"})
    answer = query(plant_db, site, rules)
    ranked = {e["botanical_name"] for e in answer["species"]}
    assert {"Juniperus virginiana", "Malus halliana"} <= ranked
    mixed = {x["botanical_name"] for x in answer["mix"]["species"]}
    assert not {"Juniperus virginiana", "Malus halliana"} <= mixed
    assert any("conflicts with" in s["why"] for s in answer["mix"]["skipped"])


def test_mix_too_few_species_says_why(plant_db):
    site, rules = conditions_from({"zone": 7, "region": "china", "forms": "palm",
                                   "plants": 100})
    mix = query(plant_db, site, rules)["mix"]
    assert mix["allocated"] == 10 and not mix["met"]  # one palm, 10 % cap of 100
    assert "10 % species cap" in mix["why_short"]


def test_mix_budget(plant_db):
    site, rules = conditions_from({"zone": 6, "plants": 20, "budget": 5,
                                   "distribution": "any"})
    mix = query(plant_db, site, rules)["mix"]
    assert mix["total_cost"] <= 5 and not mix["met"]
    assert "budget" in mix["why_short"]


@pytest.mark.parametrize("values, message", [
    ({"diversity": "30-20-10"}, "grow from species"),
    ({"diversity": "10-20"}, "three percentages"),
    ({"zone": "hot"}, "not a USDA zone"),
    ({"region": "atlantis"}, "unknown region"),
    ({"light": "dark"}, "light 'dark'"),
    ({"colour": "red"}, "unknown plant condition"),
    ({"native_share": 2}, "native share"),
])
def test_bad_conditions_are_refused(values, message):
    with pytest.raises(UsageError, match=message):
        conditions_from(values)
