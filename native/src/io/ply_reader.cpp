// SPDX-License-Identifier: GPL-3.0-or-later
// PLY reader: one pass over a memory-mapped file, no per-value callbacks, bounds checked before
// anything is allocated so that a hostile header cannot ask for terabytes.
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <optional>

#include "io/ply_format.hpp"
#include "io/text.hpp"
#include "verdant/common/errors.hpp"
#include "verdant/common/memory.hpp"
#include "verdant/io/cloud_io.hpp"

static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__,
              "the binary readers assume a little-endian host");

namespace verdant::io {
namespace {

using ply::Element;
using ply::Header;
using ply::Property;
using ply::Type;

// Where a vertex property's value goes. Values past kSlotCount are scalar fields: slot
// kSlotCount + j is the j-th extra property.
enum Slot : int {
  kX,
  kY,
  kZ,
  kNx,
  kNy,
  kNz,
  kR,
  kG,
  kB,
  kIntensity,
  kClass,
  kReturn,
  kReturns,
  kSlotCount,
  kNone = -1
};
using Values = std::vector<double>;

Slot slot_of(const Property& property) {
  const std::string& name = property.name;
  if (name == "x") return kX;
  if (name == "y") return kY;
  if (name == "z") return kZ;
  if (name == "nx" || name == "normal_x") return kNx;
  if (name == "ny" || name == "normal_y") return kNy;
  if (name == "nz" || name == "normal_z") return kNz;
  if (name == "red" || name == "r" || name == "diffuse_red") return kR;
  if (name == "green" || name == "g" || name == "diffuse_green") return kG;
  if (name == "blue" || name == "b" || name == "diffuse_blue") return kB;
  // Integer intensities and classes are the LAS-like fields; a float "intensity" (a scanner's
  // reflectance in 0..1) is kept as a scalar field instead of being rounded away.
  if (!ply::is_float(property.type)) {
    if (name == "intensity") return kIntensity;
    if (name == "classification" || name == "class") return kClass;
    if (name == "return_number") return kReturn;
    if (name == "number_of_returns") return kReturns;
  }
  return kNone;
}

template <typename T>
T load_raw(const char* p, bool swap) {
  T value;
  if (!swap) {
    std::memcpy(&value, p, sizeof(T));
  } else {
    char bytes[sizeof(T)];
    for (std::size_t i = 0; i < sizeof(T); ++i) bytes[i] = p[sizeof(T) - 1 - i];
    std::memcpy(&value, bytes, sizeof(T));
  }
  return value;
}

double load(const char* p, Type type, bool swap) {
  switch (type) {
    case Type::kInt8:
      return load_raw<std::int8_t>(p, false);
    case Type::kUint8:
      return load_raw<std::uint8_t>(p, false);
    case Type::kInt16:
      return load_raw<std::int16_t>(p, swap);
    case Type::kUint16:
      return load_raw<std::uint16_t>(p, swap);
    case Type::kInt32:
      return load_raw<std::int32_t>(p, swap);
    case Type::kUint32:
      return load_raw<std::uint32_t>(p, swap);
    case Type::kFloat32:
      return load_raw<float>(p, swap);
    case Type::kFloat64:
      return load_raw<double>(p, swap);
  }
  return 0.0;
}

// Where the vertex values go, and how colour values map to 0..255.
struct VertexLayout {
  std::array<const Property*, kSlotCount> by_slot{};
  std::vector<int> slot_of_property;     // one per property of the element; kNone for lists
  std::vector<std::string> extra_names;  // scalar fields, slot kSlotCount + j
  bool has_normals = false;
  bool has_colors = false;
  bool float_colors = false;
  bool coords_need_shift = false;  // float64 or integer coordinates: keep precision via origin
  std::size_t value_count() const { return kSlotCount + extra_names.size(); }
};

VertexLayout make_layout(const Element& vertex, std::vector<std::string>& ignored) {
  VertexLayout layout;
  for (const auto& property : vertex.properties) {
    if (property.is_list) {
      layout.slot_of_property.push_back(kNone);
      ignored.push_back("vertex." + property.name);
      continue;
    }
    int slot = slot_of(property);
    if (slot != kNone && layout.by_slot[slot] != nullptr) slot = kNone;  // a repeated name
    if (slot == kNone) {
      const bool repeated = std::find(layout.extra_names.begin(), layout.extra_names.end(),
                                      property.name) != layout.extra_names.end();
      if (repeated) {
        layout.slot_of_property.push_back(kNone);
        ignored.push_back("vertex." + property.name);
        continue;
      }
      slot = static_cast<int>(kSlotCount + layout.extra_names.size());
      layout.extra_names.push_back(property.name);
    } else {
      layout.by_slot[slot] = &property;
    }
    layout.slot_of_property.push_back(slot);
  }
  for (Slot s : {kX, kY, kZ}) {
    if (layout.by_slot[s] == nullptr) {
      throw FormatError("the vertex element has no '" + std::string(1, "xyz"[s]) +
                        "' property; a point cloud needs x, y and z");
    }
  }
  layout.has_normals = layout.by_slot[kNx] && layout.by_slot[kNy] && layout.by_slot[kNz];
  layout.has_colors = layout.by_slot[kR] && layout.by_slot[kG] && layout.by_slot[kB];
  if (layout.has_colors) {
    layout.float_colors = ply::is_float(layout.by_slot[kR]->type) ||
                          ply::is_float(layout.by_slot[kG]->type) ||
                          ply::is_float(layout.by_slot[kB]->type);
  }
  for (Slot s : {kX, kY, kZ}) {
    if (layout.by_slot[s]->type != Type::kFloat32) layout.coords_need_shift = true;
  }
  return layout;
}

template <typename T>
T clamp_to(double value) {
  if (!std::isfinite(value)) return 0;
  return static_cast<T>(
      std::clamp(std::round(value), 0.0, static_cast<double>(std::numeric_limits<T>::max())));
}

std::uint8_t integer_color(double value, Type type) {
  if (type == Type::kUint16) value = value / 257.0;  // 65535 -> 255
  return static_cast<std::uint8_t>(std::clamp(std::lround(value), 0L, 255L));
}

// Collects decoded vertices; converts to the cloud's types once the element is done.
class VertexSink {
 public:
  VertexSink(const VertexLayout& layout, std::size_t count) : layout_(layout) {
    reserve_huge(points_, count);
    if (layout.by_slot[kIntensity]) reserve_huge(intensity_, count);
    if (layout.by_slot[kClass]) reserve_huge(classification_, count);
    if (layout.by_slot[kReturn]) reserve_huge(return_number_, count);
    if (layout.by_slot[kReturns]) reserve_huge(number_of_returns_, count);
    extras_.resize(layout.extra_names.size());
    for (auto& extra : extras_) reserve_huge(extra, count);
    if (layout.has_normals) reserve_huge(normals_, count);
    if (layout.has_colors) {
      if (layout.float_colors) {
        reserve_huge(float_colors_, count);
      } else {
        reserve_huge(colors_, count);
      }
    }
  }

