# SPDX-License-Identifier: GPL-3.0-or-later
"""verdant.core.plants.graph: the typed knowledge graph, its walks and its GraphML."""

from __future__ import annotations

import xml.etree.ElementTree as ET

from verdant.core import plants
from verdant.core.plants import graph

NS = {"g": "http://graphml.graphdrawing.org/xmlns"}


def test_nodes_and_typed_edges(plant_db):
    g = graph.from_database(plant_db)
    kinds = {kind for kind, _ in g.nodes}
    assert kinds == set(graph.NODE_KINDS)
    assert {e.type for e in g.edges} == set(graph.EDGE_TYPES)
    ginkgo = ("species", "Ginkgo biloba")
    genus = [n for n, _ in g.neighbours(ginkgo, "member-of", "genus")]
    assert genus == [("genus", "Ginkgo")]
    assert g.neighbours(genus[0], "member-of", "family")[0][0] == ("family", "Ginkgoaceae")
    assert ("condition", "zone:3") in [n for n, _ in g.neighbours(ginkgo, "tolerates")]
    assert ("condition", "zone:9") not in [n for n, _ in g.neighbours(ginkgo, "tolerates")]


def test_walks(plant_db):
    g = graph.from_database(plant_db)
    assert {"yangtze-riverside", "southeastern-swamp-forest"} <= set(g.communities_in(["wetland"]))
    members = {name for name, _, _ in g.members("yangtze-evergreen-broadleaf")}
    assert "Cinnamomum camphora" in members and "Ophiopogon japonicus" in members
    assert "Osmanthus fragrans" in g.companions("Cinnamomum camphora")
    others = {name for name, _ in g.conflicts("Juglans nigra")}
    assert {"Malus halliana", "Rhododendron simsii", "Pinus strobus"} <= others
    # undirected: the relation is seen from both ends
    assert "Juglans nigra" in {name for name, _ in g.conflicts("Malus halliana")}


def test_graphml_is_valid_and_complete(plant_db, tmp_path):
    out = tmp_path / "plants.graphml"
    summary = plants.export_graph(plant_db, out)
    root = ET.parse(out).getroot()
    graph_el = root.find("g:graph", NS)
    assert graph_el.get("edgedefault") == "undirected"
    nodes = graph_el.findall("g:node", NS)
    edges = graph_el.findall("g:edge", NS)
    assert len(nodes) == summary["nodes"] and len(edges) == summary["edges"]
    ids = {n.get("id") for n in nodes}
    assert all(e.get("source") in ids and e.get("target") in ids for e in edges)
    keys = {k.get("id") for k in root.findall("g:key", NS)}
    for element in root.iter(f"{{{NS['g']}}}data"):
        assert element.get("key") in keys
    zh = [d.text for d in root.iter(f"{{{NS['g']}}}data") if d.get("key") == "n_common_zh"]
    assert "银杏" in zh


def test_empty_graph_writes_valid_graphml(tmp_path):
    g = graph.build([], [], [])
    g.write_graphml(str(tmp_path / "empty.graphml"))
    root = ET.parse(tmp_path / "empty.graphml").getroot()
    assert root.find("g:graph", NS).findall("g:node", NS) == []
