# SPDX-License-Identifier: GPL-3.0-or-later
"""``report.md``: a scene's figures, stage by stage, for a person to read (report.json has them
all for programs)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from .files import write_text


def _ms(value: float | None) -> str:
    return "-" if value is None else f"{value:.0f} ms"


def markdown(report: dict[str, Any]) -> str:
    stages = report.get("stages", {})
    timings = report.get("timings_ms", {})
    lines = [f"# Verdant report: {report.get('scene')}", "",
             f"Verdant {report.get('verdant_version')}; outputs in `{report.get('output_dir')}`.", ""]
    if "ingest" in stages:
        lines += ["## Ingest", "", "| cloud | points | ms |", "| --- | ---: | ---: |"]
        for cloud in stages["ingest"]["clouds"]:
            lines.append(f"| `{Path(cloud['output']).name}` | {cloud['points']:,} | "
                         f"{_ms(cloud['timings_ms']['total'])} |")
        lines += [""]
    if "register" in stages:
        r = stages["register"]
        f = r["fusion"]
        lines += ["## Registration", "",
                  f"{r['frames']} frames of `{Path(r['sequence']).name}` registered frame to frame "
                  f"({r['pairs']['kept']} of {r['pairs']['tried']} pairs kept, pose graph: "
                  f"{r['walk']['pose_graph']['stop_reason']}); fusion onto `{r['survey']}` "
                  f"({f['method']}): {'converged' if r['fused'] else 'did not converge'}, "
                  f"{f['stop_reason']}, fitness {f['fitness']:.3f}, inlier RMSE "
                  f"{f['inlier_rmse_m'] * 1e3:.1f} mm; {r['points']:,} points in "
                  f"`{Path(r['output']).name}`; {_ms(timings.get('register'))}.", ""]
        g = r.get("ground_truth")
        if g:
            lines += ["| against the true poses | mean | max |", "| --- | ---: | ---: |",
                      f"| position, {'fused' if r['fused'] else 'placed, not fused'} | "
                      f"{g['position_error_mean_m'] * 100:.1f} cm | {g['position_error_max_m'] * 100:.1f} cm |",
                      f"| rotation | {g['rotation_error_mean_deg']:.2f} deg | {g['rotation_error_max_deg']:.2f} deg |",
                      f"| the walk alone (ATE after alignment) | {g['walk_ate_rmse_m'] * 100:.1f} cm (RMSE) | "
                      f"{g['walk_ate_max_m'] * 100:.1f} cm |",
                      f"| the placement it started from | {g['placement_error_m'] * 100:.1f} cm, "
                      f"{g['placement_error_deg']:.1f} deg | |", ""]
        lines += [f"Warning: {w}" for w in r["warnings"]] + ([""] if r["warnings"] else [])
    if "mesh" in stages:
        m = stages["mesh"]
        q = m["quality"]
        lines += ["## Terrain", "",
                  f"{m['triangles']:,} triangles ({m['method']}), mean distance to the data "
                  f"{q['mean_distance_m'] * 1e3:.1f} mm, {q['fraction_outside_support'] * 100:.1f} % "
                  f"of the area outside the data's support; {_ms(timings.get('mesh'))}.", ""]
        if "reference" in m:
            e = m["reference"]
            lines += [f"Against the true ground (`{Path(e['file']).name}`, {e['covered']:,} of "
                      f"{e['points']:,} points under the mesh): mean error {e['mean_error_m'] * 1e3:+.1f} mm, "
                      f"mean absolute {e['mean_abs_error_m'] * 1e3:.1f} mm, RMSE {e['rmse_m'] * 1e3:.1f} mm, "
                      f"95th percentile {e['p95_abs_error_m'] * 1e3:.1f} mm, max {e['max_abs_error_m'] * 1e3:.0f} mm.", ""]
    if "plants" in stages:
        c = stages["plants"]["counts"]
        lines += ["## Plants", "",
                  f"{c['B_sg']} of {c['species']} species suit the site (B_s {c['B_s']}, "
                  f"B_g {c['B_g']}); communities: {', '.join(stages['plants']['communities']) or 'none'}"
                  + ("" if stages["plants"]["mix_met"] is None else
                     f"; the mix meets every rule: {'yes' if stages['plants']['mix_met'] else 'no'}")
                  + f"; {_ms(timings.get('plants'))}.", ""]
    if "site" in stages:
        s = stages["site"]
        areas = ", ".join(f"{name} {a:,.0f} m2" for name, a in s["area_m2"].items() if a > 0)
        lines += ["## Site zones", "", f"{s['width']} x {s['height']} cells of {s['cell_size']:g} m: "
                  f"{areas}; {s['trees']} existing trees; {_ms(timings.get('site'))}.", ""]
    if "layout" in stages:
        layout = stages["layout"]
        o = layout["objective"]
        lines += ["## Layout", "",
                  f"{layout['trees']} trees and {layout['shrubs']} shrubs; objective "
                  f"{o['heuristic']['objective']:.4f} after the heuristic, {o['final']['objective']:.4f} "
                  f"after PSO ({o['improvement'] * 100:.1f} %); canopy and polygon rule violations "
                  f"{layout['violations']}; {_ms(timings.get('layout'))}.", ""]
    render = report.get("render")
    if render:
        images = ", ".join(f"{name} `{Path(path).name}`" for name, path in render["images"].items())
        lines += ["## Render", "",
                  f"Cycles CPU, {render['samples']} samples, {render['resolution'][0]} x "
                  f"{render['resolution'][1]}: {images}; {render.get('plant_instances', 0)} plant "
                  f"instances (the existing trees among them), {render.get('buildings', 0)} "
                  f"building{'' if render.get('buildings', 0) == 1 else 's'}; build {_ms(render['timings_ms']['build'])}, render "
                  f"{_ms(render['timings_ms']['render'])}.", ""]
        shares = render.get("plant_share") or {}
        if shares:
            lines += ["Plants on " + ", ".join(f"{v * 100:.1f} % of the {k.replace('_', '-')} view"
                                               for k, v in shares.items())
                      + f" (object-index pass); shown in {render['appearance']['season']}, "
                      f"{render['appearance']['plant_size']} size.", ""]
        if render.get("unknown_colours"):
            lines += ["Colour names without a colour to show (left out): "
                      + ", ".join(render["unknown_colours"]) + ".", ""]
    lines += [f"Total (stages without rendering): {_ms(timings.get('total'))}.", ""]
    return "\n".join(lines)


def write(report: dict[str, Any], path: str | Path) -> None:
    write_text(path, markdown(report))