  void add(const Values& v) {
    if (layout_.coords_need_shift && !shift_ && std::isfinite(v[kX]) && std::isfinite(v[kY]) &&
        std::isfinite(v[kZ])) {
      // Survey coordinates in float64 (UTM northings of 10^6 m and more): move the first point
      // to the origin so that float32 keeps sub-millimetre resolution across the site.
      shift_ = Eigen::Vector3d(std::round(v[kX]), std::round(v[kY]), std::round(v[kZ]));
    }
    const Eigen::Vector3d s = shift_.value_or(Eigen::Vector3d::Zero());
    points_.emplace_back(static_cast<float>(v[kX] - s.x()), static_cast<float>(v[kY] - s.y()),
                         static_cast<float>(v[kZ] - s.z()));
    if (layout_.has_normals) {
      normals_.emplace_back(static_cast<float>(v[kNx]), static_cast<float>(v[kNy]),
                            static_cast<float>(v[kNz]));
    }
    if (layout_.has_colors) {
      if (layout_.float_colors) {
        float_colors_.emplace_back(static_cast<float>(v[kR]), static_cast<float>(v[kG]),
                                   static_cast<float>(v[kB]));
      } else {
        colors_.push_back({integer_color(v[kR], layout_.by_slot[kR]->type),
                           integer_color(v[kG], layout_.by_slot[kG]->type),
                           integer_color(v[kB], layout_.by_slot[kB]->type)});
      }
    }
    if (layout_.by_slot[kIntensity]) intensity_.push_back(clamp_to<std::uint16_t>(v[kIntensity]));
    if (layout_.by_slot[kClass]) classification_.push_back(clamp_to<std::uint8_t>(v[kClass]));
    if (layout_.by_slot[kReturn]) return_number_.push_back(clamp_to<std::uint8_t>(v[kReturn]));
    if (layout_.by_slot[kReturns]) {
      number_of_returns_.push_back(clamp_to<std::uint8_t>(v[kReturns]));
    }
    for (std::size_t j = 0; j < extras_.size(); ++j) extras_[j].push_back(v[kSlotCount + j]);
  }

