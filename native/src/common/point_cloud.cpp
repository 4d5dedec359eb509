// SPDX-License-Identifier: GPL-3.0-or-later
#include "verdant/common/point_cloud.hpp"

#include <stdexcept>
#include <string>

namespace verdant {

void PointCloud::check_consistent() const {
  if (has_normals() && normals.size() != points.size()) {
    throw std::invalid_argument("cloud has " + std::to_string(points.size()) + " points but " +
                                std::to_string(normals.size()) +
                                " normals; give one normal per point or none");
  }
  if (has_colors() && colors.size() != points.size()) {
    throw std::invalid_argument("cloud has " + std::to_string(points.size()) + " points but " +
                                std::to_string(colors.size()) +
                                " colours; give one colour per point or none");
  }
  if (!origin.allFinite()) {
    throw std::invalid_argument("cloud origin is not finite; give a finite float64 origin");
  }
}

Bounds PointCloud::bounds() const {
  if (points.empty()) throw std::invalid_argument("an empty cloud has no bounds");
  Eigen::Vector3f lo = points.front();
  Eigen::Vector3f hi = points.front();
  for (const auto& p : points) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  return {origin + lo.cast<double>(), origin + hi.cast<double>()};
}

void PointCloud::reserve(std::size_t n) {
  points.reserve(n);
  if (has_normals()) normals.reserve(n);
  if (has_colors()) colors.reserve(n);
}

NonFiniteReport remove_non_finite(PointCloud& cloud) {
  cloud.check_consistent();
  NonFiniteReport report;
  const bool normals = cloud.has_normals();
  const bool colors = cloud.has_colors();
  std::size_t kept = 0;
  for (std::size_t i = 0; i < cloud.points.size(); ++i) {
    if (!cloud.points[i].allFinite()) continue;
    if (kept != i) {
      cloud.points[kept] = cloud.points[i];
      if (normals) cloud.normals[kept] = cloud.normals[i];
      if (colors) cloud.colors[kept] = cloud.colors[i];
    }
    if (normals && !cloud.normals[kept].allFinite()) {
      cloud.normals[kept].setZero();
      ++report.cleared_normals;
    }
    ++kept;
  }
  report.removed_points = cloud.points.size() - kept;
  cloud.points.resize(kept);
  if (normals) cloud.normals.resize(kept);
  if (colors) cloud.colors.resize(kept);
  return report;
}

}  // namespace verdant
