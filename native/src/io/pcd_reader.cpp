// SPDX-License-Identifier: GPL-3.0-or-later
// PCD reader (PCL's Point Cloud Data format 0.5-0.7: ascii, binary, binary_compressed).
//
// Why not pcl::PCDReader: it turns an unparsable ASCII value into 0 without a word (copyStringValue
// falls back to atof), and it trusts the sizes stored in a binary_compressed body, so a corrupt
// file reads out of bounds. Verdant parses the format itself, checks every count against the file
// size before allocating, and uses PCL's bounds-checked LZF decoder for compressed bodies.
#include <pcl/io/lzf.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <optional>

#include "io/text.hpp"
#include "verdant/common/errors.hpp"
#include "verdant/io/cloud_io.hpp"

namespace verdant::io {
namespace {

constexpr std::size_t kMaxHeaderBytes = 1 << 20;

struct Field {
  std::string name;
  std::size_t size = 4;  // bytes per value
  char type = 'F';       // I, U or F
  std::size_t count = 1;
  std::size_t offset = 0;  // within a binary point record
  std::size_t bytes() const { return size * count; }
  bool padding() const { return name == "_"; }
};

enum class Encoding { kAscii, kBinary, kBinaryCompressed };

struct PcdHeader {
  std::vector<Field> fields;
  std::uint64_t width = 0;
  std::uint64_t height = 0;
  std::uint64_t points = 0;
  Encoding encoding = Encoding::kAscii;
  std::size_t point_size = 0;
  std::size_t body_offset = 0;
  // VIEWPOINT tx ty tz qw qx qy qz: where the sensor stood (PCL's sensor_origin/orientation).
  std::optional<Eigen::Matrix4d> viewpoint;
};

[[noreturn]] void bad_header(std::size_t line, const std::string& what) {
  throw FormatError("PCD header line " + std::to_string(line) + ": " + what);
}

std::uint64_t header_uint(const std::vector<std::string_view>& words, std::size_t line) {
  if (words.size() != 2) bad_header(line, "expected '" + std::string(words[0]) + " <number>'");
  const auto value = text::parse_uint64(words[1]);
  if (!value) {
    bad_header(line, "'" + std::string(words[1]) + "' is not a non-negative integer");
  }
  return *value;
}

PcdHeader parse_header(std::string_view data) {
  if (data.empty()) throw FormatError("the file is empty (0 bytes); it is not a PCD file");
  PcdHeader header;
  std::vector<std::size_t> sizes;
  std::vector<char> types;
  std::vector<std::size_t> counts;
  std::optional<std::uint64_t> points;
  bool have_width = false;
  bool have_height = false;
  std::size_t pos = 0;
  std::size_t line_number = 0;
  while (true) {
    if (pos >= data.size() || pos >= kMaxHeaderBytes) {
      throw FormatError(line_number == 0 || header.fields.empty()
                            ? "not a PCD file: no FIELDS and DATA lines at its start"
                            : "PCD header ends before its DATA line (truncated file?)");
    }
    std::size_t eol = data.find('\n', pos);
    if (eol == std::string_view::npos) eol = data.size();
    std::string_view line = data.substr(pos, eol - pos);
    pos = std::min(data.size(), eol + 1);
    ++line_number;
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    const auto words = text::split_whitespace(line);
    if (words.empty() || words[0].front() == '#') continue;
    const std::string_view key = words[0];
    if (key == "VERSION") continue;
    if (key == "FIELDS" || key == "COLUMNS") {
      header.fields.clear();
      for (std::size_t i = 1; i < words.size(); ++i) {
        Field field;
        field.name = std::string(words[i]);
        header.fields.push_back(field);
      }
      if (header.fields.empty()) bad_header(line_number, "FIELDS names no field");
    } else if (key == "SIZE") {
      sizes.clear();
      for (std::size_t i = 1; i < words.size(); ++i) {
        const auto v = text::parse_uint64(words[i]);
        if (!v || (*v != 1 && *v != 2 && *v != 4 && *v != 8)) {
          bad_header(line_number, "SIZE '" + std::string(words[i]) + "' is not 1, 2, 4 or 8");
        }
        sizes.push_back(static_cast<std::size_t>(*v));
      }
    } else if (key == "TYPE") {
      types.clear();
      for (std::size_t i = 1; i < words.size(); ++i) {
        if (words[i].size() != 1 ||
            std::string_view("IUF").find(words[i][0]) == std::string_view::npos) {
          bad_header(line_number, "TYPE '" + std::string(words[i]) + "' is not I, U or F");
        }
        types.push_back(words[i][0]);
      }
    } else if (key == "COUNT") {
      counts.clear();
      for (std::size_t i = 1; i < words.size(); ++i) {
        const auto v = text::parse_uint64(words[i]);
        if (!v || *v == 0 || *v > 1 << 20) {
          bad_header(line_number, "COUNT '" + std::string(words[i]) + "' is not a positive count");
        }
        counts.push_back(static_cast<std::size_t>(*v));
      }
    } else if (key == "WIDTH") {
      header.width = header_uint(words, line_number);
      have_width = true;
    } else if (key == "HEIGHT") {
      header.height = header_uint(words, line_number);
      have_height = true;
    } else if (key == "POINTS") {
      points = header_uint(words, line_number);
    } else if (key == "VIEWPOINT") {
      if (words.size() != 8) bad_header(line_number, "VIEWPOINT needs 7 numbers");
      double v[7];
      for (int k = 0; k < 7; ++k) {
        const auto value = text::parse_double(words[static_cast<std::size_t>(k + 1)]);
        if (!value || !std::isfinite(*value))
          bad_header(line_number, "VIEWPOINT value is not a number");
        v[k] = *value;
      }
      const Eigen::Quaterniond q(v[3], v[4], v[5], v[6]);
      if (q.norm() < 1e-9) bad_header(line_number, "VIEWPOINT has a zero quaternion");
      Eigen::Matrix4d pose = Eigen::Matrix4d::Identity();
      pose.block<3, 3>(0, 0) = q.normalized().toRotationMatrix();
      pose.block<3, 1>(0, 3) = Eigen::Vector3d(v[0], v[1], v[2]);
      // The identity viewpoint is PCL's default for "unknown", so it says nothing.
      if (!pose.isIdentity()) header.viewpoint = pose;
    } else if (key == "DATA") {
      if (words.size() != 2)
        bad_header(line_number, "expected 'DATA ascii|binary|binary_compressed'");
      if (words[1] == "ascii") {
        header.encoding = Encoding::kAscii;
      } else if (words[1] == "binary") {
        header.encoding = Encoding::kBinary;
      } else if (words[1] == "binary_compressed") {
        header.encoding = Encoding::kBinaryCompressed;
      } else {
        bad_header(line_number, "unknown DATA encoding '" + std::string(words[1]) + "'");
      }
      header.body_offset = pos;
      break;
    } else if (line_number == 1) {
      throw FormatError("not a PCD file: its first line is neither a comment nor a header key");
    } else {
      bad_header(line_number, "unknown key '" + std::string(key) + "'");
    }
  }
  if (header.fields.empty()) throw FormatError("PCD header has no FIELDS line");
  const std::size_t n = header.fields.size();
  if (sizes.size() != n) {
    throw FormatError("PCD header: SIZE gives " + std::to_string(sizes.size()) + " values for " +
                      std::to_string(n) + " FIELDS");
  }
  if (types.size() != n) {
    throw FormatError("PCD header: TYPE gives " + std::to_string(types.size()) + " values for " +
                      std::to_string(n) + " FIELDS");
  }
  if (counts.empty()) counts.assign(n, 1);  // COUNT is optional before PCD 0.7
  if (counts.size() != n) {
    throw FormatError("PCD header: COUNT gives " + std::to_string(counts.size()) + " values for " +
                      std::to_string(n) + " FIELDS");
  }
  std::size_t offset = 0;
  for (std::size_t i = 0; i < n; ++i) {
    Field& f = header.fields[i];
    f.size = sizes[i];
    f.type = types[i];
    f.count = counts[i];
    f.offset = offset;
    if (f.type == 'F' && f.size != 4 && f.size != 8) {
      throw FormatError("PCD header: field '" + f.name + "' is a float of " +
                        std::to_string(f.size) + " bytes; floats are 4 or 8 bytes");
    }
    offset += f.bytes();
  }
  header.point_size = offset;
  // Old files give only POINTS, or only WIDTH; both forms are read as PCL reads them.
  if (!points) {
    if (!have_width) throw FormatError("PCD header has neither POINTS nor WIDTH");
    points = header.width * (have_height ? header.height : 1);
  }
  header.points = *points;
  if (!have_width && !have_height) {
    header.width = header.points;
    header.height = 1;
  } else if (!have_height) {
    header.height = 1;
  } else if (!have_width) {
    throw FormatError("PCD header gives HEIGHT but no WIDTH");
  }
  if (header.height != 0 &&
      header.width > std::numeric_limits<std::uint64_t>::max() / header.height) {
    throw FormatError("PCD header: WIDTH x HEIGHT overflows");
  }
  if (header.width * header.height != header.points) {
    throw FormatError("PCD header: WIDTH (" + std::to_string(header.width) + ") x HEIGHT (" +
                      std::to_string(header.height) + ") is not POINTS (" +
                      std::to_string(header.points) + ")");
  }
  return header;
}

struct FieldIndex {
  const Field* x = nullptr;
  const Field* y = nullptr;
  const Field* z = nullptr;
  const Field* nx = nullptr;
  const Field* ny = nullptr;
  const Field* nz = nullptr;
  const Field* rgb = nullptr;  // "rgb" or "rgba", packed 0x(AA)RRGGBB in 4 bytes
  // Every other single-valued field (intensity, label, curvature, ...) becomes a scalar field.
  std::vector<const Field*> extras;
};

FieldIndex index_fields(const PcdHeader& header, std::vector<std::string>& ignored) {
  FieldIndex index;
  for (const Field& f : header.fields) {
    const Field** slot = nullptr;
    if (f.name == "x") slot = &index.x;
    if (f.name == "y") slot = &index.y;
    if (f.name == "z") slot = &index.z;
    if (f.name == "normal_x") slot = &index.nx;
    if (f.name == "normal_y") slot = &index.ny;
    if (f.name == "normal_z") slot = &index.nz;
    if (f.name == "rgb" || f.name == "rgba") slot = &index.rgb;
    const bool repeated = std::any_of(index.extras.begin(), index.extras.end(),
                                      [&](const Field* e) { return e->name == f.name; });
    if (slot != nullptr && *slot == nullptr && f.count == 1) {
      *slot = &f;
    } else if (slot == nullptr && f.count == 1 && !f.padding() && !repeated) {
      index.extras.push_back(&f);
    } else if (!f.padding()) {
      ignored.push_back(f.name);
    }
  }
  if (!index.x || !index.y || !index.z) {
    throw FormatError("the PCD file has no x, y and z fields, so it holds no points");
  }
  for (const Field* f : {index.x, index.y, index.z, index.nx, index.ny, index.nz}) {
    if (f != nullptr && f->type != 'F') {
      throw FormatError("PCD field '" + f->name + "' has TYPE " + std::string(1, f->type) +
                        "; coordinates and normals must be floats");
    }
  }
  if (index.rgb != nullptr && index.rgb->size != 4) {
    throw FormatError("PCD field '" + index.rgb->name + "' must be 4 bytes (packed colour)");
  }
  if (!(index.nx && index.ny && index.nz)) index.nx = index.ny = index.nz = nullptr;
  return index;
}

double load_float(const char* p, std::size_t size) {
  if (size == 8) {
    double v;
    std::memcpy(&v, p, 8);
    return v;
  }
  float v;
  std::memcpy(&v, p, 4);
  return v;
}

// Any PCD value (I, U or F of 1, 2, 4 or 8 bytes) as a double.
double load_number(const char* p, const Field& f) {
  if (f.type == 'F') return load_float(p, f.size);
  auto load = [p](auto value) {
    std::memcpy(&value, p, sizeof(value));
    return static_cast<double>(value);
  };
  const bool is_signed = f.type == 'I';
  switch (f.size) {
    case 1:
      return is_signed ? load(std::int8_t{}) : load(std::uint8_t{});
    case 2:
      return is_signed ? load(std::int16_t{}) : load(std::uint16_t{});
    case 4:
      return is_signed ? load(std::int32_t{}) : load(std::uint32_t{});
    default:
      return is_signed ? load(std::int64_t{}) : load(std::uint64_t{});
  }
}

Rgb8 unpack_rgb(std::uint32_t packed) {
  return {static_cast<std::uint8_t>((packed >> 16) & 0xff),
          static_cast<std::uint8_t>((packed >> 8) & 0xff),
          static_cast<std::uint8_t>(packed & 0xff)};
}

// Turns decoded per-point values into the cloud, moving float64 survey coordinates to an origin.
class CloudBuilder {
 public:
  CloudBuilder(const FieldIndex& index, std::size_t n) : index_(index) {
    need_shift_ = index.x->size == 8 || index.y->size == 8 || index.z->size == 8;
    cloud_.points.reserve(n);
    if (index.nx) cloud_.normals.reserve(n);
    if (index.rgb) cloud_.colors.reserve(n);
    for (const Field* f : index.extras) cloud_.add_scalar_field(f->name).values.reserve(n);
  }

