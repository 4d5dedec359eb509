# SPDX-License-Identifier: GPL-3.0-or-later
"""Make the plant asset library, assets/plants/plants.blend, from a seed.

    blender -b --factory-startup --python-exit-code 1 --python assets/plants/generate.py \
        -- [--seed N] [--out FILE] [--check FILE]

One asset per growth form and crown shape (verdant.core.assets.KINDS), each twice: a light proxy
the viewport shows (the crown's envelope, a few hundred faces) and a render version (trunk,
branches, leaf clusters, flowers); and each of those again without its leaves, for deciduous
plants in winter. Every asset is 1 m across its crown and 1 m tall, standing on its origin; the
instancing scales it to a species' crown diameter and height.

Three materials serve all of them, driven by attributes of each plant's instance (the instancing
sets them from the species and the season, see verdant.core.assets.look): ``verdant_leaf``
(foliage colour) and ``verdant_flower`` (flower colour; alpha 1 while in flower, else the flowers
are not there), with a per-instance variation of hue and brightness. With no attributes (the
asset on its own) the foliage is a mid green and no flower shows.

The content (objects, meshes, materials) depends only on the seed: ``--check FILE`` rebuilds the
library in memory and compares it with FILE's, digest by digest.
"""

from __future__ import annotations

import argparse
import hashlib
import math
import os
import sys
from pathlib import Path

import bpy
import numpy as np

ROOT = Path(__file__).resolve().parents[2]


