// SPDX-License-Identifier: GPL-3.0-or-later
#include <charconv>
#include <cstring>
#include <stdexcept>
#include <string>

#include "common/file.hpp"
#include "io/ply_format.hpp"
#include "verdant/common/errors.hpp"
#include "verdant/io/cloud_io.hpp"

namespace verdant::io {

std::string to_string(PlyEncoding encoding) {
  switch (encoding) {
    case PlyEncoding::kAscii:
      return "ascii";
    case PlyEncoding::kBinaryLittleEndian:
      return "binary_little_endian";
    case PlyEncoding::kBinaryBigEndian:
      return "binary_big_endian";
  }
  return "unknown";
}

PlyEncoding ply_encoding_from_string(const std::string& name) {
  if (name == "ascii") return PlyEncoding::kAscii;
  if (name == "binary" || name == "binary_little_endian") return PlyEncoding::kBinaryLittleEndian;
  if (name == "binary_big_endian") return PlyEncoding::kBinaryBigEndian;
  throw std::invalid_argument("unknown PLY encoding '" + name +
                              "'; use ascii, binary_little_endian or binary_big_endian");
}

namespace {

// Shortest text that reads back to the same double (std::to_chars round-trip guarantee).
template <typename T>
void append_number(std::string& out, T value) {
  char buffer[32];
  const auto [end, error] = std::to_chars(buffer, buffer + sizeof(buffer), value);
  if (error != std::errc()) throw std::logic_error("to_chars failed");
  out.append(buffer, end);
}

template <typename T>
void append_binary(std::string& out, T value, bool swap) {
  char bytes[sizeof(T)];
  std::memcpy(bytes, &value, sizeof(T));
  if (swap) {
    for (std::size_t i = 0; i < sizeof(T) / 2; ++i) std::swap(bytes[i], bytes[sizeof(T) - 1 - i]);
  }
  out.append(bytes, sizeof(T));
}

std::string make_header(const PointCloud& cloud, const PlyWriteOptions& options, bool normals,
                        bool colors) {
  std::string header = "ply\nformat " + to_string(options.encoding) + " 1.0\n";
  header += "comment written by Verdant " VERDANT_VERSION "\n";
  if (!options.comment.empty()) {
    if (options.comment.find_first_of("\r\n") != std::string::npos) {
      throw std::invalid_argument("a PLY comment must be a single line");
    }
    header += "comment " + options.comment + "\n";
  }
  header += "obj_info ";
  header += ply::kOriginKey;
  for (int k = 0; k < 3; ++k) {
    header += ' ';
    append_number(header, cloud.origin[k]);
  }
  header += "\nelement vertex " + std::to_string(cloud.size()) + "\n";
  header += "property float x\nproperty float y\nproperty float z\n";
  if (normals) header += "property float nx\nproperty float ny\nproperty float nz\n";
  if (colors) header += "property uchar red\nproperty uchar green\nproperty uchar blue\n";
  header += "end_header\n";
  return header;
}

}  // namespace

void write_ply(const PointCloud& cloud, const std::string& path, const PlyWriteOptions& options) {
  cloud.check_consistent();
  const bool normals = options.write_normals && cloud.has_normals();
  const bool colors = options.write_colors && cloud.has_colors();
  detail::AtomicFile file(path);
  file.write(make_header(cloud, options, normals, colors));

  // Chunks keep memory flat for clouds of hundreds of millions of points.
  constexpr std::size_t kChunk = 1 << 16;
  std::string buffer;
  const bool ascii = options.encoding == PlyEncoding::kAscii;
  const bool swap = options.encoding == PlyEncoding::kBinaryBigEndian;
  buffer.reserve(kChunk * (ascii ? 96 : 27));
  for (std::size_t start = 0; start < cloud.size(); start += kChunk) {
    buffer.clear();
    const std::size_t end = std::min(cloud.size(), start + kChunk);
    for (std::size_t i = start; i < end; ++i) {
      const auto& p = cloud.points[i];
      if (ascii) {
        for (int k = 0; k < 3; ++k) {
          if (k > 0) buffer += ' ';
          append_number(buffer, p[k]);
        }
        if (normals) {
          for (int k = 0; k < 3; ++k) {
            buffer += ' ';
            append_number(buffer, cloud.normals[i][k]);
          }
        }
        if (colors) {
          const Rgb8& c = cloud.colors[i];
          for (int channel : {c.r, c.g, c.b}) {
            buffer += ' ';
            append_number(buffer, channel);
          }
        }
        buffer += '\n';
      } else {
        for (int k = 0; k < 3; ++k) append_binary(buffer, p[k], swap);
        if (normals) {
          for (int k = 0; k < 3; ++k) append_binary(buffer, cloud.normals[i][k], swap);
        }
        if (colors) {
          const Rgb8& c = cloud.colors[i];
          buffer += static_cast<char>(c.r);
          buffer += static_cast<char>(c.g);
          buffer += static_cast<char>(c.b);
        }
      }
    }
    file.write(buffer);
  }
  file.commit();
}

}  // namespace verdant::io
