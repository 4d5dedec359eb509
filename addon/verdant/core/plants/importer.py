# SPDX-License-Identifier: GPL-3.0-or-later
"""``plants import``: CSV tables into the plant database through a column mapping.

A mapping (TOML) says what the table is and how its columns become Verdant's fields::

    [import]
    target = "species"          # species facts, or "measurements" (one measured tree per row)
    encoding = "utf-8"
    reference = { key = "NatCap", title = "Natural Capital plant database", url = "..." }
    units = { height = "ft", crown = "ft" }

    [columns]                   # Verdant field = column of the table
    botanical_name = "Scientific Name"
    height_m = "Height"
    zones = "Hardiness Zone"    # a range "5-9" (spreadsheet dates like "11-Sep" are undone)
    ph = "Soil pH"              # a range "5.5 - 7.0"

    [values.form]               # table value = Verdant value, for fields with vocabularies
    "Evergreen Tree" = "tree"

    [defaults]                  # constants for fields the table does not have
    sources = "NatCap"

Species rows either *merge* into species already in the database (filling facts the database
does not know and reporting disagreements, never overwriting) or are *added* as new species,
which then need every required field. Measurement rows are fitted per species into allometric
relations (crown diameter and height against trunk diameter and each other).

Every row that cannot be used is reported with its line and the reason and skipped; nothing is
guessed. The import is one transaction: ``strict`` makes the first bad row abort it, and an
error or interrupt part-way leaves the database as it was.
"""

from __future__ import annotations

import csv
import hashlib
import io
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from ..errors import FormatError, UsageError, VerdantError
from .db import Allometry, PlantDatabase
from .records import (FOLIAGE, FORMS, GROWTH_RATES, LEVELS, LIGHTS, SOILS, WUCOLS, RecordError,
                      build_species, parse_zone_range, split_list)

TARGETS = ("species", "measurements")
MODES = ("merge", "add")
LENGTH_UNITS = {"m": 1.0, "cm": 0.01, "ft": 0.3048, "in": 0.0254}
SPECIES_COLUMNS = ("botanical_name", "synonyms", "common_en", "common_zh", "family", "genus",
                   "form", "foliage", "height_m", "crown_m", "zones", "zone_min", "zone_max",
                   "light", "wucols", "native_regions", "habitats", "sources", "growth_rate",
                   "ph", "ph_min", "ph_max", "soil", "drought", "flood", "salt", "flowering",
                   "flower_colour", "autumn_colour", "pollinator", "allergenicity",
                   "invasive_regions")
MEASUREMENT_COLUMNS = ("botanical_name", "height_m", "crown_m", "dbh_cm", "age_years")
VOCABULARIES = {"form": FORMS, "foliage": FOLIAGE, "light": LIGHTS, "wucols": WUCOLS,
                "growth_rate": GROWTH_RATES, "soil": SOILS, "drought": LEVELS, "flood": LEVELS,
                "salt": LEVELS, "pollinator": LEVELS, "allergenicity": LEVELS}
MULTI_VALUED = ("light", "soil")
# Merging keeps the database's value; a table that disagrees by more than this is reported.
HEIGHT_CROWN_TOLERANCE = 0.5  # relative
ZONE_TOLERANCE = 2  # zones
MIN_TREES_FOR_FIT = 10


class ImportAborted(VerdantError):
    """A strict import met a bad row; nothing was written."""