def _kinds() -> tuple[str, ...]:
    """The asset kinds, from verdant.core.assets itself (one list), read without importing the
    add-on package: the library can be made before the native module is built."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "verdant_assets", ROOT / "addon" / "verdant" / "core" / "assets.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.KINDS


KINDS = _kinds()

DEFAULT_SEED = 1
PROXY, RENDER = "Verdant Assets Proxy", "Verdant Assets Render"
SEED_KEY, KINDS_KEY, DIGEST_KEY = "verdant_asset_seed", "verdant_asset_kinds", "verdant_asset_digest"
LEAF, FLOWER = "verdant_leaf", "verdant_flower"
BARK_RGB, LEAF_RGB, FLOWER_RGB = (0.07, 0.045, 0.03), (0.09, 0.24, 0.05), (0.85, 0.35, 0.45)


# --- Geometry ------------------------------------------------------------------------------

def _icosphere(subdivisions: int) -> tuple[np.ndarray, list[tuple[int, ...]]]:
    """Unit icosphere (Blender's own), as vertex and face arrays to copy and displace."""
    import bmesh

    bm = bmesh.new()
    bmesh.ops.create_icosphere(bm, subdivisions=subdivisions, radius=1.0)
    verts = np.array([tuple(v.co) for v in bm.verts], dtype=np.float64)
    faces = [tuple(v.index for v in f.verts) for f in bm.faces]
    bm.free()
    return verts, faces


class Mesh:
    """Vertices, faces and a material slot per face, gathered part by part."""

    SLOTS = ("bark", "leaf", "flower")

    def __init__(self) -> None:
        self.verts: list[np.ndarray] = []
        self.faces: list[tuple[int, ...]] = []
        self.slots: list[int] = []
        self.count = 0
        self._spheres: dict[int, tuple[np.ndarray, list]] = {}

    def add(self, verts: np.ndarray, faces: list[tuple[int, ...]], slot: str) -> None:
        self.verts.append(np.asarray(verts, dtype=np.float64))
        self.faces += [tuple(i + self.count for i in f) for f in faces]
        self.slots += [self.SLOTS.index(slot)] * len(faces)
        self.count += len(verts)

    def blob(self, centre, radii, slot: str, rng: np.random.Generator, subdivisions: int = 2,
             roughness: float = 0.18) -> None:
        """A leaf or flower cluster: an icosphere, its surface roughened."""
        if subdivisions not in self._spheres:
            self._spheres[subdivisions] = _icosphere(subdivisions)
        unit, faces = self._spheres[subdivisions]
        bumps = 1.0 + roughness * (rng.random(len(unit)) - 0.5) * 2
        self.add(unit * bumps[:, None] * np.asarray(radii) + np.asarray(centre), faces, slot)

    def tube(self, path: np.ndarray, radii: np.ndarray, slot: str = "bark", sides: int = 7) -> None:
        """A tapered tube along a polyline (trunks, branches, stems), capped at its tip."""
        path = np.asarray(path, dtype=np.float64)
        k = len(path)
        tangents = np.gradient(path, axis=0)
        tangents /= np.linalg.norm(tangents, axis=1, keepdims=True)
        ring = []
        for point, tangent, radius in zip(path, tangents, radii):
            helper = np.array([1.0, 0.0, 0.0]) if abs(tangent[0]) < 0.9 else np.array([0, 1.0, 0])
            u = np.cross(tangent, helper)
            u /= np.linalg.norm(u)
            v = np.cross(tangent, u)
            angles = np.arange(sides) * 2 * math.pi / sides
            ring.append(point + radius * (np.cos(angles)[:, None] * u + np.sin(angles)[:, None] * v))
        verts = np.vstack(ring + [path[-1:]])
        faces = [(i * sides + j, i * sides + (j + 1) % sides, (i + 1) * sides + (j + 1) % sides,
                  (i + 1) * sides + j) for i in range(k - 1) for j in range(sides)]
        tip = k * sides
        faces += [((k - 1) * sides + j, (k - 1) * sides + (j + 1) % sides, tip)
                  for j in range(sides)]
        self.add(verts, faces, slot)

    def ribbon(self, path: np.ndarray, widths: np.ndarray, across: np.ndarray,
               slot: str = "leaf") -> None:
        """A flat strip along a polyline (grass blades, palm fronds), ``across`` its width."""
        path = np.asarray(path, dtype=np.float64)
        offset = np.asarray(across, dtype=np.float64)[None, :] * np.asarray(widths)[:, None] / 2
        verts = np.vstack([path - offset, path + offset])
        k = len(path)
        faces = [(i, i + 1, k + i + 1, k + i) for i in range(k - 1)]
        self.add(verts, faces, slot)

    def without(self, slot: str) -> "Mesh":
        """A copy with the faces of one material slot left out (the leaves, for a plant in
        leaf-off), and the vertices only they used."""
        out = Mesh()
        drop = self.SLOTS.index(slot)
        keep = [(f, m) for f, m in zip(self.faces, self.slots) if m != drop]
        verts = np.vstack(self.verts) if self.verts else np.empty((0, 3))
        used = sorted({i for f, _ in keep for i in f})
        renumber = {old: new for new, old in enumerate(used)}
        out.verts = [verts[used]] if used else []
        out.faces = [tuple(renumber[i] for i in f) for f, _ in keep]
        out.slots = [m for _, m in keep]
        out.count = len(used)
        return out

    def to_object(self, name: str, materials: dict[str, bpy.types.Material]) -> bpy.types.Object:
        verts = np.vstack(self.verts) if self.verts else np.empty((0, 3))
        verts[:, 2] = np.maximum(verts[:, 2], 0.0)  # low clusters rest on the ground, not in it
        mesh = bpy.data.meshes.new(name)
        mesh.from_pydata(verts.tolist(), [], self.faces)
        used = sorted(set(self.slots))
        for slot in used:
            mesh.materials.append(materials[self.SLOTS[slot]])
        mesh.polygons.foreach_set("material_index", [used.index(s) for s in self.slots])
        mesh.polygons.foreach_set("use_smooth", [True] * len(self.faces))
        mesh.validate()
        mesh.update()
        return bpy.data.objects.new(name, mesh)


def _arc(start, end, lift: float, n: int = 5) -> np.ndarray:
    """Points on a branch from start to end, bowed upward by ``lift`` in its middle."""
    t = np.linspace(0.0, 1.0, n)[:, None]
    points = (1 - t) * np.asarray(start, dtype=np.float64) + t * np.asarray(end, dtype=np.float64)
    points[:, 2] += lift * np.sin(np.pi * t[:, 0])
    return points


# --- Crown envelopes -----------------------------------------------------------------------

class Crown:
    """A crown as a solid of revolution: between heights z0 and z1, radius profile(t) with t
    from -1 (bottom) to 1 (top); the proxy is this envelope, the render version's leaf
    clusters fill its outer shell."""

    def __init__(self, z0: float, z1: float, profile) -> None:
        self.z0, self.z1, self.profile = z0, z1, profile

    def radius(self, z: np.ndarray) -> np.ndarray:
        t = np.clip((np.asarray(z) - self.z0) / (self.z1 - self.z0) * 2 - 1, -1, 1)
        return self.profile(t)

    def shell(self, rng: np.random.Generator, n: int, inner: float = 0.55,
              outer: float = 0.92) -> np.ndarray:
        """n points between ``inner`` and ``outer`` of the envelope's radius, by rejection."""
        out: list[np.ndarray] = [np.empty((0, 3))]
        while sum(len(o) for o in out) < n:
            p = rng.random((4 * n, 3))
            p[:, :2] = p[:, :2] - 0.5
            p[:, 2] = self.z0 + p[:, 2] * (self.z1 - self.z0)
            r = np.hypot(p[:, 0], p[:, 1])
            limit = self.radius(p[:, 2])
            # The top and bottom of the shell too: heights where the envelope is thin count.
            keep = (r <= outer * limit) & ((r >= inner * limit) | (limit < 0.18))
            out.append(p[keep])
        return np.vstack(out)[:n]

    def envelope(self, rings: int = 9, segments: int = 12) -> tuple[np.ndarray, list]:
        """The envelope as a low-poly closed surface (poles at its bottom and top)."""
        t = np.linspace(-1.0, 1.0, rings + 2)[1:-1]
        z = self.z0 + (t + 1) / 2 * (self.z1 - self.z0)
        r = self.profile(t)
        a = np.arange(segments) * 2 * math.pi / segments
        verts = [(0.0, 0.0, self.z0)]
        for zi, ri in zip(z, r):
            verts += [(ri * math.cos(x), ri * math.sin(x), zi) for x in a]
        verts.append((0.0, 0.0, self.z1))
        top = len(verts) - 1
        faces = [(0, 1 + (j + 1) % segments, 1 + j) for j in range(segments)]
        for i in range(rings - 1):
            base = 1 + i * segments
            faces += [(base + j, base + (j + 1) % segments, base + segments + (j + 1) % segments,
                       base + segments + j) for j in range(segments)]
        last = 1 + (rings - 1) * segments
        faces += [(last + j, last + (j + 1) % segments, top) for j in range(segments)]
        return np.array(verts), faces


def _closed(profile, k: float = 6.0):
    """A profile pulled in to 0 at the bottom pole (cones, columns), so the envelope closes."""
    return lambda t: profile(t) * np.minimum(1.0, (np.asarray(t) + 1.0) * k)


ELLIPSE = lambda t: 0.5 * np.sqrt(np.clip(1 - np.asarray(t) ** 2, 0, 1))  # noqa: E731
EGG = lambda t: ELLIPSE(t) * (1 - 0.22 * np.asarray(t))  # noqa: E731  broadest below the middle
COLUMN = lambda t: 0.5 * np.clip(1 - np.abs(np.asarray(t)) ** 5, 0, 1) ** 0.2  # noqa: E731
CONE = _closed(lambda t: 0.5 * (1 - np.asarray(t)) / 2)
VASE = lambda t: ELLIPSE(t) * (0.85 + 0.15 * np.asarray(t))  # noqa: E731  broadest high up

CROWNS = {
    "tree_round": Crown(0.3, 1.0, ELLIPSE),
    "tree_oval": Crown(0.22, 1.0, EGG),
    "tree_columnar": Crown(0.06, 1.0, COLUMN),
    "tree_conical": Crown(0.07, 1.0, CONE),
    "tree_weeping": Crown(0.4, 1.0, ELLIPSE),
    "tree_multistem": Crown(0.35, 1.0, VASE),
    "palm": Crown(0.72, 1.0, ELLIPSE),
    "shrub_mound": Crown(-0.02, 1.0, lambda t: ELLIPSE(np.minimum(t, 0.9) * 0.9)),
    "hedge": None,
    "grass_clump": Crown(0.0, 1.0, _closed(lambda t: 0.5 * (0.35 + 0.65 * (np.asarray(t) + 1) / 2))),
    "perennial": Crown(0.0, 0.62, lambda t: ELLIPSE(t * 0.8) * 1.1),
}
# Where the proxy's envelope is not the render version's leaf crown: a perennial's flowers
# stand above its leaves.
PROXY_CROWNS = {"perennial": Crown(0.0, 1.0, lambda t: ELLIPSE(np.maximum(t, -0.6)))}
TRUNK = {"tree_round": 0.45, "tree_oval": 0.35, "tree_columnar": 0.15, "tree_conical": 0.9,
         "tree_weeping": 0.5, "tree_multistem": 0.0, "palm": 0.8}


# --- Assets --------------------------------------------------------------------------------

def _box(low, high) -> tuple[np.ndarray, list]:
    (x0, y0, z0), (x1, y1, z1) = low, high
    verts = np.array([(x0, y0, z0), (x1, y0, z0), (x1, y1, z0), (x0, y1, z0),
                      (x0, y0, z1), (x1, y0, z1), (x1, y1, z1), (x0, y1, z1)])
    faces = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]
    return verts, faces


