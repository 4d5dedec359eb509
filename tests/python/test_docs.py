# SPDX-License-Identifier: GPL-3.0-or-later
"""The parts of docs/ and README.md that must stay true to the code."""

from __future__ import annotations

import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "scripts"))

import update_docs  # noqa: E402


def test_scene_schema_in_the_docs_matches_the_code():
    text = (ROOT / "docs" / "scene-file.md").read_text()
    assert update_docs.splice(text, update_docs.generated_schema()) == text, (
        "docs/scene-file.md is out of date: run scripts/update_docs.py"
    )


def test_every_cli_command_is_documented():
    from verdant.core.cli import build_parser

    parser = build_parser()
    commands = parser._subparsers._group_actions[0].choices  # argparse keeps them here
    text = (ROOT / "docs" / "cli.md").read_text()
    for name in commands:
        assert re.search(rf"^## {re.escape(name)}$", text, re.M), f"docs/cli.md lacks '{name}'"


def test_readme_gives_the_two_commands():
    text = (ROOT / "README.md").read_text()
    assert "make demo" in text and "make test" in text
    for link in re.findall(r"\]\(([^)#]+)\)", text):
        if not link.startswith("http"):
            assert (ROOT / link).exists(), f"README links to a missing {link}"
