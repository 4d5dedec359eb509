# SPDX-License-Identifier: GPL-3.0-or-later
"""What a species record is: its fields, their vocabularies, and the checks a record must pass.

The built-in catalogue and every imported table go through the same :func:`check_species`, so a
fact enters the database only in one shape. Required fields are those a landscape architect
needs to screen a species at all; optional fields are ``None`` when a reference does not give
them, never a guess.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field, fields
from typing import Any

FORMS = ("tree", "palm", "shrub", "groundcover", "grass", "perennial", "climber")
FOLIAGE = ("evergreen", "semi-evergreen", "deciduous")
LIGHTS = ("full-sun", "part-shade", "shade")
# WUCOLS IV water-use classes, driest first; a hydrozone admits plants of its class or drier.
WUCOLS = ("VL", "L", "M", "H")
LEVELS = ("low", "medium", "high")
GROWTH_RATES = ("slow", "moderate", "fast")
SOILS = ("clay", "loam", "sand")
HABITATS = ("street", "park", "woodland", "woodland-edge", "riverside", "wetland", "coastal",
            "dry", "hedge", "border")

# Native and invasive ranges use one set of broad regions (botanical-country groups, kept coarse
# so that a site can name its region without a gazetteer).
REGIONS = (
    "china-east", "china-central", "china-south", "china-southwest", "china-north",
    "china-northeast", "taiwan", "japan", "korea", "himalaya", "india", "southeast-asia",
    "western-asia", "caucasus", "europe-north", "europe-west", "europe-central", "europe-south",
    "europe-east", "north-africa", "africa-south", "north-america-east",
    "north-america-southeast", "north-america-central", "north-america-west",
    "north-america-southwest", "mexico", "central-america", "caribbean", "south-america",
    "australia", "new-zealand", "pacific-islands",
)
REGION_GROUPS = {
    "china": ("china-east", "china-central", "china-south", "china-southwest", "china-north",
              "china-northeast"),
    "east-asia": ("china-east", "china-central", "china-south", "china-southwest", "china-north",
                  "china-northeast", "taiwan", "japan", "korea"),
    "yangtze-delta": ("china-east",),
    "europe": ("europe-north", "europe-west", "europe-central", "europe-south", "europe-east"),
    "mediterranean": ("europe-south", "north-africa", "western-asia"),
    "north-america": ("north-america-east", "north-america-southeast", "north-america-central",
                      "north-america-west", "north-america-southwest"),
}
# A hybrid or cultigen has no wild range: it is native nowhere.
CULTIVATED = "cultivated"

REQUIRED = ("botanical_name", "common_en", "common_zh", "family", "genus", "form", "foliage",
            "height_m", "crown_m", "zone_min", "zone_max", "light", "wucols", "native_regions",
            "sources")

# Sizes outside these bounds are a unit mistake (inches read as feet, centimetres as metres),
# not a plant: the tallest landscape trees stay under 120 m, herbs under 6 m.
MAX_HEIGHT_M = {"tree": 120.0, "palm": 60.0, "shrub": 15.0, "climber": 40.0, "perennial": 6.0,
                "grass": 6.0, "groundcover": 2.0}
MAX_CROWN_M = {"tree": 60.0, "palm": 25.0, "shrub": 15.0, "climber": 30.0, "perennial": 6.0,
               "grass": 6.0, "groundcover": 10.0}


@dataclass
class Species:
    """One species, as the database stores it (lists are semicolon-joined in CSV)."""

    botanical_name: str
    common_en: str
    common_zh: str | None
    family: str
    genus: str
    form: str
    foliage: str
    height_m: float
    crown_m: float
    zone_min: int
    zone_max: int
    light: list[str]
    wucols: str
    native_regions: list[str]
    sources: list[str]
    synonyms: list[str] = field(default_factory=list)
    common_names: dict[str, list[str]] = field(default_factory=dict)
    habitats: list[str] = field(default_factory=list)
    growth_rate: str | None = None
    ph_min: float | None = None
    ph_max: float | None = None
    soil: list[str] = field(default_factory=list)
    drought: str | None = None
    flood: str | None = None
    salt: str | None = None
    flowering: list[int] = field(default_factory=list)
    flower_colour: str | None = None
    autumn_colour: str | None = None
    pollinator: str | None = None
    allergenicity: str | None = None
    invasive_regions: list[str] = field(default_factory=list)

    @property
    def native_anywhere(self) -> bool:
        return bool(self.native_regions) and self.native_regions != [CULTIVATED]

    def as_dict(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


SPECIES_FIELDS = tuple(f.name for f in fields(Species))


class RecordError(ValueError):
    """A value cannot become a field of a species record."""


def split_list(text: str | None) -> list[str]:
    if text is None:
        return []
    return [part.strip() for part in re.split(r"[;,]", str(text)) if part.strip()]


def expand_regions(names: list[str]) -> list[str]:
    """Region codes with groups ("china", "europe") expanded; unknown names raise RecordError."""
    out: list[str] = []
    for name in names:
        key = name.strip().lower()
        if key in REGION_GROUPS:
            out.extend(REGION_GROUPS[key])
        elif key in REGIONS or key == CULTIVATED:
            out.append(key)
        else:
            raise RecordError(f"unknown region '{name}' (known: {', '.join(REGIONS)}, or a group: "
                              f"{', '.join(REGION_GROUPS)}, or '{CULTIVATED}')")
    return list(dict.fromkeys(out))


_MONTHS = {m: i + 1 for i, m in enumerate(
    ("jan", "feb", "mar", "apr", "may", "jun", "jul", "aug", "sep", "oct", "nov", "dec"))}


def parse_zone_range(text: str) -> tuple[int, int]:
    """USDA hardiness zones "5-9", "5 - 9", "9", "5a-9b" (half zones widen to the whole zone).

    A spreadsheet that read "9-11" as a date shows it as "11-Sep" (day-month) or "Sep-11": the
    month is the lower zone and the day the upper one, and that is undone here.
    """
    value = str(text).strip()
    damaged = re.fullmatch(r"(\d{1,2})-([A-Za-z]{3})", value) or re.fullmatch(
        r"([A-Za-z]{3})-(\d{1,2})", value)
    if damaged:
        a, b = damaged.groups()
        day, month = (a, b) if a.isdigit() else (b, a)
        if month.lower() not in _MONTHS:
            raise RecordError(f"hardiness zone '{value}' is neither a zone range nor a date")
        lo, hi = _MONTHS[month.lower()], int(day)
    else:
        match = re.fullmatch(r"(\d{1,2})\s*[ab]?\s*(?:(?:-|–|to)\s*(\d{1,2})\s*[ab]?)?", value)
        if not match:
            raise RecordError(f"hardiness zone '{value}' is not a zone or a range like 5-9")
        lo = int(match.group(1))
        hi = int(match.group(2)) if match.group(2) else lo
    if not (1 <= lo <= 13 and 1 <= hi <= 13):
        raise RecordError(f"hardiness zone range '{value}' is outside USDA zones 1-13")
    if lo > hi:
        raise RecordError(f"hardiness zone range '{value}' runs backwards")
    return lo, hi


def parse_site_zone(value: Any) -> float:
    """A site's zone: 9, "9", "9a" (= 9.0) or "9b" (= 9.5)."""
    text = str(value).strip().lower()
    match = re.fullmatch(r"(\d{1,2})(?:\.(\d))?\s*([ab])?", text)
    if not match:
        raise RecordError(f"hardiness zone '{value}' is not a USDA zone like 8, 8a or 8b")
    zone = float(match.group(1) + ("." + match.group(2) if match.group(2) else ""))
    if match.group(3) == "b":
        zone += 0.5
    if not 1 <= zone < 14:
        raise RecordError(f"hardiness zone '{value}' is outside USDA zones 1-13")
    return zone