def build_proxy(kind: str) -> Mesh:
    """The viewport version: the crown's envelope and a trunk, or a box for a hedge."""
    mesh = Mesh()
    if kind == "hedge":
        mesh.add(*_box((-0.5, -0.5, 0.0), (0.5, 0.5, 1.0)), "leaf")
        return mesh
    crown = PROXY_CROWNS.get(kind) or CROWNS[kind]
    if kind in TRUNK and TRUNK[kind] > 0:
        mesh.tube(np.array([(0, 0, 0), (0, 0, min(TRUNK[kind], crown.z0 + 0.1))]),
                  np.array([0.05, 0.04]), sides=6)
    if kind == "tree_multistem":
        for a in range(3):
            angle = a * 2 * math.pi / 3
            mesh.tube(np.array([(0, 0, 0), (0.18 * math.cos(angle), 0.18 * math.sin(angle),
                                            crown.z0 + 0.1)]), np.array([0.035, 0.025]), sides=5)
    mesh.add(*crown.envelope(), "leaf")
    return mesh


def _clusters(mesh: Mesh, crown: Crown, rng: np.random.Generator, n: int, size: float,
              flowers: int, squash: float = 1.0) -> None:
    for centre in crown.shell(rng, n):
        r = size * (0.8 + 0.4 * rng.random())
        mesh.blob(centre, (r, r, r * squash), "leaf", rng)
    for centre in crown.shell(rng, flowers, inner=0.88, outer=1.0):
        r = size * 0.3 * (0.8 + 0.4 * rng.random())
        mesh.blob(centre, (r, r, r), "flower", rng, subdivisions=1, roughness=0.3)


