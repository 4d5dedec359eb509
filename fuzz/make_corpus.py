#!/usr/bin/python3
# SPDX-License-Identifier: GPL-3.0-or-later
"""Write the seed corpus of the fuzz targets: small valid files of every form each parser reads,
made here (never copied from ../shared/data). libFuzzer grows the corpus from these."""

from __future__ import annotations

import json
import struct
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "addon"))

import numpy as np  # noqa: E402

from verdant import _native  # noqa: E402


def las(minor: int, fmt: int, extra: bool = False) -> bytes:
    base = [20, 28, 26, 34, 57, 63, 30, 36, 38, 59, 67][fmt]
    header_size = 375 if minor >= 4 else (235 if minor == 3 else 227)
    vlrs = b""
    keys = struct.pack("<12H", 1, 1, 0, 2, 3072, 0, 1, 32633, 3076, 0, 1, 9001)
    vlrs += struct.pack("<H16sHH32s", 0, b"LASF_Projection", 34735, len(keys), b"") + keys
    record = base + (2 if extra else 0)
    if extra:
        d = bytearray(192)
        d[2], d[3] = 3, 0x18
        d[4:4 + 6] = b"height"
        struct.pack_into("<d", d, 112, 0.01)
        vlrs += struct.pack("<H16sHH32s", 0, b"LASF_Spec", 4, 192, b"") + bytes(d)
    h = bytearray(header_size)
    h[0:4] = b"LASF"
    h[24], h[25] = 1, minor
    struct.pack_into("<HIIBHI", h, 94, header_size, header_size + len(vlrs), 1 + extra, fmt, record,
                     0 if minor >= 4 else 3)
    struct.pack_into("<3d3d6d", h, 131, 0.01, 0.01, 0.01, 500000, 4000000, 0,
                     1, 0, 1, 0, 1, 0)
    if minor >= 4:
        struct.pack_into("<Q", h, 247, 3)
    body = b""
    for i in range(3):
        r = bytearray(record)
        struct.pack_into("<3iH", r, 0, i * 30, i * 40, i * 50, 100 * i)
        r[14] = 0x11
        body += bytes(r)
    return bytes(h) + vlrs + body


def main() -> int:
    corpus = HERE / "corpus"
    for name in ("las", "ply", "pcd", "text", "intrinsics", "image"):
        (corpus / name).mkdir(parents=True, exist_ok=True)
    for minor, fmt in ((0, 0), (2, 1), (2, 3), (3, 5), (4, 6), (4, 8), (4, 10)):
        (corpus / "las" / f"1.{minor}_format{fmt}.las").write_bytes(las(minor, fmt, extra=fmt == 8))

    rng = np.random.default_rng(1)
    cloud = _native.PointCloud(rng.uniform(-1, 1, (6, 3)).astype(np.float32),
                               normals=np.tile([0, 0, 1], (6, 1)).astype(np.float32),
                               colors=rng.integers(0, 255, (6, 3), dtype=np.uint8),
                               origin=(612000.5, 4512000.25, 10.0))
    cloud.intensity = np.arange(6, dtype=np.uint16)
    cloud.set_scalar_field("t", np.linspace(0, 1, 6))
    for encoding in ("ascii", "binary_little_endian", "binary_big_endian"):
        options = _native.PlyWriteOptions()
        options.encoding = encoding
        _native.write_ply(cloud, str(corpus / "ply" / f"{encoding}.ply"), options)
    (corpus / "ply" / "range_grid.ply").write_text(
        "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n"
        "property float z\nelement range_grid 3\nproperty list uchar int vertex_indices\n"
        "end_header\n0 0 0\n1 1 1\n1 0\n0\n1 1\n")

    header = ("# .PCD v0.7\nVERSION 0.7\nFIELDS x y z rgb\nSIZE 4 4 4 4\nTYPE F F F U\nCOUNT 1 1 1 1\n"
              "WIDTH 2\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 2\nDATA ")
    (corpus / "pcd" / "ascii.pcd").write_text(header + "ascii\n1 2 3 4278190335\n4 5 6 16711680\n")
    (corpus / "pcd" / "binary.pcd").write_bytes(
        (header + "binary\n").encode() + struct.pack("<3fI3fI", 1, 2, 3, 255, 4, 5, 6, 65280))
    # LZF literal run: control byte n-1 then n bytes; the body is column-wise.
    columns = struct.pack("<2f2f2f2I", 1, 4, 2, 5, 3, 6, 255, 65280)
    lzf = bytes([len(columns) - 1]) + columns
    (corpus / "pcd" / "compressed.pcd").write_bytes(
        (header + "binary_compressed\n").encode() + struct.pack("<II", len(lzf), len(columns)) + lzf)

    (corpus / "text" / "xyz.xyz").write_text("1 2 3\n4 5 6\n")
    (corpus / "text" / "header.csv").write_text("x,y,z,intensity,red,green,blue\n1,2,3,10,255,0,0\n")
    (corpus / "text" / "cloudcompare.txt").write_text("//X Y Z R G B\n1 2 3 0.5 0.5 0.5\n")
    (corpus / "text" / "leica.pts").write_text("2\n1 2 3 50 1 2 3\n4 5 6 60 4 5 6\n")

    (corpus / "intrinsics" / "tum.txt").write_text("517.3 516.5 318.6 255.3 5000\n")
    (corpus / "intrinsics" / "keyed.yaml").write_text("fx: 500\nfy: 500\ncx: 320\ncy: 240\nk1: 0.1\n")
    (corpus / "intrinsics" / "grabber.xml").write_text(
        '<?xml version="1.0"?>\n<depth><focal_length_x>525</focal_length_x><focal_length_y>525'
        "</focal_length_y><principal_point_x>320</principal_point_x><principal_point_y>240"
        "</principal_point_y><z_multiplication_factor>0.001</z_multiplication_factor></depth>\n")
    (corpus / "intrinsics" / "open3d.json").write_text(json.dumps(
        {"width": 640, "height": 480, "intrinsic_matrix": [525, 0, 0, 0, 525, 0, 319.5, 239.5, 1]}))
    camera = {"Intrinsics": {"ModelParameters": [0.5, 0.5, 0.49, 0.49] + [0.1] * 6 + [0, 0, 0, 0]},
              "Rt": {"Rotation": [1, 0, 0, 0, 1, 0, 0, 0, 1], "Translation": [0, 0, 0]}}
    (corpus / "intrinsics" / "azure.json").write_text(json.dumps({"CalibrationInformation": {
        "Cameras": [{**camera, "Location": "CALIBRATION_CameraLocationD0"},
                    {**camera, "Location": "CALIBRATION_CameraLocationPV0",
                     "SensorWidth": 4096, "SensorHeight": 3072}]}}))

    depth = (np.arange(64, dtype=np.uint16) * 997).reshape(8, 8)
    _write_png(depth, corpus / "image" / "depth16.png")
    print(f"corpus written to {corpus}")
    return 0


def _write_png(array: np.ndarray, path: Path) -> None:
    """A 16-bit grey PNG written with zlib, independently of Verdant's writer."""
    import zlib

    rows = b"".join(b"\x00" + row.astype(">u2").tobytes() for row in array)
    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
    ihdr = struct.pack(">IIBBBBB", array.shape[1], array.shape[0], 16, 0, 0, 0, 0)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(rows))
                     + chunk(b"IEND", b""))


if __name__ == "__main__":
    sys.exit(main())