@dataclass
class Mapping:
    target: str
    encoding: str
    reference: dict[str, str] | None
    units: dict[str, str]
    columns: dict[str, str]
    values: dict[str, dict[str, str]]
    defaults: dict[str, Any]
    delimiter: str = ","

    @classmethod
    def load(cls, path: str | Path) -> Mapping:
        try:
            with open(path, "rb") as stream:
                raw = tomllib.load(stream)
        except tomllib.TOMLDecodeError as error:
            raise FormatError(f"mapping {path} is not valid TOML: {error}") from None
        except FileNotFoundError:
            raise FileNotFoundError(f"mapping {path} does not exist") from None
        unknown = set(raw) - {"import", "columns", "values", "defaults"}
        if unknown:
            raise UsageError(f"mapping {path}: unknown section(s) {', '.join(sorted(unknown))}; "
                             "use [import], [columns], [values.FIELD], [defaults]")
        head = raw.get("import", {})
        target = head.get("target", "species")
        if target not in TARGETS:
            raise UsageError(f"mapping {path}: target '{target}' is not one of {TARGETS}")
        known = SPECIES_COLUMNS if target == "species" else MEASUREMENT_COLUMNS
        columns = raw.get("columns", {})
        bad = [k for k in list(columns) + list(raw.get("defaults", {})) if k not in known]
        if bad:
            raise UsageError(f"mapping {path}: unknown field(s) {', '.join(bad)} for target "
                             f"{target}; known: {', '.join(known)}")
        if "botanical_name" not in columns:
            raise UsageError(f"mapping {path}: [columns] must map botanical_name")
        units = head.get("units", {})
        for key, unit in units.items():
            if key not in ("height", "crown", "dbh") or unit not in LENGTH_UNITS:
                raise UsageError(f"mapping {path}: units.{key} = '{unit}': give height, crown "
                                 f"or dbh in {', '.join(LENGTH_UNITS)}")
        values = raw.get("values", {})
        for key, table in values.items():
            if key not in VOCABULARIES:
                raise UsageError(f"mapping {path}: [values.{key}] is not a field with a "
                                 "vocabulary")
            for source, target_value in table.items():
                for item in split_list(target_value):
                    if item not in VOCABULARIES[key]:
                        raise UsageError(f"mapping {path}: [values.{key}] maps '{source}' to "
                                         f"'{item}', not one of {', '.join(VOCABULARIES[key])}")
        reference = head.get("reference")
        if reference is not None and not (reference.get("key") and reference.get("title")):
            raise UsageError(f"mapping {path}: import.reference needs key and title")
        return cls(target, head.get("encoding", "utf-8"), reference, units, columns, values,
                   raw.get("defaults", {}), head.get("delimiter", ","))


@dataclass
class ImportReport:
    file: str
    target: str
    mode: str
    rows: int = 0
    accepted: int = 0
    rejected: list[dict[str, Any]] = field(default_factory=list)
    notes: list[dict[str, Any]] = field(default_factory=list)
    added: list[str] = field(default_factory=list)
    merged: list[str] = field(default_factory=list)
    fits: list[dict[str, Any]] = field(default_factory=list)
    dry_run: bool = False

    def reject(self, line: int, kind: str, reason: str) -> None:
        self.rejected.append({"line": line, "kind": kind, "reason": reason})

    def as_dict(self) -> dict[str, Any]:
        by_reason: dict[str, int] = {}
        for r in self.rejected:
            by_reason[r["kind"]] = by_reason.get(r["kind"], 0) + 1
        return {"file": self.file, "target": self.target, "mode": self.mode, "rows": self.rows,
                "accepted": self.accepted, "rejected_rows": len(self.rejected),
                "rejected": self.rejected, "rejections_by_reason": by_reason,
                "notes": self.notes, "added": self.added, "merged": self.merged,
                "fits": self.fits, "dry_run": self.dry_run}


def _rows(path: Path, mapping: Mapping) -> Iterator[tuple[int, dict[str, str]]]:
    try:
        text = path.read_bytes().decode(mapping.encoding)
    except UnicodeDecodeError as error:
        raise FormatError(f"{path} is not {mapping.encoding} text (byte {error.start}); set "
                          "import.encoding in the mapping (for example 'latin-1')") from None
    except LookupError:
        raise UsageError(f"mapping encoding '{mapping.encoding}' is not a known text encoding"
                         ) from None
    reader = csv.DictReader(io.StringIO(text, newline=""), delimiter=mapping.delimiter)
    header = reader.fieldnames or []
    missing = [c for c in mapping.columns.values() if c not in header]
    if missing:
        raise FormatError(f"{path}: the mapping names column(s) {', '.join(map(repr, missing))}"
                          f" that the table does not have (its header: {', '.join(header)})")
    start = 2
    for row in reader:
        yield start, row
        start = reader.line_num + 1