def _branches(mesh: Mesh, crown: Crown, rng: np.random.Generator, start_z: float, n: int,
              reach: float = 0.6, radius: float = 0.022) -> None:
    for b in range(n):
        angle = (b + rng.random() * 0.6) * 2 * math.pi / n
        z = crown.z0 + (0.3 + 0.5 * rng.random()) * (crown.z1 - crown.z0)
        r = float(crown.radius(z)) * reach
        end = (r * math.cos(angle), r * math.sin(angle), z)
        mesh.tube(_arc((0, 0, start_z), end, 0.05, 5), np.linspace(radius, radius * 0.3, 5), sides=5)


def build_render(kind: str, rng: np.random.Generator) -> Mesh:
    """The render version: bark, leaf clusters in the crown's outer shell, flowers on its
    surface, shaped by growth form."""
    mesh = Mesh()
    crown = CROWNS.get(kind)
    if kind in ("tree_round", "tree_oval"):
        top = TRUNK[kind]
        mesh.tube(np.array([(0, 0, 0), (0.01, 0, top * 0.5), (0, 0.01, top)]),
                  np.array([0.05, 0.042, 0.033]), sides=9)
        _branches(mesh, crown, rng, top * 0.9, 7)
        _clusters(mesh, crown, rng, 150, 0.085, 60)
    elif kind == "tree_columnar":
        mesh.tube(np.array([(0, 0, 0), (0, 0, 0.5), (0, 0, 0.9)]), np.array([0.045, 0.03, 0.012]))
        _branches(mesh, crown, rng, 0.12, 8, reach=0.5, radius=0.015)
        _clusters(mesh, crown, rng, 160, 0.065, 50, squash=1.4)
    elif kind == "tree_conical":
        mesh.tube(np.array([(0, 0, 0), (0, 0, 0.5), (0, 0, 0.95)]), np.array([0.045, 0.03, 0.008]))
        # Whorls of drooping branches, each tier shorter up the leader, needles in flat sprays.
        tiers = 9
        for tier in range(tiers):
            z = crown.z0 + (tier + 0.5) / tiers * (crown.z1 - crown.z0) * 0.95
            for b in range(6):
                angle = (b + tier * 0.5 + rng.random() * 0.3) * 2 * math.pi / 6
                r = float(crown.radius(z)) * 0.92
                end = (r * math.cos(angle), r * math.sin(angle), z - 0.04)
                mesh.tube(_arc((0, 0, z), end, 0.02, 4), np.linspace(0.012, 0.004, 4), sides=4)
                for s in np.linspace(0.35, 1.0, 3):
                    centre = (end[0] * s, end[1] * s, z - 0.04 * s)
                    size = max(0.04, r * 0.28)
                    mesh.blob(centre, (size, size, size * 0.45), "leaf", rng)
        for centre in crown.shell(rng, 20, inner=0.85, outer=1.0):  # cones
            mesh.blob(centre, (0.018, 0.018, 0.03), "flower", rng, subdivisions=1)
    elif kind == "tree_weeping":
        top = TRUNK[kind]
        mesh.tube(np.array([(0, 0, 0), (0.02, 0, top * 0.6), (0, 0, top)]),
                  np.array([0.055, 0.045, 0.035]), sides=9)
        _branches(mesh, crown, rng, top * 0.9, 6, reach=0.8)
        _clusters(mesh, crown, rng, 80, 0.08, 30, squash=0.8)
        # The curtain: strands that arch out over the dome and hang almost to the ground.
        for s in range(28):
            angle = (s + rng.random() * 0.5) * 2 * math.pi / 28
            r = 0.4 + 0.08 * rng.random()
            z_top = 0.82 + 0.08 * rng.random()
            z_end = 0.08 + 0.12 * rng.random()
            c, si = math.cos(angle), math.sin(angle)
            path = np.array([(r * 0.8 * c, r * 0.8 * si, z_top + 0.04), (r * c, r * si, z_top),
                             (r * 1.05 * c, r * 1.05 * si, (z_top + z_end) / 2),
                             (r * 1.08 * c, r * 1.08 * si, z_end)])
            mesh.tube(path, np.array([0.006, 0.005, 0.004, 0.002]), sides=3)
            for h in np.linspace(z_top - 0.05, z_end + 0.05, 5):
                mesh.blob((r * 1.06 * c, r * 1.06 * si, h), (0.035, 0.035, 0.08), "leaf", rng)
    elif kind == "tree_multistem":
        for stem in range(4):
            angle = (stem + rng.random() * 0.4) * 2 * math.pi / 4
            lean = 0.2 + 0.06 * rng.random()
            end = (lean * math.cos(angle), lean * math.sin(angle), crown.z0 + 0.2)
            mesh.tube(_arc((0.03 * math.cos(angle), 0.03 * math.sin(angle), 0), end, 0.02, 5),
                      np.linspace(0.028, 0.014, 5), sides=7)
        _branches(mesh, crown, rng, crown.z0 + 0.15, 6, reach=0.7, radius=0.012)
        _clusters(mesh, crown, rng, 140, 0.08, 70)
    elif kind == "palm":
        trunk = np.array([(0, 0, 0), (0.02, 0, 0.3), (0.035, 0, 0.6), (0.03, 0, 0.82)])
        mesh.tube(trunk, np.array([0.05, 0.042, 0.038, 0.034]), sides=10)
        head = trunk[-1]
        for f in range(18):
            angle = (f + rng.random() * 0.4) * 2 * math.pi / 18
            rise = math.radians(45 - 75 * rng.random())
            direction = np.array([math.cos(angle), math.sin(angle), 0.0])
            across = np.array([-math.sin(angle), math.cos(angle), 0.0])
            t = np.linspace(0, 1, 12)[:, None]
            # A frond arches out and droops toward its tip (a parabola under gravity); leaflets
            # hang from its rib on both sides, longest in its middle.
            path = (head + direction * 0.5 * t
                    + np.array([0, 0, 1.0]) * (0.5 * t * math.sin(rise) - 0.22 * t ** 2))
            mesh.ribbon(path, np.full(12, 0.012), across)
            for k in range(1, 12):
                length = 0.14 * math.sin(math.pi * k / 12) + 0.02
                for side in (-1.0, 1.0):
                    tip = path[k] + side * across * length + np.array([0, 0, -0.5 * length])
                    leaflet = np.array([path[k], (path[k] + tip) / 2, tip])
                    mesh.ribbon(leaflet, np.array([0.018, 0.016, 0.004]), direction)
    elif kind == "shrub_mound":
        for stem in range(5):
            angle = stem * 2 * math.pi / 5
            mesh.tube(np.array([(0, 0, 0), (0.15 * math.cos(angle), 0.15 * math.sin(angle), 0.4)]),
                      np.array([0.02, 0.01]), sides=4)
        _clusters(mesh, crown, rng, 120, 0.09, 70)
    elif kind == "hedge":
        # A clipped block: a dense core and leaf clusters over its faces, the top flat.
        mesh.add(*_box((-0.44, -0.44, 0.0), (0.44, 0.44, 0.93)), "leaf")
        # Clusters half sunk into every face but the bottom hide the box: a clipped surface.
        placed = 0
        while placed < 260:
            p = rng.random(3) - 0.5
            axis = int(rng.integers(0, 3))
            if axis == 2 and p[2] < 0:
                continue
            p[axis] = 0.5 * np.sign(p[axis] or 1.0)
            centre = (p[0] * 0.88, p[1] * 0.88, 0.465 + p[2] * 0.93)
            r = 0.075 + 0.02 * rng.random()
            mesh.blob(centre, (r, r, r), "leaf", rng, roughness=0.1)
            placed += 1
        for _ in range(30):
            p = rng.random(3) - 0.5
            mesh.blob((p[0] * 0.96, p[1] * 0.96, 0.97), (0.02, 0.02, 0.02), "flower", rng,
                      subdivisions=1)
    elif kind == "grass_clump":
        for blade in range(80):
            angle = rng.random() * 2 * math.pi
            lean = 0.25 + 0.25 * rng.random()
            height = 0.72 + 0.22 * rng.random()
            direction = np.array([math.cos(angle), math.sin(angle), 0.0])
            t = np.linspace(0, 1, 6)[:, None]
            base = direction * 0.06 * rng.random()
            path = base + direction * lean * t ** 1.6 + np.array([0, 0, height]) * (
                t * (1.3 - 0.3 * t))
            mesh.ribbon(path, 0.025 * (1 - t[:, 0]) + 0.002,
                        np.array([-math.sin(angle), math.cos(angle), 0.0]))
            if blade % 6 == 0:  # flowering stems end in a plume
                mesh.blob(path[-1] + np.array([0, 0, 0.03]), (0.02, 0.02, 0.07), "flower", rng,
                          subdivisions=1)
    else:  # perennial: a leafy mound and stems of flowers above it
        _clusters(mesh, crown, rng, 80, 0.075, 0)
        for stem in range(18):
            angle = rng.random() * 2 * math.pi
            r = 0.35 * math.sqrt(rng.random())
            top = (r * math.cos(angle), r * math.sin(angle), 0.78 + 0.18 * rng.random())
            mesh.tube(_arc((r * 0.5 * math.cos(angle), r * 0.5 * math.sin(angle), 0.1), top, 0.0,
                           3), np.array([0.006, 0.005, 0.004]), "leaf", sides=3)
            mesh.blob(top, (0.055, 0.055, 0.04), "flower", rng, roughness=0.3)
    return mesh


