# SPDX-License-Identifier: GPL-3.0-or-later
"""``bin/verdant``: the command line of DESIGN.md.

Exit status: 0 on success, 1 when the work failed (one line on stderr says why; ``--debug``
adds the traceback), 2 for a usage error (argparse prints the usage), 130 when interrupted.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import traceback
from pathlib import Path
from typing import Any, Callable, Sequence

from . import cad as cad_stage
from . import cli_plants, demo_site
from . import layout as layout_stage
from . import site as site_stage
from . import ingest as ingest_stage
from . import pipeline, preprocess
from . import registration as registration_stage
from . import surface as surface_stage
from .errors import EXPECTED_ERRORS, UsageError, VerdantError
from .files import write_json
from .native import _native
from .scene import load_scene, scene_files, shard

PROG = "verdant"


def _write_report(args: argparse.Namespace, report: dict[str, Any]) -> None:
    if getattr(args, "json", None):
        write_json(args.json, report)


def _cmd_ingest(args: argparse.Namespace) -> int:
    options = {
        "format": args.format,
        "columns": args.columns or "",
        "drop_non_finite": not args.keep_non_finite,
        "units": args.units,
        "crs": args.crs or "",
        "source_crs": args.source_crs or "",
        "crop_box": args.crop_box or [],
        "outliers": args.outliers,
        "voxel_size_m": args.voxel_size,
        "normals": args.normals,
        "normal_neighbours": args.normal_neighbours,
        "normal_orientation": args.normal_orientation,
        "ground": args.ground,
        "encoding": args.encoding,
    }
    from . import rgbd

    if Path(args.input).is_dir() or rgbd.is_recording(args.input):
        if not args.out_dir or args.out:
            what = "a recording" if rgbd.is_recording(args.input) else "a folder of frames"
            raise UsageError(f"{args.input} is {what}: give --out-dir DIR (not --out)")
        sequence_options = {
            key: value for key, value in options.items()
            if key not in ("format", "columns", "units", "crs", "source_crs")
        }
        sequence_options.update({
            "intrinsics": args.intrinsics or "",
            "min_depth_m": args.min_depth, "max_depth_m": args.max_depth,
            "edge_jump_ratio": args.edge_jump_ratio, "stride": args.stride,
        })
        overrides = {key: getattr(args, key) for key in ("fx", "fy", "cx", "cy")
                     if getattr(args, key) is not None}
        if args.depth_unit is not None:
            overrides["depth_unit_m"] = args.depth_unit
        report = ingest_stage.ingest_sequence(args.input, args.out_dir, sequence_options,
                                              overrides, log=print)
        _write_report(args, report)
        points = sum(frame["points"] for frame in report["frames"])
        print(f"{args.out_dir}: {len(report['frames'])} frames, {points} points "
              f"(intrinsics: {report['calibration']['source']})")
        return 0
    if not args.out or args.out_dir:
        raise UsageError(f"{args.input} is a file: give --out CLOUD.ply (--out-dir is for frame "
                         "folders)")
    report = ingest_stage.ingest_file(args.input, args.out, options)
    _write_report(args, report)
    print(
        f"{args.out}: {report['points']} points"
        f" (colour: {'yes' if report['has_color'] else 'no'},"
        f" normals: {'yes' if report['has_normals'] else 'no'}, units: {report['units']})"
    )
    return 0


def _registration_options(args: argparse.Namespace) -> dict[str, Any]:
    options: dict[str, Any] = {
        "method": args.method,
        "voxel_size_m": args.voxel_size,
        "fine_voxel_size_m": args.fine_voxel_size,
        "fine_on_full_source": args.fine_full_source,
        "fine_max_points": args.fine_max_points,
        "icp_metric": args.icp_metric,
        "overlap": args.overlap,
        "auto_overlap": args.auto_overlap,
        "max_correspondence_m": args.max_correspondence,
        "max_iterations": args.max_iterations,
        "min_fitness": args.min_fitness,
        "seed": args.seed,
    }
    if args.ndt_resolutions:
        options["ndt_resolutions_m"] = args.ndt_resolutions
    if args.initial:
        path = Path(args.initial)
        if path.is_file():
            import json

            try:
                value = json.loads(path.read_text())
            except ValueError as error:
                raise UsageError(f"--initial {path}: not JSON ({error})") from error
            if isinstance(value, dict):
                value = value.get("T_target_source", value)
        else:
            try:
                value = [float(v) for v in args.initial.split(",")]
            except ValueError as error:
                raise UsageError("--initial takes 16 comma-separated numbers (row-major) or a "
                                 "JSON file with a 4x4 matrix") from error
        options["initial"] = registration_stage.matrix(value, "--initial")
    return options


def _cmd_register(args: argparse.Namespace) -> int:
    options = _registration_options(args)
    if args.sequence:
        if args.merged:
            raise UsageError("with --sequence, --out is the merged cloud (there is no --merged)")
        if "initial" in options:
            raise UsageError("--initial is for one pair; a sequence needs no initial guesses")
        report = registration_stage.register_sequence_files(
            args.inputs, args.out, options, {"merged_voxel_size_m": args.merged_voxel_size,
                                             "loops_per_frame": args.loops_per_frame,
                                             "loop_min_fitness": args.loop_min_fitness},
            units=args.units, log=print)
        _write_report(args, report)
        for warning in report["warnings"]:
            print(f"warning: {warning}", file=sys.stderr)
        summary = f"{len(report['poses'])} clouds registered, pose graph of " \
                  f"{report['pose_graph']['edges']} pairs"
        if "ground_truth" in report:
            summary += f", ATE {report['ground_truth']['ate_rmse_m'] * 100:.2f} cm"
        if "outputs" in report:
            summary += f"; {report['outputs']['merged']}: {report['outputs']['points']} points"
        print(summary)
        return 0
    if len(args.inputs) != 2:
        raise UsageError(f"register takes SOURCE and TARGET ({len(args.inputs)} given); "
                         "use --sequence for more")
    source, target = args.inputs
    try:
        report = registration_stage.register_files(source, target, options, out=args.out,
                                                   merged=args.merged, units=args.units)
    except registration_stage.NotConvergedError as error:
        _write_report(args, error.report)
        raise
    _write_report(args, report)
    for warning in report["warnings"]:
        print(f"warning: {warning}", file=sys.stderr)
    angle = _rotation_deg(report["T_target_source"])
    shift = sum(v * v for v in (row[3] for row in report["T_target_source"][:3])) ** 0.5
    print(f"{source} -> {target}: converged ({report['method']}), fitness {report['fitness']:.3f}, "
          f"inlier RMSE {report['inlier_rmse_m'] * 1e3:.2f} mm, rotation {angle:.2f} deg, "
          f"translation {shift:.4f} m, {report['timings_ms']['total']:.0f} ms")
    return 0


def _rotation_deg(T: list[list[float]]) -> float:
    import math

    trace = T[0][0] + T[1][1] + T[2][2]
    return math.degrees(math.acos(max(-1.0, min(1.0, (trace - 1.0) / 2.0))))


def _cmd_mesh(args: argparse.Namespace) -> int:
    options = {
        "method": args.method,
        "depth": args.depth,
        "trim": args.trim,
        "boundary": args.boundary,
        "samples_per_node": args.samples_per_node,
        "screening": args.screening,
        "resolution_m": args.resolution,
        "ground": args.ground,
        "max_gap_m": -1.0 if args.fill_all_gaps else args.max_gap,
        "smoothing": args.smoothing,
    }
    report = surface_stage.mesh_file(args.cloud, args.out, options, units=args.units,
                                     reference=args.reference)
    _write_report(args, report)
    for warning in report["warnings"]:
        print(f"warning: {warning}", file=sys.stderr)
    q = report["quality"]
    if "terrain" in report:
        detail = f"terrain, {report['terrain']['resolution_m']:.3g} m cells"
    elif report["method"] == "screened-poisson":
        m = report["mesher"]
        cell = m["cell_size_m"]
        cell_text = f"{cell:.3g} m" if cell >= 1.0 else f"{cell * 1e3:.3g} mm"
        detail = (f"screened Poisson, depth {args.depth}, {cell_text} cells, "
                  f"{m['triangles_trimmed']} triangles trimmed")
    else:
        detail = report["mesher"]["method"]
    print(f"{args.out}: {report['triangles']} triangles ({detail}), mean distance to the data "
          f"{q['mean_distance_m'] * 1e3:.1f} mm, {q['fraction_outside_support'] * 100:.1f} % of the "
          f"area outside the data's support, {report['timings_ms']['total']:.0f} ms")
    if "reference" in report:
        e = report["reference"]
        print(f"against {args.reference}: vertical error {e['mean_abs_error_m'] * 1e3:.1f} mm mean, "
              f"{e['p95_abs_error_m'] * 1e3:.1f} mm 95th percentile, {e['max_abs_error_m'] * 1e3:.0f} mm max "
              f"({e['covered']} of {e['points']} points under the mesh)")
    return 0


def _cmd_site(args: argparse.Namespace) -> int:
    options = {"cell_size_m": args.cell_size or site_stage.default_options()["cell_size_m"],
               "scan_cell_m": args.cell_size or 0.0, "label_property": args.label_property or "",
               "layer_map": args.layer_map or "", "units": args.units,
               "background": args.background}
    report = site_stage.site_file(args.input, args.out, options)
    _write_report(args, report)
    for warning in report["warnings"]:
        print(f"warning: {warning}", file=sys.stderr)
    print(site_stage.describe(report))
    return 0


def _cmd_layout(args: argparse.Namespace) -> int:
    conditions = cli_plants.read_conditions(args.conditions)
    options = {"seed": args.seed}
    if args.no_pso:
        options["optimise"] = False
    doc = layout_stage.layout_file(args.site, args.out, conditions, options, terrain=args.terrain,
                                   database=args.db)
    m = doc["metrics"]
    _write_report(args, {"layout": str(args.out), "metrics": m, "pso": {
        k: v for k, v in doc["pso"].items() if k != "history"}, "timings_ms": doc["timings_ms"]})
    o = m["objective"]
    print(f"{args.out}: {m['polygons']['placed']} planting polygons, {m['trees']} trees, "
          f"{m['shrubs']} shrubs, {m['herbaceous_plants']} herbaceous plants; canopy cover "
          f"{m['canopy_cover'] * 100:.1f} % of the lawn; objective {o['heuristic']['objective']:.4f}"
          f" -> {o['final']['objective']:.4f} after PSO ({o['improvement'] * 100:.1f} %, "
          f"{doc['pso']['stop_reason']}); rule violations {m['violations']['total']}; "
          f"{doc['timings_ms']['total']:.0f} ms")
    for check in m["tree_diversity"]:
        if not check["met"]:
            print(f"warning: NOT met: {check['rule']} ({check['largest']} {check['share'] * 100:.0f} %)",
                  file=sys.stderr)
    for why in m["mix"]["why_short"]:
        print(f"warning: {why}", file=sys.stderr)
    return 0


def _cmd_export_dxf(args: argparse.Namespace) -> int:
    report = cad_stage.export(args.layout, args.out, schedule_path=args.schedule,
                              per_area=args.per_area, project=args.project, scale=args.scale,
                              zones_path=args.zones)
    _write_report(args, report)
    print(f"{args.out}: {report['inserts']} plants as block inserts of {report['blocks']} species "
          f"on {report['layers']} layers, {report['bytes'] / 1e3:.0f} kB in "
          f"{report['elapsed_ms']:.0f} ms" + (f"; schedule {args.schedule}" if args.schedule else ""))
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    scene = load_scene(args.scene)
    out = Path(args.out) if args.out else None
    report = pipeline.run(scene, out, log=print)
    _write_report(args, report)
    print(f"scene '{scene.name}' done in {report['timings_ms']['total'] / 1e3:.2f} s; "
          f"outputs in {report['output_dir']}")
    return 0


def _blender() -> str:
    chosen = os.environ.get("VERDANT_BLENDER")
    if chosen:
        if not (os.path.isfile(chosen) and os.access(chosen, os.X_OK)):
            raise VerdantError(f"VERDANT_BLENDER={chosen} is not an executable file; point it "
                               "at a Blender 3.4+ binary or unset it")
        return chosen
    blender = shutil.which("blender")
    if not blender:
        raise VerdantError("Blender is not installed; install Debian's 'blender' package "
                           "(scripts/install-deps.sh) or set VERDANT_BLENDER")
    return blender


def _cmd_render(args: argparse.Namespace) -> int:
    batch = Path(args.scene).is_dir()
    files = shard(scene_files(args.scene), args.shard)
    scenes = [load_scene(path) for path in files]  # a bad scene fails here, before Blender starts
    if batch and args.out:
        names = [scene.name for scene in scenes]
        clash = sorted({n for n in names if names.count(n) > 1})
        if clash:
            raise VerdantError(f"scenes of {args.scene} share the name(s) {', '.join(clash)}: "
                               "their outputs would overwrite each other in --out; name them "
                               "apart ([scene] name)")
    entry = Path(__file__).resolve().parents[1] / "headless.py"
    results = []
    for number, (path, scene) in enumerate(zip(files, scenes), start=1):
        if batch:
            print(f"=== scene {number}/{len(files)}: {path.name}", flush=True)
        out = (Path(args.out) / scene.name if batch else Path(args.out)) if args.out else None
        command = [_blender(), "-b", "--factory-startup", "--python-exit-code", "1",
                   "--python", str(entry), "--", str(path)]
        if out is not None:
            command += ["--out", str(out)]
        if args.json and not batch:
            command += ["--json", str(args.json)]
        if args.debug:
            command.append("--debug")
        # Each scene in its own Blender: one that fails leaves the others' state untouched.
        status = subprocess.run(command, check=False).returncode
        results.append({"scene": str(path), "name": scene.name, "status": status,
                        "output_dir": str(out if out is not None else scene.output_dir)})
        if not batch and status != 0:
            raise VerdantError(f"headless Blender failed (exit status {status}); its output "
                               "above says why")
    if batch:
        failed = [r for r in results if r["status"] != 0]
        _write_report(args, {"batch": str(args.scene), "shard": args.shard, "scenes": results,
                             "failed": len(failed)})
        print(f"batch: {len(results) - len(failed)} of {len(results)} scenes rendered"
              + (f"; failed: {', '.join(Path(r['scene']).name for r in failed)}" if failed else ""))
        if failed:
            raise VerdantError(f"{len(failed)} of {len(results)} scenes failed; their output "
                               "above says why")
    return 0


def _cmd_demo_site(args: argparse.Namespace) -> int:
    summary = demo_site.generate(args.out, seed=args.seed, density_per_m2=args.density,
                                 kinect_frames=args.kinect_frames)
    _write_report(args, summary)
    print(demo_site.describe(summary))
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    try:
        from benchmarks import driver  # a source checkout puts the repository on sys.path
    except ImportError:
        raise UsageError(
            "the benchmarks are not part of this installation; run bin/verdant bench from a "
            "source checkout of Verdant (they live in benchmarks/)"
        ) from None
    if args.json:
        # The results' folder is made before a run that may take many minutes, not after it.
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    report = driver.run_suite(args.suite, repeat=args.repeat, quick=args.quick, log=print)
    if args.json:
        write_json(args.json, report)
    return 0


def _numbers(count: int) -> Callable[[str], list[float]]:
    def parse(text: str) -> list[float]:
        try:
            values = [float(v) for v in text.split(",")]
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {count} comma-separated numbers") from None
        if len(values) != count:
            raise argparse.ArgumentTypeError(f"expected {count} comma-separated numbers, got "
                                             f"{len(values)}")
        return values

    return parse


def _positive_list(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError as error:
        raise argparse.ArgumentTypeError(f"'{text}' is not a comma-separated list of numbers") from error
    if not values or any(not v > 0 for v in values):
        raise argparse.ArgumentTypeError("every value must be a positive length in metres")
    return values


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=PROG,
        description="Verdant: from scans of a real site to a planted landscape design.",
    )
    parser.add_argument("--version", action="version", version=f"verdant {_native.__version__}")
    parser.add_argument("--debug", action="store_true", help="show the traceback of a failure")
    commands = parser.add_subparsers(dest="command", metavar="<command>")
    commands.required = True

    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--json", metavar="FILE", help="write the machine-readable report here")

    defaults = ingest_stage.default_options()
    ingest = commands.add_parser(
        "ingest", parents=[common], help="read a scan (PLY, PCD) and write it as PLY",
        description="Read one point cloud, drop non-finite points, convert known units to "
        "metres and write a PLY that keeps the float64 origin.",
    )
    ingest.add_argument("input", help="PLY, PCD, LAS or text (XYZ/CSV/TXT/PTS) file, a folder "
                        "of RGB-D frames (TUM, depth/ + color/, PCL grabber), or an Azure Kinect / "
                        "Orbbec Femto recording (.mkv)")
    ingest.add_argument("--out", metavar="CLOUD.ply", help="output PLY (for a file)")
    ingest.add_argument("--out-dir", metavar="DIR",
                        help="output folder of frame_NNNN.ply and frames.json (for a frame "
                        "folder or a recording)")
    ingest.add_argument("--format", choices=("auto", "ply", "pcd", "las", "text"),
                        default=defaults["format"],
                        help="input format (default: %(default)s, decided by the content, then "
                        "the extension)")
    ingest.add_argument("--columns", metavar="SPEC",
                        help="columns of a text cloud, e.g. x,y,z,intensity,r,g,b ('_' skips "
                        "one); default: the header line, or the usual layouts")
    ingest.add_argument("--units", choices=tuple(ingest_stage.UNITS_TO_METRES),
                        default=defaults["units"],
                        help="units of the input; auto takes them from the file's CRS; known "
                        "units are converted to metres (default: %(default)s)")
    ingest.add_argument("--crs", metavar="EPSG:N",
                        help="reproject to this CRS through PROJ (EPSG code or WKT)")
    ingest.add_argument("--source-crs", metavar="EPSG:N",
                        help="the input's CRS, when the file does not say or says it wrongly")
    ingest.add_argument("--encoding", choices=("binary_little_endian", "binary_big_endian", "ascii"),
                        default=defaults["encoding"], help="output encoding (default: %(default)s)")
    ingest.add_argument("--keep-non-finite", action="store_true",
                        help="keep points with NaN/inf coordinates (default: drop them)")
    seq_defaults = ingest_stage.default_sequence_options()
    frames = ingest.add_argument_group("RGB-D frames")
    frames.add_argument("--intrinsics", metavar="FILE|PRESET",
                        help="calibration file (PCL XML, Open3D JSON, Azure Kinect JSON, TUM text) "
                        "or preset tum-fr1|tum-fr2|tum-fr3|kinect; default: the folder's own file")
    for key in ("fx", "fy", "cx", "cy"):
        frames.add_argument(f"--{key}", type=float, help=f"override {key} (pixels)")
    frames.add_argument("--depth-unit", type=float, metavar="M",
                        help="metres per depth value (TUM 0.0002, Kinect 0.001)")
    frames.add_argument("--min-depth", type=float, default=seq_defaults["min_depth_m"], metavar="M",
                        help="nearest depth kept (default: %(default)s m)")
    frames.add_argument("--max-depth", type=float, default=seq_defaults["max_depth_m"], metavar="M",
                        help="farthest depth kept (default: %(default)s m)")
    frames.add_argument("--edge-jump-ratio", type=float, default=seq_defaults["edge_jump_ratio"],
                        metavar="R", help="drop flying pixels whose depth jumps by more than R x "
                        "depth to a neighbour; 0 keeps them (default: %(default)s)")
    frames.add_argument("--stride", type=int, default=seq_defaults["stride"],
                        help="use every n-th pixel (default: %(default)s)")
    prep = ingest.add_argument_group("preprocessing (in this order)")
    prep.add_argument("--crop-box", type=_numbers(6), metavar="XMIN,YMIN,ZMIN,XMAX,YMAX,ZMAX",
                      help="keep the points inside this box (absolute coordinates, metres)")
    prep.add_argument("--outliers", choices=preprocess.OUTLIER_METHODS,
                      default=defaults["outliers"], help="outlier removal (default: %(default)s)")
    prep.add_argument("--voxel-size", type=float, default=defaults["voxel_size_m"], metavar="M",
                      help="voxel-grid downsampling; 0 keeps every point (default: %(default)s)")
    prep.add_argument("--normals", choices=preprocess.NORMAL_MODES, default=defaults["normals"],
                      help="keep the file's normals or estimate them (default: %(default)s)")
    prep.add_argument("--normal-neighbours", type=int, default=defaults["normal_neighbours"],
                      metavar="K", help="k of the PCA normals (default: %(default)s)")
    prep.add_argument("--normal-orientation", choices=preprocess.ORIENTATIONS,
                      default=defaults["normal_orientation"],
                      help="which way normals face (default: %(default)s)")
    prep.add_argument("--ground", choices=preprocess.GROUND_MODES, default=defaults["ground"],
                      help="keep the file's classes or label ground with SMRF "
                      "(default: %(default)s)")
    ingest.set_defaults(command_parser=ingest, handler=_cmd_ingest)

    reg_defaults = registration_stage.default_options()
    register = commands.add_parser(
        "register", parents=[common], help="align a scan onto another (NDT + Trimmed ICP)",
        description="Register SOURCE onto TARGET: voxel grid, multi-resolution NDT, then "
        "Trimmed ICP (the paper's Fig. 1), or one of the comparisons. Exits 1 without writing "
        "outputs when the registration did not converge (the --json report says why).",
    )
    register.add_argument("inputs", nargs="+", metavar="CLOUD", help="SOURCE TARGET (PLY, PCD, "
                          "LAS or text); with --sequence, the clouds in order")
    register.add_argument("--sequence", action="store_true",
                          help="register N clouds into the first one's frame")
    register.add_argument("--method", choices=registration_stage.METHODS,
                          default=reg_defaults["method"], help="(default: %(default)s)")
    register.add_argument("--voxel-size", type=float, default=reg_defaults["voxel_size_m"],
                          metavar="M", help="voxel grid of the coarse stage; 0: three times the "
                          "target's point spacing (default: %(default)s)")
    register.add_argument("--fine-voxel-size", type=float,
                          default=reg_defaults["fine_voxel_size_m"], metavar="M",
                          help="voxel grid of the fine stage's source; 0: half the coarse voxel "
                          "(default: %(default)s)")
    register.add_argument("--fine-max-points", type=int, default=reg_defaults["fine_max_points"],
                          metavar="N", help="thin the fine stage's voxel grid uniformly to at most "
                          "N points; 0: every point (default: %(default)s)")
    register.add_argument("--fine-full-source", action="store_true",
                          help="run the fine stage on every source point (the paper's Fig. 1)")
    register.add_argument("--icp-metric", choices=registration_stage.ICP_METRICS,
                          default=reg_defaults["icp_metric"],
                          help="error of the fine stage; the paper's Eq. 3 is point-to-point "
                          "(default: %(default)s)")
    register.add_argument("--overlap", type=float, default=reg_defaults["overlap"], metavar="K",
                          help="Trimmed ICP's overlap ratio k (Eq. 2) (default: %(default)s)")
    register.add_argument("--auto-overlap", action="store_true",
                          help="estimate k at each iteration (Chetverikov's FICP)")
    register.add_argument("--max-correspondence", type=float,
                          default=reg_defaults["max_correspondence_m"], metavar="M",
                          help="pairs farther apart never count; 0: no limit for Trimmed ICP, "
                          "5 voxels for plain ICP (default: %(default)s)")
    register.add_argument("--max-iterations", type=int, default=reg_defaults["max_iterations"],
                          metavar="N", help="ICP iteration cap (default: %(default)s)")
    register.add_argument("--ndt-resolutions", type=_positive_list, metavar="M,M,...",
                          help="NDT voxel sizes, coarse to fine (default: from the target's size "
                          "down to 4 voxels)")
    register.add_argument("--min-fitness", type=float, default=reg_defaults["min_fitness"],
                          help="below this inlier fraction the clouds are taken not to overlap "
                          "(default: %(default)s)")
    register.add_argument("--initial", metavar="16 NUMBERS|FILE.json",
                          help="initial guess of T_target_source: 16 comma-separated numbers "
                          "(row-major) or a JSON file (a 4x4 list, or a report of this command)")
    register.add_argument("--units", choices=tuple(ingest_stage.UNITS_TO_METRES), default="auto",
                          help="units of both clouds (default: %(default)s, from the files)")
    register.add_argument("--seed", type=int, default=reg_defaults["seed"],
                          help="random seed of SAC-IA (default: %(default)s)")
    register.add_argument("--out", metavar="ALIGNED.ply",
                          help="write the source moved onto the target (with --sequence: the "
                          "merged cloud)")
    register.add_argument("--merged", metavar="MERGED.ply", help="write source and target as one cloud")
    register.add_argument("--merged-voxel-size", type=float, default=0.0, metavar="M",
                          help="with --sequence: voxel grid of the merged cloud; 0 keeps every "
                          "point (default: %(default)s)")
    register.add_argument("--loops-per-frame", type=int,
                          default=registration_stage.default_sequence_options()["loops_per_frame"],
                          metavar="N", help="with --sequence: at most N loop closures a frame, one "
                          "onto each run of earlier frames it overlaps; 0 registers consecutive "
                          "frames only, as odometry does (default: %(default)s)")
    register.add_argument("--loop-min-fitness", type=float,
                          default=registration_stage.default_sequence_options()["loop_min_fitness"],
                          metavar="F", help="with --sequence: register a loop closure only "
                          "between frames that overlap this much (the share of one within 3 "
                          "voxels of the other) at the poses found so far, and keep it only if "
                          "its own fitness is as high (default: %(default)s)")
    register.set_defaults(command_parser=register, handler=_cmd_register)

    mesh_defaults = surface_stage.default_options()
    mesh = commands.add_parser(
        "mesh", parents=[common], help="reconstruct the surface of a cloud",
        description="Mesh a cloud (in metres where its units are known) and measure the mesh "
        "against the data: distance, area outside the data's support, boundary, manifold.",
    )
    mesh.add_argument("cloud", metavar="CLOUD", help="PLY, PCD, LAS or text cloud")
    mesh.add_argument("--out", required=True, metavar="MESH.ply|MESH.obj",
                      help="the mesh, with vertex colours and confidence (PLY) or colours (OBJ)")
    mesh.add_argument("--method", choices=surface_stage.METHODS, default=mesh_defaults["method"],
                      help="screened-poisson: Verdant's screened Poisson of every point; terrain: a "
                      "2.5-D height field of the ground points; poisson (CGAL), gpt (PCL's greedy "
                      "projection), ball-pivoting (CGAL's advancing front): the paper's "
                      "comparisons (default: %(default)s)")
    mesh.add_argument("--depth", type=int, default=mesh_defaults["depth"], metavar="D",
                      help="screened Poisson: 2^D cells across the cloud; each step up halves the "
                      "cell and needs about four times the memory (default: %(default)s)")
    mesh.add_argument("--trim", choices=surface_stage.TRIM_MODES, default=mesh_defaults["trim"],
                      help="screened Poisson: auto removes the surface farther from the data than "
                      "twice the local point spacing; none keeps the closed surface "
                      "(default: %(default)s)")
    mesh.add_argument("--boundary", choices=surface_stage.BOUNDARIES,
                      default=mesh_defaults["boundary"],
                      help="screened Poisson: the condition at the edge of the solver's cube "
                      "(default: %(default)s, the paper's choice where data is missing)")
    mesh.add_argument("--samples-per-node", type=float, default=mesh_defaults["samples_per_node"],
                      metavar="N", help="screened Poisson: sparse points spread over cells that "
                      "hold this many; raise it for noisy scans (default: %(default)s)")
    mesh.add_argument("--screening", type=float, default=mesh_defaults["screening"],
                      metavar="ALPHA", help="screened Poisson: weight of the points' values "
                      "(Eq. 4's alpha); 0 is plain Poisson (default: %(default)s)")
    mesh.add_argument("--resolution", type=float, default=mesh_defaults["resolution_m"],
                      metavar="M", help="grid step; 0: twice the ground points' spacing "
                      "(default: %(default)s)")
    mesh.add_argument("--ground", choices=surface_stage.GROUND_MODES,
                      default=mesh_defaults["ground"],
                      help="which points are ground: auto (the cloud's class 2, else the ground "
                      "filter), classified, filter, or all (default: %(default)s)")
    mesh.add_argument("--max-gap", type=float, default=mesh_defaults["max_gap_m"], metavar="M",
                      help="fill holes up to this far from data; 0: five cells "
                      "(default: %(default)s)")
    mesh.add_argument("--fill-all-gaps", action="store_true",
                      help="fill every hole inside the grid, however far from data")
    mesh.add_argument("--smoothing", type=float, default=mesh_defaults["smoothing"],
                      metavar="LAMBDA", help="membrane weight against the data; 0 keeps the "
                      "measured heights (default: %(default)s)")
    mesh.add_argument("--units", choices=tuple(ingest_stage.UNITS_TO_METRES), default="auto",
                      help="units of the cloud (default: %(default)s, from the file)")
    mesh.add_argument("--reference", metavar="CLOUD",
                      help="points of the true surface (metres): report the mesh's vertical "
                      "error against them")
    mesh.set_defaults(command_parser=mesh, handler=_cmd_mesh)

    site_defaults = site_stage.default_options()
    site = commands.add_parser(
        "site", parents=[common], help="site zones (the scene matrix M) from a site plan",
        description="Rasterise a GeoJSON site plan (polygons labelled lawn, building, water, "
        "road, path, paving, steep, outside; existing trees as points), or classify a scan, "
        "into zones.json.")
    site.add_argument("input", metavar="INPUT",
                      help="GeoJSON or DXF site plan, a scan (PLY, PCD, LAS, XYZ) or a "
                      "zones.json")
    site.add_argument("--out", required=True, metavar="ZONES.json")
    site.add_argument("--cell-size", type=float, metavar="M",
                      help=f"zone cell size in metres (default: {site_defaults['cell_size_m']} "
                      "for a plan; twice the point spacing for a scan)")
    site.add_argument("--label-property", metavar="NAME",
                      help="the feature property naming the zone (default: the first of "
                      + ", ".join(site_stage.LABEL_PROPERTIES) + ")")
    site.add_argument("--layer-map", metavar="LAYER=ZONE,...",
                      help="DXF plans: the zone of layers whose names do not say it (names with "
                      "a zone word or a CAD-standard code such as L-SITE-LAWN are mapped alone)")
    site.add_argument("--units", choices=("auto", "m", "ft", "us-ft"), default="auto",
                      help="units of the plan (default: from its CRS, or $INSUNITS of a DXF; "
                      "longitude/latitude is projected to UTM)")
    site.add_argument("--background", choices=site_stage.LABELS, default=site_defaults["background"],
                      help="zone of cells no polygon covers (default: %(default)s)")
    site.set_defaults(command_parser=site, handler=_cmd_site)

    layout = commands.add_parser(
        "layout", parents=[common], help="plan the planting: polygons, trees, shrubs, PSO",
        description="Place planting polygons on the lawn (the paper's heuristic, Eqs. 8-10), "
        "fill them with trees and shrubs under the canopy rules, choose species from the plant "
        "knowledge network, refine by PSO (Eq. 13) and write layout.json with a plan PNG.")
    layout.add_argument("--site", required=True, metavar="ZONES.json")
    layout.add_argument("--terrain", metavar="MESH.ply", help="set plants on this terrain")
    layout.add_argument("--conditions", metavar="FILE",
                        help="site conditions and rules (TOML: a scene's [plants] keys)")
    layout.add_argument("--out", required=True, metavar="LAYOUT.json")
    layout.add_argument("--seed", type=int, default=0, help="random seed (default: %(default)s)")
    layout.add_argument("--no-pso", action="store_true", help="the heuristic layout only")
    layout.add_argument("--db", metavar="FILE", help="plant database (default: as `plants`)")
    layout.set_defaults(command_parser=layout, handler=_cmd_layout)

    dxf = commands.add_parser(
        "export-dxf", parents=[common], help="the layout as a DXF planting plan and CSV schedule",
        description="Write the layout as a DXF R2000 planting plan (layers after the US National "
        "CAD Standard, a block per species with attributes, an insert per plant, planting beds "
        "with hatch, the plant schedule, north arrow, scale bar and title block) and, with "
        "--schedule, the schedule as CSV.")
    dxf.add_argument("layout", metavar="LAYOUT.json")
    dxf.add_argument("--out", required=True, metavar="PLAN.dxf")
    dxf.add_argument("--schedule", metavar="SCHEDULE.csv", help="also write the schedule as CSV")
    dxf.add_argument("--per-area", action="store_true",
                     help="the CSV schedule per planting area (polygon)")
    dxf.add_argument("--zones", metavar="ZONES.json",
                     help="draw the site's existing trees and their root protection zones")
    dxf.add_argument("--project", help="project name for the title block")
    dxf.add_argument("--scale", type=float, default=500.0,
                     help="sheet scale 1:N, for lettering sizes (default: %(default)s)")
    dxf.set_defaults(command_parser=dxf, handler=_cmd_export_dxf)

    run = commands.add_parser(
        "run", parents=[common], help="run a scene file's stages (everything but rendering)",
        description="Validate a scene file, then run the stages it has sections for.",
    )
    run.add_argument("scene", help="scene file (.toml)")
    run.add_argument("--out", metavar="DIR", help="output folder (default: the scene's output_dir)")
    run.set_defaults(command_parser=run, handler=_cmd_run)

    render = commands.add_parser(
        "render", parents=[common], help="run a scene file and render it in headless Blender",
        description="Run the scene's stages, build the Blender scene, render with Cycles on the "
        "CPU and save the .blend.",
    )
    render.add_argument("scene", help="scene file (.toml), or a folder of them: a batch, each "
                        "scene in its own Blender")
    render.add_argument("--out", metavar="DIR", help="output folder (default: the scene's "
                        "output_dir); for a batch, each scene's outputs go to DIR/<scene name>")
    render.add_argument("--shard", metavar="i/N", help="of a batch, run only the i-th of every "
                        "N scenes (in name order), so that N machines share it")
    render.set_defaults(command_parser=render, handler=_cmd_render)

    demo = commands.add_parser(
        "demo-site", parents=[common], help="generate the built-in demo park and its survey",
        description="Write the demo park's simulated drone LiDAR survey (PLY), the site plan "
        "(GeoJSON), the site's true layout (JSON) and a simulated Azure Kinect DK walk through "
        "its entrance garden (a TUM RGB-D folder with the device's calibration.json and the "
        "true poses).",
    )
    demo.add_argument("--out", required=True, metavar="DIR", help="output folder")
    demo.add_argument("--seed", type=int, default=7, help="random seed (default: %(default)s)")
    demo.add_argument("--density", type=float, default=40.0, metavar="PTS_PER_M2",
                      help="LiDAR points per square metre (default: %(default)s)")
    demo.add_argument("--kinect-frames", type=int, default=40, metavar="N",
                      help="frames of the Kinect walk; 0 writes none (default: %(default)s)")
    demo.set_defaults(command_parser=demo, handler=_cmd_demo_site)

    bench = commands.add_parser(
        "bench", parents=[common], help="benchmark Verdant side by side with its peers",
        description="Run a benchmark suite: Verdant and its peers on the same data in one run.",
    )
    bench.add_argument("suite", choices=("ingest", "registration", "surface", "layout", "dxf",
                                         "blender"),
                       help="which benchmark to run")
    bench.add_argument("--repeat", type=int, default=7, metavar="N",
                       help="timed repetitions per case (default: %(default)s)")
    bench.add_argument("--quick", action="store_true", help="fewer cases and repetitions (smoke run)")
    bench.set_defaults(command_parser=bench, handler=_cmd_bench)

    cli_plants.add_parser(commands, common)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    handler: Callable[[argparse.Namespace], int] = args.handler
    try:
        return handler(args)
    except UsageError as error:
        # Arguments that argparse cannot check alone (--out for a file, --out-dir for a folder):
        # the same answer as argparse gives, the usage and exit status 2.
        args.command_parser.print_usage(sys.stderr)
        print(f"{args.command_parser.prog}: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130
    except EXPECTED_ERRORS as error:
        if args.debug:
            traceback.print_exc()
        message = " ".join(str(error).split("\n"))
        print(f"{PROG}: error: {message}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