  // `extras` holds one value per index.extras entry.
  void add(double x, double y, double z, const Eigen::Vector3f& normal, std::uint32_t rgb,
           const std::vector<double>& extras) {
    if (need_shift_ && !shift_ && std::isfinite(x) && std::isfinite(y) && std::isfinite(z)) {
      shift_ = Eigen::Vector3d(std::round(x), std::round(y), std::round(z));
    }
    const Eigen::Vector3d s = shift_.value_or(Eigen::Vector3d::Zero());
    cloud_.points.emplace_back(static_cast<float>(x - s.x()), static_cast<float>(y - s.y()),
                               static_cast<float>(z - s.z()));
    if (index_.nx) cloud_.normals.push_back(normal);
    if (index_.rgb) cloud_.colors.push_back(unpack_rgb(rgb));
    for (std::size_t j = 0; j < extras.size(); ++j)
      cloud_.scalar_fields[j].values.push_back(extras[j]);
  }

  PointCloud finish(const std::optional<Eigen::Matrix4d>& viewpoint) {
    cloud_.origin = shift_.value_or(Eigen::Vector3d::Zero());
    cloud_.sensor_pose = viewpoint;
    return std::move(cloud_);
  }

 private:
  const FieldIndex& index_;
  bool need_shift_ = false;
  std::optional<Eigen::Vector3d> shift_;
  PointCloud cloud_;
};

constexpr std::size_t kProgressStride = 1 << 16;

// Binary records: `column(f, i)` gives the address of field f's value for point i, which covers
// both the row-wise binary layout and the column-wise layout of a decompressed body.
template <typename Column>
PointCloud decode_records(const PcdHeader& header, const FieldIndex& index, Column column,
                          ProgressReporter& progress) {
  const auto n = static_cast<std::size_t>(header.points);
  CloudBuilder builder(index, n);
  Eigen::Vector3f normal = Eigen::Vector3f::Zero();
  std::vector<double> extras(index.extras.size());
  for (std::size_t i = 0; i < n; ++i) {
    const double x = load_float(column(*index.x, i), index.x->size);
    const double y = load_float(column(*index.y, i), index.y->size);
    const double z = load_float(column(*index.z, i), index.z->size);
    if (index.nx) {
      normal =
          Eigen::Vector3f(static_cast<float>(load_float(column(*index.nx, i), index.nx->size)),
                          static_cast<float>(load_float(column(*index.ny, i), index.ny->size)),
                          static_cast<float>(load_float(column(*index.nz, i), index.nz->size)));
    }
    std::uint32_t rgb = 0;
    if (index.rgb) std::memcpy(&rgb, column(*index.rgb, i), 4);
    for (std::size_t j = 0; j < index.extras.size(); ++j) {
      extras[j] = load_number(column(*index.extras[j], i), *index.extras[j]);
    }
    builder.add(x, y, z, normal, rgb, extras);
    if (i % kProgressStride == 0) progress.update(static_cast<double>(i) / static_cast<double>(n));
  }
  return builder.finish(header.viewpoint);
}

PointCloud decode_binary(std::string_view data, const PcdHeader& header, const FieldIndex& index,
                         ProgressReporter& progress) {
  const std::size_t available = data.size() - header.body_offset;
  if (header.point_size == 0 || header.points > available / header.point_size) {
    throw FormatError("truncated file: the header declares " + std::to_string(header.points) +
                      " points of " + std::to_string(header.point_size) + " bytes but only " +
                      std::to_string(available) + " bytes follow the header");
  }
  const char* base = data.data() + header.body_offset;
  const std::size_t stride = header.point_size;
  return decode_records(
      header, index, [&](const Field& f, std::size_t i) { return base + i * stride + f.offset; },
      progress);
}

PointCloud decode_compressed(std::string_view data, const PcdHeader& header,
                             const FieldIndex& index, ProgressReporter& progress) {
  const std::size_t available = data.size() - header.body_offset;
  if (available < 8) {
    throw FormatError("truncated file: a binary_compressed body needs 8 bytes of sizes, found " +
                      std::to_string(available));
  }
  std::uint32_t compressed_size = 0;
  std::uint32_t uncompressed_size = 0;
  std::memcpy(&compressed_size, data.data() + header.body_offset, 4);
  std::memcpy(&uncompressed_size, data.data() + header.body_offset + 4, 4);
  if (compressed_size > available - 8) {
    throw FormatError("truncated file: the compressed body declares " +
                      std::to_string(compressed_size) + " bytes but " +
                      std::to_string(available - 8) + " follow");
  }
  // PCL's writer leaves the "_" padding fields out of the compressed columns.
  std::vector<const Field*> columns;
  std::size_t unpadded = 0;
  for (const Field& f : header.fields) {
    if (f.padding()) continue;
    columns.push_back(&f);
    unpadded += f.bytes();
  }
  if (header.points == 0 && uncompressed_size == 0) {
    return CloudBuilder(index, 0).finish(header.viewpoint);
  }
  if (unpadded == 0 || header.points > std::numeric_limits<std::uint32_t>::max() / unpadded ||
      uncompressed_size != header.points * unpadded) {
    throw FormatError("corrupt binary_compressed body: it says it expands to " +
                      std::to_string(uncompressed_size) + " bytes, but " +
                      std::to_string(header.points) + " points of " + std::to_string(unpadded) +
                      " bytes need " + std::to_string(header.points * unpadded));
  }
  std::vector<char> expanded(uncompressed_size);
  const unsigned got = pcl::lzfDecompress(data.data() + header.body_offset + 8, compressed_size,
                                          expanded.data(), uncompressed_size);
  if (got != uncompressed_size) {
    throw FormatError("corrupt binary_compressed body: LZF data expands to " + std::to_string(got) +
                      " bytes instead of " + std::to_string(uncompressed_size));
  }
  // Column start of every field within the expanded block (structure of arrays).
  std::vector<std::size_t> column_start(header.fields.size(), 0);
  std::size_t start = 0;
  for (const Field* f : columns) {
    column_start[static_cast<std::size_t>(f - header.fields.data())] = start;
    start += f->bytes() * static_cast<std::size_t>(header.points);
  }
  const char* base = expanded.data();
  return decode_records(
      header, index,
      [&](const Field& f, std::size_t i) {
        return base + column_start[static_cast<std::size_t>(&f - header.fields.data())] +
               i * f.bytes();
      },
      progress);
}

PointCloud decode_ascii(std::string_view data, const PcdHeader& header, const FieldIndex& index,
                        ProgressReporter& progress) {
  std::size_t values_per_point = 0;
  for (const Field& f : header.fields) values_per_point += f.count;
  const std::size_t available = data.size() - header.body_offset;
  if (header.points > available / (2 * values_per_point) + 1) {
    throw FormatError("the header declares " + std::to_string(header.points) + " points but only " +
                      std::to_string(available) +
                      " bytes follow it; the file is truncated or POINTS is wrong");
  }
  // Token position of each wanted field within a line.
  auto token_of = [&](const Field* f) -> std::ptrdiff_t {
    if (f == nullptr) return -1;
    std::size_t t = 0;
    for (const Field& g : header.fields) {
      if (&g == f) return static_cast<std::ptrdiff_t>(t);
      t += g.count;
    }
    return -1;
  };
  const std::ptrdiff_t tx = token_of(index.x), ty = token_of(index.y), tz = token_of(index.z);
  const std::ptrdiff_t tnx = token_of(index.nx), tny = token_of(index.ny), tnz = token_of(index.nz);
  const std::ptrdiff_t trgb = token_of(index.rgb);
  std::vector<std::ptrdiff_t> textras;
  for (const Field* f : index.extras) textras.push_back(token_of(f));

  const auto n = static_cast<std::size_t>(header.points);
  CloudBuilder builder(index, n);
  std::vector<double> extras(index.extras.size());
  std::vector<std::string_view> tokens;
  std::size_t pos = header.body_offset;
  std::size_t line_number = static_cast<std::size_t>(
      std::count(data.begin(), data.begin() + static_cast<std::ptrdiff_t>(pos), '\n'));
  std::size_t read = 0;
  auto number = [&](std::ptrdiff_t t, const char* what) {
    const auto v = text::parse_double(tokens[static_cast<std::size_t>(t)]);
    if (!v) {
      throw FormatError("line " + std::to_string(line_number) + ": '" +
                        std::string(tokens[static_cast<std::size_t>(t)]) +
                        "' is not a number (field " + what + ")");
    }
    return *v;
  };
  while (read < n && pos < data.size()) {
    std::size_t eol = data.find('\n', pos);
    if (eol == std::string_view::npos) eol = data.size();
    const std::string_view line = data.substr(pos, eol - pos);
    pos = eol + 1;
    ++line_number;
    tokens = text::split_whitespace(line);
    if (tokens.empty()) continue;
    if (tokens.size() != values_per_point) {
      throw FormatError("line " + std::to_string(line_number) + " has " +
                        std::to_string(tokens.size()) + " values but the header's FIELDS and " +
                        "COUNT describe " + std::to_string(values_per_point));
    }
    Eigen::Vector3f normal = Eigen::Vector3f::Zero();
    if (tnx >= 0) {
      normal = Eigen::Vector3f(static_cast<float>(number(tnx, "normal_x")),
                               static_cast<float>(number(tny, "normal_y")),
                               static_cast<float>(number(tnz, "normal_z")));
    }
    std::uint32_t rgb = 0;
    if (trgb >= 0) {
      const std::string_view token = tokens[static_cast<std::size_t>(trgb)];
      if (index.rgb->type == 'F') {
        // PCL writes packed colour as the float with the same bits.
        const auto v = text::parse_double(token);
        if (!v) {
          throw FormatError("line " + std::to_string(line_number) + ": '" + std::string(token) +
                            "' is not a packed colour");
        }
        const auto f = static_cast<float>(*v);
        std::memcpy(&rgb, &f, 4);
      } else {
        const auto v = text::parse_int64(token);
        if (!v || *v < 0 || *v > 0xffffffffLL) {
          throw FormatError("line " + std::to_string(line_number) + ": '" + std::string(token) +
                            "' is not a packed colour (0 .. 4294967295)");
        }
        rgb = static_cast<std::uint32_t>(*v);
      }
    }
    for (std::size_t j = 0; j < textras.size(); ++j) {
      extras[j] = number(textras[j], index.extras[j]->name.c_str());
    }
    builder.add(number(tx, "x"), number(ty, "y"), number(tz, "z"), normal, rgb, extras);
    ++read;
    if (read % kProgressStride == 0)
      progress.update(static_cast<double>(read) / static_cast<double>(n));
  }
  if (read < n) {
    throw FormatError("truncated file: the header declares " + std::to_string(n) +
                      " points but the data holds " + std::to_string(read));
  }
  return builder.finish(header.viewpoint);
}

ReadResult read_pcd_view(std::string_view data, const ReadOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  const PcdHeader header = parse_header(data);
  ReadResult result;
  result.report.format = "pcd";
  const FieldIndex index = index_fields(header, result.report.ignored);
  ProgressReporter progress(options.progress);
  switch (header.encoding) {
    case Encoding::kAscii:
      result.report.encoding = "ascii";
      result.cloud = decode_ascii(data, header, index, progress);
      break;
    case Encoding::kBinary:
      result.report.encoding = "binary";
      result.cloud = decode_binary(data, header, index, progress);
      break;
    case Encoding::kBinaryCompressed:
      result.report.encoding = "binary_compressed";
      result.cloud = decode_compressed(data, header, index, progress);
      break;
  }
  result.report.points_in_file = result.cloud.size();
  result.report.width = static_cast<std::uint32_t>(
      std::min<std::uint64_t>(header.width, std::numeric_limits<std::uint32_t>::max()));
  result.report.height = static_cast<std::uint32_t>(
      std::min<std::uint64_t>(header.height, std::numeric_limits<std::uint32_t>::max()));
  if (options.drop_non_finite) {
    const auto removed = remove_non_finite(result.cloud);
    result.report.dropped_non_finite = removed.removed_points;
    result.report.cleared_normals = removed.cleared_normals;
  }
  progress.finish();
  result.report.read_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  return result;
}

}  // namespace

ReadResult read_pcd_buffer(const char* data, std::size_t size, const ReadOptions& options) {
  return read_pcd_view(std::string_view(data, size), options);
}

}  // namespace verdant::io