# --- Materials -----------------------------------------------------------------------------

def _attribute(nodes, name: str):
    node = nodes.new("ShaderNodeAttribute")
    node.attribute_type = "INSTANCER"  # the plant's instance (falls back to the object's)
    node.attribute_name = name
    node.name = f"Attribute {name}"
    return node


def _principled(nodes):
    return next(n for n in nodes if n.bl_idname == "ShaderNodeBsdfPrincipled")


def make_materials() -> dict[str, bpy.types.Material]:
    bark = bpy.data.materials.new("Verdant Bark")
    bark.use_nodes = True
    shader = _principled(bark.node_tree.nodes)
    shader.inputs["Base Color"].default_value = (*BARK_RGB, 1.0)
    shader.inputs["Roughness"].default_value = 0.95
    bark.diffuse_color = (*BARK_RGB, 1.0)

    leaf = bpy.data.materials.new("Verdant Foliage")
    leaf.use_nodes = True
    nodes, links = leaf.node_tree.nodes, leaf.node_tree.links
    shader = _principled(nodes)
    output = nodes["Material Output"]
    colour = _attribute(nodes, LEAF)
    # The species' colour where the instance has one, else the default green.
    pick = nodes.new("ShaderNodeMixRGB")
    pick.name = "Species colour"
    pick.inputs["Color1"].default_value = (*LEAF_RGB, 1.0)
    links.new(colour.outputs["Alpha"], pick.inputs["Fac"])
    links.new(colour.outputs["Color"], pick.inputs["Color2"])
    # Each plant a little different: hue and brightness from the instance's random number.
    info = nodes.new("ShaderNodeObjectInfo")
    hue = nodes.new("ShaderNodeMapRange")
    hue.name = "Hue variation"
    hue.inputs["To Min"].default_value, hue.inputs["To Max"].default_value = 0.48, 0.52
    value = nodes.new("ShaderNodeMapRange")
    value.name = "Value variation"
    value.inputs["To Min"].default_value, value.inputs["To Max"].default_value = 0.8, 1.2
    links.new(info.outputs["Random"], hue.inputs["Value"])
    links.new(info.outputs["Random"], value.inputs["Value"])
    vary = nodes.new("ShaderNodeHueSaturation")
    links.new(pick.outputs["Color"], vary.inputs["Color"])
    links.new(hue.outputs["Result"], vary.inputs["Hue"])
    links.new(value.outputs["Result"], vary.inputs["Value"])
    links.new(vary.outputs["Color"], shader.inputs["Base Color"])
    shader.inputs["Roughness"].default_value = 0.7
    # Leaves pass light: a little translucency keeps crowns from reading as solid balls.
    translucent = nodes.new("ShaderNodeBsdfTranslucent")
    links.new(vary.outputs["Color"], translucent.inputs["Color"])
    lit = nodes.new("ShaderNodeMixShader")
    lit.name = "Translucency"
    lit.inputs["Fac"].default_value = 0.2
    links.new(shader.outputs[0], lit.inputs[1])
    links.new(translucent.outputs[0], lit.inputs[2])
    links.new(lit.outputs[0], output.inputs["Surface"])
    leaf.diffuse_color = (*LEAF_RGB, 1.0)

    flower = bpy.data.materials.new("Verdant Flower")
    flower.use_nodes = True
    nodes, links = flower.node_tree.nodes, flower.node_tree.links
    shader = _principled(nodes)
    shader.inputs["Roughness"].default_value = 0.6
    output = nodes["Material Output"]
    colour = _attribute(nodes, FLOWER)
    links.new(colour.outputs["Color"], shader.inputs["Base Color"])
    show = nodes.new("ShaderNodeMixShader")
    show.name = "In flower"
    transparent = nodes.new("ShaderNodeBsdfTransparent")
    links.new(colour.outputs["Alpha"], show.inputs["Fac"])  # out of flower: not there
    links.new(transparent.outputs[0], show.inputs[1])
    links.new(shader.outputs[0], show.inputs[2])
    links.new(show.outputs[0], output.inputs["Surface"])
    flower.diffuse_color = (*FLOWER_RGB, 1.0)
    flower.blend_method = "HASHED"
    flower.shadow_method = "HASHED"
    return {"bark": bark, "leaf": leaf, "flower": flower}


