# SPDX-License-Identifier: GPL-3.0-or-later
"""Scene files: one TOML file names a scene's inputs, per-stage options and outputs.

The schema is built from sections that each stage defines with :func:`define_section`. Loading
checks the whole file against it before any work starts: an unknown section or key, a value of
the wrong type, a choice outside its list or an input file that does not exist is rejected with
a :class:`SceneError` that names the key and the reason.
"""

from __future__ import annotations

import difflib
import math
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from .errors import SceneError

REQUIRED = object()

# Kinds of value a key may hold.
BOOL, INT, FLOAT, STR, CHOICE, PATH, INPUT_FILES, FLOATS = (
    "bool",
    "int",
    "float",
    "str",
    "choice",
    "path",
    "input files",
    "list of numbers",
)


@dataclass(frozen=True)
class Key:
    name: str
    kind: str
    default: Any = REQUIRED
    doc: str = ""
    choices: tuple[str, ...] = ()
    minimum: float | None = None
    maximum: float | None = None


@dataclass
class Section:
    name: str
    doc: str
    keys: dict[str, Key] = field(default_factory=dict)
    # Checks across keys or of values richer than a kind (a zone "8b", a region name): takes the
    # section's converted values, returns the reason they are wrong or None.
    check: Callable[[dict[str, Any]], str | None] | None = None


SCHEMA: dict[str, Section] = {}


def define_section(name: str, doc: str, keys: list[Key],
                   check: Callable[[dict[str, Any]], str | None] | None = None) -> Section:
    """Add a section to the scene schema (each stage defines its own, once)."""
    if name in SCHEMA:
        raise RuntimeError(f"scene section [{name}] is defined twice")
    section = Section(name, doc, {key.name: key for key in keys}, check)
    SCHEMA[name] = section
    return section


define_section(
    "scene",
    "What the scene is and where its outputs go.",
    [
        Key("name", STR, None, "name used in reports; defaults to the file name without .toml"),
        Key(
            "output_dir",
            PATH,
            None,
            "folder for every output, relative to the scene file; defaults to out/<name>; "
            "`--out` overrides it",
        ),
        Key("seed", INT, 0, "seed of every random choice, so a scene reruns to the same bytes",
            minimum=0, maximum=2**63 - 1),
        Key("description", STR, "", "free text carried into the report"),
    ],
)


@dataclass
class Scene:
    """A validated scene: every section present in the file, with defaults filled in."""

    path: Path | None
    base_dir: Path
    values: dict[str, dict[str, Any]]

    @property
    def name(self) -> str:
        return self.values["scene"]["name"]

    @property
    def output_dir(self) -> Path:
        return self.values["scene"]["output_dir"]

    def has(self, section: str) -> bool:
        return section in self.values

    def section(self, section: str) -> dict[str, Any]:
        return self.values[section]

    def effective(self) -> dict[str, Any]:
        """The effective options as JSON-able data (paths as strings)."""

        def plain(value: Any) -> Any:
            if isinstance(value, Path):
                return str(value)
            if isinstance(value, list):
                return [plain(v) for v in value]
            return value

        return {
            name: {key: plain(value) for key, value in section.items()}
            for name, section in self.values.items()
        }


def _suggest(word: str, known: list[str]) -> str:
    close = difflib.get_close_matches(word, known, n=1)
    return f" (did you mean '{close[0]}'?)" if close else ""


def _type_name(value: Any) -> str:
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string",
            list: "a list", dict: "a table"}.get(type(value), type(value).__name__)