def _convert(mapping: Mapping, row: dict[str, str]) -> tuple[dict[str, Any], list[str],
                                                             dict[str, str]]:
    """Verdant field values from one row; notes; and the fields that could not be read."""
    out: dict[str, Any] = dict(mapping.defaults)
    notes: list[str] = []
    errors: dict[str, str] = {}
    for key, column in mapping.columns.items():
        raw = (row.get(column) or "").strip()
        if not raw:
            continue
        try:
            if key in mapping.values:
                out[key] = _mapped(mapping.values[key], key, column, raw, notes)
            elif key in ("height_m", "crown_m", "dbh_cm"):
                unit = mapping.units.get(key.split("_")[0], "cm" if key == "dbh_cm" else "m")
                try:
                    number = float(raw)
                except ValueError:
                    raise RecordError(f"{column} '{raw}' is not a number") from None
                scale = LENGTH_UNITS[unit] / (0.01 if key == "dbh_cm" else 1.0)
                out[key] = number * scale
            elif key == "zones":
                out["zone_min"], out["zone_max"] = parse_zone_range(raw)
            elif key == "ph":
                parts = [p.strip() for p in raw.replace("–", "-").split("-")]
                try:
                    lo, hi = float(parts[0]), float(parts[-1])
                except ValueError:
                    raise RecordError(f"{column} '{raw}' is not a pH range like 5.5 - 7.0"
                                      ) from None
                if lo == 0 and hi == 0:
                    notes.append(f"{column} '{raw}' is a no-data placeholder; pH left unknown")
                else:
                    out["ph_min"], out["ph_max"] = lo, hi
            else:
                out[key] = raw
        except RecordError as error:
            errors["zone_min" if key == "zones" else "ph_min" if key == "ph" else key] = str(error)
    return out, notes, errors


def _mapped(table: dict[str, str], key: str, column: str, raw: str, notes: list[str]) -> str:
    if raw in table:
        return table[raw]
    items = split_list(raw)
    if key in MULTI_VALUED:
        unmapped = [item for item in items if item not in table]
        if unmapped:
            raise RecordError(f"{column} '{unmapped[0]}' has no {key} in the mapping "
                              f"(mapped: {', '.join(table)})")
        return ";".join(dict.fromkeys(v for item in items for v in split_list(table[item])))
    # A single-valued field listed several ways ("Tree, Shrub"): the first listed that maps.
    for item in items:
        if item in table:
            if len(items) > 1:
                notes.append(f"{column} '{raw}': took '{table[item]}', the first listed")
            return table[item]
    raise RecordError(f"{column} '{raw}' has no {key} in the mapping (mapped: "
                      f"{', '.join(table) or 'nothing'})")


# The fields a merge reads; a bad value elsewhere in the row is noted, not a reason to skip it.
MERGED_FIELDS = ("height_m", "crown_m", "zone_min", "zone_max", "growth_rate", "drought", "flood",
                 "salt", "pollinator", "allergenicity", "flower_colour", "autumn_colour",
                 "ph_min", "ph_max", "soil")


def run(db: PlantDatabase, table: str | Path, mapping: Mapping, *, mode: str = "merge",
        strict: bool = False, dry_run: bool = False) -> ImportReport:
    """Import one table; returns the report (the database is unchanged when dry_run)."""
    if mode not in MODES:
        raise UsageError(f"mode '{mode}' is not one of {', '.join(MODES)}")
    path = Path(table)
    if not path.is_file():
        raise FileNotFoundError(f"table {path} does not exist")
    report = ImportReport(str(path), mapping.target, mode, dry_run=dry_run)

    class _Rollback(Exception):
        pass

    try:
        with db.transaction():
            if mapping.reference:
                ref = mapping.reference
                db.upsert_reference(ref["key"], ref["title"], ref.get("url"))
            if mapping.target == "species":
                _import_species(db, path, mapping, mode, strict, report)
            else:
                _import_measurements(db, path, mapping, strict, report)
            digest = hashlib.sha256(path.read_bytes()).hexdigest()
            db.log_import(str(path), digest, mapping.target, mode, report.rows, report.accepted,
                          len(report.rejected))
            if dry_run:
                raise _Rollback
    except _Rollback:
        pass
    return report