# --- Library -------------------------------------------------------------------------------

def build(seed: int = DEFAULT_SEED) -> dict[str, bpy.types.Collection]:
    """The two asset collections in the open file (emptied first), from ``seed``."""
    bpy.ops.wm.read_homefile(use_empty=True)
    for block in (bpy.data.objects, bpy.data.meshes, bpy.data.materials, bpy.data.collections):
        for item in list(block):
            block.remove(item)
    scene = bpy.context.scene
    materials = make_materials()
    collections = {}
    for version, name in (("proxy", PROXY), ("render", RENDER)):
        collection = bpy.data.collections.new(name)
        scene.collection.children.link(collection)
        for index, kind in enumerate(KINDS):
            rng = np.random.default_rng([seed, index])
            mesh = build_proxy(kind) if version == "proxy" else build_render(kind, rng)
            # Each asset then its leaf-off version (bark and flowers, no leaves): deciduous
            # plants in winter. Names sort in this order, which is the instancing's index:
            # 2 * kind + leaf-off.
            for bare, part in ((False, mesh), (True, mesh.without("leaf"))):
                label = f"{index:02d}_{kind}.{version}" + (".bare" if bare else "")
                obj = part.to_object(label, materials)
                obj["verdant_asset"] = kind
                obj["verdant_bare"] = bare
                collection.objects.link(obj)
        collections[version] = collection
    # Side by side for whoever opens the file; the instancing resets their offsets.
    for version, collection in collections.items():
        for obj in collection.objects:
            index = KINDS.index(obj["verdant_asset"])
            row = (0.0 if version == "proxy" else 1.5) + (3.0 if obj["verdant_bare"] else 0.0)
            obj.location = (index * 1.5, row, 0.0)
        collection.instance_offset = (0.0, 0.0, 0.0)
    scene[SEED_KEY] = seed
    scene[KINDS_KEY] = list(KINDS)
    scene[DIGEST_KEY] = digest()
    return collections


