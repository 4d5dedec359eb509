# SPDX-License-Identifier: GPL-3.0-or-later
"""The pipeline: the stages of DESIGN.md, run in order for the sections a scene file has.

Each stage defines its scene section here, next to the function that runs it, so the schema and
the stage cannot drift apart. ``bin/verdant run``, the add-on and batch scripts all call
:func:`run`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from . import assets
from . import ingest as ingest_stage
from .files import write_json
from .native import _native
from .errors import SceneError
from . import cad as cad_stage
from . import layout as layout_stage
from . import plants as plants_stage
from . import site as site_stage
from . import preprocess
from . import report as report_md
from . import surface as surface_stage
from .errors import VerdantError
from .scene import (BOOL, CHOICE, FLOAT, FLOATS, INPUT_FILES, INT, PATH, STR, Key, Scene,
                    define_section)

Log = Callable[[str], None]


@dataclass(frozen=True)
class Stage:
    name: str
    run: Callable[[Scene, Path, Log], dict[str, Any]]


_ingest_defaults = ingest_stage.default_options()
define_section(
    "ingest",
    "Scans to read. Each input is written to `ingest/<name>.ply` with its float64 origin.",
    [
        Key("inputs", INPUT_FILES,
            doc="PLY, PCD, LAS or text (XYZ/CSV) files, relative to the scene file"),
        Key("format", CHOICE, _ingest_defaults["format"], "file format; auto reads the content",
            choices=("auto", "ply", "pcd", "las", "text")),
        Key("columns", STR, _ingest_defaults["columns"],
            "columns of text inputs, e.g. \"x,y,z,r,g,b\"; empty: their header or the usual "
            "layouts"),
        Key("drop_non_finite", BOOL, _ingest_defaults["drop_non_finite"],
            "drop points with NaN or infinite coordinates"),
        Key("units", CHOICE, _ingest_defaults["units"],
            "units of the input coordinates; auto takes them from the file's CRS; known units "
            "are converted to metres", choices=tuple(ingest_stage.UNITS_TO_METRES)),
        Key("crs", STR, _ingest_defaults["crs"],
            "reproject to this CRS (EPSG:N or WKT) through PROJ; empty keeps the input's"),
        Key("source_crs", STR, _ingest_defaults["source_crs"],
            "the inputs' CRS when the files do not say; empty takes it from the files"),
        Key("crop_box", FLOATS, _ingest_defaults["crop_box"],
            "keep only points inside [xmin, ymin, zmin, xmax, ymax, zmax] (absolute, after unit "
            "conversion); empty keeps all"),
        Key("outliers", CHOICE, _ingest_defaults["outliers"],
            "outlier removal: statistical (mean k-neighbour distance) or radius",
            choices=preprocess.OUTLIER_METHODS),
        Key("outlier_neighbours", INT, _ingest_defaults["outlier_neighbours"],
            "k of the statistical filter", minimum=1, maximum=1000),
        Key("outlier_std_ratio", FLOAT, _ingest_defaults["outlier_std_ratio"],
            "the statistical filter removes points beyond mean + ratio * std", minimum=0,
            maximum=100),
        Key("outlier_radius_m", FLOAT, _ingest_defaults["outlier_radius_m"],
            "radius of the radius filter", minimum=1e-9, maximum=1e6),
        Key("outlier_min_neighbours", INT, _ingest_defaults["outlier_min_neighbours"],
            "neighbours the radius filter asks for", minimum=1, maximum=1000),
        Key("voxel_size_m", FLOAT, _ingest_defaults["voxel_size_m"],
            "voxel-grid downsampling to one centroid per voxel; 0 keeps every point", minimum=0,
            maximum=1e6),
        Key("normals", CHOICE, _ingest_defaults["normals"],
            "keep the file's normals, or estimate them by PCA (Eq. 7)", choices=preprocess.NORMAL_MODES),
        Key("normal_neighbours", INT, _ingest_defaults["normal_neighbours"],
            "k of the PCA normals", minimum=3, maximum=1000),
        Key("normal_orientation", CHOICE, _ingest_defaults["normal_orientation"],
            "which way normals face: toward the sensor, up (terrain), propagated, or auto",
            choices=preprocess.ORIENTATIONS),
        Key("ground", CHOICE, _ingest_defaults["ground"],
            "keep the file's classes, or label ground (2) and the rest (1) with SMRF",
            choices=preprocess.GROUND_MODES),
        Key("encoding", CHOICE, _ingest_defaults["encoding"], "encoding of the written PLY",
            choices=("binary_little_endian", "binary_big_endian", "ascii")),
    ],
)


def _unique_names(paths: list[Path]) -> list[str]:
    names: list[str] = []
    for path in paths:
        stem, n = path.stem, 2
        name = stem
        while name in names:
            name, n = f"{stem}_{n}", n + 1
        names.append(name)
    return names


def _run_ingest(scene: Scene, out_dir: Path, log: Log) -> dict[str, Any]:
    section = scene.section("ingest")
    options = {key: section[key] for key in _ingest_defaults}
    out_dir.mkdir(parents=True, exist_ok=True)
    write_json(out_dir / "options.json", scene.effective()["ingest"])
    clouds = []
    inputs: list[Path] = section["inputs"]
    for index, (path, name) in enumerate(zip(inputs, _unique_names(inputs)), start=1):
        report = ingest_stage.ingest_file(path, out_dir / f"{name}.ply", options)
        log(f"  ingest [{index}/{len(inputs)}] {path.name}: {report['points']} points"
            f" -> {out_dir.name}/{name}.ply ({report['timings_ms']['total']:.0f} ms)")
        clouds.append(report)
    return {"clouds": clouds, "points": sum(c["points"] for c in clouds)}


define_section(
    "register",
    "An RGB-D walk (or a series of scans) registered into one cloud with no initial guesses "
    "(`register --sequence`), then fused with the first [ingest] cloud from a rough placement "
    "of its first frame: `register/<name>.ply` in survey coordinates, used by [mesh]. A fusion "
    "that does not converge is not used: the walk is written where the placement puts it "
    "(`register/<name>.placed.ply`), left out of the terrain, and the report says so. When the "
    "frames come with true poses (TUM `groundtruth.txt`), the report gives the error of every "
    "pose against them.",
    [
        Key("sequence", PATH, doc="a folder of RGB-D frames (TUM, numbered or grabber layout), "
            "an Azure Kinect / Orbbec Femto recording (.mkv), or a folder of clouds written by "
            "`ingest SEQUENCE --out-dir`, relative to the scene file"),
        Key("placement", PATH, doc="JSON with `T_world_frame`: the rough pose (4x4, survey "
            "coordinates) of the first frame, e.g. a GNSS fix and a compass heading"),
        Key("method", CHOICE, "ndt-trimmed-icp", "registration method of every pair and of the "
            "fusion", choices=("ndt-trimmed-icp", "ndt-icp", "icp")),
        Key("voxel_size_m", FLOAT, 0.0, "voxel grid of the walk's pairs; 0: three times the first "
            "frame's point spacing", minimum=0, maximum=100),
        Key("fusion_voxel_size_m", FLOAT, 0.0, "voxel grid of the fusion onto the survey; 0: three "
            "times the survey's point spacing", minimum=0, maximum=100),
        Key("merged_voxel_size_m", FLOAT, 0.02, "voxel grid of the written walk cloud; 0 keeps "
            "every point", minimum=0, maximum=100),
    ],
)


def _run_register(scene: Scene, out_dir: Path, log: Log) -> dict[str, Any]:
    import json

    import numpy as np

    from . import registration as reg

    section = scene.section("register")
    where = scene.path or "scene"
    if not scene.has("ingest"):
        raise SceneError(f"{where}: [register] fuses the walk with a survey: add an [ingest] section")
    folder, placement_file = section["sequence"], section["placement"]
    from . import rgbd

    if not (folder.is_dir() or rgbd.is_recording(folder)):
        raise SceneError(f"{where}: [register] sequence {folder} is not a folder of frames or a "
                         "recording (.mkv)")
    try:
        placement = np.array(json.loads(placement_file.read_text())["T_world_frame"], dtype=float)
        if placement.shape != (4, 4):
            raise ValueError("T_world_frame is not 4x4")
    except (OSError, ValueError, KeyError, TypeError) as error:
        raise SceneError(f"{where}: [register] placement {placement_file}: {error}; give a JSON "
                         "file with T_world_frame, a 4x4 matrix") from error
    out_dir.mkdir(parents=True, exist_ok=True)
    write_json(out_dir / "options.json", scene.effective()["register"])
    started = time.perf_counter()
    clouds, names, truth = reg.load_sequence([folder], log=lambda m: log(f"  {m}"))
    read_ms = (time.perf_counter() - started) * 1e3
    if len(clouds) < 2:
        raise SceneError(f"{where}: [register] {folder} holds {len(clouds)} frame; a walk needs two")
    options = {"method": section["method"], "voxel_size_m": section["voxel_size_m"]}
    walk = reg.register_sequence(clouds, names, options, None, lambda m: None)
    pose_graph = walk["pose_graph"]
    log(f"  {len(clouds)} frames registered ({read_ms:.0f} ms to read, "
        f"{walk['timings_ms']['total']:.0f} ms); pose graph of {pose_graph['edges']} pairs: "
        f"{pose_graph['stop_reason']}")
    # The walk in its first frame's coordinates, then onto the survey from the placement.
    merged, _dropped = reg.merge_posed(clouds, walk["poses"], section["merged_voxel_size_m"])
    survey_name = _unique_names(scene.section("ingest")["inputs"])[0]
    survey, _ = _native.read_cloud(str(out_dir.parent / "ingest" / f"{survey_name}.ply"))
    # The survey is the sparser cloud: its spacing sets the grid both are compared on.
    fusion_voxel = section["fusion_voxel_size_m"] or 3.0 * _native.point_spacing(survey)
    fusion_options = {"method": section["method"], "initial": placement.tolist(),
                      "voxel_size_m": fusion_voxel}
    fusion = {k: v for k, v in reg.register(merged, survey, fusion_options).items()
              if not k.startswith("_")}
    log(f"  fusion onto {survey_name}: fitness {fusion['fitness']:.3f}, RMSE "
        f"{fusion['inlier_rmse_m'] * 1e3:.1f} mm, {fusion['stop_reason']}")
    name = folder.stem if folder.is_file() else folder.name
    fused_path, placed_path = out_dir / f"{name}.ply", out_dir / f"{name}.placed.ply"
    for stale in (fused_path, placed_path):
        stale.unlink(missing_ok=True)
    # A fusion that did not meet its tolerances is not used: the walk is written where its
    # placement puts it, for inspection, and the terrain is made without it.
    fused = bool(fusion["converged"])
    T_fusion = np.array(fusion["T_target_source"]) if fused else placement
    _native.transform_cloud(merged, T_fusion)
    write = _native.PlyWriteOptions()
    write.comment = (f"{len(clouds)} frames of {name} registered and fused with {survey_name}"
                     if fused else f"{len(clouds)} frames of {name}, placed (not fused)")
    _native.write_ply(merged, str(fused_path if fused else placed_path), write)
    poses = [T_fusion @ np.array(p) for p in walk["poses"]]
    report: dict[str, Any] = {
        "sequence": str(folder), "frames": len(clouds), "points": len(merged), "fused": fused,
        "output": str(fused_path if fused else placed_path), "survey": survey_name,
        "poses": [p.tolist() for p in poses], "fusion": fusion,
        "walk": {k: walk[k] for k in ("voxel_size_m", "pose_graph", "warnings")},
        "pairs": {"kept": sum(1 for p in walk["pairs"] if p.get("kept")),
                  "tried": len(walk["pairs"]),
                  "degenerate": sum(1 for p in walk["pairs"] if p.get("kept") and p["degenerate"])},
        "warnings": list(walk["warnings"]),
        "timings_ms": {"read": round(read_ms, 3), "walk": walk["timings_ms"]["total"],
                       "fusion": fusion["timings_ms"].get("total", 0.0)},
    }
    if not fused:
        report["warnings"].append(
            f"the walk could not be fused with {survey_name} ({fusion['stop_reason']}): it is "
            f"written where its placement puts it ({placed_path.name}) and left out of the "
            "terrain; a closer placement or a survey denser than its "
            f"{_native.point_spacing(survey) * 100:.0f} cm spacing may let it fuse")
    if fusion["degenerate"]:
        report["warnings"].append("the fusion is ill-conditioned: the overlap leaves "
                                  + ", ".join(fusion["weak_directions"]) + " free")
    if all(t is not None for t in truth):
        # Against the true poses as they are, not after aligning the trajectories: the error a
        # designer sees where the walk's detail lands on the survey.
        position = [float(np.linalg.norm(p[:3, 3] - t[:3, 3])) for p, t in zip(poses, truth)]
        rotation = [reg._angle_deg(np.linalg.inv(t) @ p) for p, t in zip(poses, truth)]
        aligned = reg.absolute_trajectory_error(walk["poses"], truth)
        report["ground_truth"] = {
            "position_error_mean_m": float(np.mean(position)),
            "position_error_max_m": float(np.max(position)),
            "rotation_error_mean_deg": float(np.mean(rotation)),
            "rotation_error_max_deg": float(np.max(rotation)),
            "walk_ate_rmse_m": aligned["ate_rmse_m"], "walk_ate_max_m": aligned["ate_max_m"],
            "placement_error_m": float(np.linalg.norm(placement[:3, 3] - truth[0][:3, 3])),
            "placement_error_deg": reg._angle_deg(np.linalg.inv(truth[0]) @ placement),
        }
        g = report["ground_truth"]
        log(f"  {'fused' if fused else 'placed (not fused)'}, against the true poses: position {g['position_error_mean_m'] * 100:.1f} cm mean, "
            f"{g['position_error_max_m'] * 100:.1f} cm max; rotation {g['rotation_error_mean_deg']:.2f} "
            f"deg mean (placement was {g['placement_error_m'] * 100:.0f} cm, "
            f"{g['placement_error_deg']:.1f} deg off); the walk alone: ATE "
            f"{g['walk_ate_rmse_m'] * 100:.1f} cm")
    for warning in report["warnings"]:
        log(f"  warning: {warning}")
    write_json(out_dir / "poses.json", {"names": names, "T_world_frame": report["poses"]})
    return report


_mesh_defaults = surface_stage.default_options()
define_section(
    "mesh",
    "The surface the plants stand on, made from every ingested cloud together; written to "
    "`mesh/terrain.ply` with vertex colours, confidence and the float64 origin.",
    [
        # The scene's surface is what plants stand on: the terrain unless the scene asks for more.
        Key("method", CHOICE, "terrain",
            "terrain: a 2.5-D height field of the ground points; screened-poisson: Verdant's "
            "screened Poisson of every point (buildings and trees too); poisson, gpt, "
            "ball-pivoting: the paper's comparisons", choices=surface_stage.METHODS),
        Key("depth", INT, _mesh_defaults["depth"],
            "screened Poisson: 2^depth cells across the cloud", minimum=2,
            maximum=surface_stage.MAX_DEPTH),
        Key("trim", CHOICE, _mesh_defaults["trim"],
            "screened Poisson: auto removes the surface farther from the data than twice the "
            "local point spacing; none keeps the closed surface", choices=surface_stage.TRIM_MODES),
        Key("boundary", CHOICE, _mesh_defaults["boundary"],
            "screened Poisson: the condition at the edge of the solver's cube",
            choices=surface_stage.BOUNDARIES),
        Key("samples_per_node", FLOAT, _mesh_defaults["samples_per_node"],
            "screened Poisson: sparse points spread their normals over cells that hold this many; "
            "raise it for noisy scans", minimum=0.01, maximum=100),
        Key("screening", FLOAT, _mesh_defaults["screening"],
            "screened Poisson: weight of the points' values (Eq. 4's alpha); 0 is plain Poisson",
            minimum=0, maximum=1e4),
        Key("resolution_m", FLOAT, _mesh_defaults["resolution_m"],
            "grid step; 0: twice the ground points' median spacing", minimum=0, maximum=1e4),
        Key("ground", CHOICE, _mesh_defaults["ground"],
            "which points are ground: the cloud's class 2 (auto falls back to the ground filter), "
            "the filter, or every point", choices=surface_stage.GROUND_MODES),
        Key("max_gap_m", FLOAT, _mesh_defaults["max_gap_m"],
            "fill holes up to this far from data (0: five cells; negative: every hole)",
            minimum=-1e9, maximum=1e9),
        Key("smoothing", FLOAT, _mesh_defaults["smoothing"],
            "membrane weight against the data; 0 fits the data alone", minimum=0, maximum=1e6),
        Key("colour_neighbours", INT, _mesh_defaults["colour_neighbours"],
            "k of the colour mapping", minimum=1, maximum=1000),
        Key("reference", PATH, None, "a cloud of the true ground (metres, survey coordinates) "
            "to score the terrain against: the report gives its vertical error"),
    ],
)


def _run_mesh(scene: Scene, out_dir: Path, log: Log) -> dict[str, Any]:
    section = scene.section("mesh")
    options = {key: section[key] for key in ("method", "depth", "trim", "boundary",
                                               "samples_per_node", "screening", "resolution_m",
                                               "ground", "max_gap_m", "smoothing",
                                               "colour_neighbours")}
    if not scene.has("ingest"):
        raise SceneError(f"{scene.path or 'scene'}: [mesh] needs clouds: add an [ingest] section")
    out_dir.mkdir(parents=True, exist_ok=True)
    write_json(out_dir / "options.json", scene.effective()["mesh"])
    # The ingest stage's outputs, named as it names them.
    clouds = [out_dir.parent / "ingest" / f"{name}.ply"
              for name in _unique_names(scene.section("ingest")["inputs"])]
    if scene.has("register"):
        # The walk, when the [register] stage could fuse it with the survey.
        sequence = scene.section("register")["sequence"]
        walk = out_dir.parent / "register" / \
            f"{sequence.stem if sequence.is_file() else sequence.name}.ply"
        if walk.exists():
            clouds.append(walk)
    if len(clouds) == 1:
        source = clouds[0]
    else:
        # Several scans of one site, already in one frame (registration joins them otherwise).
        parts = [_native.read_cloud(str(p))[0] for p in clouds]
        merged, _dropped = _native.merge_clouds(parts)
        source = out_dir / "merged.ply"
        _native.write_ply(merged, str(source), _native.PlyWriteOptions())
    report = surface_stage.mesh_file(source, out_dir / "terrain.ply", options, units="m",
                                     reference=section["reference"])
    q = report["quality"]
    cells = (report["terrain"]["resolution_m"] if "terrain" in report
             else report["mesher"].get("cell_size_m"))
    detail = f" at {cells:.3g} m" if cells else ""
    log(f"  mesh {report['method']}: {report['triangles']} triangles{detail}, "
        f"mean distance {q['mean_distance_m'] * 1e3:.1f} mm, "
        f"{q['fraction_outside_support'] * 100:.1f} % outside the data "
        f"({report['timings_ms']['total']:.0f} ms)")
    if "reference" in report:
        e = report["reference"]
        log(f"  against the true ground: {e['mean_abs_error_m'] * 1e3:.1f} mm mean, "
            f"{e['p95_abs_error_m'] * 1e3:.1f} mm at the 95th percentile, "
            f"{e['max_abs_error_m'] * 1e3:.0f} mm at most ({e['covered']} of {e['points']} points)")
    for warning in report["warnings"]:
        log(f"  warning: {warning}")
    return report


def _plant_conditions(section: dict[str, Any]) -> dict[str, Any]:
    return {key: section[key] for key in plants_stage.CONDITION_KEYS}


def _check_plants(section: dict[str, Any]) -> str | None:
    try:
        plants_stage.conditions_from(_plant_conditions(section))
    except (VerdantError, ValueError) as error:
        return str(error)
    return None


_k = plants_stage.CONDITION_KEYS
_rules = plants_stage.Rules()  # the defaults, defined once there
_diversity = "-".join(f"{share * 100:g}" for share in (
    _rules.max_species_share, _rules.max_genus_share, _rules.max_family_share))
define_section(
    "plants",
    "Site conditions and planting rules: species and communities are screened and ranked "
    "from the plant database, and a mix is composed when `plants` > 0; written to "
    "`plants/plants.json`. Empty strings and zeros mean \"not given\".",
    [
        Key("zone", STR, "", _k["zone"]),
        Key("light", CHOICE, "", _k["light"], choices=("",) + plants_stage.LIGHTS),
        Key("region", STR, "", _k["region"]),
        Key("water", CHOICE, "", _k["water"],
            choices=("", "VL", "L", "M", "H", "very-low", "low", "moderate", "high")),
        Key("soil", CHOICE, "", _k["soil"], choices=("",) + plants_stage.SOILS),
        Key("ph", FLOAT, 0.0, _k["ph"] + "; 0: not given", minimum=0, maximum=11),
        Key("drought", BOOL, False, _k["drought"]),
        Key("flood", BOOL, False, _k["flood"]),
        Key("salt", BOOL, False, _k["salt"]),
        Key("habitat", CHOICE, "", _k["habitat"], choices=("",) + plants_stage.HABITATS),
        Key("forms", STR, "", _k["forms"]),
        Key("max_height_m", FLOAT, 0.0, _k["max_height_m"] + "; 0: no limit", minimum=0,
            maximum=200),
        Key("plants", INT, 0, _k["plants"], minimum=0, maximum=10_000_000),
        Key("mix_forms", STR, ",".join(_rules.mix_forms), _k["mix_forms"]),
        Key("diversity", STR, _diversity, _k["diversity"]),
        Key("native_share", FLOAT, 0.0, _k["native_share"], minimum=0, maximum=1),
        Key("budget", FLOAT, 0.0, _k["budget"] + "; 0: no limit", minimum=0, maximum=1e12),
        Key("distribution", CHOICE, _rules.distribution, _k["distribution"],
            choices=("native", "any")),
        Key("database", PATH, None, "plant database file; default: $VERDANT_PLANT_DB or the "
            "user's data folder, created from the built-in catalogue"),
    ],
    check=_check_plants,
)


def _run_plants(scene: Scene, out_dir: Path, log: Log) -> dict[str, Any]:
    section = scene.section("plants")
    site, rules = plants_stage.conditions_from(_plant_conditions(section))
    out_dir.mkdir(parents=True, exist_ok=True)
    write_json(out_dir / "options.json", scene.effective()["plants"])
    with plants_stage.open_database(section["database"]) as db:
        answer = plants_stage.query(db, site, rules)
    write_json(out_dir / "plants.json", answer)
    counts = answer["counts"]
    log(f"  plants: {counts['B_sg']} of {counts['species']} species and {counts['G_sg']} "
        f"communities suit the site")
    if not answer["species"]:
        log(f"  warning: no species suits the site; the {answer['eliminated_by']['screen']} "
            "screen eliminated the last candidates")
    if "mix" in answer:
        mix = answer["mix"]
        unmet = [c["rule"] for c in mix["checks"] if not c["met"]]
        log(f"  mix: {mix['allocated']} of {mix['plants']} plants, {len(mix['species'])} species"
            + (f"; NOT met: {', '.join(unmet)}" if unmet else "; every rule met"))
    return {"counts": counts, "species": len(answer["species"]),
            "communities": [c["key"] for c in answer["communities"]],
            "mix_met": answer["mix"]["met"] if "mix" in answer else None,
            "output": str(out_dir / "plants.json")}


_site_defaults = site_stage.default_options()
define_section(
    "site",
    "The site zones (the scene matrix M): a GeoJSON or DXF site plan rasterised to "
    "`site/zones.json` "
    "(lawn, building, water, road, path, paving, steep, outside; existing trees as points with "
    "their root protection zones).",
    [
        Key("plan", INPUT_FILES, doc="GeoJSON or DXF site plan, or a scan to classify (PLY, "
            "PCD, LAS), relative to the scene file (one file)"),
        Key("cell_size_m", FLOAT, _site_defaults["cell_size_m"], "zone cell size", minimum=0.05,
            maximum=100),
        Key("label_property", STR, _site_defaults["label_property"],
            "feature property naming the zone; empty: the first of "
            + ", ".join(site_stage.LABEL_PROPERTIES)),
        Key("layer_map", STR, _site_defaults["layer_map"],
            "DXF plans: LAYER=zone,... for layers whose names do not say their zone (names "
            "with a zone word or a CAD-standard code, L-SITE-LAWN, C-ROAD, are mapped alone)"),
        Key("units", CHOICE, _site_defaults["units"], "units of the plan; auto: from its CRS "
            "(GeoJSON) or $INSUNITS (DXF)",
            choices=("auto", "m", "ft", "us-ft")),
        Key("background", CHOICE, _site_defaults["background"],
            "zone of cells no polygon covers", choices=site_stage.LABELS),
    ],
)


def _run_site(scene: Scene, out_dir: Path, log: Log) -> dict[str, Any]:
    section = scene.section("site")
    plans = section["plan"]
    if len(plans) != 1:
        raise SceneError(f"{scene.path or 'scene'}: [site] plan takes one file, not {len(plans)}")
    out_dir.mkdir(parents=True, exist_ok=True)
    write_json(out_dir / "options.json", scene.effective()["site"])
    options = {k: section[k] for k in ("cell_size_m", "label_property", "layer_map", "units",
                                       "background")}
    report = site_stage.site_file(plans[0], out_dir / "zones.json", options)
    log(f"  {site_stage.describe(report)}")
    return report


_layout_defaults = layout_stage.default_options()
define_section(
    "layout",
    "The planting layout (paper Eqs. 8-13) on the [site] zones with the [plants] conditions and "
    "rules, set on the [mesh] terrain when there is one: `layout/layout.json` and "
    "`layout/layout.png`. The seed is the scene's.",
    [
        Key("fill_fraction", FLOAT, _layout_defaults["fill_fraction"],
            "share of the lawn the planting polygons aim to cover", minimum=0.01, maximum=1),
        Key("mean_polygon_area_m2", FLOAT, _layout_defaults["mean_polygon_area_m2"],
            "mean planting-polygon area; 0 chooses one from the lawn area", minimum=0,
            maximum=1e6),
        Key("gap_m", FLOAT, _layout_defaults["gap_m"],
            "clearance the polygons keep from one another (d of Eq. 10)", minimum=0, maximum=100),
        Key("rotations", INT, _layout_defaults["rotations"], "|Omega|: rotations a polygon may take",
            minimum=1, maximum=360),
        Key("optimise", BOOL, _layout_defaults["optimise"], "refine the heuristic layout by PSO"),
        Key("max_iterations", INT, _layout_defaults["max_iterations"], "PSO iteration cap",
            minimum=1, maximum=100000),
        Key("particles", INT, _layout_defaults["particles"], "PSO swarm size", minimum=2,
            maximum=1000),
        Key("priority_range", FLOAT, _layout_defaults["priority_range"],
            "PSO species priorities within +- this; 0 keeps the heuristic's species order",
            minimum=0, maximum=10),
    ],
)


def _run_layout(scene: Scene, out_dir: Path, log: Log) -> dict[str, Any]:
    for needed in ("site", "plants"):
        if not scene.has(needed):
            raise SceneError(f"{scene.path or 'scene'}: [layout] needs a [{needed}] section")
    section = scene.section("layout")
    out_dir.mkdir(parents=True, exist_ok=True)
    write_json(out_dir / "options.json", scene.effective()["layout"])
    options = {**dict(section), "seed": scene.values["scene"]["seed"]}
    terrain = out_dir.parent / "mesh" / "terrain.ply" if scene.has("mesh") else None
    plants_section = scene.section("plants")
    doc = layout_stage.layout_file(out_dir.parent / "site" / "zones.json", out_dir / "layout.json",
                                   _plant_conditions(plants_section), options, terrain=terrain,
                                   database=plants_section["database"])
    m = doc["metrics"]
    o = m["objective"]
    log(f"  layout: {m['polygons']['placed']} polygons, {m['trees']} trees, {m['shrubs']} shrubs, "
        f"{m['herbaceous_plants']} herbaceous plants; objective {o['heuristic']['objective']:.4f} "
        f"-> {o['final']['objective']:.4f} by PSO; rule violations {m['violations']['total']}")
    for check in m["tree_diversity"]:
        if not check["met"]:
            log(f"  warning: NOT met: {check['rule']} ({check['largest']} {check['share'] * 100:.0f} %)")
    return {"layout": str(out_dir / "layout.json"), "trees": m["trees"], "shrubs": m["shrubs"],
            "violations": m["violations"]["total"], "objective": o}


define_section(
    "cad",
    "The planting plan for CAD from the [layout]: `cad/plan.dxf` (DXF R2000) and the plant "
    "schedule `cad/schedule.csv`.",
    [
        Key("project", STR, "", "project name in the title block; empty: the scene's name"),
        Key("scale", FLOAT, 500.0, "sheet scale 1:N (sets the lettering size)", minimum=1,
            maximum=1e6),
        Key("per_area", BOOL, False, "the CSV schedule per planting area"),
    ],
)


def _run_cad(scene: Scene, out_dir: Path, log: Log) -> dict[str, Any]:
    if not scene.has("layout"):
        raise SceneError(f"{scene.path or 'scene'}: [cad] needs a [layout] section")
    section = scene.section("cad")
    out_dir.mkdir(parents=True, exist_ok=True)
    write_json(out_dir / "options.json", scene.effective()["cad"])
    report = cad_stage.export(out_dir.parent / "layout" / "layout.json", out_dir / "plan.dxf",
                              schedule_path=out_dir / "schedule.csv", per_area=section["per_area"],
                              project=section["project"] or scene.name, scale=section["scale"],
                              zones_path=out_dir.parent / "site" / "zones.json")
    log(f"  cad: {report['inserts']} plants of {report['species']} species in plan.dxf "
        f"({report['bytes'] / 1e3:.0f} kB), schedule.csv")
    return report


STAGES: list[Stage] = [Stage("ingest", _run_ingest), Stage("register", _run_register),
                       Stage("mesh", _run_mesh),
                       Stage("plants", _run_plants), Stage("site", _run_site),
                       Stage("layout", _run_layout), Stage("cad", _run_cad)]

# Rendering runs inside Blender (``bin/verdant render``), not in :func:`run`; its section is
# defined here so that every scene file validates the same way under ``run`` and ``render``.
RENDER_SECTION = define_section(
    "render",
    "Headless renders by `bin/verdant render` (Cycles on the CPU).",
    [
        Key("samples", INT, 16, "Cycles samples per pixel", minimum=1, maximum=4096),
        Key("resolution_x", INT, 960, "image width in pixels", minimum=16, maximum=16384),
        Key("resolution_y", INT, 540, "image height in pixels", minimum=16, maximum=16384),
        Key("season", CHOICE, "summer", "season the plants are shown in: fresh leaves, "
            "flowers in their months, autumn colour, deciduous plants bare in winter",
            choices=assets.SEASONS),
        Key("plant_size", CHOICE, "mature", "plants at their mature size, or at their "
            "planting size (the 'year one' view); existing trees stay as surveyed",
            choices=assets.PLANT_SIZES),
    ],
)


def render_defaults() -> dict[str, Any]:
    return {key.name: key.default for key in RENDER_SECTION.keys.values()}


def run(scene: Scene, out_dir: str | Path | None = None, log: Log | None = None) -> dict[str, Any]:
    """Run every stage the scene has a section for; returns the scene report.

    Writes ``scene.effective.json`` (the options in force, defaults included) and
    ``report.json`` into the output folder, and each stage's outputs into a folder of its name.
    """
    log = log or (lambda message: None)
    stages = [stage for stage in STAGES if scene.has(stage.name)]
    if not stages:
        raise SceneError(
            f"{scene.path or 'scene'}: names no stage to run; add a section for one of: "
            + ", ".join(f"[{stage.name}]" for stage in STAGES)
        )
    out = Path(out_dir) if out_dir is not None else scene.output_dir
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "scene.effective.json", scene.effective())
    report: dict[str, Any] = {
        "scene": scene.name,
        "scene_file": str(scene.path) if scene.path else None,
        "verdant_version": _native.__version__,
        "output_dir": str(out),
        "stages": {},
        "timings_ms": {},
    }
    started = time.perf_counter()
    for number, stage in enumerate(stages, start=1):
        log(f"[{number}/{len(stages)}] {stage.name}")
        stage_started = time.perf_counter()
        report["stages"][stage.name] = stage.run(scene, out / stage.name, log)
        report["timings_ms"][stage.name] = round((time.perf_counter() - stage_started) * 1e3, 3)
    report["timings_ms"]["total"] = round((time.perf_counter() - started) * 1e3, 3)
    write_json(out / "report.json", report)
    report_md.write(report, out / "report.md")
    return report