  PointCloud finish(const Eigen::Vector3d& header_origin) {
    PointCloud cloud;
    cloud.origin = header_origin + shift_.value_or(Eigen::Vector3d::Zero());
    cloud.points = std::move(points_);
    cloud.normals = std::move(normals_);
    cloud.intensity = std::move(intensity_);
    cloud.classification = std::move(classification_);
    cloud.return_number = std::move(return_number_);
    cloud.number_of_returns = std::move(number_of_returns_);
    for (std::size_t j = 0; j < extras_.size(); ++j) {
      cloud.scalar_fields.push_back({layout_.extra_names[j], std::move(extras_[j])});
    }
    if (layout_.float_colors) {
      // Float colour is 0..1 by convention, but some writers store 0..255 as float: decide from
      // the data, not from a guess per value.
      float max_value = 0.0f;
      for (const auto& c : float_colors_) {
        if (c.allFinite()) max_value = std::max(max_value, c.maxCoeff());
      }
      const float scale = max_value <= 1.0f ? 255.0f : 1.0f;
      cloud.colors.reserve(float_colors_.size());
      for (const auto& c : float_colors_) {
        auto channel = [scale](float x) {
          if (!std::isfinite(x)) return std::uint8_t{0};
          return static_cast<std::uint8_t>(std::clamp(std::lround(x * scale), 0L, 255L));
        };
        cloud.colors.push_back({channel(c.x()), channel(c.y()), channel(c.z())});
      }
    } else {
      cloud.colors = std::move(colors_);
    }
    return cloud;
  }

 private:
  const VertexLayout& layout_;
  std::optional<Eigen::Vector3d> shift_;
  Buffer<Eigen::Vector3f> points_;
  Buffer<Eigen::Vector3f> normals_;
  Buffer<Rgb8> colors_;
  Buffer<Eigen::Vector3f> float_colors_;
  Buffer<std::uint16_t> intensity_;
  Buffer<std::uint8_t> classification_;
  Buffer<std::uint8_t> return_number_;
  Buffer<std::uint8_t> number_of_returns_;
  std::vector<Buffer<double>> extras_;
};

constexpr std::size_t kProgressStride = 1 << 16;

// ---- binary bodies -------------------------------------------------------------------------

class BinaryBody {
 public:
  BinaryBody(std::string_view data, std::size_t offset, bool swap)
      : data_(data), pos_(offset), swap_(swap) {}

  std::size_t remaining() const { return data_.size() - pos_; }

  [[noreturn]] void truncated(const Element& element, std::uint64_t item) const {
    throw FormatError("truncated file: the header declares " + std::to_string(element.count) +
                      " items of element '" + element.name + "' but the data ends in item " +
                      std::to_string(item));
  }

  // Reads one item, storing slot values when `values` is given.
  void read_item(const Element& element, const VertexLayout* layout, std::uint64_t item,
                 Values* values) {
    for (std::size_t k = 0; k < element.properties.size(); ++k) {
      const Property& property = element.properties[k];
      if (property.is_list) {
        const std::size_t count_size = ply::size_of(property.count_type);
        if (remaining() < count_size) truncated(element, item);
        const double count = load(data_.data() + pos_, property.count_type, swap_);
        pos_ += count_size;
        if (count < 0) {
          throw FormatError("element '" + element.name + "' item " + std::to_string(item) +
                            ": list '" + property.name + "' has a negative length");
        }
        const double bytes = count * static_cast<double>(ply::size_of(property.type));
        if (bytes > static_cast<double>(remaining())) truncated(element, item);
        pos_ += static_cast<std::size_t>(bytes);
        continue;
      }
      const std::size_t size = ply::size_of(property.type);
      if (remaining() < size) truncated(element, item);
      if (values != nullptr) {
        const int slot = layout->slot_of_property[k];
        if (slot != kNone) {
          (*values)[static_cast<std::size_t>(slot)] =
              load(data_.data() + pos_, property.type, swap_);
        }
      }
      pos_ += size;
    }
  }

