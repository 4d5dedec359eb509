# SPDX-License-Identifier: GPL-3.0-or-later
"""Small files made by the tests themselves: a valid coloured cloud and the bad files every
layer must refuse cleanly (truncated, empty, wrong header, a directory, all NaN)."""

from __future__ import annotations

import struct
from pathlib import Path

COLOURED_POINTS = [
    ((0.0, 0.0, 0.0), (255, 0, 0)),
    ((1.0, 0.0, 0.0), (0, 255, 0)),
    ((0.0, 1.0, 0.5), (0, 0, 255)),
    ((1.0, 1.0, 0.25), (128, 128, 128)),
]


def coloured_ply(path: Path, origin: tuple[float, float, float] | None = None) -> Path:
    header = ["ply", "format binary_little_endian 1.0"]
    if origin is not None:
        header.append("obj_info verdant_origin " + " ".join(repr(v) for v in origin))
    header += [
        f"element vertex {len(COLOURED_POINTS)}",
        "property float x", "property float y", "property float z",
        "property uchar red", "property uchar green", "property uchar blue",
        "end_header",
    ]
    body = b"".join(struct.pack("<fffBBB", *p, *c) for p, c in COLOURED_POINTS)
    path.write_bytes(("\n".join(header) + "\n").encode() + body)
    return path


def bad_files(directory: Path) -> dict[str, Path]:
    """Each bad input by name; the value is the path to hand to a reader."""
    directory.mkdir(parents=True, exist_ok=True)
    good = coloured_ply(directory / "good.ply").read_bytes()
    files = {
        "empty": directory / "empty.ply",
        "truncated": directory / "truncated.ply",
        "wrong_header": directory / "wrong_header.ply",
        "directory": directory / "a_directory.ply",
        "all_nan": directory / "all_nan.pcd",
        "unknown_format": directory / "notes.odt",
    }
    files["empty"].write_bytes(b"")
    files["truncated"].write_bytes(good[:-7])
    files["wrong_header"].write_bytes(b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\n"
                                      b"property float qq\nbogus line\nend_header\n1 2\n")
    files["directory"].mkdir(exist_ok=True)
    files["all_nan"].write_text("FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 2\nHEIGHT 1\n"
                                "POINTS 2\nDATA ascii\nnan nan nan\nnan nan nan\n")
    files["unknown_format"].write_text("these are my field notes, not a point cloud\n")
    return files
