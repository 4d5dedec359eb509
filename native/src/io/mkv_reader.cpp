// SPDX-License-Identifier: GPL-3.0-or-later
// Azure Kinect / Orbbec Femto recordings (Matroska) through FFmpeg's demuxer. The layout is the
// one the Azure Kinect Sensor SDK documents (docs/recording-file-format): video tracks named
// COLOR, DEPTH and IR, depth and IR as V_MS/VFW/FOURCC "b16g" (16-bit grey, big-endian), colour
// as V_MJPEG or FOURCC NV12 / YUY2 / BGRA, and the device calibration as the attachment
// calibration.json. Only demuxing is FFmpeg's; JPEG goes through libjpeg (decode_image), the raw
// formats are converted here.
#include "verdant/io/mkv.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>

#include "verdant/common/errors.hpp"

extern "C" {
#include <libavcodec/avcodec.h>
#include <libavformat/avformat.h>
#include <libavutil/avutil.h>
#include <libavutil/error.h>
#include <libavutil/pixfmt.h>
}

namespace verdant::io {

namespace {

std::string av_error(int code) {
  char text[AV_ERROR_MAX_STRING_SIZE] = {0};
  av_strerror(code, text, sizeof text);
  return text;
}

std::string fourcc(std::uint32_t tag) {
  std::string out;
  for (int i = 0; i < 4; ++i) {
    const char c = static_cast<char>((tag >> (8 * i)) & 0xff);
    if (c >= 32 && c < 127) out += c;
  }
  return out;
}

std::string lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return std::tolower(c); });
  return s;
}

std::string codec_of(const AVCodecParameters* par) {
  if (par->codec_id == AV_CODEC_ID_MJPEG) return "mjpeg";
  // The FOURCC first: a build of FFmpeg that does not know one still passes it through.
  const std::string tag = lower(fourcc(par->codec_tag));
  for (const char* known : {"b16g", "nv12", "yuy2", "bgra"})
    if (tag == known) return known;
  if (par->codec_id == AV_CODEC_ID_RAWVIDEO) {
    if (par->format == AV_PIX_FMT_GRAY16BE) return "b16g";
    if (par->format == AV_PIX_FMT_NV12) return "nv12";
    if (par->format == AV_PIX_FMT_YUYV422) return "yuy2";
    if (par->format == AV_PIX_FMT_BGRA) return "bgra";
    return tag.empty() ? "rawvideo" : tag;
  }
  return avcodec_get_name(par->codec_id);
}

std::uint8_t clamp8(double v) {
  return static_cast<std::uint8_t>(std::lround(std::clamp(v, 0.0, 255.0)));
}

// BT.601 limited range (16-235 luma), the convention of UVC cameras.
void yuv_to_rgb(int y, int u, int v, std::uint8_t* rgb) {
  const double c = 1.164383 * (y - 16), d = u - 128.0, e = v - 128.0;
  rgb[0] = clamp8(c + 1.596027 * e);
  rgb[1] = clamp8(c - 0.391762 * d - 0.812968 * e);
  rgb[2] = clamp8(c + 2.017232 * d);
}

Image rgb_image(int width, int height) {
  Image image;
  image.width = width;
  image.height = height;
  image.channels = 3;
  image.bits = 8;
  image.data8.resize(image.pixels() * 3);
  return image;
}

void check_size(std::size_t size, std::size_t expected, const char* format, int width,
                int height) {
  if (size != expected)
    throw FormatError(std::string("a ") + std::to_string(width) + "x" + std::to_string(height) +
                      " " + format + " frame has " + std::to_string(expected) + " bytes, this one " +
                      std::to_string(size) + ": the recording is truncated or damaged");
}

}  // namespace

Image nv12_to_rgb(const std::uint8_t* data, std::size_t size, int width, int height) {
  if (width <= 0 || height <= 0 || width % 2 || height % 2)
    throw std::invalid_argument("NV12 frames have even, positive sizes");
  const std::size_t w = width, h = height;
  check_size(size, w * h * 3 / 2, "NV12", width, height);
  Image image = rgb_image(width, height);
  const std::uint8_t* uv = data + w * h;
  for (std::size_t r = 0; r < h; ++r)
    for (std::size_t c = 0; c < w; ++c) {
      const std::uint8_t* pair = uv + (r / 2) * w + (c / 2) * 2;
      yuv_to_rgb(data[r * w + c], pair[0], pair[1], &image.data8[(r * w + c) * 3]);
    }
  return image;
}

Image yuy2_to_rgb(const std::uint8_t* data, std::size_t size, int width, int height) {
  if (width <= 0 || height <= 0 || width % 2)
    throw std::invalid_argument("YUY2 frames have an even, positive width");
  const std::size_t w = width, h = height;
  check_size(size, w * h * 2, "YUY2", width, height);
  Image image = rgb_image(width, height);
  for (std::size_t i = 0; i < w * h / 2; ++i) {
    const std::uint8_t* q = data + i * 4;  // Y0 U Y1 V
    yuv_to_rgb(q[0], q[1], q[3], &image.data8[i * 6]);
    yuv_to_rgb(q[2], q[1], q[3], &image.data8[i * 6 + 3]);
  }
  return image;
}

