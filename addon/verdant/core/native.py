# SPDX-License-Identifier: GPL-3.0-or-later
"""The compiled library, imported once with an error that says how to build it."""

from __future__ import annotations

try:
    from .. import _native
except ImportError as error:  # pragma: no cover - exercised only on a broken install
    raise ImportError(
        "Verdant's compiled module verdant._native is missing or was built for another "
        f"Python ({error}); build it with 'make build' (Debian 12, /usr/bin/python3 3.11)"
    ) from error

__all__ = ["_native"]