def _fail(strict: bool, report: ImportReport, line: int, kind: str, reason: str) -> None:
    report.reject(line, kind, reason)
    if strict:
        raise ImportAborted(f"{report.file} line {line}: {reason}; nothing was imported "
                            "(strict mode)")


def _import_species(db: PlantDatabase, path: Path, mapping: Mapping, mode: str, strict: bool,
                    report: ImportReport) -> None:
    refs = set(db.references())
    known = _by_name(db)
    seen: dict[str, int] = {}
    source = mapping.reference["key"] if mapping.reference else None
    for line, row in _rows(path, mapping):
        report.rows += 1
        values, notes, errors = _convert(mapping, row)
        name = " ".join(str(values.get("botanical_name", "")).split())
        if not name:
            _fail(strict, report, line, "no name", "botanical name is empty")
            continue
        if name in seen:
            _fail(strict, report, line, "duplicate", f"{name} was already on line {seen[name]}")
            continue
        seen[name] = line
        if source and not values.get("sources"):
            values["sources"] = source
        existing = known.get(name)
        if existing is None and mode == "merge":
            _fail(strict, report, line, "not in the database",
                  f"{name} is not in the database (use --mode add with a mapping that gives "
                  "every required field to add species)")
            continue
        blocking = [msg for key, msg in errors.items()
                    if existing is None or key in MERGED_FIELDS]
        if blocking:
            _fail(strict, report, line, "bad value", f"{name}: {blocking[0]}")
            continue
        notes += [f"ignored: {msg}" for msg in errors.values()]
        for text in notes:
            report.notes.append({"line": line, "species": name, "note": text})
        if existing is None:
            if not values.get("family"):
                genus = values.get("genus") or name.split()[0]
                family = db.family_of_genus(genus)
                if family:  # a fact the database already holds for the genus
                    values["family"] = family
            try:
                record = build_species(values, refs)
            except RecordError as error:
                _fail(strict, report, line, "incomplete or bad record", f"{name}: {error}")
                continue
            if record.botanical_name in known:
                _fail(strict, report, line, "duplicate",
                      f"{name} is {record.botanical_name}, already in the database")
                continue
            db.upsert_species(record, f"import:{source or path.name}")
            known[record.botanical_name] = record
            report.added.append(record.botanical_name)
            report.accepted += 1
            continue
        try:
            _merge(db, existing, values, line, report)
        except RecordError as error:
            _fail(strict, report, line, "bad value", f"{name}: {error}")
            continue
        if source:
            db.add_source(existing.botanical_name, source)
        report.merged.append(existing.botanical_name)
        report.accepted += 1


def _merge(db: PlantDatabase, s, values: dict[str, Any], line: int,
           report: ImportReport) -> None:
    """Fill what the database does not know; report where the table disagrees."""
    updates: dict[str, Any] = {}

    def note(text: str) -> None:
        report.notes.append({"line": line, "species": s.botanical_name, "note": text})

    for key in ("height_m", "crown_m"):
        if key in values:
            table_value = float(values[key])
            if table_value <= 0:
                raise RecordError(f"{key} {table_value:g} is not positive")
            ours = getattr(s, key)
            if abs(table_value - ours) > HEIGHT_CROWN_TOLERANCE * ours:
                note(f"{key} {table_value:.3g} differs from the database's {ours:g} by more "
                     f"than {HEIGHT_CROWN_TOLERANCE * 100:g} %; kept the database's")
    if "zone_min" in values:
        lo, hi = int(values["zone_min"]), int(values["zone_max"])
        if abs(lo - s.zone_min) > ZONE_TOLERANCE or abs(hi - s.zone_max) > ZONE_TOLERANCE:
            note(f"zones {lo}-{hi} differ from the database's {s.zone_min}-{s.zone_max} by more "
                 f"than {ZONE_TOLERANCE}; kept the database's")
    for key in ("growth_rate", "drought", "flood", "salt", "pollinator", "allergenicity",
                "flower_colour", "autumn_colour"):
        if key in values and getattr(s, key) is None:
            value = str(values[key]).strip()
            if key in VOCABULARIES and value not in VOCABULARIES[key]:
                raise RecordError(f"{key} '{value}' is not one of {', '.join(VOCABULARIES[key])}")
            updates[key] = value
    if "ph_min" in values and s.ph_min is None:
        lo, hi = float(values["ph_min"]), float(values["ph_max"])
        if not 2 <= lo <= hi <= 11:
            raise RecordError(f"soil pH {lo:g}-{hi:g} is not a range within 2..11")
        updates["ph_min"], updates["ph_max"] = lo, hi
    if "soil" in values and not s.soil:
        db.add_soils(s.botanical_name, split_list(values["soil"]))
        note(f"soil textures filled: {values['soil']}")
    if updates:
        db.update_fields(s.botanical_name, updates)
        note("filled " + ", ".join(f"{k} = {v}" for k, v in updates.items()))