struct MkvReader::Context {
  AVFormatContext* format = nullptr;
  AVPacket* packet = nullptr;
  ~Context() {
    if (packet != nullptr) av_packet_free(&packet);
    if (format != nullptr) avformat_close_input(&format);
  }
};

MkvReader::MkvReader(const std::string& path) : path_(path), context_(std::make_unique<Context>()) {
  std::error_code error;
  if (!std::filesystem::is_regular_file(path, error))
    throw IoError(path + ": no such file (or not a file)");
  av_log_set_level(AV_LOG_QUIET);  // our exceptions carry its reasons; no stderr noise
  // Only Matroska: FFmpeg would otherwise guess among all its formats.
  const AVInputFormat* matroska = av_find_input_format("matroska");
  if (int code = avformat_open_input(&context_->format, path.c_str(), matroska, nullptr); code < 0)
    throw FormatError(path + ": not a Matroska recording (" + av_error(code) +
                      "); Azure Kinect and Orbbec Femto recordings are .mkv files");
  AVFormatContext* format = context_->format;
  if (format->duration > 0)
    duration_s_ = static_cast<double>(format->duration) / static_cast<double>(AV_TIME_BASE);
  for (unsigned i = 0; i < format->nb_streams; ++i) {
    AVStream* stream = format->streams[i];
    const AVCodecParameters* par = stream->codecpar;
    const AVDictionaryEntry* title = av_dict_get(stream->metadata, "title", nullptr, 0);
    if (par->codec_type == AVMEDIA_TYPE_ATTACHMENT) {
      const AVDictionaryEntry* file = av_dict_get(stream->metadata, "filename", nullptr, 0);
      if (file != nullptr && lower(file->value) == "calibration.json" && par->extradata != nullptr)
        calibration_.assign(reinterpret_cast<const char*>(par->extradata), par->extradata_size);
      continue;
    }
    stream->discard = AVDISCARD_ALL;  // until chosen below
    if (par->codec_type != AVMEDIA_TYPE_VIDEO) continue;
    tracks_.push_back({static_cast<int>(i), title != nullptr ? title->value : "", codec_of(par),
                       par->width, par->height});
  }
  auto find = [&](auto accept) {
    for (std::size_t k = 0; k < tracks_.size(); ++k)
      if (accept(tracks_[k])) return static_cast<int>(k);
    return -1;
  };
  auto colour_codec = [](const MkvTrack& t) {
    return t.codec == "mjpeg" || t.codec == "nv12" || t.codec == "yuy2" || t.codec == "bgra";
  };
  depth_ = find([](const MkvTrack& t) { return lower(t.name) == "depth" && t.codec == "b16g"; });
  if (depth_ < 0)  // no track named DEPTH: the first 16-bit grey one that is not infrared
    depth_ = find([](const MkvTrack& t) { return t.codec == "b16g" && lower(t.name) != "ir"; });
  if (depth_ < 0) {
    std::string listed;
    for (const MkvTrack& t : tracks_)
      listed += (listed.empty() ? "" : ", ") + (t.name.empty() ? "(unnamed)" : t.name) + " " + t.codec;
    throw FormatError(path + ": no depth track (a 16-bit b16g video track named DEPTH); its "
                      "video tracks: " + (listed.empty() ? "none" : listed));
  }
  color_ = find([&](const MkvTrack& t) { return lower(t.name) == "color" && colour_codec(t); });
  if (color_ < 0) color_ = find(colour_codec);
  const MkvTrack& depth = tracks_[depth_];
  if (depth.width <= 0 || depth.height <= 0 || depth.width > 16384 || depth.height > 16384)
    throw FormatError(path + ": the depth track's frames are " + std::to_string(depth.width) +
                      "x" + std::to_string(depth.height) + " pixels, not an image size");
  AVStream* stream = format->streams[depth.stream];
  stream->discard = AVDISCARD_DEFAULT;
  const AVRational rate = stream->avg_frame_rate.num > 0 ? stream->avg_frame_rate : stream->r_frame_rate;
  if (rate.num > 0 && rate.den > 0) pair_gap_us_ = std::llround(0.5e6 * rate.den / rate.num);
  if (color_ >= 0) format->streams[tracks_[color_].stream]->discard = AVDISCARD_DEFAULT;
  context_->packet = av_packet_alloc();
  if (context_->packet == nullptr) throw std::bad_alloc();
}

MkvReader::~MkvReader() = default;

