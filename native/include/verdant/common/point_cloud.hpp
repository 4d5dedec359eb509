// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "verdant/common/memory.hpp"

namespace verdant {

// Per-point storage. Clouds run to hundreds of millions of points, so their arrays live on huge
// pages (see memory.hpp); otherwise a std::vector.
template <typename T>
using Buffer = std::vector<T, HugePageAllocator<T>>;

struct Rgb8 {
  std::uint8_t r = 0;
  std::uint8_t g = 0;
  std::uint8_t b = 0;
  bool operator==(const Rgb8& o) const { return r == o.r && g == o.g && b == o.b; }
};

// A named per-point value that has no field of its own (LAS extra bytes, PLY properties such
// as a scanner's confidence), kept in float64 so scaled integers survive exactly.
struct ScalarField {
  std::string name;
  Buffer<double> values;
};

// ASPRS classes (LAS 1.4 R15, table 17) that Verdant reads and writes.
namespace asprs {
inline constexpr std::uint8_t kNeverClassified = 0;
inline constexpr std::uint8_t kUnclassified = 1;
inline constexpr std::uint8_t kGround = 2;
inline constexpr std::uint8_t kLowVegetation = 3;
inline constexpr std::uint8_t kMediumVegetation = 4;
inline constexpr std::uint8_t kHighVegetation = 5;
inline constexpr std::uint8_t kBuilding = 6;
inline constexpr std::uint8_t kLowPoint = 7;
inline constexpr std::uint8_t kWater = 9;
}  // namespace asprs

// Axis-aligned box in absolute coordinates (origin applied), in float64.
struct Bounds {
  Eigen::Vector3d min = Eigen::Vector3d::Zero();
  Eigen::Vector3d max = Eigen::Vector3d::Zero();
};

// The one cloud type of Verdant. Survey coordinates (UTM, state plane) need more digits than a
// float holds, so every point is stored as float32 relative to a float64 `origin`:
// absolute = origin + point. Attribute vectors are either empty or hold one entry per point;
// the storage is contiguous so the bindings can hand it to numpy without a copy.
class PointCloud {
 public:
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  Buffer<Eigen::Vector3f> points;
  Buffer<Eigen::Vector3f> normals;  // a zero vector marks a point whose normal is unknown
  Buffer<Rgb8> colors;
  Buffer<std::uint16_t> intensity;
  Buffer<std::uint8_t> classification;  // ASPRS codes (asprs::kGround, ...)
  Buffer<std::uint8_t> return_number;
  Buffer<std::uint8_t> number_of_returns;
  std::vector<ScalarField> scalar_fields;
  // Where the sensor stood, as T_cloud_sensor in absolute coordinates; known for RGB-D frames
  // and PCD VIEWPOINTs, and used to orient normals toward the sensor.
  std::optional<Eigen::Matrix4d> sensor_pose;

  std::size_t size() const { return points.size(); }
  bool empty() const { return points.empty(); }
  bool has_normals() const { return !normals.empty(); }
  bool has_colors() const { return !colors.empty(); }
  bool has_intensity() const { return !intensity.empty(); }
  bool has_classification() const { return !classification.empty(); }
  bool has_returns() const { return !return_number.empty(); }

  // nullptr when the cloud has no field of that name.
  const ScalarField* scalar_field(const std::string& name) const;
  ScalarField& add_scalar_field(const std::string& name);  // throws if the name exists

  // Applies `keep` (ascending indices into the cloud) to every attribute at once.
  void select(const std::vector<std::size_t>& keep);

  // Throws std::invalid_argument when an attribute's length differs from the point count.
  void check_consistent() const;

  // Throws std::invalid_argument on an empty cloud: an empty cloud has no bounds.
  Bounds bounds() const;

  // Reserves storage for n points and the attributes currently in use.
  void reserve(std::size_t n);

  // Calls f(name, vector) for every per-point attribute vector other than the points, in a fixed
  // order, so that filters keep every field aligned without naming each one.
  template <typename F>
  void for_each_attribute(F&& f) {
    f("normals", normals);
    f("colors", colors);
    f("intensity", intensity);
    f("classification", classification);
    f("return_number", return_number);
    f("number_of_returns", number_of_returns);
    for (auto& field : scalar_fields) f(field.name.c_str(), field.values);
  }
  template <typename F>
  void for_each_attribute(F&& f) const {
    const_cast<PointCloud*>(this)->for_each_attribute(
        [&](const char* name, const auto& values) { f(name, values); });
  }
};

// The bounding box of `n` points in their float frame (origin not applied) and whether every
// coordinate is finite, from one pass on every core (unless called inside a parallel region).
// Minima and maxima do not depend on the order, so it is the box a serial pass gives; with a
// non-finite point the box is not meaningful. n = 0 gives a zero box.
struct PointBox {
  Eigen::Vector3f lo = Eigen::Vector3f::Zero();
  Eigen::Vector3f hi = Eigen::Vector3f::Zero();
  bool finite = true;
};
PointBox point_box(const Eigen::Vector3f* points, std::size_t n);

// Removes every point with a non-finite coordinate, keeping attributes aligned; a non-finite
// normal of a kept point becomes the zero ("unknown") normal. Returns how many points went.
struct NonFiniteReport {
  std::size_t removed_points = 0;
  std::size_t cleared_normals = 0;
};
NonFiniteReport remove_non_finite(PointCloud& cloud);

// Multiplies every coordinate (origin, points, sensor position) by `factors` per axis: a unit
// conversion such as feet to metres, with a different factor for heights where the CRS says so.
// Normals follow the inverse transpose and stay unit length. Throws std::invalid_argument for a
// factor that is not finite and positive.
void scale_coordinates(PointCloud& cloud, const Eigen::Vector3d& factors);

// Moves the cloud by the rigid transform T (absolute coordinates: x -> R x + t), in place. The
// origin takes the motion in float64 and the points only turn about it, so a survey keeps its
// precision however far it moves; normals and the sensor pose turn with it. Throws
// std::invalid_argument when T is not rigid.
void transform_cloud(PointCloud& cloud, const Eigen::Matrix4d& T);

// One cloud holding every point of `clouds`, relative to the first cloud's origin. An attribute
// (normals, colours, intensity, classes, returns, a scalar field by name) is kept when every
// non-empty input has it, and dropped otherwise; `dropped` (if given) names what was dropped.
PointCloud merge_clouds(const std::vector<const PointCloud*>& clouds,
                        std::vector<std::string>* dropped = nullptr);

}  // namespace verdant
