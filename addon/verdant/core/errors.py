# SPDX-License-Identifier: GPL-3.0-or-later
"""Every error Verdant raises on purpose derives from :class:`VerdantError`.

The native library's own errors (``FormatError``, ``IoError``, ``Cancelled``) already derive from
``verdant._native.VerdantError``; the Python layer adds errors for scene files and usage. The
command line prints ``str(error)`` of any of them as its one-line reason, and the add-on shows it
in an operator report.
"""

from __future__ import annotations

from .native import _native

VerdantError = _native.VerdantError
FormatError = _native.FormatError
IoError = _native.IoError
Cancelled = _native.Cancelled


class SceneError(VerdantError, ValueError):
    """A scene file is malformed, names an unknown key or has a bad value."""


class UsageError(VerdantError, ValueError):
    """A command or function was called with arguments that cannot work together."""


# What callers catch to turn a failure into a message instead of a traceback: Verdant's own
# errors, bad arguments (ValueError) and file-system refusals (OSError).
EXPECTED_ERRORS = (VerdantError, ValueError, OSError)


class EmptyInputError(VerdantError, ValueError):
    """An input holds no usable data (zero points, or none left after cleaning)."""
