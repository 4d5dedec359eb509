// SPDX-License-Identifier: GPL-3.0-or-later
#include "verdant/common/point_cloud.hpp"

#include <algorithm>
#include <stdexcept>
#include <string>

namespace verdant {

void PointCloud::check_consistent() const {
  for_each_attribute([&](const char* name, const auto& values) {
    if (!values.empty() && values.size() != points.size()) {
      throw std::invalid_argument("cloud has " + std::to_string(points.size()) + " points but " +
                                  std::to_string(values.size()) + " values of '" + name +
                                  "'; give one per point or none");
    }
  });
  for (std::size_t i = 0; i < scalar_fields.size(); ++i) {
    if (scalar_fields[i].values.size() != points.size()) {
      throw std::invalid_argument("scalar field '" + scalar_fields[i].name + "' has " +
                                  std::to_string(scalar_fields[i].values.size()) + " values for " +
                                  std::to_string(points.size()) + " points");
    }
    for (std::size_t j = 0; j < i; ++j) {
      if (scalar_fields[j].name == scalar_fields[i].name) {
        throw std::invalid_argument("two scalar fields are named '" + scalar_fields[i].name + "'");
      }
    }
  }
  if (!origin.allFinite()) {
    throw std::invalid_argument("cloud origin is not finite; give a finite float64 origin");
  }
  if (sensor_pose && !sensor_pose->allFinite()) {
    throw std::invalid_argument("sensor pose is not finite");
  }
}

const ScalarField* PointCloud::scalar_field(const std::string& name) const {
  for (const auto& field : scalar_fields)
    if (field.name == name) return &field;
  return nullptr;
}

ScalarField& PointCloud::add_scalar_field(const std::string& name) {
  if (name.empty()) throw std::invalid_argument("a scalar field needs a name");
  if (scalar_field(name) != nullptr) {
    throw std::invalid_argument("the cloud already has a scalar field '" + name + "'");
  }
  scalar_fields.push_back({name, {}});
  return scalar_fields.back();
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
  for_each_attribute([n](const char*, auto& values) {
    if (!values.empty()) values.reserve(n);
  });
}

namespace {

template <typename T, typename A>
void gather(std::vector<T, A>& values, const std::vector<std::size_t>& keep) {
  if (values.empty()) return;
  // keep is ascending, so an in-place forward compaction never overwrites a value it still needs.
  for (std::size_t k = 0; k < keep.size(); ++k) values[k] = values[keep[k]];
  values.resize(keep.size());
}

}  // namespace

void PointCloud::select(const std::vector<std::size_t>& keep) {
  check_consistent();
  for (std::size_t k = 0; k < keep.size(); ++k) {
    if (keep[k] >= points.size() || (k > 0 && keep[k] <= keep[k - 1])) {
      throw std::invalid_argument("select: indices must be ascending and below the point count");
    }
  }
  gather(points, keep);
  for_each_attribute([&](const char*, auto& values) { gather(values, keep); });
}

NonFiniteReport remove_non_finite(PointCloud& cloud) {
  cloud.check_consistent();
  NonFiniteReport report;
  std::vector<std::size_t> keep;
  keep.reserve(cloud.size());
  for (std::size_t i = 0; i < cloud.points.size(); ++i) {
    if (cloud.points[i].allFinite()) keep.push_back(i);
  }
  report.removed_points = cloud.size() - keep.size();
  if (report.removed_points > 0) cloud.select(keep);
  for (auto& n : cloud.normals) {
    if (!n.allFinite()) {
      n.setZero();
      ++report.cleared_normals;
    }
  }
  return report;
}

void scale_coordinates(PointCloud& cloud, const Eigen::Vector3d& factors) {
  if (!factors.allFinite() || (factors.array() <= 0.0).any()) {
    throw std::invalid_argument("unit factors must be finite and positive");
  }
  cloud.origin = cloud.origin.cwiseProduct(factors);
  const Eigen::Vector3f f = factors.cast<float>();
  for (auto& p : cloud.points) p = p.cwiseProduct(f);
  if (factors.x() != factors.y() || factors.y() != factors.z()) {
    const Eigen::Vector3f inverse = f.cwiseInverse();
    for (auto& n : cloud.normals) {
      if (n.squaredNorm() > 0.0f) n = n.cwiseProduct(inverse).normalized();
    }
  }
  if (cloud.sensor_pose) {
    cloud.sensor_pose->block<3, 1>(0, 3) =
        cloud.sensor_pose->block<3, 1>(0, 3).cwiseProduct(factors);
  }
}

}  // namespace verdant
