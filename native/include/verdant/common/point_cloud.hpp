// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <vector>

namespace verdant {

struct Rgb8 {
  std::uint8_t r = 0;
  std::uint8_t g = 0;
  std::uint8_t b = 0;
  bool operator==(const Rgb8& o) const { return r == o.r && g == o.g && b == o.b; }
};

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
  std::vector<Eigen::Vector3f> points;
  std::vector<Eigen::Vector3f> normals;  // a zero vector marks a point whose normal is unknown
  std::vector<Rgb8> colors;

  std::size_t size() const { return points.size(); }
  bool empty() const { return points.empty(); }
  bool has_normals() const { return !normals.empty(); }
  bool has_colors() const { return !colors.empty(); }

  // Throws std::invalid_argument when an attribute's length differs from the point count.
  void check_consistent() const;

  // Throws std::invalid_argument on an empty cloud: an empty cloud has no bounds.
  Bounds bounds() const;

  // Reserves storage for n points and the attributes currently in use.
  void reserve(std::size_t n);
};

// Removes every point with a non-finite coordinate, keeping attributes aligned; a non-finite
// normal of a kept point becomes the zero ("unknown") normal. Returns how many points went.
struct NonFiniteReport {
  std::size_t removed_points = 0;
  std::size_t cleared_normals = 0;
};
NonFiniteReport remove_non_finite(PointCloud& cloud);

}  // namespace verdant
