# SPDX-License-Identifier: GPL-3.0-or-later
"""Which plant asset stands for a species, and how it looks in a season.

Pure Python (no bpy), so the choice is the same in Blender, in tests and for the DXF symbols.
The assets themselves are in assets/plants/plants.blend, made by assets/plants/generate.py.
"""

from __future__ import annotations

from typing import Any, Iterable

import numpy as np

# Asset kinds in the order the instancing picks them (its Instance Index): growth form, and for
# trees the crown shape.
KINDS = ("tree_round", "tree_oval", "tree_columnar", "tree_conical", "tree_weeping",
         "tree_multistem", "palm", "shrub_mound", "hedge", "grass_clump", "perennial")

# Conifers, whose crowns are cones (or columns when narrow enough).
CONIFER_GENERA = {"Pinus", "Picea", "Cedrus", "Abies", "Pseudotsuga", "Metasequoia", "Larix",
                  "Taxodium", "Cryptomeria", "Sequoia", "Sequoiadendron", "Calocedrus",
                  "Juniperus", "Thuja", "Platycladus", "Taxus", "Podocarpus", "Cunninghamia",
                  "Cupressus", "Chamaecyparis", "Tsuga", "Cephalotaxus"}
# Crown shapes the dimensions alone do not tell: the umbrella pine is broad, the weeping willow
# hangs, and these small trees are grown (and sold) with several stems from the ground.
ROUND_SPECIES = {"Pinus pinea"}
WEEPING_SPECIES = {"Salix babylonica", "Salix alba 'Tristis'"}
MULTISTEM_GENERA = {"Lagerstroemia", "Amelanchier", "Cercis", "Parrotia", "Hamamelis"}
MULTISTEM_SPECIES = {"Acer palmatum", "Cornus kousa"}
# Height over crown diameter at which a crown reads as columnar, or oval rather than round.
COLUMNAR_RATIO, CONIFER_COLUMNAR_RATIO, OVAL_RATIO = 2.5, 3.9, 1.45
TREE_FORMS = ("tree",)


def asset_kind(species: str, form: str, genus: str, foliage: str | None = None,
               height_m: float | None = None, crown_m: float | None = None,
               habitats: Iterable[str] = ()) -> str:
    """The asset kind for a species: its growth form, and its crown shape from its genus, its
    name (cultivars 'Fastigiata', 'Pendula') and its mature height over crown diameter."""
    name = species.lower()
    if form == "palm":
        return "palm"
    if form in TREE_FORMS:
        ratio = height_m / crown_m if height_m and crown_m else 1.0
        if species in WEEPING_SPECIES or "'pendula'" in name:
            return "tree_weeping"
        if "'fastigiata'" in name or "'italica'" in name:
            return "tree_columnar"
        if species in ROUND_SPECIES:
            return "tree_round"
        if genus in CONIFER_GENERA:
            return "tree_columnar" if ratio >= CONIFER_COLUMNAR_RATIO else "tree_conical"
        if genus in MULTISTEM_GENERA or species in MULTISTEM_SPECIES:
            return "tree_multistem"
        if ratio >= COLUMNAR_RATIO:
            return "tree_columnar"
        return "tree_oval" if ratio >= OVAL_RATIO else "tree_round"
    if form == "shrub":
        habitats = list(habitats)
        # Evergreens whose first use is the hedge are shown clipped, as they are mostly grown.
        if foliage == "evergreen" and habitats[:1] == ["hedge"]:
            return "hedge"
        return "shrub_mound"
    if form == "climber":
        return "shrub_mound"
    if form == "grass":
        return "grass_clump"
    return "perennial"


def species_look(s: Any, planting_height_m: float | None) -> dict[str, Any]:
    """The fields of a layout plant that say how its species looks (a plants.Species record in,
    plain values out): its asset, foliage, flowering months and colours, and its height when
    planted."""
    return {"asset": asset_kind(s.botanical_name, s.form, s.genus, s.foliage, s.height_m,
                                s.crown_m, s.habitats),
            "foliage": s.foliage, "flowering": list(s.flowering),
            "flower_colour": s.flower_colour, "autumn_colour": s.autumn_colour,
            "planting_height_m": planting_height_m}


LOOK_KEYS = ("asset", "foliage", "flowering", "flower_colour", "autumn_colour",
             "planting_height_m")

# --- Seasons -------------------------------------------------------------------------------

SEASONS = ("spring", "summer", "autumn", "winter")
PLANT_SIZES = ("mature", "planting")
# The plant database's flowering months are those of the northern hemisphere, where its
# references observed them; a season is a season, so a southern site in its spring shows what
# flowers in (northern) March to May.
_SEASON_MONTHS = {"spring": (3, 4, 5), "summer": (6, 7, 8), "autumn": (9, 10, 11),
                  "winter": (12, 1, 2)}