def digest() -> str:
    """A digest of the library's content in the open file: each asset object's name, kind and
    mesh (vertices to 10 um, faces, material slots) and each material's nodes, values and links.
    The .blend bytes differ between saves; this does not."""
    h = hashlib.sha256()
    for name in (PROXY, RENDER):
        collection = bpy.data.collections.get(name)
        if collection is None:
            raise ValueError(f"no '{name}' collection: this is not a Verdant plant library")
        for obj in sorted(collection.objects, key=lambda o: o.name):
            mesh = obj.data
            h.update(f"{name}/{obj.name}/{obj.get('verdant_asset')}/{obj.get('verdant_bare')}"
                     .encode())
            co = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
            mesh.vertices.foreach_get("co", co)
            h.update(np.round(co.astype(np.float64), 5).tobytes())
            loops = np.empty(len(mesh.loops), dtype=np.int32)
            mesh.loops.foreach_get("vertex_index", loops)
            h.update(loops.tobytes())
            slots = np.empty(len(mesh.polygons), dtype=np.int32)
            mesh.polygons.foreach_get("material_index", slots)
            h.update(slots.tobytes())
            h.update("|".join(m.name for m in mesh.materials).encode())
    for material in sorted({m for c in (PROXY, RENDER) for o in bpy.data.collections[c].objects
                            for m in o.data.materials}, key=lambda m: m.name):
        h.update(material.name.encode())
        for node in sorted(material.node_tree.nodes, key=lambda n: n.name):
            h.update(f"{node.name}:{node.bl_idname}:{getattr(node, 'attribute_name', '')}".encode())
            for socket in node.inputs:
                value = getattr(socket, "default_value", None)
                if value is None:
                    continue
                values = list(value) if hasattr(value, "__len__") else [value]
                h.update(np.round(np.array(values, dtype=np.float64), 5).tobytes())
        for link in sorted(f"{k.from_node.name}.{k.from_socket.identifier}>{k.to_node.name}."
                           f"{k.to_socket.identifier}" for k in material.node_tree.links):
            h.update(link.encode())
    return h.hexdigest()