def _check_value(key: Key, value: Any, base_dir: Path) -> tuple[Any, str | None]:
    """Returns (converted value, None) or (None, reason)."""
    if key.kind == BOOL:
        if not isinstance(value, bool):
            return None, f"expected true or false, got {_type_name(value)}"
        return value, None
    if key.kind in (INT, FLOAT):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return None, f"expected a number, got {_type_name(value)}"
        if key.kind == INT and not isinstance(value, int):
            return None, f"expected an integer, got {value!r}"
        if isinstance(value, float) and not math.isfinite(value):
            return None, f"expected a finite number, got {value!r}"
        if key.minimum is not None and value < key.minimum:
            return None, f"{value!r} is below the minimum {key.minimum:g}"
        if key.maximum is not None and value > key.maximum:
            return None, f"{value!r} is above the maximum {key.maximum:g}"
        return (float(value) if key.kind == FLOAT else value), None
    if key.kind in (STR, CHOICE, PATH):
        if not isinstance(value, str):
            return None, f"expected a string, got {_type_name(value)}"
        if key.kind == CHOICE and value not in key.choices:
            return None, f"'{value}' is not one of {', '.join(key.choices)}"
        if key.kind == PATH:
            if not value:
                return None, "the path is empty"
            return (base_dir / value), None
        return value, None
    if key.kind == FLOATS:
        if not isinstance(value, list) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in value
        ):
            return None, "expected a list of numbers"
        if not all(math.isfinite(v) for v in value):
            return None, "the list holds a number that is not finite"
        return [float(v) for v in value], None
    if key.kind == INPUT_FILES:
        if isinstance(value, str):
            value = [value]
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            return None, "expected a file name or a list of file names"
        if not value:
            return None, "the list is empty; name at least one input file"
        paths = []
        for item in value:
            path = base_dir / item
            if not path.exists():
                return None, f"'{item}' does not exist (looked for {path})"
            if not path.is_file():
                return None, f"'{item}' is not a file ({path})"
            paths.append(path)
        return paths, None
    raise RuntimeError(f"unknown key kind {key.kind!r}")


def _check_section(section: Section, content: dict[str, Any], base_dir: Path,
                   required: bool = True) -> tuple[dict[str, Any], list[str]]:
    """(converted values with the defaults filled in, problems)."""
    problems: list[str] = []
    checked: dict[str, Any] = {}
    for key_name, value in content.items():
        key = section.keys.get(key_name)
        if key is None:
            problems.append(
                f"[{section.name}] unknown key '{key_name}'"
                f"{_suggest(key_name, list(section.keys))}; known keys: "
                f"{', '.join(section.keys)}"
            )
            continue
        converted, reason = _check_value(key, value, base_dir)
        if reason is not None:
            problems.append(f"[{section.name}] {key_name}: {reason}")
        else:
            checked[key_name] = converted
    for key in section.keys.values():
        if key.name in checked or key.name in content:
            continue
        if key.default is REQUIRED:
            if required:
                problems.append(f"[{section.name}] {key.name}: required ({key.doc})")
        else:
            checked[key.name] = key.default
    if section.check is not None and not problems:
        reason = section.check(checked)
        if reason:
            problems.append(f"[{section.name}] {reason}")
    return checked, problems


def check_section(name: str, content: dict[str, Any], base_dir: Path,
                  required: bool = True) -> dict[str, Any]:
    """One section's values checked as a scene file's would be (the add-on's settings go
    through here): converted, defaults filled in; raises SceneError naming every problem.
    With ``required`` False a required key that is not given is left out, not an error (the
    add-on gives a stage its inputs itself)."""
    if name not in SCHEMA:
        raise SceneError(f"unknown section [{name}]; known sections: {', '.join(sorted(SCHEMA))}")
    checked, problems = _check_section(SCHEMA[name], content, base_dir, required)
    if problems:
        more = f" (and {len(problems) - 1} more: {'; '.join(problems[1:])})" if len(problems) > 1 else ""
        raise SceneError(f"{problems[0]}{more}")
    return checked


