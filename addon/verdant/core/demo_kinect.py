# SPDX-License-Identifier: GPL-3.0-or-later
"""A simulated Azure Kinect DK walk through the demo park's entrance garden.

The camera is carried at chest height along the garden walk toward the building's door, looking
ahead and down and sweeping left and right, the way a designer records the detail a drone pass
misses (the planters' sides, the kerbs, the bench, the wall). Each frame is ray-cast against the same park
that the drone survey samples (:class:`~verdant.core.demo_site.DemoSite`), so the two surveys
agree where they overlap, and is written the way the device's recorder and the Sensor SDK give
it:

* depth in the NFOV unbinned mode: 640 x 576 pixels, a 75 x 65 degree field of view, 0.5 to
  3.86 m of range, 16-bit millimetres (Azure Kinect DK hardware specification);
* time-of-flight noise whose standard deviation grows with the square of the distance
  (:func:`noise_sigma_m`); no return from
  open water (the beam reflects away); pixels missing beyond the range and in the corners the
  NFOV illumination does not reach; flying pixels (a mix of foreground and background) and
  drop-outs where depth jumps at an edge;
* colour from the separate RGB camera in its 720p mode (1280 x 720, 90 x 59 degrees), mounted
  about 32 mm to the side with the depth camera tilted 6 degrees down from it, so ingest must
  register depth to colour;
* a ``calibration.json`` in the device's own format (``CalibrationInformation``, normalised
  Brown-Conrady parameters, the colour camera's ``Rt``), and the true pose of every frame
  (``groundtruth.txt``, camera to world in survey coordinates), in a TUM RGB-D folder.

``placement.json`` is the rough pose of the first frame a surveyor would have (a GNSS fix and a
compass heading: decimetres and degrees off); registration starts from it.
"""

from __future__ import annotations

import math
import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from .files import write_json, write_text
from .native import _native

DEPTH_SIZE = (640, 576)
DEPTH_FOV_DEG = (75.0, 65.0)
DEPTH_RANGE_M = (0.5, 3.86)
COLOR_SIZE = (1280, 720)
COLOR_FOV_DEG = (90.0, 59.0)
# Depth camera in the colour camera's frame: 6 degrees down, 32 mm across (device drawings).
DEPTH_TILT_DEG = 6.0
COLOR_FROM_DEPTH_T = (-0.032, -0.002, 0.004)
FRAME_INTERVAL_S = 0.2  # a 5 fps recording, or a 30 fps one kept every sixth frame
T_MAX = 6.0  # rays are followed this far (camera depth, metres): beyond the sensor's range

# Surfaces a ray can hit.
NOTHING, LAWN, PATH, WATER, WALL, ROOF, PLANTER_SIDE, SOIL, BARK, FOLIAGE, BENCH, METAL = range(12)
ALBEDO = {
    PATH: (188, 172, 146), WATER: (42, 68, 84), WALL: (166, 96, 74), ROOF: (142, 72, 58),
    PLANTER_SIDE: (172, 168, 158), SOIL: (84, 64, 46), BARK: (98, 80, 62),
    FOLIAGE: (52, 98, 40), BENCH: (120, 92, 64), METAL: (58, 62, 66), NOTHING: (205, 218, 236),
}


def intrinsics(size: tuple[int, int], fov_deg: tuple[float, float]) -> tuple[float, ...]:
    """fx, fy, cx, cy of a pinhole camera with that image size and field of view, with pixel
    centres at integer coordinates."""
    w, h = size
    fx = (w / 2) / math.tan(math.radians(fov_deg[0]) / 2)
    fy = (h / 2) / math.tan(math.radians(fov_deg[1]) / 2)
    return fx, fy, (w - 1) / 2, (h - 1) / 2


def noise_sigma_m(depth_m: np.ndarray) -> np.ndarray:
    """Standard deviation of the time-of-flight depth: the returned light falls with the square
    of the range, and the noise grows with it (0.5 mm + 0.5 mm/m^2: about 1 mm at 1 m and 2.5 mm
    at 2 m as measured by Tolgyessy et al. 2021, 8 mm at the 3.86 m limit, within the
    specification's 17 mm)."""
    return 0.0005 + 0.0005 * depth_m * depth_m


def _rot_x(deg: float) -> np.ndarray:
    a = math.radians(deg)
    return np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])


