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

// The integer LAS-like attributes of point i, in header order.
template <typename F>
void for_each_integer_attribute(const PointCloud& cloud, std::size_t i, F&& f) {
  if (cloud.has_intensity()) f(cloud.intensity[i]);
  if (cloud.has_classification()) f(cloud.classification[i]);
  if (!cloud.return_number.empty()) f(cloud.return_number[i]);
  if (!cloud.number_of_returns.empty()) f(cloud.number_of_returns[i]);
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
  header += "\n";
  if (cloud.sensor_pose) {
    header += "obj_info ";
    header += ply::kSensorPoseKey;
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 4; ++c) {
        header += ' ';
        append_number(header, (*cloud.sensor_pose)(r, c));
      }
    }
    header += "\n";
  }
  header += "element vertex " + std::to_string(cloud.size()) + "\n";
  header += "property float x\nproperty float y\nproperty float z\n";
  if (normals) header += "property float nx\nproperty float ny\nproperty float nz\n";
  if (colors) header += "property uchar red\nproperty uchar green\nproperty uchar blue\n";
  if (cloud.has_intensity()) header += "property ushort intensity\n";
  if (cloud.has_classification()) header += "property uchar classification\n";
  if (!cloud.return_number.empty()) header += "property uchar return_number\n";
  if (!cloud.number_of_returns.empty()) header += "property uchar number_of_returns\n";
  for (const auto& field : cloud.scalar_fields) {
    if (field.name.find_first_of(" \t\r\n") != std::string::npos) {
      throw std::invalid_argument("scalar field name '" + field.name +
                                  "' has white space; PLY property names cannot");
    }
    header += "property double " + field.name + "\n";
  }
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
  buffer.reserve(kChunk * (ascii ? 128 : 32));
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
        for_each_integer_attribute(cloud, i, [&](auto value) {
          buffer += ' ';
          append_number(buffer, static_cast<unsigned>(value));
        });
        for (const auto& field : cloud.scalar_fields) {
          buffer += ' ';
          append_number(buffer, field.values[i]);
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
        for_each_integer_attribute(cloud, i,
                                   [&](auto value) { append_binary(buffer, value, swap); });
        for (const auto& field : cloud.scalar_fields) append_binary(buffer, field.values[i], swap);
      }
    }
    file.write(buffer);
  }
  file.commit();
}

}  // namespace verdant::io
