# SPDX-License-Identifier: GPL-3.0-or-later
"""Which plant asset stands for a species: by growth form, and for trees by crown shape.

Pure Python (no bpy), so the choice is the same in Blender, in tests and for the DXF symbols.
The assets themselves are built by ``verdant.planting`` inside Blender.
"""

from __future__ import annotations

# Asset kinds in the order the instancing picks them (its Instance Index).
KINDS = ("tree_round", "tree_conical", "tree_columnar", "palm", "shrub_mound", "grass_clump",
         "perennial")

# Genera of conifers whose crowns are cones; columnar ones are named by species.
CONICAL_GENERA = {"Pinus", "Picea", "Cedrus", "Abies", "Pseudotsuga", "Metasequoia",
                  "Taxodium", "Cryptomeria", "Sequoia", "Calocedrus", "Juniperus", "Thuja",
                  "Platycladus", "Taxus", "Podocarpus", "Cunninghamia"}
COLUMNAR_SPECIES = {"Cupressus sempervirens", "Populus nigra", "Carpinus betulus 'Fastigiata'"}


def asset_kind(species: str, form: str, genus: str) -> str:
    """The asset kind for a plant of layout.json."""
    if species in COLUMNAR_SPECIES:
        return "tree_columnar"
    if form == "palm":
        return "palm"
    if form == "tree":
        return "tree_conical" if genus in CONICAL_GENERA else "tree_round"
    if form in ("shrub", "climber"):
        return "shrub_mound"
    if form == "grass":
        return "grass_clump"
    return "perennial"
