# SPDX-License-Identifier: GPL-3.0-or-later
"""``bench blender``: plants on a terrain in headless Blender, scene built and its dependency
graph evaluated, Verdant's instancing beside one object per plant and a plain geometry-nodes
scatter of the same count, in the same run (benchmarks/blender_scene.py, one Blender process
per count and contender). Targets: 100,000 plants in at most 0.5 s and 1,000,000 in at most
3 s, terrain heights included, memory reported."""

from __future__ import annotations

import json
import shutil
import subprocess
import tempfile
from pathlib import Path

from benchmarks.driver import ROOT, Bench

BASELINE = "Verdant (instances)"
CONTENDERS = {
    "verdant": BASELINE,
    "verdant-json": "Verdant from layout.json",
    "scatter": "geometry-nodes scatter",
    "objects": "one object per plant",
}
TARGETS_MS = {100_000: 500.0, 1_000_000: 3000.0}
# One object per plant grows worse than linearly (Blender keeps every new object's name unique
# by a search of the others): it is run up to this count, and a run that takes longer than
# OBJECTS_TIMEOUT_S is reported as not finished.
MAX_OBJECTS = 100_000
OBJECTS_TIMEOUT_S = 240


def _blender() -> str:
    blender = shutil.which("blender")
    if not blender:
        raise FileNotFoundError("Blender is not installed (Debian's 'blender' package)")
    return blender


def _run(count: int, contender: str, repeat: int, tmp: Path,
         timeout: float | None = None) -> dict | None:
    """The scene script's result, or None when it ran past ``timeout`` seconds."""
    out = tmp / f"{contender}-{count}.json"
    command = [_blender(), "-b", "--factory-startup", "--python-exit-code", "1", "--python",
               str(ROOT / "benchmarks" / "blender_scene.py"), "--", "--plants", str(count),
               "--contender", contender, "--repeat", str(repeat), "--json", str(out)]
    try:
        result = subprocess.run(command, capture_output=True, text=True, check=False,
                                timeout=timeout)
    except subprocess.TimeoutExpired:
        return None
    if result.returncode != 0 or not out.exists():
        raise RuntimeError(f"blender_scene.py {contender} {count} failed: "
                           f"{(result.stderr or result.stdout).strip()[-2000:]}")
    return json.loads(out.read_text())


def run(bench: Bench) -> None:
    counts = (10_000, 100_000) if bench.quick else (10_000, 100_000, 1_000_000)
    repeat = min(bench.repeat, 3)  # each sample builds a scene of up to a million plants
    results = []
    with tempfile.TemporaryDirectory(prefix="verdant-bench-") as folder:
        for count in counts:
            for key, label in CONTENDERS.items():
                if key == "objects" and count > MAX_OBJECTS:
                    bench.log(f"  {count:,} plants: {label} not run (above {MAX_OBJECTS:,})")
                    continue
                timeout = OBJECTS_TIMEOUT_S if key == "objects" else None
                runs = 1 if count >= 1_000_000 or (key == "objects" and count > 10_000) else repeat
                r = _run(count, key, runs, Path(folder), timeout)
                case = f"{count:,} plants"
                if r is None:
                    bench.log(f"  {case}: {label} did not finish in {timeout} s")
                    bench.extra.setdefault("not_finished", []).append(
                        {"case": case, "contender": label, "timeout_s": timeout})
                    continue
                bench.add(case, label, count, r["samples_ms"],
                          note=f"{r['instances']:,} instances, +{r['memory_mb']:.0f} MB")
                results.append({**r, "case": case, "key": key, "contender": label})
            bench.describe_case(f"{count:,} plants", plants=count,
                                site_m=results[-1]["site_m"], terrain_cells="400 x 400")
    rows = []
    for count, budget in TARGETS_MS.items():
        ours = next((r for r in results if r["plants"] == count and r["contender"] == BASELINE),
                    None)
        if ours is None:
            continue
        median = sorted(ours["samples_ms"])[len(ours["samples_ms"]) // 2]
        rows.append({"plants": count, "budget_ms": budget, "median_ms": round(median, 1),
                     "memory_mb": ours["memory_mb"], "met": median <= budget})
    bench.extra["blender"] = results
    bench.extra["targets"] = rows
    memory = ["| plants | contender | instances | memory MB |", "| ---: | --- | ---: | ---: |"]
    memory += [f"| {r['plants']:,} | {r['contender']} | {r['instances']:,} | {r['memory_mb']:.0f} |"
               for r in results]
    targets = ["| target | median ms | result |", "| --- | ---: | --- |"]
    targets += [f"| {r['plants']:,} plants in at most {r['budget_ms'] / 1e3:g} s | {r['median_ms']:.0f} | "
                f"{'met' if r['met'] else 'not met'} |" for r in rows]
    bench.extra["memory_markdown"] = "\n".join(memory)
    bench.extra["targets_markdown"] = "\n".join(targets)
    bench.log("")
    bench.log(bench.extra["memory_markdown"])
    bench.log("")
    bench.log(bench.extra["targets_markdown"])