def parse_months(text: str | None) -> list[int]:
    """Flowering months: "4-5", "11-1" (wraps over the new year), "3;6" or month names."""
    months: list[int] = []
    for part in split_list(text):
        bounds = [b.strip().lower() for b in re.split(r"\s*-\s*", part)]
        nums = []
        for b in bounds:
            if b.isdigit():
                nums.append(int(b))
            elif b[:3] in _MONTHS:
                nums.append(_MONTHS[b[:3]])
            else:
                raise RecordError(f"flowering '{text}' is not a month or a month range like 4-5")
        if any(not 1 <= n <= 12 for n in nums) or len(nums) > 2:
            raise RecordError(f"flowering '{text}' is not a month or a month range like 4-5")
        lo, hi = nums[0], nums[-1]
        m = lo
        while True:
            months.append(m)
            if m == hi:
                break
            m = m % 12 + 1
    return sorted(set(months))


def _choice(name: str, value: Any, allowed: tuple[str, ...]) -> str:
    text = str(value).strip()
    for option in allowed:
        if text.lower() == option.lower():
            return option
    raise RecordError(f"{name} '{value}' is not one of {', '.join(allowed)}")


def _choices(name: str, value: Any, allowed: tuple[str, ...]) -> list[str]:
    items = value if isinstance(value, list) else split_list(value)
    return list(dict.fromkeys(_choice(name, item, allowed) for item in items))


def _number(name: str, value: Any, low: float, high: float) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise RecordError(f"{name} '{value}' is not a number") from None
    if not math.isfinite(number) or not low <= number <= high:
        raise RecordError(f"{name} {number:g} is outside {low:g}..{high:g}")
    return number


def _blank(value: Any) -> bool:
    return value is None or (isinstance(value, str) and not value.strip()) or value == []