def _by_name(db: PlantDatabase) -> dict[str, Any]:
    """Species by accepted name and by synonym, read once per import."""
    out = {}
    for s in db.all_species():
        out[s.botanical_name] = s
        for synonym in s.synonyms:
            out[synonym] = s
    return out


def _fit_power(x: np.ndarray, y: np.ndarray) -> tuple[float, float, float]:
    """y = a x^b by least squares in log-log space; returns (a, b, r^2 in log space)."""
    lx, ly = np.log(x), np.log(y)
    A = np.column_stack([np.ones_like(lx), lx])
    (log_a, b), *_ = np.linalg.lstsq(A, ly, rcond=None)
    residual = ly - (log_a + b * lx)
    total = ly - ly.mean()
    r2 = 1.0 - float(residual @ residual) / float(total @ total) if total @ total > 0 else 0.0
    return float(math.exp(log_a)), float(b), r2


def _import_measurements(db: PlantDatabase, path: Path, mapping: Mapping, strict: bool,
                         report: ImportReport) -> None:
    trees: dict[str, list[tuple[float, float, float]]] = {}
    known = _by_name(db)
    source = mapping.reference["key"] if mapping.reference else None
    for line, row in _rows(path, mapping):
        report.rows += 1
        values, _, errors = _convert(mapping, row)
        if errors:
            _fail(strict, report, line, "bad value", next(iter(errors.values())))
            continue
        name = " ".join(str(values.get("botanical_name", "")).split())
        if name not in known:
            _fail(strict, report, line, "not in the database",
                  f"{name or '(no name)'} is not in the database")
            continue
        h, c, d = (values.get("height_m"), values.get("crown_m"), values.get("dbh_cm"))
        bad = [k for k, v in (("height", h), ("crown diameter", c), ("trunk diameter", d))
               if v is None or not math.isfinite(v) or v <= 0]
        if bad:
            _fail(strict, report, line, "missing measurement",
                  f"{name}: {', '.join(bad)} missing or not positive")
            continue
        trees.setdefault(known[name].botanical_name, []).append((h, c, d))
        report.accepted += 1
    for name in sorted(trees):
        data = np.array(trees[name])
        if len(data) < MIN_TREES_FOR_FIT:
            report.notes.append({"species": name, "note": f"only {len(data)} trees; at least "
                                 f"{MIN_TREES_FOR_FIT} are needed to fit allometry"})
            continue
        h, c, d = data[:, 0], data[:, 1], data[:, 2]
        for model, x, y in (("crown_m_from_height_m", h, c), ("height_m_from_dbh_cm", d, h),
                            ("crown_m_from_dbh_cm", d, c)):
            a, b, r2 = _fit_power(x, y)
            db.set_allometry(Allometry(name, model, a, b, r2, len(data), float(x.min()),
                                       float(x.max()), source))
            report.fits.append({"species": name, "model": model, "a": round(a, 5),
                                "b": round(b, 5), "r2": round(r2, 4), "n": len(data),
                                "x_range": [float(x.min()), float(x.max())],
                                "height_p95_m": round(float(np.percentile(h, 95)), 3),
                                "crown_p95_m": round(float(np.percentile(c, 95)), 3)})
