# SPDX-License-Identifier: GPL-3.0-or-later
"""Azure Kinect / Orbbec Femto recordings (.mkv): the native MkvReader and `ingest` of a
recording. The recordings are made by FFmpeg and mkvtoolnix (tests/samples.py), not by Verdant,
in the layout the Sensor SDK documents; every frame must come back as it was written."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from verdant import _native
from verdant.core import demo_kinect, ingest
from verdant.core.errors import FormatError, UsageError

ROOT = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(ROOT / "tests"))
from samples import coloured_ply, kinect_recording  # noqa: E402

pytestmark = pytest.mark.skipif(shutil.which("mkvmerge") is None or shutil.which("ffmpeg") is None,
                                reason="needs ffmpeg and mkvtoolnix (scripts/install-deps.sh)")
CALIBRATION = json.dumps(demo_kinect.calibration_json()).encode()


def read_all(path):
    reader = _native.MkvReader(str(path))
    frames = []
    while (frame := reader.next_frame()) is not None:
        frames.append(frame)
    return reader, frames


def test_every_depth_frame_round_trips_with_its_colour_and_calibration(tmp_path):
    made = kinect_recording(tmp_path, frames=5, calibration=CALIBRATION)
    reader, frames = read_all(made["path"])
    assert [t["name"] for t in reader.tracks] == ["COLOR", "DEPTH"]
    assert reader.depth_track == {"name": "DEPTH", "codec": "b16g", "width": 320, "height": 288}
    assert reader.color_track["codec"] == "mjpeg"
    assert reader.calibration_json == CALIBRATION
    assert len(frames) == 5
    for k, frame in enumerate(frames):
        assert frame["index"] == k
        assert frame["depth"].dtype == np.uint16
        assert np.array_equal(frame["depth"], made["depth"][k])  # bit for bit
        # 30 fps: a frame every 33.3 ms, the colour of the same capture beside it.
        assert frame["timestamp_us"] == pytest.approx(k * 1e6 / 30, abs=1000)
        assert frame["color_timestamp_us"] == frame["timestamp_us"]
        colour = frame["color"].astype(int)
        assert colour.shape == (720, 1280, 3)
        assert np.abs(colour - made["color"][k]).mean() < 3  # MJPEG is lossy, a little


@pytest.mark.parametrize("codec", ["nv12", "yuy2"])
def test_raw_yuv_colour_tracks_are_converted_to_rgb(tmp_path, codec):
    made = kinect_recording(tmp_path, frames=3, colour=codec, colour_size=(64, 48))
    reader, frames = read_all(made["path"])
    assert reader.color_track["codec"] == codec and reader.calibration_json == b""
    for frame, expected in zip(frames, made["color"]):
        # FFmpeg's RGB -> YUV (BT.601, limited range, chroma subsampled) and back.
        error = np.abs(frame["color"].astype(int) - expected)
        assert error.mean() < 4 and np.percentile(error, 99) < 16


def test_a_depth_only_recording_has_frames_without_colour(tmp_path):
    made = kinect_recording(tmp_path, frames=3, colour=None)
    reader, frames = read_all(made["path"])
    assert reader.color_track is None and len(frames) == 3
    assert all(f["color"] is None and f["color_timestamp_us"] is None for f in frames)


def test_ingest_of_a_recording_writes_a_cloud_per_capture(tmp_path):
    made = kinect_recording(tmp_path / "rec", frames=4, calibration=CALIBRATION)
    report = ingest.ingest_sequence(made["path"], tmp_path / "frames")
    assert report["kind"] == "mkv" and len(report["frames"]) == 4
    assert "calibration.json" in report["calibration"]["source"]
    assert report["tracks"]["depth"]["codec"] == "b16g"
    for frame, depth in zip(report["frames"], made["depth"]):
        cloud = _native.read_cloud(str(tmp_path / "frames" / frame["file"]))[0]
        z = np.asarray(cloud.points)[:, 2]
        # Millimetres on the plane: the cloud lies as far in front of the camera as the frame says.
        assert len(z) > 0.5 * 320 * 288
        assert depth[depth > 0].min() / 1e3 - 1e-6 <= z.min() and z.max() <= depth.max() / 1e3 + 1e-6
        assert cloud.has_colors
    # Through the command line, as DESIGN.md's `ingest SEQUENCE --out-dir DIR`.
    result = subprocess.run([str(ROOT / "bin" / "verdant"), "ingest", str(made["path"]),
                             "--out-dir", str(tmp_path / "cli")], capture_output=True, text=True, encoding="utf-8")
    assert result.returncode == 0, result.stderr
    assert "4 frames" in result.stdout
    result = subprocess.run([str(ROOT / "bin" / "verdant"), "ingest", str(made["path"]),
                             "--out", str(tmp_path / "x.ply")], capture_output=True, text=True, encoding="utf-8")
    assert result.returncode != 0 and "is a recording: give --out-dir" in result.stderr


def test_a_recording_without_calibration_needs_intrinsics(tmp_path):
    made = kinect_recording(tmp_path / "rec", frames=2, colour_size=(320, 288))  # registered
    with pytest.raises(UsageError, match="carries no calibration.json: give --intrinsics"):
        ingest.ingest_sequence(made["path"], tmp_path / "frames")
    # Intrinsics of another camera are refused, not applied.
    with pytest.raises(ValueError, match="320 x 288 but the calibration is for 640 x 480"):
        ingest.ingest_sequence(made["path"], tmp_path / "frames", {"intrinsics": "kinect"})
    report = ingest.ingest_sequence(made["path"], tmp_path / "frames",
                                    overrides={"fx": 250.0, "fy": 250.0, "cx": 160.0, "cy": 144.0})
    assert len(report["frames"]) == 2 and report["calibration"]["source"] == "flags"


def test_bad_recordings_are_refused_with_the_reason(tmp_path):
    with pytest.raises(OSError, match="no such file"):
        _native.MkvReader(str(tmp_path / "missing.mkv"))
    ply = coloured_ply(tmp_path / "cloud.ply")
    fake = tmp_path / "cloud.mkv"
    fake.write_bytes(ply.read_bytes())
    with pytest.raises(FormatError, match="not a Matroska recording"):
        _native.MkvReader(str(fake))
    # Colour but no depth track.
    made = kinect_recording(tmp_path / "colour", frames=2, colour_size=(64, 48))
    colour_only = tmp_path / "colour_only.mkv"
    subprocess.run(["mkvmerge", "-q", "-o", str(colour_only), "--video-tracks", "0",
                    str(made["path"])], capture_output=True)
    with pytest.raises(FormatError, match="no depth track.*COLOR mjpeg"):
        _native.MkvReader(str(colour_only))


def test_a_truncated_recording_says_so(tmp_path):
    made = kinect_recording(tmp_path, frames=6, colour=None)
    data = made["path"].read_bytes()
    cut = tmp_path / "cut.mkv"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    reader = _native.MkvReader(str(cut))
    frames = []
    with pytest.raises(FormatError, match="truncated"):
        while (frame := reader.next_frame()) is not None:
            frames.append(frame)
    # The frames before the cut came back whole.
    for k, frame in enumerate(frames):
        assert np.array_equal(frame["depth"], made["depth"][k])


def test_a_recording_is_a_sequence_for_registration(tmp_path):
    from verdant.core import registration

    made = kinect_recording(tmp_path, frames=5, calibration=CALIBRATION)
    clouds, names, truth = registration.load_sequence([made["path"]], step=2)
    assert names == [f"recording.mkv frame {k}" for k in (0, 2, 4)]
    assert len(clouds) == 3 and truth == [None] * 3
    stops = []
    with pytest.raises(_native.Cancelled):
        registration.load_sequence([made["path"]], progress=lambda f: stops.append(f) or False)
    assert len(stops) == 1
    with pytest.raises(UsageError, match="frame step 0"):
        registration.load_sequence([made["path"]], step=0)
