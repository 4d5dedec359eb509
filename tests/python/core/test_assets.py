# SPDX-License-Identifier: GPL-3.0-or-later
"""Which asset shows a species, and how it looks by season and size (verdant.core.assets)."""

from __future__ import annotations

import numpy as np
import pytest

from verdant.core import assets
from verdant.core.plants import catalogue


def kind(name, form="tree", h=10.0, c=10.0, foliage="deciduous", habitats=()):
    return assets.asset_kind(name, form, name.split()[0], foliage, h, c, habitats)


# --- asset_kind: known answers ---------------------------------------------------------------

@pytest.mark.parametrize("name, h, c, expected", [
    ("Quercus robur", 25, 20, "tree_round"),           # 1.25: broad
    ("Liriodendron tulipifera", 27, 15, "tree_oval"),  # 1.8
    ("Populus simonii", 30, 10, "tree_columnar"),      # 3.0, a broadleaf
    ("Cupressus sempervirens", 15, 2, "tree_columnar"),
    ("Picea pungens", 18, 7, "tree_conical"),          # a conifer of 2.6 stays a cone
    ("Pinus pinea", 20, 15, "tree_round"),             # the umbrella pine
    ("Salix babylonica", 12, 12, "tree_weeping"),
    ("Fagus sylvatica 'Pendula'", 20, 15, "tree_weeping"),
    ("Carpinus betulus 'Fastigiata'", 15, 6, "tree_columnar"),
    ("Lagerstroemia indica", 7, 6, "tree_multistem"),
    ("Acer palmatum", 8, 8, "tree_multistem"),
])
def test_trees_by_crown_shape(name, h, c, expected):
    assert kind(name, h=h, c=c) == expected


def test_other_forms():
    assert kind("Trachycarpus fortunei", "palm") == "palm"
    assert kind("Buxus sempervirens", "shrub", foliage="evergreen",
                habitats=("hedge",)) == "hedge"
    # Deciduous, or not chiefly a hedge plant: a free-growing mound.
    assert kind("Berberis thunbergii", "shrub", habitats=("hedge",)) == "shrub_mound"
    assert kind("Camellia japonica", "shrub", foliage="evergreen",
                habitats=("woodland-edge", "hedge")) == "shrub_mound"
    assert kind("Wisteria sinensis", "climber") == "shrub_mound"
    assert kind("Miscanthus sinensis", "grass") == "grass_clump"
    assert kind("Hosta plantaginea", "perennial") == "perennial"
    assert kind("Ophiopogon japonicus", "groundcover") == "perennial"


def test_degenerate_sizes_fall_back_to_a_round_crown():
    assert assets.asset_kind("Quercus robur", "tree", "Quercus") == "tree_round"
    assert assets.asset_kind("Quercus robur", "tree", "Quercus", None, 0.0, 0.0) == "tree_round"


def test_the_catalogue_uses_every_asset():
    """Real data: each of the catalogue's 215 species maps to an asset, and every asset of the
    library stands for at least one of them."""
    used = {assets.asset_kind(s.botanical_name, s.form, s.genus, s.foliage, s.height_m, s.crown_m,
                              s.habitats) for s in catalogue.load().species}
    assert used == set(assets.KINDS)


# --- seasons and colours -----------------------------------------------------------------------

def test_season_months():
    assert assets.season_months("spring") == (3, 4, 5)
    assert assets.season_months("winter") == (12, 1, 2)
    with pytest.raises(ValueError, match="one of spring"):
        assets.season_months("monsoon")


def test_colour_names():
    assert assets.colour_rgb("red") == assets.COLOUR_WORDS["red"]
    pink, purple = assets.COLOUR_WORDS["pink"], assets.COLOUR_WORDS["purple"]
    assert assets.colour_rgb("purple-pink") == pytest.approx(
        [(a + b) / 2 for a, b in zip(purple, pink)])
    assert assets.colour_rgb("Green White") == assets.colour_rgb("green-white")
    assert assets.colour_rgb("chartreuse") is None
    assert assets.colour_rgb("") is None and assets.colour_rgb(None) is None


def test_every_catalogue_colour_is_known():
    """Real data: the catalogue's flower and autumn colours all have a colour to show."""
    names = {n for s in catalogue.load().species for n in (s.flower_colour, s.autumn_colour) if n}
    assert names and all(assets.colour_rgb(n) is not None for n in names), \
        sorted(n for n in names if assets.colour_rgb(n) is None)


MAPLE = {"species": "Acer rubrum", "form": "tree", "genus": "Acer", "asset": "tree_oval",
         "foliage": "deciduous", "flowering": [3, 4], "flower_colour": "red",
         "autumn_colour": "scarlet", "crown_diameter_m": 12.0, "height_m": 20.0,
         "planting_height_m": 3.0}


def test_a_deciduous_tree_through_the_year():
    spring, summer = assets.look(MAPLE, "spring"), assets.look(MAPLE, "summer")
    autumn, winter = assets.look(MAPLE, "autumn"), assets.look(MAPLE, "winter")
    assert spring["bloom"] == pytest.approx(2 / 3) and spring["flower"] == assets.COLOUR_WORDS["red"]
    assert summer["bloom"] == 0 and summer["leaf_off"] == 0
    assert spring["leaf"] != summer["leaf"]  # fresh leaves are lighter
    assert autumn["leaf"] == assets.COLOUR_WORDS["scarlet"]
    assert winter["leaf_off"] == 1.0