  // Every item takes at least its scalars and its list counts; refuse counts the file cannot
  // hold before anything is reserved for them.
  void check_plausible(const Element& element) const {
    std::size_t min_bytes = 0;
    for (const auto& p : element.properties) {
      min_bytes += ply::size_of(p.is_list ? p.count_type : p.type);
    }
    if (min_bytes != 0 && element.count > remaining() / min_bytes) {
      truncated(element, remaining() / min_bytes);
    }
  }

  void skip_element(const Element& element, ProgressReporter& progress) {
    check_plausible(element);
    if (!element.has_lists()) {
      const std::size_t stride = element.fixed_stride();
      if (stride != 0 && element.count > remaining() / stride)
        truncated(element, remaining() / stride);
      pos_ += static_cast<std::size_t>(element.count) * stride;
      return;
    }
    for (std::uint64_t i = 0; i < element.count; ++i) {
      read_item(element, nullptr, i, nullptr);
      if (i % kProgressStride == 0) progress.update(0.0);
    }
  }

  void read_vertices(const Element& element, const VertexLayout& layout, VertexSink& sink,
                     ProgressReporter& progress) {
    Values values(layout.value_count(), 0.0);
    if (!element.has_lists()) {
      // Fixed stride: one bounds check for the whole element, then straight loads.
      const std::size_t stride = element.fixed_stride();
      if (stride == 0 || element.count > remaining() / stride) {
        truncated(element, stride == 0 ? 0 : remaining() / stride);
      }
      struct Field {
        std::size_t offset;
        Type type;
        std::size_t slot;
      };
      std::vector<Field> fields;
      std::size_t offset = 0;
      for (std::size_t k = 0; k < element.properties.size(); ++k) {
        if (layout.slot_of_property[k] != kNone) {
          fields.push_back({offset, element.properties[k].type,
                            static_cast<std::size_t>(layout.slot_of_property[k])});
        }
        offset += ply::size_of(element.properties[k].type);
      }
      const char* base = data_.data() + pos_;
      for (std::uint64_t i = 0; i < element.count; ++i) {
        const char* item = base + i * stride;
        for (const Field& f : fields) values[f.slot] = load(item + f.offset, f.type, swap_);
        sink.add(values);
        if (i % kProgressStride == 0)
          progress.update(static_cast<double>(i) / static_cast<double>(element.count));
      }
      pos_ += static_cast<std::size_t>(element.count) * stride;
      return;
    }
    for (std::uint64_t i = 0; i < element.count; ++i) {
      read_item(element, &layout, i, &values);
      sink.add(values);
      if (i % kProgressStride == 0)
        progress.update(static_cast<double>(i) / static_cast<double>(element.count));
    }
  }

 private:
  std::string_view data_;
  std::size_t pos_;
  bool swap_;
};

// ---- ascii bodies --------------------------------------------------------------------------

class AsciiBody {
 public:
  AsciiBody(std::string_view data, std::size_t offset) : data_(data), pos_(offset) {}

  std::size_t remaining() const { return data_.size() - pos_; }

  std::optional<std::string_view> next() {
    while (pos_ < data_.size() && text::is_space(data_[pos_])) ++pos_;
    if (pos_ >= data_.size()) return std::nullopt;
    const std::size_t start = pos_;
    while (pos_ < data_.size() && !text::is_space(data_[pos_])) ++pos_;
    return data_.substr(start, pos_ - start);
  }

  std::size_t line_of(std::string_view token) const {
    const auto offset = static_cast<std::size_t>(token.data() - data_.data());
    return 1 + static_cast<std::size_t>(std::count(data_.begin(), data_.begin() + offset, '\n'));
  }

  [[noreturn]] void truncated(const Element& element, std::uint64_t item) const {
    throw FormatError("truncated file: the header declares " + std::to_string(element.count) +
                      " items of element '" + element.name + "' but the data ends in item " +
                      std::to_string(item));
  }

  std::string_view token(const Element& element, std::uint64_t item) {
    const auto t = next();
    if (!t) truncated(element, item);
    return *t;
  }

  void check_plausible(const Element& element) const {
    // Every scalar takes at least one character and one separator.
    const std::size_t per_item = std::max<std::size_t>(1, element.properties.size());
    if (element.count > (remaining() / 2 + 1) / per_item) {
      throw FormatError("the header declares " + std::to_string(element.count) +
                        " items of element '" + element.name + "' but only " +
                        std::to_string(remaining()) +
                        " bytes follow the header; the file is truncated or its count is wrong");
    }
  }

