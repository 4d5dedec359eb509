# SPDX-License-Identifier: GPL-3.0-or-later
"""verdant.core.plants.records: zone ranges (with spreadsheet damage), months, regions, records."""

from __future__ import annotations

import pytest

from verdant.core.plants import records
from verdant.core.plants.records import RecordError, build_species

GOOD = {
    "botanical_name": "Ginkgo biloba", "common_en": "maidenhair tree", "common_zh": "银杏",
    "family": "Ginkgoaceae", "form": "tree", "foliage": "deciduous", "height_m": "22",
    "crown_m": "12", "zone_min": "3", "zone_max": "8", "light": "full-sun", "wucols": "M",
    "native_regions": "china-east", "sources": "FOC",
}


@pytest.mark.parametrize("text, expected", [
    ("5-9", (5, 9)), ("5 - 9", (5, 9)), ("9", (9, 9)), ("5a-9b", (5, 9)), ("7 to 10", (7, 10)),
    # a spreadsheet turned "9-11" into a date; month = lower zone, day = upper zone
    ("11-Sep", (9, 11)), ("10-Mar", (3, 10)), ("12-Oct", (10, 12)), ("Sep-11", (9, 11)),
])
def test_zone_ranges_known_answers(text, expected):
    assert records.parse_zone_range(text) == expected


@pytest.mark.parametrize("text", ["", "nine", "9-5", "0-3", "5-14", "11-Foo", "3-Jan-5"])
def test_zone_ranges_refused(text):
    with pytest.raises(RecordError):
        records.parse_zone_range(text)


def test_site_zone_half_zones():
    assert records.parse_site_zone("8b") == 8.5
    assert records.parse_site_zone("8a") == 8.0
    assert records.parse_site_zone(9) == 9.0
    with pytest.raises(RecordError):
        records.parse_site_zone("hot")


def test_months_ranges_wrap_over_new_year():
    assert records.parse_months("4-5") == [4, 5]
    assert records.parse_months("11-1") == [1, 11, 12]
    assert records.parse_months("3;6") == [3, 6]
    assert records.parse_months("apr-jun") == [4, 5, 6]
    with pytest.raises(RecordError):
        records.parse_months("13")


def test_region_groups_expand_and_unknown_is_refused():
    assert records.expand_regions(["yangtze-delta"]) == ["china-east"]
    assert "europe-south" in records.expand_regions(["europe"])
    with pytest.raises(RecordError, match="unknown region 'atlantis'"):
        records.expand_regions(["atlantis"])


def test_build_species_known_answer():
    s = build_species(GOOD, {"FOC"})
    assert s.genus == "Ginkgo"  # the first word of the name
    assert (s.zone_min, s.zone_max, s.height_m) == (3, 8, 22.0)
    assert s.native_anywhere and s.ph_min is None and s.drought is None  # unknown stays None


@pytest.mark.parametrize("field, value, message", [
    ("common_zh", "", "common_zh is missing"),
    ("family", "Ginkgo", "not a plant family"),
    ("form", "bush", "form 'bush'"),
    ("height_m", "600", "height_m 600 is outside"),  # feet read as metres, or worse
    ("wucols", "medium", "wucols 'medium'"),
    ("sources", "Wikipedia", "unknown references Wikipedia"),
    ("botanical_name", "ginkgo", "not a binomial"),
    ("light", "sun", "light 'sun'"),
])
def test_build_species_names_the_bad_field(field, value, message):
    with pytest.raises(RecordError, match=message):
        build_species({**GOOD, field: value}, {"FOC"})


def test_ph_needs_both_ends():
    with pytest.raises(RecordError, match="both"):
        build_species({**GOOD, "ph_min": "5"}, {"FOC"})
    with pytest.raises(RecordError, match="backwards"):
        build_species({**GOOD, "ph_min": "7", "ph_max": "5"}, {"FOC"})
