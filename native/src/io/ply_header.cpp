// SPDX-License-Identifier: GPL-3.0-or-later
#include <charconv>
#include <cmath>
#include <limits>
#include <vector>

#include "io/ply_format.hpp"
#include "io/text.hpp"
#include "verdant/common/errors.hpp"

namespace verdant::io::ply {

std::size_t size_of(Type type) {
  switch (type) {
    case Type::kInt8:
    case Type::kUint8:
      return 1;
    case Type::kInt16:
    case Type::kUint16:
      return 2;
    case Type::kInt32:
    case Type::kUint32:
    case Type::kFloat32:
      return 4;
    case Type::kFloat64:
      return 8;
  }
  return 0;
}

bool is_float(Type type) { return type == Type::kFloat32 || type == Type::kFloat64; }

std::optional<Type> parse_type(std::string_view name) {
  // Both the original names (Turk) and the sized names later writers use.
  if (name == "char" || name == "int8") return Type::kInt8;
  if (name == "uchar" || name == "uint8") return Type::kUint8;
  if (name == "short" || name == "int16") return Type::kInt16;
  if (name == "ushort" || name == "uint16") return Type::kUint16;
  if (name == "int" || name == "int32") return Type::kInt32;
  if (name == "uint" || name == "uint32") return Type::kUint32;
  if (name == "float" || name == "float32") return Type::kFloat32;
  if (name == "double" || name == "float64") return Type::kFloat64;
  return std::nullopt;
}

bool Element::has_lists() const {
  for (const auto& p : properties)
    if (p.is_list) return true;
  return false;
}

std::size_t Element::fixed_stride() const {
  std::size_t stride = 0;
  for (const auto& p : properties) stride += size_of(p.type);
  return stride;
}

namespace {

// No real header comes near this; a file without end_header in it is not a PLY file.
constexpr std::size_t kMaxHeaderBytes = 1 << 20;

[[noreturn]] void bad_line(std::size_t line, const std::string& what) {
  throw FormatError("PLY header line " + std::to_string(line) + ": " + what);
}

}  // namespace

Header parse_header(std::string_view data) {
  if (data.empty()) throw FormatError("the file is empty (0 bytes); it is not a PLY file");
  if (data.substr(0, 3) != "ply" || data.size() < 4 || (data[3] != '\n' && data[3] != '\r')) {
    throw FormatError("not a PLY file: it does not start with the line 'ply'");
  }
  Header header;
  bool have_format = false;
  std::size_t pos = 0;
  std::size_t line_number = 0;
  const std::size_t limit = std::min(data.size(), kMaxHeaderBytes);
  while (true) {
    if (pos >= limit) {
      throw FormatError(data.size() > kMaxHeaderBytes
                            ? "PLY header has no end_header line in its first megabyte"
                            : "PLY header ends before its end_header line (truncated file?)");
    }
    const std::size_t eol = data.find('\n', pos);
    if (eol == std::string_view::npos) {
      throw FormatError("PLY header ends before its end_header line (truncated file?)");
    }
    std::string_view line = data.substr(pos, eol - pos);
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    pos = eol + 1;
    ++line_number;
    const auto words = text::split_whitespace(line);
    if (line_number == 1) continue;  // "ply"
    if (words.empty()) continue;
    const std::string_view keyword = words[0];
    if (keyword == "end_header") {
      header.body_offset = pos;
      break;
    }
    if (keyword == "comment") continue;
    if (keyword == "format") {
      if (words.size() != 3) bad_line(line_number, "expected 'format <encoding> 1.0'");
      if (words[1] == "ascii") {
        header.encoding = PlyEncoding::kAscii;
      } else if (words[1] == "binary_little_endian") {
        header.encoding = PlyEncoding::kBinaryLittleEndian;
      } else if (words[1] == "binary_big_endian") {
        header.encoding = PlyEncoding::kBinaryBigEndian;
      } else {
        bad_line(line_number, "unknown encoding '" + std::string(words[1]) +
                                  "' (ascii, binary_little_endian or binary_big_endian)");
      }
      if (words[2] != "1.0") {
        bad_line(line_number, "version '" + std::string(words[2]) + "' is not 1.0");
      }
      have_format = true;
      continue;
    }
    if (keyword == "obj_info") {
      if (words.size() >= 2 && (words[1] == kOriginKey || words[1] == kSensorPoseKey)) {
        const bool is_origin = words[1] == kOriginKey;
        const std::size_t count = is_origin ? 3 : 12;
        if (words.size() != 2 + count) {
          bad_line(line_number, "obj_info " + std::string(words[1]) + " needs " +
                                    std::to_string(count) + " numbers");
        }
        std::vector<double> numbers;
        for (std::size_t k = 0; k < count; ++k) {
          const auto value = text::parse_double(words[2 + k]);
          if (!value || !std::isfinite(*value)) {
            bad_line(line_number, std::string(words[1]) + " value '" + std::string(words[2 + k]) +
                                      "' is not a finite number");
          }
          numbers.push_back(*value);
        }
        if (is_origin) {
          header.origin = Eigen::Vector3d(numbers[0], numbers[1], numbers[2]);
        } else {
          Eigen::Matrix4d pose = Eigen::Matrix4d::Identity();
          for (int r = 0; r < 3; ++r)
            for (int c = 0; c < 4; ++c) pose(r, c) = numbers[static_cast<std::size_t>(4 * r + c)];
          header.sensor_pose = pose;
        }
      }
      continue;
    }
    if (keyword == "element") {
      if (words.size() != 3) bad_line(line_number, "expected 'element <name> <count>'");
      Element element;
      element.name = std::string(words[1]);
      const auto count = text::parse_uint64(words[2]);
      if (!count) {
        bad_line(line_number,
                 "element count '" + std::string(words[2]) + "' is not a non-negative integer");
      }
      element.count = *count;
      header.elements.push_back(std::move(element));
      continue;
    }
    if (keyword == "property") {
      if (header.elements.empty()) bad_line(line_number, "property before any element");
      Property property;
      if (words.size() == 5 && words[1] == "list") {
        const auto count_type = parse_type(words[2]);
        const auto item_type = parse_type(words[3]);
        if (!count_type || !item_type) {
          bad_line(line_number, "unknown type in list property");
        }
        if (is_float(*count_type)) bad_line(line_number, "a list count cannot be a float");
        property.is_list = true;
        property.count_type = *count_type;
        property.type = *item_type;
        property.name = std::string(words[4]);
      } else if (words.size() == 3) {
        const auto type = parse_type(words[1]);
        if (!type) bad_line(line_number, "unknown property type '" + std::string(words[1]) + "'");
        property.type = *type;
        property.name = std::string(words[2]);
      } else {
        bad_line(line_number,
                 "expected 'property <type> <name>' or "
                 "'property list <count type> <item type> <name>'");
      }
      header.elements.back().properties.push_back(std::move(property));
      continue;
    }
    bad_line(line_number, "unknown keyword '" + std::string(keyword) + "'");
  }
  if (!have_format) throw FormatError("PLY header has no 'format' line");
  return header;
}

}  // namespace verdant::io::ply