def build_species(values: dict[str, Any], known_references: set[str] | None = None) -> Species:
    """A checked :class:`Species` from loosely typed values (strings from CSV, or numbers).

    Raises :class:`RecordError` naming the first field that is missing or wrong.
    """
    v = dict(values)
    name = " ".join(str(v.get("botanical_name") or "").split())
    if not name:
        raise RecordError("botanical_name is empty")
    if not re.fullmatch(r"[A-Z][a-z-]+( [x×] ?[a-z-]+| [a-z-]+)+.*", name):
        raise RecordError(f"botanical_name '{name}' is not a binomial like 'Ginkgo biloba'")
    v["botanical_name"] = name.replace("×", "x")
    if _blank(v.get("genus")):
        v["genus"] = name.split()[0]  # the genus is the first word of the name, by definition
    for key in REQUIRED:
        if _blank(v.get(key)):
            raise RecordError(f"{key} is missing")

    form = _choice("form", v["form"], FORMS)
    height = _number("height_m", v["height_m"], 0.01, MAX_HEIGHT_M[form])
    crown = _number("crown_m", v["crown_m"], 0.01, MAX_CROWN_M[form])
    if isinstance(v["zone_min"], str) and "-" in v["zone_min"] and _blank(v.get("zone_max")):
        zone_min, zone_max = parse_zone_range(v["zone_min"])
    else:
        zone_min, zone_max = parse_zone_range(f"{int(float(v['zone_min']))}-"
                                              f"{int(float(v['zone_max']))}")
    sources = split_list(v["sources"]) if isinstance(v["sources"], str) else list(v["sources"])
    if known_references is not None:
        unknown = [s for s in sources if s not in known_references]
        if unknown:
            raise RecordError(f"sources name unknown references {', '.join(unknown)}; add them "
                              "to the references table first")

    def optional(key: str, convert):
        return None if _blank(v.get(key)) else convert(v[key])

    ph_min = optional("ph_min", lambda x: _number("ph_min", x, 2.0, 11.0))
    ph_max = optional("ph_max", lambda x: _number("ph_max", x, 2.0, 11.0))
    if (ph_min is None) != (ph_max is None):
        raise RecordError("soil pH needs both ph_min and ph_max, or neither")
    if ph_min is not None and ph_min > ph_max:
        raise RecordError(f"soil pH range {ph_min:g}-{ph_max:g} runs backwards")

    common_zh = _names(v.get("common_zh"))
    common_en = _names(v["common_en"])
    return Species(
        botanical_name=v["botanical_name"],
        common_en=common_en[0],
        common_zh=common_zh[0] if common_zh else None,
        family=_family(v["family"]),
        genus=str(v["genus"]).strip(),
        form=form,
        foliage=_choice("foliage", v["foliage"], FOLIAGE),
        height_m=height,
        crown_m=crown,
        zone_min=zone_min,
        zone_max=zone_max,
        light=_choices("light", v["light"], LIGHTS),
        wucols=_choice("wucols", v["wucols"], WUCOLS),
        native_regions=expand_regions(split_list(v["native_regions"])
                                      if isinstance(v["native_regions"], str)
                                      else v["native_regions"]),
        sources=sources,
        synonyms=sorted({" ".join(s.split()).replace("×", "x")
                         for s in split_list(v.get("synonyms"))}),
        common_names={"en": common_en, "zh": common_zh},
        habitats=_choices("habitats", v.get("habitats") or [], HABITATS),
        growth_rate=optional("growth_rate", lambda x: _choice("growth_rate", x, GROWTH_RATES)),
        ph_min=ph_min,
        ph_max=ph_max,
        soil=_choices("soil", v.get("soil") or [], SOILS),
        drought=optional("drought", lambda x: _choice("drought", x, LEVELS)),
        flood=optional("flood", lambda x: _choice("flood", x, LEVELS)),
        salt=optional("salt", lambda x: _choice("salt", x, LEVELS)),
        flowering=parse_months(v.get("flowering")) if not _blank(v.get("flowering")) else [],
        flower_colour=optional("flower_colour", lambda x: str(x).strip()),
        autumn_colour=optional("autumn_colour", lambda x: str(x).strip()),
        pollinator=optional("pollinator", lambda x: _choice("pollinator", x, LEVELS)),
        allergenicity=optional("allergenicity", lambda x: _choice("allergenicity", x, LEVELS)),
        invasive_regions=expand_regions(split_list(v.get("invasive_regions"))),
    )


def _names(value: Any) -> list[str]:
    # Common names may hold commas ("lily, plantain"), so only semicolons separate them.
    if value is None:
        return []
    items = value if isinstance(value, list) else str(value).split(";")
    return [" ".join(str(item).split()) for item in items if str(item).strip()]


def _family(value: Any) -> str:
    text = str(value).strip()
    if not re.fullmatch(r"[A-Z][a-z]+aceae|Compositae|Gramineae|Leguminosae|Palmae|Labiatae"
                        r"|Cruciferae|Umbelliferae|Guttiferae", text):
        raise RecordError(f"family '{value}' is not a plant family name like 'Rosaceae'")
    return text
