// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <cstdint>
#include <deque>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "verdant/io/image.hpp"

namespace verdant::io {

// One track of a recording, as the container describes it.
struct MkvTrack {
  int stream = -1;
  std::string name;   // Matroska track name: "DEPTH", "COLOR", "IR" in Azure Kinect recordings
  std::string codec;  // "b16g" (16-bit depth, big-endian), "mjpeg", "nv12", "yuy2", ...
  int width = 0;
  int height = 0;
};

// One capture: a depth frame and, when the recording has colour, the colour frame nearest in
// time (within half a frame interval).
struct MkvFrame {
  int index = 0;
  std::int64_t timestamp_us = 0;  // of the depth frame, from the start of the recording
  Image depth;                    // 16-bit grey, the sensor's depth values (millimetres for K4A)
  std::optional<Image> color;     // 8-bit RGB
  std::int64_t color_timestamp_us = 0;
};

// Reads Azure Kinect DK and Orbbec Femto recordings (Matroska) without the vendor SDK, through
// FFmpeg's libavformat: the DEPTH track (b16g), the COLOR track (MJPEG, NV12 or YUY2) and the
// calibration.json attachment. Frames are read lazily, one capture at a time, paired by
// timestamp. Tracks are found by name, else by codec (the first 16-bit grey track is depth).
// Throws IoError for a file that cannot be opened, FormatError for one that is not such a
// recording (no depth track, frames of the wrong size, a truncated or undecodable frame).
class MkvReader {
 public:
  explicit MkvReader(const std::string& path);
  ~MkvReader();
  MkvReader(const MkvReader&) = delete;
  MkvReader& operator=(const MkvReader&) = delete;

  const std::string& path() const { return path_; }
  const std::vector<MkvTrack>& tracks() const { return tracks_; }
  const MkvTrack& depth_track() const { return tracks_[depth_]; }
  const MkvTrack* color_track() const { return color_ < 0 ? nullptr : &tracks_[color_]; }
  // The calibration.json attachment (Azure Kinect's raw calibration), empty when there is none.
  const std::string& calibration_json() const { return calibration_; }
  double duration_s() const { return duration_s_; }

  // The next capture, or nullopt at the end of the recording. With `decode` false its images
  // are left empty (a capture skipped costs no decoding; its timestamps are still given).
  std::optional<MkvFrame> next(bool decode = true);

 private:
  struct Packet {
    std::int64_t time_us;
    std::vector<std::uint8_t> data;
  };
  struct Context;

  bool read_packet();  // false at the end of the file
  void check_complete() const;  // throws FormatError when the frames end before the duration
  MkvFrame make_frame(const Packet& depth, bool decode);
  Image decode_depth(const Packet& packet) const;
  Image decode_color(const Packet& packet) const;

  std::string path_;
  std::unique_ptr<Context> context_;
  std::vector<MkvTrack> tracks_;
  int depth_ = -1;  // index into tracks_
  int color_ = -1;
  std::string calibration_;
  double duration_s_ = 0.0;
  std::int64_t pair_gap_us_ = 16667;  // half a frame at 30 fps; set from the track's rate
  std::deque<Packet> depth_queue_;
  std::deque<Packet> color_queue_;
  std::int64_t last_time_us_ = 0;
  std::int64_t last_depth_us_ = 0;
  bool at_end_ = false;
  int emitted_ = 0;
};

// Converts 8-bit YUV frames (BT.601, limited range, as USB cameras send them) to RGB.
Image nv12_to_rgb(const std::uint8_t* data, std::size_t size, int width, int height);
Image yuy2_to_rgb(const std::uint8_t* data, std::size_t size, int width, int height);

}  // namespace verdant::io
