# SPDX-License-Identifier: GPL-3.0-or-later
"""The plant database inside Blender's Python: SQLite is there, and a query gives the same
answer as outside Blender for the same catalogue."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

from verdant.core import plants

ROOT = Path(__file__).resolve().parents[2]


def test_query_inside_blender_matches_the_command_line(tmp_path):
    site, rules = plants.conditions_from({"zone": "9a", "light": "full-sun",
                                          "region": "yangtze-delta", "habitat": "park",
                                          "plants": 30})
    with plants.open_database(tmp_path / "inside.sqlite") as db:
        inside = plants.query(db, site, rules)
    out = tmp_path / "outside.json"
    run = subprocess.run(
        [str(ROOT / "bin" / "verdant"), "plants", "query", "--zone", "9a",
         "--light", "full-sun", "--region", "yangtze-delta", "--habitat", "park", "--plants",
         "30", "--db", str(tmp_path / "outside.sqlite"), "--json", str(out)],
        capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    outside = json.loads(out.read_text())
    assert [e["botanical_name"] for e in inside["species"]] == [
        e["botanical_name"] for e in outside["species"]]
    assert inside["mix"]["species"] == outside["mix"]["species"]