def season_months(season: str) -> tuple[int, ...]:
    """The months of a season as the plant database counts them (northern hemisphere)."""
    if season not in SEASONS:
        raise ValueError(f"unknown season '{season}' (one of {', '.join(SEASONS)})")
    return _SEASON_MONTHS[season]


# Linear RGB (as Blender's shaders take colours) of the colour words plant references use.
COLOUR_WORDS = {
    "white": (0.85, 0.85, 0.82), "cream": (0.8, 0.72, 0.5), "yellow": (0.8, 0.6, 0.04),
    "gold": (0.75, 0.45, 0.03), "orange": (0.8, 0.25, 0.02), "red": (0.6, 0.03, 0.02),
    "scarlet": (0.7, 0.04, 0.02), "crimson": (0.5, 0.01, 0.04), "pink": (0.85, 0.35, 0.45),
    "magenta": (0.65, 0.04, 0.35), "purple": (0.25, 0.04, 0.3), "violet": (0.3, 0.1, 0.55),
    "lilac": (0.55, 0.35, 0.65), "lavender": (0.45, 0.35, 0.7), "blue": (0.1, 0.18, 0.65),
    "green": (0.1, 0.3, 0.05), "brown": (0.2, 0.08, 0.02), "bronze": (0.35, 0.15, 0.04),
    "silver": (0.55, 0.58, 0.55), "maroon": (0.25, 0.01, 0.02), "rust": (0.45, 0.1, 0.02),
}


def colour_rgb(name: str | None) -> tuple[float, float, float] | None:
    """The colour a reference names ("yellow", "purple-pink", "green white") as linear RGB, the
    mean of its words; None when no word of it is known (the caller says so)."""
    if not name:
        return None
    words = [w for w in name.lower().replace("/", "-").replace(" ", "-").split("-") if w]
    known = [COLOUR_WORDS[w] for w in words if w in COLOUR_WORDS]
    if not known:
        return None
    return tuple(sum(c[i] for c in known) / len(known) for i in range(3))


# Foliage in summer, by asset and foliage type (linear RGB).
_LEAF = {"conifer": (0.035, 0.11, 0.05), "evergreen": (0.05, 0.15, 0.04),
         "deciduous": (0.09, 0.24, 0.05), "grass": (0.22, 0.3, 0.08),
         "palm": (0.08, 0.2, 0.06)}
_SPRING_LEAF = (0.16, 0.36, 0.05)       # fresh leaves of deciduous plants
_AUTUMN_UNKNOWN = (0.22, 0.2, 0.06)     # fading leaves where the reference gives no colour
_STRAW = (0.42, 0.32, 0.14)             # dormant grasses in winter


def look(plant: dict[str, Any], season: str) -> dict[str, Any]:
    """How a plant of a layout looks in a season: foliage colour, whether its leaves have
    fallen, and its flower colour with the share of the season it flowers in (0: none).
    ``unknown`` lists colour names the table above does not know (the plant shows without
    them; report them)."""
    months = season_months(season)
    asset = plant.get("asset") or ""  # the looks table fills it in (_look_record)
    foliage = plant.get("foliage") or "evergreen"
    conifer = asset in ("tree_conical", "tree_columnar") and plant.get("genus") in CONIFER_GENERA
    kind = ("grass" if asset == "grass_clump" else "palm" if asset == "palm"
            else "conifer" if conifer else "deciduous" if foliage == "deciduous" else "evergreen")
    leaf = _LEAF[kind]
    leaf_off = 0.0
    unknown: list[str] = []
    if foliage == "deciduous":
        if season == "spring":
            leaf = _SPRING_LEAF
        elif season == "autumn":
            autumn = colour_rgb(plant.get("autumn_colour"))
            if plant.get("autumn_colour") and autumn is None:
                unknown.append(plant["autumn_colour"])
            leaf = autumn or _AUTUMN_UNKNOWN
        elif season == "winter":
            if kind == "grass":
                leaf = _STRAW
            else:
                leaf_off = 1.0
    elif foliage == "semi-evergreen" and season == "winter":
        leaf = tuple(0.8 * c + 0.2 * b for c, b in zip(leaf, _LEAF["conifer"]))
    flowering = set(plant.get("flowering") or ())
    bloom = len(flowering.intersection(months)) / len(months)
    flower = colour_rgb(plant.get("flower_colour"))
    if bloom and plant.get("flower_colour") and flower is None:
        unknown.append(plant["flower_colour"])
    if flower is None:
        bloom = 0.0
    return {"leaf": leaf, "leaf_off": leaf_off, "flower": flower or (0.0, 0.0, 0.0),
            "bloom": bloom, "unknown": unknown}


