# SPDX-License-Identifier: GPL-3.0-or-later
"""Flat option dicts (CLI flags, scene sections, API calls) merged onto a stage's defaults."""

from __future__ import annotations

from typing import Any

from .errors import UsageError


def with_defaults(defaults: dict[str, Any], options: dict[str, Any] | None, what: str) -> dict[str, Any]:
    """``defaults`` updated by ``options``; an unknown key is a UsageError naming the known ones."""
    unknown = set(options or {}) - set(defaults)
    if unknown:
        raise UsageError(f"unknown {what} option(s): {', '.join(sorted(unknown))}; "
                         f"known: {', '.join(sorted(defaults))}")
    return {**defaults, **(options or {})}
