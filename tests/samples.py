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


def kinect_recording(folder: Path, frames: int = 4, depth_size: tuple[int, int] = (320, 288),
                     colour: str | None = "mjpeg", colour_size: tuple[int, int] = (1280, 720),
                     calibration: bytes | None = None, fps: int = 30) -> dict:
    """An Azure Kinect style recording (Matroska) written by tools independent of Verdant:
    FFmpeg writes each track as AVI (depth as raw 16-bit big-endian grey with FOURCC b16g,
    colour as MJPEG or raw NV12 / YUY2), then mkvtoolnix's mkvmerge muxes them into one .mkv
    with the track names DEPTH and COLOR and the calibration.json attachment, the layout the
    Sensor SDK records. Returns the path and the frames written (depth uint16, colour RGB)."""
    import subprocess

    import numpy as np

    folder.mkdir(parents=True, exist_ok=True)
    w, h = depth_size
    yy, xx = np.mgrid[0:h, 0:w]
    # A tilted plane 1 to 2 m away, a little nearer each frame, and a few holes (0 = no depth).
    depth = [(1000 + 2 * xx + yy + 7 * k).astype(np.uint16) for k in range(frames)]
    for k, d in enumerate(depth):
        d[(xx + yy + k) % 37 == 0] = 0
    (folder / "depth.raw").write_bytes(b"".join(d.astype(">u2").tobytes() for d in depth))
    run = lambda *cmd: subprocess.run(cmd, check=True, capture_output=True)  # noqa: E731
    run("ffmpeg", "-v", "error", "-y", "-f", "rawvideo", "-pix_fmt", "gray16be", "-s",
        f"{w}x{h}", "-r", str(fps), "-i", str(folder / "depth.raw"), "-c:v", "rawvideo",
        "-pix_fmt", "gray16be", "-f", "avi", str(folder / "depth.avi"))
    # FFmpeg's AVI muxer stores the frames as they are but will not name them b16g: set the
    # FOURCC in the stream header and the BITMAPINFOHEADER (biCompression) by hand.
    avi = bytearray((folder / "depth.avi").read_bytes())
    strh, strf = avi.find(b"strh"), avi.find(b"strf")
    assert avi[strh + 8:strh + 12] == b"vids" and strf > 0, "unexpected AVI layout"
    avi[strh + 12:strh + 16] = b"b16g"
    avi[strf + 8 + 14:strf + 8 + 16] = struct.pack("<H", 16)  # biBitCount
    avi[strf + 8 + 16:strf + 8 + 20] = b"b16g"                 # biCompression
    (folder / "depth.avi").write_bytes(bytes(avi))
    colours = []
    inputs = ["--track-name", "0:DEPTH", str(folder / "depth.avi")]
    if colour is not None:
        cw, ch = colour_size
        cy, cx = np.mgrid[0:ch, 0:cw]
        # Smooth gradients (MJPEG keeps them close), different each frame.
        colours = [np.stack([(cx * 255 // max(cw - 1, 1)), (cy * 255 // max(ch - 1, 1)),
                             np.full_like(cx, 40 * k % 256)], axis=-1).astype(np.uint8)
                   for k in range(frames)]
        (folder / "color.raw").write_bytes(b"".join(c.tobytes() for c in colours))
        codec = {"mjpeg": ["-c:v", "mjpeg", "-q:v", "2", "-pix_fmt", "yuvj422p"],
                 "nv12": ["-c:v", "rawvideo", "-pix_fmt", "nv12", "-vtag", "NV12"],
                 "yuy2": ["-c:v", "rawvideo", "-pix_fmt", "yuyv422", "-vtag", "YUY2"]}[colour]
        run("ffmpeg", "-v", "error", "-y", "-f", "rawvideo", "-pix_fmt", "rgb24", "-s",
            f"{cw}x{ch}", "-r", str(fps), "-i", str(folder / "color.raw"), *codec, "-f", "avi",
            str(folder / "color.avi"))
        inputs = ["--track-name", "0:COLOR", str(folder / "color.avi")] + inputs
    if calibration is not None:
        (folder / "calibration.json").write_bytes(calibration)
        inputs += ["--attachment-name", "calibration.json", "--attachment-mime-type",
                   "application/octet-stream", "--attach-file", str(folder / "calibration.json")]
    path = folder / "recording.mkv"
    result = subprocess.run(["mkvmerge", "-q", "-o", str(path), *inputs], capture_output=True,
                            text=True)
    if result.returncode not in (0, 1):  # 1: warnings only
        raise RuntimeError(f"mkvmerge failed: {result.stdout} {result.stderr}")
    return {"path": path, "depth": depth, "color": colours, "fps": fps}