def parse_scene(text: str, base_dir: Path, source: str = "<scene>",
                default_name: str = "scene") -> Scene:
    """Validate TOML text against the schema. Relative paths are taken from ``base_dir``."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise SceneError(f"{source}: not valid TOML: {error}") from None
    return scene_from_data(data, base_dir, source, default_name)


def scene_from_data(data: dict[str, Any], base_dir: Path, source: str = "<scene>",
                    default_name: str = "scene") -> Scene:
    """Validate a scene given as data (the tables a TOML file would hold: a scripted scene)
    against the schema. Relative paths are taken from ``base_dir``."""
    if not isinstance(data, dict):
        raise SceneError(f"{source}: a scene is a table of sections, not {_type_name(data)}")
    problems: list[str] = []
    values: dict[str, dict[str, Any]] = {}
    known_sections = sorted(SCHEMA)
    for section_name, content in data.items():
        if section_name not in SCHEMA:
            problems.append(
                f"unknown section [{section_name}]{_suggest(section_name, known_sections)}; "
                f"known sections: {', '.join(known_sections)}"
            )
            continue
        if not isinstance(content, dict):
            problems.append(f"'{section_name}' must be a section ([{section_name}]), not a value")
            continue
        checked, found = _check_section(SCHEMA[section_name], content, base_dir)
        values[section_name] = checked
        problems += found

    if problems:
        more = f" (and {len(problems) - 1} more: {'; '.join(problems[1:])})" if len(problems) > 1 else ""
        raise SceneError(f"{source}: {problems[0]}{more}")

    scene_values = values.setdefault(
        "scene", {key.name: key.default for key in SCHEMA["scene"].keys.values()}
    )
    if not scene_values.get("name"):
        scene_values["name"] = default_name
    if scene_values.get("output_dir") is None:
        scene_values["output_dir"] = base_dir / "out" / scene_values["name"]
    return Scene(path=None, base_dir=base_dir, values=values)


def scene_files(path: str | os.PathLike[str]) -> list[Path]:
    """The scene files a path names: the file itself, or the .toml files in a folder (not its
    subfolders), sorted by name so that every machine of a batch sees the same order."""
    path = Path(path)
    if path.is_dir():
        files = sorted(p for p in path.iterdir() if p.suffix == ".toml" and p.is_file())
        if not files:
            raise SceneError(f"{path}: the folder holds no scene file (.toml)")
        return files
    if not path.exists():
        raise SceneError(f"{path}: no such scene file or folder")
    return [path]


def shard(items: list[Any], spec: str | None) -> list[Any]:
    """The share of a batch one machine of N takes: ``"i/N"`` (1 <= i <= N) takes items i,
    i + N, i + 2N, ... (1-based), so N machines given 1/N .. N/N run each item once."""
    if spec is None:
        return list(items)
    parts = str(spec).split("/")
    if len(parts) != 2 or not all(p.strip().isdigit() for p in parts):
        raise SceneError(f"--shard {spec}: give it as i/N, e.g. 2/4 for the second of four "
                         "machines")
    i, n = int(parts[0]), int(parts[1])
    if not 1 <= i <= n:
        raise SceneError(f"--shard {spec}: i must be from 1 to N ({n})")
    return list(items)[i - 1::n]


def load_scene(path: str | os.PathLike[str]) -> Scene:
    """Read and validate a scene file; raises SceneError or OSError with the reason."""
    scene_path = Path(path)
    if scene_path.is_dir():
        raise SceneError(f"{scene_path}: is a directory; give a scene file (.toml)")
    try:
        text = scene_path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SceneError(f"{scene_path}: no such scene file") from None
    except UnicodeDecodeError:
        raise SceneError(f"{scene_path}: not a text file (scene files are UTF-8 TOML)") from None
    scene = parse_scene(text, scene_path.resolve().parent, str(scene_path), scene_path.stem)
    scene.path = scene_path.resolve()
    return scene


def _toml_literal(value: Any) -> str:
    if value is None:
        return "(see meaning)"
    if isinstance(value, bool):
        return f"`{str(value).lower()}`"
    if isinstance(value, str):
        return f'`"{value}"`'
    return f"`{value}`"


def _number(value: float) -> str:
    return f"{value:g}" if isinstance(value, float) else f"{value:,}"


def describe_schema() -> str:
    """The schema as Markdown, for docs/scene-file.md (scripts/update_docs.py writes it there)."""
    lines: list[str] = []
    for section in SCHEMA.values():
        lines += [f"### [{section.name}]", "", section.doc, "", "| key | kind | default | meaning |",
                  "| --- | --- | --- | --- |"]
        for key in section.keys.values():
            kind = key.kind if key.kind != CHOICE else " / ".join(f"`{c}`" for c in key.choices)
            if key.minimum is not None and key.maximum is not None:
                kind += f" ({_number(key.minimum)} to {_number(key.maximum)})"
            default = "required" if key.default is REQUIRED else _toml_literal(key.default)
            lines.append(f"| `{key.name}` | {kind} | {default} | {key.doc} |")
        lines.append("")
    return "\n".join(lines).rstrip() + "\n"