def shown_size(plant: dict[str, Any], size: str) -> tuple[float, float]:
    """Crown diameter and height a plant is shown at: mature, or as planted (its nursery
    height, the crown narrowed in proportion, never wider than mature)."""
    if size not in PLANT_SIZES:
        raise ValueError(f"unknown plant size '{size}' (one of {', '.join(PLANT_SIZES)})")
    crown, height = float(plant["crown_diameter_m"]), float(plant["height_m"])
    planted = plant.get("planting_height_m")
    if size == "mature" or not planted or planted >= height:
        return crown, height
    return crown * planted / height, float(planted)


def jitter(x: Any, y: Any) -> Any:
    """A repeatable number in [0, 1) from a position (numpy arrays or floats): the same plant
    gets the same variation each time it is instanced, whatever else in the layout changed."""
    h = np.sin(np.asarray(x, dtype=np.float64) * 12.9898 + np.asarray(y, dtype=np.float64) * 78.233)
    h = h * 43758.5453
    return h - np.floor(h)


# --- Columns for the instancing ------------------------------------------------------------

_LOOK_FIELDS = ("species", "form", "genus", "crown_diameter_m", "height_m", *LOOK_KEYS)


def _look_record(plant: dict[str, Any], existing: bool = False) -> dict[str, Any]:
    record = {key: plant.get(key) for key in _LOOK_FIELDS}
    if not record["asset"]:  # a layout written before plants carried their asset
        record["asset"] = asset_kind(plant.get("species") or "", plant.get("form") or "tree",
                                     plant.get("genus") or "", plant.get("foliage"),
                                     plant.get("height_m"), plant.get("crown_diameter_m"))
    if existing:
        record["existing"] = True
    return record


def layout_looks(doc: dict[str, Any]) -> dict[str, Any]:
    """A layout's plants and existing trees (those with a measured crown and height), its
    species names, and the looks table: one record per species, then one per existing tree."""
    plants = doc.get("plants") or []
    existing = [{"species": t.get("species") or "", "form": "tree", "rotation_deg": 0.0, **t}
                for t in doc.get("existing_trees") or []
                if t.get("crown_diameter_m", 0) > 0 and t.get("height_m", 0) > 0]
    first: dict[str, dict[str, Any]] = {}
    for plant in plants:
        first.setdefault(plant["species"], plant)
    names = sorted(first)
    looks = [_look_record(first[name]) for name in names]
    looks += [_look_record(tree, existing=True) for tree in existing]
    return {"plants": plants, "existing": existing, "species_names": names, "looks": looks}


def look_columns(looks: list[dict[str, Any]], look_index: Any, xy: Any, season: str = "summer",
                 plant_size: str = "mature") -> dict[str, Any]:
    """Per plant (``look_index`` into ``looks``, positions ``xy``): asset kind, shown size with
    a repeatable +-8 % variation (none for existing trees: they are as surveyed), foliage
    colour (RGBA, alpha 1: given), leaf-off, and flower colour (alpha 1 while in flower).
    Vectorised over plants; the per-species work is done once per look."""
    index = np.asarray(look_index, dtype=np.int64)
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    seen = [look(rec, season) for rec in looks]
    kinds = np.array([KINDS.index(rec["asset"]) for rec in looks], dtype=np.int32)
    sizes = np.array([shown_size(rec, "mature" if rec.get("existing") else plant_size)
                      for rec in looks], dtype=np.float64).reshape(-1, 2)
    leaf = np.array([(*s["leaf"], 1.0) for s in seen], dtype=np.float32).reshape(-1, 4)
    leaf_off = np.array([s["leaf_off"] for s in seen], dtype=np.float32)
    flower = np.array([(*s["flower"], 1.0 if s["bloom"] > 0 else 0.0) for s in seen],
                      dtype=np.float32).reshape(-1, 4)
    existing = np.array([bool(rec.get("existing")) for rec in looks], dtype=bool)
    if len(index) and (index.min() < 0 or index.max() >= len(looks)):
        raise ValueError(f"look index out of range 0..{len(looks) - 1}: the plants object does "
                         "not match its looks table; generate the planting again")
    spread = np.where(existing[index], 1.0, 0.92 + 0.16 * jitter(xy[:, 0], xy[:, 1]))
    tall = np.where(existing[index], 1.0, spread * (0.96 + 0.08 * jitter(xy[:, 1], xy[:, 0])))
    crown = sizes[index, 0] * spread
    return {"kind": kinds[index], "size": np.column_stack([crown, crown, sizes[index, 1] * tall])
            .astype(np.float32), "leaf": leaf[index], "leaf_off": leaf_off[index],
            "flower": flower[index],
            "unknown_colours": sorted({u for s in seen for u in s["unknown"]})}
