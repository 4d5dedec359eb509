# SPDX-License-Identifier: GPL-3.0-or-later
"""The plant knowledge graph (paper Section II.B): an undirected graph built from the database.

Nodes are species, genera, families, growth forms, habitats, communities, regions and site
conditions (light, hardiness zone, water-use class, soil texture, stresses). Edges are typed:

- ``member-of``: species - genus - family, species - growth form, species - community (with the
  layer and weight);
- ``grows-in``: species - habitat, species - native region, community - habitat, community -
  region;
- ``tolerates``: species - site condition (with the level for drought, flood and salt);
- ``companion``: species that share a community layer set (the template is the evidence);
- ``conflicts-with``: species that must not be planted together (with the reason and source).

Selection walks it (communities that grow in the site's habitat, their members, a species'
conflicts); ``bin/verdant plants graph`` writes it as GraphML for yEd, Gephi or networkx.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections import defaultdict
from dataclasses import dataclass, field
from typing import Any, Iterable

from ..files import atomic_path
from .db import Community, PlantDatabase, Relation
from .records import Species

EDGE_TYPES = ("member-of", "grows-in", "tolerates", "companion", "conflicts-with")
NODE_KINDS = ("species", "genus", "family", "form", "habitat", "community", "region",
              "condition")

Node = tuple[str, str]  # (kind, name)


@dataclass
class Edge:
    a: Node
    b: Node
    type: str
    attrs: dict[str, Any] = field(default_factory=dict)


class KnowledgeGraph:
    def __init__(self) -> None:
        self.nodes: dict[Node, dict[str, Any]] = {}
        self.edges: list[Edge] = []
        self._adjacent: dict[Node, list[tuple[Node, Edge]]] = defaultdict(list)

    def add_node(self, kind: str, name: str, **attrs: Any) -> Node:
        node = (kind, name)
        self.nodes.setdefault(node, {}).update(attrs)
        return node

    def add_edge(self, a: Node, b: Node, type: str, **attrs: Any) -> None:
        if type not in EDGE_TYPES:
            raise ValueError(f"edge type '{type}' is not one of {EDGE_TYPES}")
        edge = Edge(a, b, type, attrs)
        self.edges.append(edge)
        self._adjacent[a].append((b, edge))
        self._adjacent[b].append((a, edge))

    def neighbours(self, node: Node, type: str | None = None,
                   kind: str | None = None) -> list[tuple[Node, Edge]]:
        """Nodes joined to ``node`` by an edge of ``type``, optionally of one ``kind``."""
        return [(other, edge) for other, edge in self._adjacent.get(node, [])
                if (type is None or edge.type == type) and (kind is None or other[0] == kind)]

    # -- queries used by selection ------------------------------------------------------------
    def communities_in(self, habitats: Iterable[str] | None) -> list[str]:
        """Community keys that grow in any of the habitats (all communities when None)."""
        if habitats is None:
            return sorted(name for kind, name in self.nodes if kind == "community")
        found = {other[1] for h in habitats
                 for other, _ in self.neighbours(("habitat", h), "grows-in", "community")}
        return sorted(found)

    def members(self, community: str) -> list[tuple[str, str, float]]:
        """(species, layer, weight) of a community."""
        return [(other[1], edge.attrs["layer"], edge.attrs["weight"]) for other, edge in
                self.neighbours(("community", community), "member-of", "species")]

    def conflicts(self, species: str) -> list[tuple[str, str]]:
        """(other species, reason) for every conflicts-with edge of a species."""
        return [(other[1], edge.attrs.get("reason", "")) for other, edge in
                self.neighbours(("species", species), "conflicts-with", "species")]

    def companions(self, species: str) -> list[str]:
        return sorted({other[1] for other, _ in
                       self.neighbours(("species", species), "companion", "species")})

    def summary(self) -> dict[str, Any]:
        kinds: dict[str, int] = defaultdict(int)
        for kind, _ in self.nodes:
            kinds[kind] += 1
        types: dict[str, int] = defaultdict(int)
        for edge in self.edges:
            types[edge.type] += 1
        return {"nodes": len(self.nodes), "edges": len(self.edges),
                "node_kinds": dict(sorted(kinds.items())), "edge_types": dict(sorted(types.items()))}

    # -- GraphML ------------------------------------------------------------------------------
    def write_graphml(self, path: str) -> None:
        """GraphML 1.0, undirected; node ids are "kind:name", attributes declared as keys."""
        ns = "http://graphml.graphdrawing.org/xmlns"
        root = ET.Element("graphml", {"xmlns": ns})
        node_keys = {"kind": "string", "label": "string", "common_en": "string",
                     "common_zh": "string", "form": "string", "height_m": "double",
                     "crown_m": "double", "zone_min": "int", "zone_max": "int"}
        edge_keys = {"type": "string", "layer": "string", "weight": "double", "level": "string",
                     "reason": "string", "source": "string", "community": "string"}
        ids = {}
        for name, kind in node_keys.items():
            ids[("node", name)] = f"n_{name}"
            ET.SubElement(root, "key", {"id": f"n_{name}", "for": "node", "attr.name": name,
                                        "attr.type": kind})
        for name, kind in edge_keys.items():
            ids[("edge", name)] = f"e_{name}"
            ET.SubElement(root, "key", {"id": f"e_{name}", "for": "edge", "attr.name": name,
                                        "attr.type": kind})
        graph = ET.SubElement(root, "graph", {"id": "verdant-plants",
                                              "edgedefault": "undirected"})
        for (kind, name), attrs in sorted(self.nodes.items()):
            element = ET.SubElement(graph, "node", {"id": f"{kind}:{name}"})
            values = {"kind": kind, "label": name, **attrs}
            for key, value in values.items():
                if ("node", key) in ids and value is not None:
                    ET.SubElement(element, "data", {"key": ids[("node", key)]}).text = str(value)
        for number, edge in enumerate(self.edges):
            element = ET.SubElement(graph, "edge", {
                "id": f"e{number}", "source": f"{edge.a[0]}:{edge.a[1]}",
                "target": f"{edge.b[0]}:{edge.b[1]}"})
            for key, value in {"type": edge.type, **edge.attrs}.items():
                if ("edge", key) in ids and value is not None:
                    ET.SubElement(element, "data", {"key": ids[("edge", key)]}).text = str(value)
        ET.indent(root)
        with atomic_path(path) as temp:
            ET.ElementTree(root).write(temp, encoding="utf-8", xml_declaration=True)


def build(species: list[Species], communities: list[Community],
          relations: list[Relation]) -> KnowledgeGraph:
    g = KnowledgeGraph()
    for s in species:
        node = g.add_node("species", s.botanical_name, common_en=s.common_en,
                          common_zh=s.common_zh, form=s.form, height_m=s.height_m,
                          crown_m=s.crown_m, zone_min=s.zone_min, zone_max=s.zone_max)
        genus = g.add_node("genus", s.genus)
        family = g.add_node("family", s.family)
        if not g.neighbours(genus, "member-of", "family"):
            g.add_edge(genus, family, "member-of")
        g.add_edge(node, genus, "member-of")
        g.add_edge(node, g.add_node("form", s.form), "member-of")
        for habitat in s.habitats:
            g.add_edge(node, g.add_node("habitat", habitat), "grows-in")
        for region in s.native_regions:
            g.add_edge(node, g.add_node("region", region), "grows-in", level="native")
        for light in s.light:
            g.add_edge(node, g.add_node("condition", f"light:{light}"), "tolerates")
        for zone in range(s.zone_min, s.zone_max + 1):
            g.add_edge(node, g.add_node("condition", f"zone:{zone}"), "tolerates")
        g.add_edge(node, g.add_node("condition", f"water:{s.wucols}"), "tolerates")
        for texture in s.soil:
            g.add_edge(node, g.add_node("condition", f"soil:{texture}"), "tolerates")
        for stress in ("drought", "flood", "salt"):
            level = getattr(s, stress)
            if level in ("medium", "high"):
                g.add_edge(node, g.add_node("condition", stress), "tolerates", level=level)
    for c in communities:
        node = g.add_node("community", c.key, label=c.name, zone_min=c.zone_min,
                          zone_max=c.zone_max)
        for habitat in c.habitats:
            g.add_edge(node, g.add_node("habitat", habitat), "grows-in")
        for region in c.regions:
            g.add_edge(node, g.add_node("region", region), "grows-in")
        names = []
        for layer in c.layers:
            for name, weight in layer.members.items():
                g.add_edge(("species", name), node, "member-of", layer=layer.layer,
                           weight=weight)
                names.append(name)
        unique = sorted(set(names))
        for i, a in enumerate(unique):
            for b in unique[i + 1:]:
                g.add_edge(("species", a), ("species", b), "companion", community=c.key)
    for r in relations:
        g.add_edge(("species", r.a), ("species", r.b), r.type, reason=r.reason, source=r.source)
    return g


def from_database(db: PlantDatabase) -> KnowledgeGraph:
    return build(db.all_species(), db.communities(), db.relations())
