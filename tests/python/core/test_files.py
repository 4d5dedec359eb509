# SPDX-License-Identifier: GPL-3.0-or-later
from __future__ import annotations

import json

import pytest

from verdant.core import files


def test_write_json_is_atomic(tmp_path):
    target = tmp_path / "r.json"
    target.write_text("old")
    with pytest.raises(ValueError):
        files.write_json(target, {"bad": float("nan")})  # NaN is not JSON
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["r.json"]
    files.write_json(target, {"b": 1, "a": [1.5]})
    assert json.loads(target.read_text()) == {"b": 1, "a": [1.5]}


def test_unwritable_targets(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist; create it first"):
        files.write_text(tmp_path / "no" / "x.txt", "x")
    with pytest.raises(IsADirectoryError, match="it is a directory"):
        files.write_text(tmp_path, "x")
