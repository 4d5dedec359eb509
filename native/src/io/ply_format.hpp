// SPDX-License-Identifier: GPL-3.0-or-later
// The PLY header model shared by the reader and the writer (Turk 1994, "The PLY Polygon File
// Format"); internal to native/src/io.
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "verdant/io/cloud_io.hpp"

namespace verdant::io::ply {

enum class Type : std::uint8_t {
  kInt8,
  kUint8,
  kInt16,
  kUint16,
  kInt32,
  kUint32,
  kFloat32,
  kFloat64
};

std::size_t size_of(Type type);
std::optional<Type> parse_type(std::string_view name);
bool is_float(Type type);

struct Property {
  std::string name;
  Type type = Type::kFloat32;  // for a list: the item type
  bool is_list = false;
  Type count_type = Type::kUint8;
};

struct Element {
  std::string name;
  std::uint64_t count = 0;
  std::vector<Property> properties;

  bool has_lists() const;
  // Bytes per item in a binary body; only meaningful without list properties.
  std::size_t fixed_stride() const;
};

struct Header {
  PlyEncoding encoding = PlyEncoding::kAscii;
  std::vector<Element> elements;
  std::optional<Eigen::Vector3d> origin;       // obj_info verdant_origin
  std::optional<Eigen::Matrix4d> sensor_pose;  // obj_info verdant_sensor_pose (3x4, row-major)
  std::size_t body_offset = 0;            // first byte after the end_header line
};

// Throws FormatError naming the header line that is wrong.
Header parse_header(std::string_view data);

// The obj_info keyword Verdant writes and reads for the float64 origin (DESIGN.md).
inline constexpr std::string_view kOriginKey = "verdant_origin";
inline constexpr std::string_view kSensorPoseKey = "verdant_sensor_pose";

}  // namespace verdant::io::ply
