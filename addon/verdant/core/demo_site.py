# SPDX-License-Identifier: GPL-3.0-or-later
"""The built-in demo site: a small urban park, surveyed by a simulated drone LiDAR pass (and,
when asked, an Azure Kinect walk through its entrance garden: :mod:`.demo_kinect`).

About 0.2 ha (50 m x 40 m) in the paper's setting (Wuxi, Yangtze delta; UTM zone 51N), with
gentle relief, lawn, a pond, two paths, a small building with raised planters in front of it
and four existing trees. Everything is
drawn from one seeded generator, so a seed gives the same bytes. The survey is written as a
coloured PLY in survey coordinates (float64 origin), with the true layout of the site beside it
for the later stages to be scored against.

What a drone pass sees, and so what the cloud holds: the first return from the canopy where the
beam hits a crown (some beams pass through gaps to the ground), roofs, and the walls and sides
of the garden's solids at a third of the ground's density (the scanner sweeps to either side of
its flight line), and few returns from open water (the beam reflects away specularly).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .files import write_json
from .native import _native

# UTM 51N (EPSG:32651) near Wuxi; the float64 origin keeps survey coordinates exact.
SITE_ORIGIN = (243700.0, 3486000.0, 4.0)
CRS = "EPSG:32651"


@dataclass(frozen=True)
class Tree:
    x: float
    y: float
    crown_radius_m: float
    height_m: float
    trunk_diameter_m: float


@dataclass(frozen=True)
class DemoSite:
    width_m: float = 50.0
    depth_m: float = 40.0
    pond_centre: tuple[float, float] = (33.0, 12.0)
    pond_radii: tuple[float, float] = (8.0, 5.0)
    building: tuple[float, float, float, float] = (5.0, 26.0, 14.0, 34.0)  # x0 y0 x1 y1
    building_height_m: float = 4.2
    path_width_m: float = 2.2
    # The entrance garden along the walk from the curved path's south side up to the door:
    # raised planters and a bench either side, kerbs edging the walk (x0 y0 x1 y1, height, kind).
    garden: tuple[tuple[float, float, float, float, float, str], ...] = (
        (6.6, 16.0, 8.1, 18.6, 0.45, "planter"), (10.9, 16.0, 12.4, 18.6, 0.45, "planter"),
        (6.8, 19.3, 8.0, 20.6, 0.3, "planter"), (10.9, 19.6, 12.5, 20.1, 0.45, "bench"),
        (8.25, 14.0, 8.4, 21.8, 0.12, "kerb"), (10.6, 14.0, 10.75, 21.8, 0.12, "kerb"))
    # Bollards along the walk (x, y; 0.1 m radius, 0.9 m tall) and a lamp post by the bench.
    bollards: tuple[tuple[float, float], ...] = (
        (8.0, 14.6), (11.0, 14.6), (8.0, 19.0), (11.0, 18.9), (8.1, 21.4), (11.0, 21.4),
        (8.2, 25.1), (10.8, 25.1))
    lamp: tuple[float, float] = (12.8, 19.2)
    walk_south_m: float = 14.0
    trees: tuple[Tree, ...] = field(default_factory=lambda: (
        Tree(19.0, 7.0, 3.2, 7.5, 0.35),
        Tree(41.0, 31.0, 2.6, 6.0, 0.28),
        Tree(9.0, 12.0, 2.2, 5.0, 0.22),
        Tree(46.0, 5.0, 3.0, 8.0, 0.40),
    ))

    # -- geometry (site coordinates: metres from the south-west corner) -------------------------

    def ground_z(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Terrain height: a slope to the south-east, a lawn mound, and the pond's basin."""
        z = 0.012 * (self.width_m - x) + 0.008 * y
        z = z + 0.9 * np.exp(-(((x - 22.0) / 7.0) ** 2 + ((y - 25.0) / 6.0) ** 2))
        r = self._pond_r(x, y)
        basin = np.clip(1.0 - r, 0.0, None)
        return z - 1.1 * basin**0.7

    def _pond_r(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        (cx, cy), (rx, ry) = self.pond_centre, self.pond_radii
        return np.sqrt(((x - cx) / rx) ** 2 + ((y - cy) / ry) ** 2)

    def water_level(self) -> float:
        """The water surface: 0.8 m above the deepest point of the basin."""
        cx, cy = self.pond_centre
        return float(self.ground_z(np.array([cx]), np.array([cy]))[0] + 0.8)

    def in_pond(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return (self._pond_r(x, y) < 1.0) & (self.ground_z(x, y) < self.water_level())

    def path_distance(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Distance to the nearest path centre line (a curved walk and a spur to the door)."""
        curve = np.abs(y - (20.0 + 6.0 * np.sin(x / self.width_m * math.pi)))
        spur = np.where((y >= self.walk_south_m) & (y <= 26.0), np.abs(x - 9.5), np.inf)
        return np.minimum(curve, spur)

    def in_building(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        x0, y0, x1, y1 = self.building
        return (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)

    def _top(self, x0: float, y0: float, x1: float, y1: float, height: float) -> float:
        """A flat top `height` above the highest ground of a footprint."""
        gx, gy = np.meshgrid(np.linspace(x0, x1, 17), np.linspace(y0, y1, 17))
        return float(self.ground_z(gx, gy).max()) + height

    def building_box(self) -> tuple[float, float, float, float, float, float]:
        x0, y0, x1, y1 = self.building
        return (x0, y0, self._top(x0, y0, x1, y1, -1.0), x1, y1,
                self._top(x0, y0, x1, y1, self.building_height_m))

    def garden_boxes(self) -> list[tuple[float, float, float, float, float, float, str]]:
        """The garden's solids as boxes: x0 y0 z0 x1 y1 z1 (flat tops) and their kind."""
        return [(x0, y0, self._top(x0, y0, x1, y1, -1.0), x1, y1, self._top(x0, y0, x1, y1, h),
                 kind) for x0, y0, x1, y1, h, kind in self.garden]

    def in_hardscape(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Inside a planter or the bench: the plan's paving."""
        inside = np.zeros(np.shape(x), dtype=bool)
        for x0, y0, x1, y1, _, kind in self.garden:
            if kind != "kerb":
                inside |= (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)
        return inside

    def true_surface(self, spacing_m: float = 0.5) -> Any:
        """The surface a terrain of the survey should follow, sampled on a grid: the ground, and
        the water level over the pond; under the building and the garden's solids, where no
        survey sees the ground, nothing."""
        xs = np.arange(spacing_m / 2, self.width_m, spacing_m)
        ys = np.arange(spacing_m / 2, self.depth_m, spacing_m)
        x, y = (a.ravel() for a in np.meshgrid(xs, ys))
        z = np.where(self.in_pond(x, y), self.water_level(), self.ground_z(x, y))
        solid = self.in_building(x, y)
        for x0, y0, _, x1, y1, _, _ in self.garden_boxes():
            solid |= (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)
        points = np.stack([x, y, z], axis=1)[~solid].astype(np.float32)
        return _native.PointCloud(points, origin=SITE_ORIGIN)

    def site_plan(self) -> dict[str, Any]:
        """The site plan a surveyor hands over with the scan: zones as GeoJSON polygons and the
        existing trees as points, in survey coordinates (UTM 51N)."""
        ox, oy, _ = SITE_ORIGIN

        def absolute(points):
            return [[round(ox + x, 4), round(oy + y, 4)] for x, y in points]

        x0, y0, x1, y1 = self.building
        cx, cy = self.pond_centre
        rx, ry = self.pond_radii
        pond = [(cx + rx * math.cos(t), cy + ry * math.sin(t))
                for t in np.linspace(0, 2 * math.pi, 48, endpoint=False)]
        half = self.path_width_m / 2
        xs = np.linspace(0.0, self.width_m, 41)
        centre = 20.0 + 6.0 * np.sin(xs / self.width_m * math.pi)
        walk = [(x, y - half) for x, y in zip(xs, centre)] + [
            (x, y + half) for x, y in zip(xs[::-1], centre[::-1])]
        s0 = self.walk_south_m
        spur = [(9.5 - half, s0), (9.5 + half, s0), (9.5 + half, 26.0), (9.5 - half, 26.0)]
        features = [
            _feature("lawn", absolute([(0, 0), (self.width_m, 0), (self.width_m, self.depth_m),
                                       (0, self.depth_m)])),
            _feature("water", absolute(pond)),
            _feature("path", absolute(walk)),
            _feature("path", absolute(spur)),
            _feature("building", absolute([(x0, y0), (x1, y0), (x1, y1), (x0, y1)])),
        ]
        # Raised planters are hard landscape to the layout: nothing is planted into them.
        features += [_feature("paving", absolute([(a, b), (c, b), (c, d), (a, d)]))
                     for a, b, c, d, _, kind in self.garden if kind != "kerb"]
        for tree in self.trees:
            features.append({"type": "Feature", "properties": {
                "zone": "tree", "crown_diameter_m": 2 * tree.crown_radius_m,
                "height_m": tree.height_m, "trunk_diameter_m": tree.trunk_diameter_m},
                "geometry": {"type": "Point", "coordinates": absolute([(tree.x, tree.y)])[0]}})
        return {"type": "FeatureCollection", "name": "demo_park site plan",
                "crs": {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::32651"}},
                "features": features}

    def truth(self) -> dict[str, Any]:
        """The site as it was made, in site coordinates (metres from the origin)."""
        x0, y0, x1, y1 = self.building
        return {
            "crs": CRS,
            "origin": list(SITE_ORIGIN),
            "extent_m": [self.width_m, self.depth_m],
            "building": {"polygon": [[x0, y0], [x1, y0], [x1, y1], [x0, y1]],
                         "height_m": self.building_height_m},
            "pond": {"centre": list(self.pond_centre), "radii": list(self.pond_radii),
                     "water_level_m": self.water_level()},
            "path_width_m": self.path_width_m,
            "garden": [list(p) for p in self.garden],
            "bollards": [list(b) for b in self.bollards], "lamp": list(self.lamp),
            "trees": [asdict(tree) for tree in self.trees],
        }


def _feature(zone: str, ring: list[list[float]]) -> dict[str, Any]:
    return {"type": "Feature", "properties": {"zone": zone},
            "geometry": {"type": "Polygon", "coordinates": [ring + ring[:1]]}}


def lawn_albedo(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The lawn's colour at (x, y): mown stripes and patches (both surveys see the same)."""
    patch = 0.5 + 0.5 * np.sin(x * 0.7) * np.cos(y * 0.5)
    return np.stack([70 + 30 * patch, 125 + 35 * patch, 50 + 20 * patch], axis=1)


def _lawn_colour(rng: np.random.Generator, n: int, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return lawn_albedo(x, y) + rng.normal(0.0, 9.0, (n, 3))


# Returns per square metre of a vertical face, as a share of those on open ground: a scanner
# sweeping +-35 degrees from nadir meets walls at 55 degrees or more from their normal.
SIDE_SHARE = 0.3
_SIDE_TONES = {"building": (166, 96, 74), "planter": (172, 168, 158), "bench": (120, 92, 64),
               "kerb": (172, 168, 158), "bollard": (58, 62, 66)}


def _vertical_returns(site: DemoSite, rng: np.random.Generator, density: float):
    """Points on the walls of the building and the garden's solids and on the bollards."""
    xs, ys, zs, tones, labels = [], [], [], [], []
    solids = [(*site.building_box(), "building")] + site.garden_boxes()
    for x0, y0, _, x1, y1, top, kind in solids:
        for (ax, ay), (bx, by) in (((x0, y0), (x1, y0)), ((x1, y0), (x1, y1)),
                                   ((x1, y1), (x0, y1)), ((x0, y1), (x0, y0))):
            length = math.hypot(bx - ax, by - ay)
            u = rng.uniform(size=rng.poisson(density * length * 2.0) + 1)
            px, py = ax + u * (bx - ax), ay + u * (by - ay)
            ground = site.ground_z(px, py)
            # Walls stand from the ground to the flat top; sample the face as it is exposed.
            pz = ground + rng.uniform(size=u.size) * np.clip(top - ground, 0.0, None)
            xs.append(px), ys.append(py), zs.append(pz)
            tones.append(np.broadcast_to(_SIDE_TONES[kind], (u.size, 3)))
            labels.append(np.full(u.size, 3 if kind == "building" else 5, dtype=np.int8))
    for bx, by in site.bollards:
        angle = rng.uniform(0, 2 * math.pi, rng.poisson(density * 2 * math.pi * 0.1 * 0.9) + 1)
        px, py = bx + 0.1 * np.cos(angle), by + 0.1 * np.sin(angle)
        pz = site.ground_z(px, py) + rng.uniform(0, 0.9, angle.size)
        xs.append(px), ys.append(py), zs.append(pz)
        tones.append(np.broadcast_to(_SIDE_TONES["bollard"], (angle.size, 3)))
        labels.append(np.full(angle.size, 5, dtype=np.int8))
    colour = np.concatenate(tones) + rng.normal(0.0, 6.0, (sum(len(t) for t in tones), 3))
    return (np.concatenate(xs), np.concatenate(ys), np.concatenate(zs), colour,
            np.concatenate(labels))


def generate(out_dir: str | Path, seed: int = 7, density_per_m2: float = 40.0,
             kinect_frames: int = 0, kinect_span: float = 1.0) -> dict[str, Any]:
    """Write the drone LiDAR cloud and the site truth into ``out_dir``, and with
    ``kinect_frames`` a simulated Azure Kinect walk of that many frames into
    ``out_dir/kinect_walk`` (:mod:`verdant.core.demo_kinect`; ``kinect_span`` < 1 walks only
    that share of the way); returns a summary."""
    if not math.isfinite(density_per_m2) or density_per_m2 <= 0 or density_per_m2 > 2000:
        raise ValueError(f"density {density_per_m2} points/m² is outside (0, 2000]")
    if kinect_frames and not 2 <= kinect_frames <= 1000:
        raise ValueError(f"a Kinect walk of {kinect_frames} frames: give 0 (none) or 2 to 1000")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    site = DemoSite()
    rng = np.random.default_rng(seed)
    n = int(round(site.width_m * site.depth_m * density_per_m2))
    x = rng.uniform(0.0, site.width_m, n)
    y = rng.uniform(0.0, site.depth_m, n)
    z = site.ground_z(x, y)
    colour = _lawn_colour(rng, n, x, y)
    label = np.zeros(n, dtype=np.int8)  # 0 lawn, 1 path, 2 water, 3 roof, 4 canopy, 5 garden

    path = site.path_distance(x, y) < site.path_width_m / 2
    colour[path] = np.array([188, 172, 146]) + rng.normal(0.0, 8.0, (path.sum(), 3))
    label[path] = 1

    water = site.in_pond(x, y)
    z[water] = site.water_level()
    colour[water] = np.array([42, 68, 84]) + rng.normal(0.0, 5.0, (water.sum(), 3))
    label[water] = 2

    roof = site.in_building(x, y)
    z[roof] = site.building_box()[5]
    colour[roof] = np.array([142, 72, 58]) + rng.normal(0.0, 6.0, (roof.sum(), 3))
    label[roof] = 3

    for x0, y0, _, x1, y1, top, kind in site.garden_boxes():
        box = (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)
        z[box] = top
        tone = {"planter": (84, 64, 46), "bench": (120, 92, 64), "kerb": (172, 168, 158)}[kind]
        colour[box] = np.array(tone) + rng.normal(0.0, 6.0, (box.sum(), 3))
        label[box] = 5

    for tree in site.trees:
        d2 = (x - tree.x) ** 2 + (y - tree.y) ** 2
        # Most beams inside the drip line hit the crown; gaps let the rest reach the ground.
        hit = (d2 < tree.crown_radius_m**2) & (rng.uniform(size=n) < 0.85) & ~roof
        crown_base = site.ground_z(np.array([tree.x]), np.array([tree.y]))[0] + 0.45 * tree.height_m
        depth = 0.55 * tree.height_m
        z[hit] = crown_base + depth * np.sqrt(np.clip(1.0 - d2[hit] / tree.crown_radius_m**2, 0, 1))
        shade = rng.uniform(0.75, 1.1, hit.sum())[:, None]
        colour[hit] = np.array([52, 98, 40]) * shade + rng.normal(0.0, 6.0, (hit.sum(), 3))
        label[hit] = 4

    # Open water returns few echoes: keep one in seven.
    keep = ~water | (rng.uniform(size=n) < 1.0 / 7.0)
    x, y, z, colour, label = x[keep], y[keep], z[keep], colour[keep], label[keep]
    # The scanner sweeps to either side of the flight line, so vertical faces take returns too,
    # fewer than open ground (the beams meet them at a grazing angle).
    sides = _vertical_returns(site, rng, SIDE_SHARE * density_per_m2)
    x, y, z = (np.concatenate([a, b]) for a, b in zip((x, y, z), sides[:3]))
    colour = np.concatenate([colour, sides[3]])
    label = np.concatenate([label, sides[4]])
    # A LiDAR file lists its points in the order they were measured: scan line after scan line
    # (0.25 m apart along the flight), each swept across the site, alternating direction.
    line = np.floor(y / 0.25).astype(np.int64)
    across = np.where(line % 2 == 0, x, -x)
    order = np.lexsort((across, line))
    x, y, z, colour, label = x[order], y[order], z[order], colour[order], label[order]
    z = z + rng.normal(0.0, 0.02, z.shape)  # ranging noise of a survey-grade drone LiDAR

    points = np.stack([x, y, z], axis=1).astype(np.float32)
    colors = np.clip(np.round(colour), 0, 255).astype(np.uint8)
    cloud = _native.PointCloud(points, colors=colors, origin=SITE_ORIGIN)
    lidar_path = out / "drone_lidar.ply"
    options = _native.PlyWriteOptions()
    options.comment = f"Verdant demo park, simulated drone LiDAR, seed {seed}, {CRS}"
    _native.write_ply(cloud, str(lidar_path), options)

    classes = ["lawn", "path", "water", "roof", "canopy", "garden"]
    truth = site.truth() | {
        "seed": seed,
        "density_per_m2": density_per_m2,
        "points_per_class": {name: int((label == i).sum()) for i, name in enumerate(classes)},
    }
    write_json(out / "site_truth.json", truth)
    write_json(out / "site_plan.geojson", site.site_plan())
    terrain_truth = out / "terrain_truth.ply"
    truth_cloud = site.true_surface(spacing_m=0.5)
    options = _native.PlyWriteOptions()
    options.comment = f"Verdant demo park, the true ground surface (water level over the pond), {CRS}"
    _native.write_ply(truth_cloud, str(terrain_truth), options)
    walk = None
    if kinect_frames:
        from .demo_kinect import generate_walk

        walk = generate_walk(out / "kinect_walk", site, SITE_ORIGIN, kinect_frames, seed,
                             kinect_span)
    return {
        "kinect_walk": walk,
        "lidar": str(lidar_path),
        "truth": str(out / "site_truth.json"),
        "terrain_truth": str(terrain_truth),
        "site_plan": str(out / "site_plan.geojson"),
        "points": len(cloud),
        "crs": CRS,
        "origin": list(SITE_ORIGIN),
        "seed": seed,
        "points_per_class": truth["points_per_class"],
    }


def truth_labels(zones: dict[str, Any], truth: dict[str, Any]) -> np.ndarray:
    """The demo park's true zone of every cell of a zones document (as read by
    ``site.read_zones``): -1 beyond the park. For scoring the site classifier."""
    from . import site as site_stage

    grid = zones["_grid"]
    h, w = grid.shape
    cell = float(zones["cell_size"])
    ox, oy = zones["origin"][0] - truth["origin"][0], zones["origin"][1] - truth["origin"][1]
    rows, cols = np.mgrid[0:h, 0:w]
    x, y = ox + (cols + 0.5) * cell, oy + (rows + 0.5) * cell
    park = DemoSite()
    label = {name: i for i, name in enumerate(site_stage.LABELS)}
    out = np.full(grid.shape, -1)
    inside = (x >= 0) & (y >= 0) & (x <= park.width_m) & (y <= park.depth_m)
    out[inside] = label["lawn"]
    out[inside & (park.path_distance(x, y) < park.path_width_m / 2)] = label["path"]
    out[inside & (park._pond_r(x, y) < 1.0)] = label["water"]
    out[park.in_building(x, y)] = label["building"]
    out[park.in_hardscape(x, y)] = label["paving"]
    return out


def describe(summary: dict[str, Any]) -> str:
    classes = ", ".join(f"{k} {v}" for k, v in summary["points_per_class"].items())
    text = f"{summary['lidar']}: {summary['points']} points ({classes}); {summary['crs']}"
    walk = summary.get("kinect_walk")
    if walk:
        text += (f"\n{walk['folder']}: {walk['frames']} Azure Kinect frames (depth "
                 f"{walk['depth_size'][0]}x{walk['depth_size'][1]}, colour "
                 f"{walk['color_size'][0]}x{walk['color_size'][1]}) with their true poses")
    return text


__all__ = ["DemoSite", "generate", "describe", "truth_labels"]