  void read_item(const Element& element, const VertexLayout* layout, std::uint64_t item,
                 Values* values) {
    for (std::size_t k = 0; k < element.properties.size(); ++k) {
      const Property& property = element.properties[k];
      if (property.is_list) {
        const std::string_view count_token = token(element, item);
        const auto count = text::parse_uint64(count_token);
        if (!count) {
          throw FormatError("line " + std::to_string(line_of(count_token)) + ": list length '" +
                            std::string(count_token) + "' of '" + property.name +
                            "' is not a non-negative integer");
        }
        if (*count > remaining()) truncated(element, item);
        for (std::uint64_t j = 0; j < *count; ++j) token(element, item);
        continue;
      }
      const std::string_view value_token = token(element, item);
      if (values == nullptr) continue;
      const int slot = layout->slot_of_property[k];
      if (slot == kNone) continue;
      const auto value = text::parse_double(value_token);
      if (!value) {
        throw FormatError("line " + std::to_string(line_of(value_token)) + ": '" +
                          std::string(value_token) + "' is not a number (property '" +
                          property.name + "' of vertex " + std::to_string(item) + ")");
      }
      (*values)[static_cast<std::size_t>(slot)] = *value;
    }
  }

  void skip_element(const Element& element, ProgressReporter& progress) {
    check_plausible(element);
    for (std::uint64_t i = 0; i < element.count; ++i) {
      read_item(element, nullptr, i, nullptr);
      if (i % kProgressStride == 0) progress.update(0.0);
    }
  }

  // The caller has checked the count with check_plausible before reserving for it.
  void read_vertices(const Element& element, const VertexLayout& layout, VertexSink& sink,
                     ProgressReporter& progress) {
    Values values(layout.value_count(), 0.0);
    for (std::uint64_t i = 0; i < element.count; ++i) {
      read_item(element, &layout, i, &values);
      sink.add(values);
      if (i % kProgressStride == 0)
        progress.update(static_cast<double>(i) / static_cast<double>(element.count));
    }
  }

 private:
  std::string_view data_;
  std::size_t pos_;
};

template <typename Body>
PointCloud read_body(Body& body, const Header& header, ReadReport& report,
                     ProgressReporter& progress) {
  const Element* vertex = nullptr;
  for (const auto& element : header.elements) {
    if (element.name == "vertex") {
      vertex = &element;
      break;
    }
  }
  if (vertex == nullptr) {
    throw FormatError("the PLY file has no 'vertex' element, so it holds no points");
  }
  const VertexLayout layout = make_layout(*vertex, report.ignored);
  for (const auto& element : header.elements) {
    if (&element == vertex) break;
    report.ignored.push_back(element.name);
    body.skip_element(element, progress);
  }
  body.check_plausible(*vertex);
  VertexSink sink(layout, static_cast<std::size_t>(vertex->count));
  body.read_vertices(*vertex, layout, sink, progress);
  // Elements after the vertices (faces, range_grid) hold no points; they are not read at all.
  bool after = false;
  for (const auto& element : header.elements) {
    if (after) report.ignored.push_back(element.name);
    if (&element == vertex) after = true;
  }
  PointCloud cloud = sink.finish(header.origin.value_or(Eigen::Vector3d::Zero()));
  cloud.sensor_pose = header.sensor_pose;
  return cloud;
}

}  // namespace

ReadResult read_ply_buffer(const char* data, std::size_t size, const ReadOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  const std::string_view view(data, size);
  const Header header = ply::parse_header(view);
  ReadResult result;
  result.report.format = "ply";
  result.report.encoding = to_string(header.encoding);
  ProgressReporter progress(options.progress);
  if (header.encoding == PlyEncoding::kAscii) {
    AsciiBody body(view, header.body_offset);
    result.cloud = read_body(body, header, result.report, progress);
  } else {
    BinaryBody body(view, header.body_offset, header.encoding == PlyEncoding::kBinaryBigEndian);
    result.cloud = read_body(body, header, result.report, progress);
  }
  result.report.points_in_file = result.cloud.size();
  result.report.width = static_cast<std::uint32_t>(
      std::min<std::size_t>(result.cloud.size(), std::numeric_limits<std::uint32_t>::max()));
  result.report.height = 1;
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

}  // namespace verdant::io