def color_from_depth() -> np.ndarray:
    """T_color_depth: a point of the depth camera's frame in the colour camera's."""
    T = np.eye(4)
    # The depth camera looks 6 degrees further down: its optical axis (0, 0, 1) is, in the colour
    # frame (y down), tilted toward +y.
    T[:3, :3] = _rot_x(-DEPTH_TILT_DEG)
    T[:3, 3] = COLOR_FROM_DEPTH_T
    return T


def calibration_json() -> dict[str, Any]:
    """The device calibration as the Azure Kinect stores it (the recorder's attachment and
    ``k4a_device_get_raw_calibration``): intrinsics normalised by the sensor's full mode."""
    fx, fy, cx, cy = intrinsics(DEPTH_SIZE, DEPTH_FOV_DEG)
    # NFOV unbinned is a 640 x 576 crop at (192, 180) of the 1024 x 1024 sensor, and the SDK's
    # parameters put pixel centres at +0.5 (native/src/io/rgbd.cpp undoes both).
    depth = [(cx + 0.5 + 192) / 1024, (cy + 0.5 + 180) / 1024, fx / 1024, fy / 1024]
    cfx, cfy, ccx, ccy = intrinsics(COLOR_SIZE, COLOR_FOV_DEG)
    # 720p is the 4096 x 3072 sensor scaled to 1280 x 960, then 120 rows cut at top and bottom.
    color = [(ccx + 0.5) / 1280, (ccy + 0.5 + 120) / 960, cfx / 1280, cfy / 960]
    T = color_from_depth()

    def camera(location, params, width, height, R, t):
        return {"Location": location, "Purpose": "CALIBRATION_CameraPurpose" + (
                    "Depth" if location.endswith("D0") else "PhotoVideo"),
                "SensorWidth": width, "SensorHeight": height, "MetricRadius": 1.7,
                "Intrinsics": {"ModelType": "CALIBRATION_LensDistortionModelBrownConrady",
                               "ModelParameterCount": 14,
                               "ModelParameters": params + [0.0] * 10},
                "Rt": {"Rotation": [float(v) for v in np.asarray(R).ravel()],
                       "Translation": [float(v) for v in t]}}

    return {"CalibrationInformation": {
        "Cameras": [camera("CALIBRATION_CameraLocationD0", depth, 1024, 1024, np.eye(3),
                           (0.0, 0.0, 0.0)),
                    camera("CALIBRATION_CameraLocationPV0", color, 4096, 3072, T[:3, :3],
                           T[:3, 3])],
        "Metadata": {"SerialId": "verdant-demo", "Version": {"Major": 1, "Minor": 2}}}}


def walk_poses(site: Any, frames: int, span: float = 1.0) -> list[np.ndarray]:
    """T_world_camera (site coordinates) of each frame: up the garden walk toward the door,
    1.3 m above the ground, 40 degrees down, turning 30 degrees to the left and to the right;
    ``span`` < 1 walks only that first share of the way."""
    poses = []
    for k in range(frames):
        s = span * k / max(frames - 1, 1)
        x = 9.5 + 0.15 * math.sin(3 * math.pi * s)
        y = 14.5 + 6.0 * s
        z = float(site.ground_z(np.array([x]), np.array([y]))[0]) + 1.3 + 0.02 * math.sin(9 * s)
        heading = math.radians(90.0 + 30.0 * math.sin(2 * math.pi * s))
        pitch = math.radians(40.0 + 5.0 * math.sin(2 * math.pi * s + 0.5))
        roll = math.radians(2.0 * math.sin(5 * math.pi * s))
        forward = np.array([math.cos(pitch) * math.cos(heading),
                            math.cos(pitch) * math.sin(heading), -math.sin(pitch)])
        right = np.array([math.sin(heading), -math.cos(heading), 0.0])
        down = np.cross(forward, right)
        R = np.stack([right, down, forward], axis=1)
        R = R @ np.array([[math.cos(roll), -math.sin(roll), 0],
                          [math.sin(roll), math.cos(roll), 0], [0, 0, 1]])
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = (x, y, z)
        poses.append(T)
    return poses


