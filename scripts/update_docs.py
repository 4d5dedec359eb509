#!/usr/bin/python3
# SPDX-License-Identifier: GPL-3.0-or-later
"""Regenerate the parts of docs/ that are derived from the code (the scene-file schema).

tests/python/test_docs.py fails when docs/ and the code disagree; run this to fix it.
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "addon"))

BEGIN = "<!-- BEGIN generated: scene schema (scripts/update_docs.py) -->"
END = "<!-- END generated: scene schema -->"


def generated_schema() -> str:
    from verdant.core import pipeline  # noqa: F401  (defines the stage sections)
    from verdant.core.scene import describe_schema

    return describe_schema()


def splice(text: str, block: str) -> str:
    head, begin, rest = text.partition(BEGIN)
    _, end, tail = rest.partition(END)
    if not begin or not end:
        raise SystemExit(f"docs/scene-file.md lacks the {BEGIN} ... {END} markers")
    return f"{head}{BEGIN}\n\n{block}\n{END}{tail}"


def main() -> int:
    path = ROOT / "docs" / "scene-file.md"
    path.write_text(splice(path.read_text(), generated_schema()))
    print(f"updated {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