def test_evergreens_keep_their_leaves_and_grasses_turn_straw():
    holly = {**MAPLE, "foliage": "evergreen", "autumn_colour": None}
    assert assets.look(holly, "winter")["leaf_off"] == 0
    assert assets.look(holly, "winter")["leaf"] == assets.look(holly, "summer")["leaf"]
    grass = {**MAPLE, "asset": "grass_clump", "form": "grass"}
    assert assets.look(grass, "winter")["leaf_off"] == 0
    assert assets.look(grass, "winter")["leaf"] != assets.look(grass, "summer")["leaf"]


def test_unknown_colour_names_are_reported_not_guessed():
    odd = {**MAPLE, "flower_colour": "chartreuse", "autumn_colour": "vermeil"}
    spring, autumn = assets.look(odd, "spring"), assets.look(odd, "autumn")
    assert spring["bloom"] == 0 and spring["unknown"] == ["chartreuse"]
    assert autumn["unknown"] == ["vermeil"]


def test_year_one_size():
    assert assets.shown_size(MAPLE, "mature") == (12.0, 20.0)
    assert assets.shown_size(MAPLE, "planting") == pytest.approx((12.0 * 3 / 20, 3.0))
    # A nursery size taller than the mature plant (a dwarf form) shows the mature plant.
    assert assets.shown_size({**MAPLE, "planting_height_m": 25.0}, "planting") == (12.0, 20.0)
    assert assets.shown_size({**MAPLE, "planting_height_m": None}, "planting") == (12.0, 20.0)
    with pytest.raises(ValueError, match="plant size"):
        assets.shown_size(MAPLE, "huge")


# --- columns for the instancing ----------------------------------------------------------------

def layout_doc(n=200):
    rng = np.random.default_rng(4)
    box = {**MAPLE, "species": "Buxus sinica", "genus": "Buxus", "form": "shrub",
           "asset": "hedge", "foliage": "evergreen", "flowering": [], "crown_diameter_m": 1.5,
           "height_m": 1.5, "planting_height_m": 0.8}
    plants = [{**(MAPLE if k % 3 else box), "x": float(x), "y": float(y), "z": 0.0}
              for k, (x, y) in enumerate(rng.random((n, 2)) * 100)]
    return {"plants": plants, "existing_trees": [
        {"x": 1.0, "y": 2.0, "z": 0.0, "crown_diameter_m": 9.0, "height_m": 13.5},
        {"x": 3.0, "y": 2.0, "z": 0.0, "crown_diameter_m": 0.0, "height_m": 0.0}]}


def test_look_columns_match_the_per_plant_answer():
    doc = layout_doc()
    table = assets.layout_looks(doc)
    assert table["species_names"] == ["Acer rubrum", "Buxus sinica"]
    assert len(table["looks"]) == 3  # two species and the one existing tree with a size
    index = [table["species_names"].index(p["species"]) for p in doc["plants"]] + [2]
    xy = [(p["x"], p["y"]) for p in doc["plants"]] + [(1.0, 2.0)]
    cols = assets.look_columns(table["looks"], index, xy, "autumn", "planting")
    for k, p in enumerate(doc["plants"]):
        expected = assets.look(p, "autumn")
        assert cols["kind"][k] == assets.KINDS.index(p["asset"])
        assert tuple(cols["leaf"][k][:3]) == pytest.approx(expected["leaf"])
        crown, height = assets.shown_size(p, "planting")
        assert 0.92 * crown - 1e-5 <= cols["size"][k, 0] <= 1.08 * crown + 1e-5
        assert cols["size"][k, 0] == cols["size"][k, 1]
        assert 0.88 * height - 1e-5 <= cols["size"][k, 2] <= 1.125 * height
    # The existing tree: as surveyed, whatever the plant size asked, and round for its ratio.
    assert tuple(cols["size"][-1]) == pytest.approx((9.0, 9.0, 13.5))
    assert cols["kind"][-1] == assets.KINDS.index("tree_oval")  # 13.5 / 9 = 1.5
    again = assets.look_columns(table["looks"], index, xy, "autumn", "planting")
    assert np.array_equal(again["size"], cols["size"])


def test_look_columns_degenerate_and_bad_input():
    empty = assets.look_columns([], [], np.empty((0, 2)))
    assert len(empty["kind"]) == 0 and empty["size"].shape == (0, 3)
    table = assets.layout_looks(layout_doc(5))
    with pytest.raises(ValueError, match="look index out of range"):
        assets.look_columns(table["looks"], [0, 7], [(0, 0), (1, 1)])


def test_older_layouts_get_their_asset_from_the_species():
    doc = layout_doc(3)
    for p in doc["plants"]:
        del p["asset"]
    looks = assets.layout_looks(doc)["looks"]
    assert looks[0]["asset"] == "tree_oval"      # Acer rubrum 20 x 12
    assert looks[1]["asset"] == "shrub_mound"    # no habitats known: not shown as a hedge


def test_jitter_is_repeatable_and_in_range():
    x = np.linspace(-1e5, 1e5, 10001)
    j = assets.jitter(x, x * 0.5)
    assert np.all((j >= 0) & (j < 1))
    assert np.array_equal(j, assets.jitter(x, x * 0.5))
    assert 0.4 < j.mean() < 0.6