def save(path: Path) -> Path:
    """Save the open file to ``path`` (Blender writes '<path>@' and renames it into place)."""
    target = path.resolve()
    target.parent.mkdir(parents=True, exist_ok=True)
    bpy.ops.wm.save_as_mainfile(filepath=str(target), check_existing=False, compress=True)
    return target


def check(path: Path, seed: int | None = None) -> tuple[str, str]:
    """(digest of FILE, digest of the library rebuilt from FILE's seed or ``seed``)."""
    bpy.ops.wm.open_mainfile(filepath=str(path))
    stored = digest()
    used = seed if seed is not None else int(bpy.context.scene[SEED_KEY])
    build(used)
    return stored, digest()


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="generate.py")
    parser.add_argument("--seed", type=int, default=None,
                        help=f"random seed (default {DEFAULT_SEED}; with --check, FILE's own)")
    parser.add_argument("--out", type=Path, default=Path(__file__).with_name("plants.blend"))
    parser.add_argument("--check", type=Path, metavar="FILE",
                        help="rebuild FILE's library from its seed and compare the content")
    args = parser.parse_args(argv)
    if args.check is not None:
        if not args.check.is_file():
            print(f"generate.py: error: {args.check} does not exist", file=sys.stderr)
            return 2
        stored, rebuilt = check(args.check, args.seed)
        same = stored == rebuilt
        print(f"{args.check}: {'same content as' if same else 'DIFFERS from'} its seed's "
              f"library ({stored[:12]} vs {rebuilt[:12]})")
        return 0 if same else 1
    seed = DEFAULT_SEED if args.seed is None else args.seed
    build(seed)
    faces = {c: sum(len(o.data.polygons) for o in bpy.data.collections[c].objects)
             for c in (PROXY, RENDER)}
    target = save(args.out)
    print(f"{target}: {len(KINDS)} assets, seed {seed}, {faces[PROXY]} proxy and {faces[RENDER]} "
          f"render faces, {os.path.getsize(target) / 1e6:.2f} MB, content {digest()[:12]}")
    return 0


if __name__ == "__main__":
    arguments = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    sys.exit(main(arguments))