class RayCaster:
    """The park as surfaces: the terrain height field and its pond, the building, the garden's
    planters, kerbs, bench, bollards and lamp post, and the trees (trunk cylinders under
    ellipsoid crowns)."""

    def __init__(self, site: Any):
        self.site = site
        self.boxes = [(*site.building_box(), WALL, ROOF)]
        tops = {"planter": SOIL, "bench": BENCH, "kerb": PLANTER_SIDE}
        self.boxes += [(*box[:6], PLANTER_SIDE, tops[box[6]]) for box in site.garden_boxes()]
        # Vertical cylinders: x, y, radius, bottom, top, surface.
        self.cylinders = []
        for x, y in site.bollards:
            g = self._ground(x, y)
            self.cylinders.append((x, y, 0.1, g - 0.5, g + 0.9, METAL))
        g = self._ground(*site.lamp)
        self.cylinders.append((*site.lamp, 0.07, g - 0.5, g + 3.5, METAL))
        for tree in site.trees:
            g = self._ground(tree.x, tree.y)
            self.cylinders.append((tree.x, tree.y, tree.trunk_diameter_m / 2, g - 0.5,
                                   g + 0.65 * tree.height_m, BARK))

    def _ground(self, x: float, y: float) -> float:
        return float(self.site.ground_z(np.array([x]), np.array([y]))[0])

    def cast(self, origin: np.ndarray, dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The parameter t (camera depth where dirs have a camera z of 1) and the surface hit by
        each ray from ``origin`` along ``dirs`` (N, 3, world)."""
        n = len(dirs)
        t_hit = np.full(n, np.inf)
        what = np.full(n, NOTHING, dtype=np.int8)
        self._terrain(origin, dirs, t_hit, what)
        # Nothing farther than the longest ray can be hit.
        reach = T_MAX * float(np.sqrt((dirs * dirs).sum(1)).max())
        for box in self.boxes:
            nearest = np.clip(origin[:2], box[0:2], box[3:5])
            if np.hypot(*(nearest - origin[:2])) < reach:
                self._box(origin, dirs, box, t_hit, what)
        for tree in self.site.trees:
            if math.hypot(tree.x - origin[0], tree.y - origin[1]) < reach + tree.crown_radius_m:
                self._crown(origin, dirs, tree, t_hit, what)
        for cylinder in self.cylinders:
            if math.hypot(cylinder[0] - origin[0], cylinder[1] - origin[1]) < reach + cylinder[2]:
                self._cylinder(origin, dirs, cylinder, t_hit, what)
        return t_hit, what

    def _terrain(self, o, d, t_hit, what):
        site = self.site

        def above(t):
            x, y = o[0] + t * d[:, 0], o[1] + t * d[:, 1]
            return o[2] + t * d[:, 2] - site.ground_z(x, y)

        # The ground is gentle and the rays that reach it within range look well down, so the
        # secant method from the hit on the level plane under the camera converges in a few
        # steps; rays that do not meet the ground within T_MAX are dropped by the final test.
        with np.errstate(divide="ignore", invalid="ignore"):
            level = float(site.ground_z(np.array([o[0]]), np.array([o[1]]))[0])
            t0 = np.clip((level - o[2]) / d[:, 2], 0.0, T_MAX)
            t0 = np.where(np.isfinite(t0), t0, T_MAX)
            f0 = above(t0)
            t1 = np.clip(t0 - f0 / np.where(d[:, 2] < -1e-6, d[:, 2], -1e-6), 0.0, 2 * T_MAX)
            f1 = above(t1)
            for _ in range(4):
                slope = (f1 - f0) / (t1 - t0)
                step = np.where(np.abs(t1 - t0) > 1e-7, f1 / slope, 0.0)
                t0, f0 = t1, f1
                t1 = np.clip(t1 - np.where(np.isfinite(step), step, 0.0), 0.0, 2 * T_MAX)
                f1 = above(t1)
        hits = (np.abs(f1) < 1e-4) & (t1 > 0) & (t1 <= T_MAX) & (d[:, 2] < 0)
        t = np.where(hits, t1, np.inf)
        x, y = o[0] + t * d[:, 0], o[1] + t * d[:, 1]
        inside = hits & (x >= 0) & (y >= 0) & (x <= site.width_m) & (y <= site.depth_m)
        t = np.where(inside, t, np.inf)
        x, y = np.where(inside, x, 0.0), np.where(inside, y, 0.0)
        surface = np.where(site.path_distance(x, y) < site.path_width_m / 2, PATH, LAWN)
        # Over the pond the water surface lies above the basin's floor.
        with np.errstate(divide="ignore", invalid="ignore"):
            t_water = (site.water_level() - o[2]) / d[:, 2]
        wx, wy = o[0] + t_water * d[:, 0], o[1] + t_water * d[:, 1]
        on_water = inside & (t_water > 0) & (t_water <= t) & site.in_pond(wx, wy)
        t = np.where(on_water, t_water, t)
        surface = np.where(on_water, WATER, surface)
        closer = t < t_hit
        t_hit[closer] = t[closer]
        what[closer] = surface[closer]

    @staticmethod
    def _box(o, d, box, t_hit, what):
        x0, y0, z0, x1, y1, z1, side, top = box
        with np.errstate(divide="ignore", invalid="ignore"):
            near = np.full(len(d), -np.inf)
            far = np.full(len(d), np.inf)
            entering = np.zeros(len(d), dtype=np.int8)
            for axis, (a, b) in enumerate(((x0, x1), (y0, y1), (z0, z1))):
                inv = 1.0 / d[:, axis]
                ta, tb = (a - o[axis]) * inv, (b - o[axis]) * inv
                t_in, t_out = np.minimum(ta, tb), np.maximum(ta, tb)
                # A ray parallel to the slab is inside it everywhere or nowhere.
                parallel = d[:, axis] == 0
                inside = (o[axis] >= a) & (o[axis] <= b)
                t_in = np.where(parallel, np.where(inside, -np.inf, np.inf), t_in)
                t_out = np.where(parallel, np.where(inside, np.inf, -np.inf), t_out)
                entering = np.where(t_in > near, axis, entering)
                near = np.maximum(near, t_in)
                far = np.minimum(far, t_out)
        hit = (near <= far) & (near > 0) & (near < t_hit)
        t_hit[hit] = near[hit]
        what[hit] = np.where(entering[hit] == 2, top, side)

    def _crown(self, o, d, tree, t_hit, what):
        crown_base = self._ground(tree.x, tree.y) + 0.45 * tree.height_m
        # An ellipsoid whose top is the drone survey's crown top.
        centre = np.array([tree.x, tree.y, crown_base + 0.15 * tree.height_m])
        radii = np.array([tree.crown_radius_m, tree.crown_radius_m, 0.4 * tree.height_m])
        q, v = (o - centre) / radii, d / radii
        t = _first_root((v * v).sum(1), 2 * (q * v).sum(1), float((q * q).sum()) - 1)
        hit = t < t_hit
        t_hit[hit] = t[hit]
        what[hit] = FOLIAGE

    @staticmethod
    def _cylinder(o, d, cylinder, t_hit, what):
        x, y, r, z0, z1, surface = cylinder
        qx, qy = o[0] - x, o[1] - y
        t = _first_root(d[:, 0] ** 2 + d[:, 1] ** 2, 2 * (qx * d[:, 0] + qy * d[:, 1]),
                        qx * qx + qy * qy - r * r)
        z = o[2] + t * d[:, 2]
        t = np.where((z >= z0) & (z <= z1), t, np.inf)
        # The top, seen from above.
        with np.errstate(divide="ignore", invalid="ignore"):
            t_cap = (z1 - o[2]) / d[:, 2]
        cx, cy = qx + t_cap * d[:, 0], qy + t_cap * d[:, 1]
        t_cap = np.where((t_cap > 0) & (cx * cx + cy * cy <= r * r), t_cap, np.inf)
        t = np.minimum(t, t_cap)
        hit = t < t_hit
        t_hit[hit] = t[hit]
        what[hit] = surface


def _first_root(a: np.ndarray, b: np.ndarray, c: float | np.ndarray) -> np.ndarray:
    """The smallest positive root of a t^2 + b t + c = 0 per ray (inf where none)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        disc = b * b - 4 * a * c
        root = np.sqrt(np.where(disc >= 0, disc, np.nan))
        t0, t1 = (-b - root) / (2 * a), (-b + root) / (2 * a)
    t = np.where(t0 > 1e-9, t0, np.where(t1 > 1e-9, t1, np.inf))
    return np.where(np.isfinite(t), t, np.inf)


def _rays(size: tuple[int, int], K: tuple[float, ...]) -> np.ndarray:
    w, h = size
    fx, fy, cx, cy = K
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    return np.stack([(u - cx) / fx, (v - cy) / fy, np.ones_like(u)], axis=-1).reshape(-1, 3)


def _colour(site: Any, points: np.ndarray, what: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    from .demo_site import lawn_albedo

    out = np.empty((len(points), 3))
    for surface, albedo in ALBEDO.items():
        out[what == surface] = albedo
    lawn = what == LAWN
    out[lawn] = lawn_albedo(points[lawn, 0], points[lawn, 1])
    leaves = what == FOLIAGE
    out[leaves] *= rng.uniform(0.75, 1.1, leaves.sum())[:, None]
    return np.clip(out + rng.normal(0.0, 5.0, out.shape), 0, 255).astype(np.uint8)


def render_frame(caster: RayCaster, T_world_depth: np.ndarray, rng: np.random.Generator
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The depth image (uint16 millimetres, 0 where invalid) and the colour image of one frame."""
    w, h = DEPTH_SIZE
    K = intrinsics(DEPTH_SIZE, DEPTH_FOV_DEG)
    R, o = T_world_depth[:3, :3], T_world_depth[:3, 3]
    t, what = caster.cast(o, _rays(DEPTH_SIZE, K) @ R.T)
    depth = t.reshape(h, w)
    kind = what.reshape(h, w)
    valid = np.isfinite(depth) & (kind != WATER) & (kind != NOTHING)
    valid &= (depth >= DEPTH_RANGE_M[0]) & (depth <= DEPTH_RANGE_M[1])
    # The NFOV illumination leaves the image's corners dark.
    u, v = np.meshgrid(np.linspace(-1, 1, w), np.linspace(-1, 1, h))
    valid &= np.abs(u) + np.abs(v) < 1.55
    noisy = np.where(valid, depth, 0.0)
    noisy = np.where(valid, noisy + rng.normal(0.0, 1.0, noisy.shape) * noise_sigma_m(noisy), 0.0)
    # Where depth jumps, a pixel straddling the edge mixes both surfaces (a flying pixel) or
    # returns nothing.
    padded = np.pad(np.where(valid, depth, 0.0), 1, mode="edge")
    neighbours = np.stack([padded[1:-1, :-2], padded[1:-1, 2:], padded[:-2, 1:-1], padded[2:, 1:-1]])
    farther = neighbours.max(axis=0)
    edge = valid & (farther > np.where(valid, depth, np.inf) * 1.08)
    mix = rng.uniform(size=depth.shape)
    flying = edge & (mix < 0.5)
    near = np.where(valid, depth, 0.0)
    noisy = np.where(flying, near + rng.uniform(0.2, 0.8, depth.shape) * (farther - near), noisy)
    noisy[edge & ~flying] = 0.0
    noisy[rng.uniform(size=depth.shape) < 0.003] = 0.0
    depth_mm = np.clip(np.round(noisy * 1000.0), 0, 65535).astype(np.uint16)

    # The colour camera sees the same surfaces from 32 mm away and 6 degrees up.
    T_world_color = T_world_depth @ np.linalg.inv(color_from_depth())
    Rc, oc = T_world_color[:3, :3], T_world_color[:3, 3]
    rays = _rays(COLOR_SIZE, intrinsics(COLOR_SIZE, COLOR_FOV_DEG)) @ Rc.T
    tc, whatc = caster.cast(oc, rays)
    tc = np.where(np.isfinite(tc), tc, 0.0)
    points = oc + tc[:, None] * rays
    colour = _colour(caster.site, points, whatc, rng).reshape(COLOR_SIZE[1], COLOR_SIZE[0], 3)
    return depth_mm, colour


def _tum_pose(T: np.ndarray, origin: tuple[float, float, float]) -> str:
    R = T[:3, :3]
    # Shepperd's method: the quaternion from the largest of the four candidate pivots.
    tr = np.trace(R)
    if tr > 0:
        s = 2 * math.sqrt(1 + tr)
        q = ((R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, s / 4)
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2 * math.sqrt(1 + R[i, i] - R[j, j] - R[k, k])
        v = [0.0, 0.0, 0.0]
        v[i] = s / 4
        v[j] = (R[j, i] + R[i, j]) / s
        v[k] = (R[k, i] + R[i, k]) / s
        q = (*v, (R[k, j] - R[j, k]) / s)
    x, y, z = (T[:3, 3] + np.asarray(origin))
    return f"{x:.6f} {y:.6f} {z:.6f} {q[0]:.9f} {q[1]:.9f} {q[2]:.9f} {q[3]:.9f}"


def _write_frame(job: tuple[Any, np.ndarray, tuple[int, int], Path, str]) -> int:
    site, T, seed, out, stamp = job
    depth, colour = render_frame(RayCaster(site), T, np.random.default_rng(seed))
    _native.write_png(depth, str(out / "depth" / f"{stamp}.png"))
    _native.write_png(colour, str(out / "rgb" / f"{stamp}.png"))
    return int((depth > 0).sum())


def generate_walk(out_dir: str | Path, site: Any, origin: tuple[float, float, float],
                  frames: int = 40, seed: int = 7, span: float = 1.0,
                  first: int = 0, last: int | None = None) -> dict[str, Any]:
    """Write the walk as a TUM RGB-D folder; returns a summary. ``first`` > 0 or ``last`` (the
    frame after the stretch) write only the frames from ``first`` to before ``last``, the same
    bytes as in the whole walk (a stretch of it for tests)."""
    if not 2 <= frames <= 1000:
        raise ValueError(f"a walk of {frames} frames: give 2 to 1000")
    if not 0 <= first <= frames - 2:
        raise ValueError(f"a walk from frame {first} of {frames}: give 0 to {frames - 2}")
    end = frames if last is None else last
    if not first + 2 <= end <= frames:
        raise ValueError(f"a walk from frame {first} to before {end} of {frames}: give at least "
                         f"two frames, ending by {frames}")
    out = Path(out_dir)
    (out / "depth").mkdir(parents=True, exist_ok=True)
    (out / "rgb").mkdir(parents=True, exist_ok=True)
    if not 0 < span <= 1:
        raise ValueError(f"a walk span of {span}: give a share of the way in (0, 1]")
    poses = walk_poses(site, frames, span)[first:end]
    stamps = [f"{1700000000.0 + k * FRAME_INTERVAL_S:.6f}" for k in range(first, end)]
    jobs = [(site, poses[k], (seed, first + k), out, stamps[k]) for k in range(len(poses))]
    # Frames are independent: ray-cast them on every core (each is seeded by its number, so
    # the bytes do not depend on how many cores there are).
    workers = min(len(jobs), os.cpu_count() or 1)
    if workers > 1:
        with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("fork")) as pool:
            valid = sum(pool.map(_write_frame, jobs))
    else:
        valid = sum(map(_write_frame, jobs))
    depth_lines = ["# depth maps: 16-bit millimetres, 0 = no return (simulated Azure Kinect DK, "
                   "NFOV unbinned)", "# timestamp filename"]
    rgb_lines = ["# colour images: 1280x720 (720p), the RGB camera's own view", "# timestamp filename"]
    truth_lines = ["# camera (depth sensor) to world, survey coordinates (EPSG:32651)",
                   "# timestamp tx ty tz qx qy qz qw"]
    for stamp, T in zip(stamps, poses):
        depth_lines.append(f"{stamp} depth/{stamp}.png")
        rgb_lines.append(f"{stamp} rgb/{stamp}.png")
        truth_lines.append(f"{stamp} {_tum_pose(T, origin)}")
    write_text(out / "depth.txt", "\n".join(depth_lines) + "\n")
    write_text(out / "rgb.txt", "\n".join(rgb_lines) + "\n")
    write_text(out / "groundtruth.txt", "\n".join(truth_lines) + "\n")
    write_json(out / "calibration.json", calibration_json())
    # The surveyor's rough placement of the first frame: 0.4 m and 4 degrees off the truth.
    rng = np.random.default_rng([seed, 10_000])
    offset = rng.normal(0.0, 1.0, 3)
    offset = 0.4 * offset / np.linalg.norm(offset) * np.array([1.0, 1.0, 0.3])
    turn = math.radians(4.0) * (1 if rng.uniform() < 0.5 else -1)
    yaw = np.array([[math.cos(turn), -math.sin(turn), 0], [math.sin(turn), math.cos(turn), 0],
                    [0, 0, 1]])
    placed = np.eye(4)
    placed[:3, :3] = yaw @ poses[0][:3, :3]
    placed[:3, 3] = poses[0][:3, 3] + offset + np.asarray(origin)
    write_json(out / "placement.json", {
        "T_world_frame": placed.tolist(), "frame": 0, "crs": "EPSG:32651",
        "note": "approximate pose of the first frame (GNSS fix and compass heading)"})
    return {"folder": str(out), "frames": len(poses), "valid_depth_pixels": valid,
            "depth_size": list(DEPTH_SIZE), "color_size": list(COLOR_SIZE)}


__all__ = ["generate_walk", "render_frame", "walk_poses", "calibration_json", "RayCaster",
           "intrinsics", "color_from_depth"]