bool MkvReader::read_packet() {
  AVPacket* packet = context_->packet;
  const int code = av_read_frame(context_->format, packet);
  if (code == AVERROR_EOF) return false;
  if (code < 0)
    throw FormatError(path_ + ": cannot read past frame " + std::to_string(emitted_) + " (" +
                      av_error(code) + "): the recording is truncated or damaged");
  const AVStream* stream = context_->format->streams[packet->stream_index];
  const std::int64_t ts = packet->pts != AV_NOPTS_VALUE ? packet->pts : packet->dts;
  const std::int64_t time_us = ts == AV_NOPTS_VALUE ? last_time_us_
                                                    : av_rescale_q(ts, stream->time_base, {1, 1000000});
  Packet copy{time_us, std::vector<std::uint8_t>(packet->data, packet->data + packet->size)};
  if (packet->stream_index == tracks_[depth_].stream) {
    depth_queue_.push_back(std::move(copy));
  } else if (color_ >= 0 && packet->stream_index == tracks_[color_].stream) {
    color_queue_.push_back(std::move(copy));
    if (color_queue_.size() > 64) color_queue_.pop_front();  // colour without depth: not kept
  }
  last_time_us_ = std::max(last_time_us_, time_us);
  av_packet_unref(packet);
  return true;
}

std::optional<MkvFrame> MkvReader::next(bool decode) {
  for (;;) {
    // A depth frame goes out once no colour frame closer to it can still come: the demuxer
    // returns packets in time order.
    if (!depth_queue_.empty() &&
        (at_end_ || color_ < 0 || last_time_us_ > depth_queue_.front().time_us + pair_gap_us_)) {
      Packet depth = std::move(depth_queue_.front());
      depth_queue_.pop_front();
      return make_frame(depth, decode);
    }
    if (at_end_) {
      check_complete();
      return std::nullopt;
    }
    if (!read_packet()) at_end_ = true;
  }
}

void MkvReader::check_complete() const {
  // The segment's duration is written in its header: frames ending well before it mean the
  // file was cut short (a copy that stopped, a recorder that crashed).
  if (duration_s_ <= 0) return;
  const double frame_s = 2.0 * static_cast<double>(pair_gap_us_) / 1e6;
  const double end_s = emitted_ > 0 ? static_cast<double>(last_depth_us_) / 1e6 + frame_s : 0.0;
  if (end_s < duration_s_ - 1.5 * frame_s)
    throw FormatError(path_ + ": the recording is truncated: its header says " +
                      std::to_string(duration_s_) + " s, its depth frames end at " +
                      std::to_string(end_s) + " s (after frame " + std::to_string(emitted_) + ")");
}

MkvFrame MkvReader::make_frame(const Packet& depth, bool decode) {
  MkvFrame frame;
  frame.index = emitted_;
  frame.timestamp_us = depth.time_us;
  last_depth_us_ = depth.time_us;
  try {
    if (decode) frame.depth = decode_depth(depth);
    // Colour frames too old for this depth frame are too old for the later ones as well.
    while (!color_queue_.empty() && color_queue_.front().time_us < depth.time_us - pair_gap_us_)
      color_queue_.pop_front();
    auto best = color_queue_.end();
    for (auto it = color_queue_.begin(); it != color_queue_.end(); ++it)
      if (std::llabs(it->time_us - depth.time_us) <= pair_gap_us_ &&
          (best == color_queue_.end() ||
           std::llabs(it->time_us - depth.time_us) < std::llabs(best->time_us - depth.time_us)))
        best = it;
    if (best != color_queue_.end()) {
      if (decode) frame.color = decode_color(*best);
      frame.color_timestamp_us = best->time_us;
      color_queue_.erase(best);
    }
  } catch (const FormatError& e) {
    throw FormatError(path_ + ": frame " + std::to_string(emitted_) + ": " + e.what());
  }
  ++emitted_;
  return frame;
}

Image MkvReader::decode_depth(const Packet& packet) const {
  const MkvTrack& track = tracks_[depth_];
  const std::size_t n = static_cast<std::size_t>(track.width) * track.height;
  check_size(packet.data.size(), n * 2, "b16g depth", track.width, track.height);
  Image image;
  image.width = track.width;
  image.height = track.height;
  image.channels = 1;
  image.bits = 16;
  image.data16.resize(n);
  for (std::size_t i = 0; i < n; ++i)  // big-endian, whatever the machine
    image.data16[i] = static_cast<std::uint16_t>(packet.data[2 * i] << 8 | packet.data[2 * i + 1]);
  return image;
}

Image MkvReader::decode_color(const Packet& packet) const {
  const MkvTrack& track = tracks_[color_];
  const std::uint8_t* data = packet.data.data();
  const std::size_t size = packet.data.size();
  if (track.codec == "mjpeg") return decode_image(data, size, "colour frame (MJPEG)");
  if (track.codec == "nv12") return nv12_to_rgb(data, size, track.width, track.height);
  if (track.codec == "yuy2") return yuy2_to_rgb(data, size, track.width, track.height);
  // BGRA32: drop alpha, swap to RGB.
  const std::size_t n = static_cast<std::size_t>(track.width) * track.height;
  check_size(size, n * 4, "BGRA", track.width, track.height);
  Image image = rgb_image(track.width, track.height);
  for (std::size_t i = 0; i < n; ++i) {
    image.data8[3 * i] = data[4 * i + 2];
    image.data8[3 * i + 1] = data[4 * i + 1];
    image.data8[3 * i + 2] = data[4 * i];
  }
  return image;
}

}  // namespace verdant::io
