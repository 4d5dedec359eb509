# SPDX-License-Identifier: GPL-3.0-or-later
"""The side-by-side benchmark driver behind ``bin/verdant bench``.

A suite is a module ``benchmarks.<name>`` with ``run(bench)``: it adds cases, each timing Verdant
and its peers on the same input in this one run. The driver repeats every measurement, keeps
the median and the spread (min, max), prints a table and returns the report (written as JSON by
the CLI). Timings are wall-clock milliseconds of the work itself, after one untimed warm-up, so
every contender reads from a warm page cache.
"""

from __future__ import annotations

import importlib
import json
import os
import platform
import statistics
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

ROOT = Path(__file__).resolve().parents[1]
SUITES = ("ingest", "registration", "surface", "layout", "dxf", "blender")


def data_dir() -> Path:
    override = os.environ.get("VERDANT_DATA")
    return Path(override) if override else ROOT.parent / "shared" / "data"


def build_dir() -> Path:
    return Path(os.environ.get("VERDANT_BUILD_DIR", ROOT / "build"))


def peer_program(name: str) -> Path:
    path = build_dir() / "benchmarks" / "peers" / name
    if not path.exists():
        raise FileNotFoundError(f"benchmark program {path} is missing; run 'make build' first")
    return path


def summarize(samples_ms: list[float]) -> dict[str, float]:
    return {
        "median_ms": statistics.median(samples_ms),
        "min_ms": min(samples_ms),
        "max_ms": max(samples_ms),
        "repeat": len(samples_ms),
    }


def time_python(fn: Callable[[], Any], repeat: int) -> list[float]:
    fn()  # warm-up
    samples = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        samples.append((time.perf_counter() - start) * 1e3)
    return samples


def time_program(args: list[str | os.PathLike[str]]) -> dict[str, Any]:
    """Run a peer program that prints {"points", "samples_ms"} as JSON on stdout."""
    result = subprocess.run([str(a) for a in args], capture_output=True, text=True, check=False)
    if result.returncode != 0:
        raise RuntimeError(f"{Path(str(args[0])).name} failed: {result.stderr.strip()}")
    return json.loads(result.stdout)


@dataclass
class Row:
    case: str
    contender: str
    points: int
    samples_ms: list[float]
    note: str = ""

    def as_dict(self) -> dict[str, Any]:
        stats = summarize(self.samples_ms)
        return {
            "case": self.case,
            "contender": self.contender,
            "points": self.points,
            **stats,
            "points_per_s": self.points / (stats["median_ms"] / 1e3) if stats["median_ms"] else None,
            "samples_ms": self.samples_ms,
            "note": self.note,
        }


@dataclass
class Bench:
    suite: str
    repeat: int
    quick: bool
    log: Callable[[str], None]
    rows: list[Row] = field(default_factory=list)
    cases: list[dict[str, Any]] = field(default_factory=list)
    extra: dict[str, Any] = field(default_factory=dict)  # suite-specific results for the JSON

    def add(self, case: str, contender: str, points: int, samples_ms: list[float],
            note: str = "") -> None:
        self.rows.append(Row(case, contender, points, samples_ms, note))
        self.log(f"  {case:<34} {contender:<20} {statistics.median(samples_ms):10.2f} ms")

    def describe_case(self, case: str, **facts: Any) -> None:
        self.cases.append({"case": case, **facts})


def format_table(rows: list[dict[str, Any]], baseline: str) -> str:
    """Markdown table; 'vs ours' is the peer's median over Verdant's (above 1: Verdant faster)."""
    lines = [
        "| case | contender | points | median ms | min-max ms | Mpoints/s | time / Verdant's |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: |",
    ]
    ours = {r["case"]: r["median_ms"] for r in rows if r["contender"] == baseline}
    for r in rows:
        ratio = r["median_ms"] / ours[r["case"]] if r["case"] in ours and ours[r["case"]] else None
        rate = f"{r['points_per_s'] / 1e6:.2f}" if r["points_per_s"] else "-"
        lines.append(
            f"| {r['case']} | {r['contender']} | {r['points']:,} | {r['median_ms']:.2f} | "
            f"{r['min_ms']:.2f}-{r['max_ms']:.2f} | {rate} | "
            f"{'-' if ratio is None else f'{ratio:.2f}x'} |"
        )
    return "\n".join(lines)


def machine() -> dict[str, Any]:
    info: dict[str, Any] = {"python": platform.python_version(), "cpus": os.cpu_count()}
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                info["cpu"] = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return info


def run_suite(name: str, repeat: int = 7, quick: bool = False,
              log: Callable[[str], None] = print) -> dict[str, Any]:
    if name not in SUITES:
        raise ValueError(f"unknown benchmark suite '{name}'; choose from {', '.join(SUITES)}")
    if repeat < 1:
        raise ValueError("--repeat must be at least 1")
    if not data_dir().is_dir():
        raise FileNotFoundError(f"benchmark data not found at {data_dir()} (../shared/data, or "
                                "set VERDANT_DATA)")
    module = importlib.import_module(f"benchmarks.{name}")
    bench = Bench(name, repeat=2 if quick else repeat, quick=quick, log=log)
    log(f"bench {name}: {bench.repeat} timed runs per contender after one warm-up")
    started = time.perf_counter()
    module.run(bench)
    rows = [row.as_dict() for row in bench.rows]
    table = format_table(rows, module.BASELINE)
    log("")
    log(table)
    return {
        "suite": name,
        "repeat": bench.repeat,
        "quick": quick,
        "machine": machine(),
        "wall_s": time.perf_counter() - started,
        "baseline": module.BASELINE,
        "cases": bench.cases,
        "rows": rows,
        "table_markdown": table,
        **bench.extra,
    }
