// SPDX-License-Identifier: GPL-3.0-or-later
#include "verdant/common/point_cloud.hpp"

#include <Eigen/LU>
#include <algorithm>
#include <stdexcept>
#include <string>
#include <vector>

#include "verdant/common/parallel.hpp"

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

PointBox point_box(const Eigen::Vector3f* points, std::size_t n) {
  PointBox box;
  if (n == 0) return box;
  // A few parts a core, so a slower core does not hold the pass up.
  const std::size_t parts = static_cast<std::size_t>(std::max(1, worker_count())) * 4;
  const std::size_t part = (n + parts - 1) / parts;
  std::vector<PointBox> partial(parts, PointBox{points[0], points[0], true});
  parallel_for(parts, 1, [&](std::size_t begin, std::size_t end) {
    for (std::size_t t = begin; t < end; ++t) {
      PointBox local = partial[t];  // in locals: the parts' boxes share cache lines
      for (std::size_t i = t * part, e = std::min(n, (t + 1) * part); i < e; ++i) {
        const Eigen::Vector3f& p = points[i];
        local.finite &= p.allFinite();
        local.lo = local.lo.cwiseMin(p);
        local.hi = local.hi.cwiseMax(p);
      }
      partial[t] = local;
    }
  });
  box = partial[0];
  for (std::size_t t = 1; t < parts; ++t) {
    box.finite &= partial[t].finite;
    box.lo = box.lo.cwiseMin(partial[t].lo);
    box.hi = box.hi.cwiseMax(partial[t].hi);
  }
  return box;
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

void transform_cloud(PointCloud& cloud, const Eigen::Matrix4d& T) {
  const Eigen::Matrix3d R = T.block<3, 3>(0, 0);
  if (!T.allFinite() || (R * R.transpose() - Eigen::Matrix3d::Identity()).norm() > 1e-4 || R.determinant() < 0 ||
      (T.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).norm() > 1e-9) {
    throw std::invalid_argument("the transform is not rigid (orthonormal rotation, last row 0 0 0 1)");
  }
  // absolute' = R (o + p) + t = (R o + t) + R p: the origin takes the motion in float64 and the
  // points only turn, so nothing is rounded however far the cloud moves.
  cloud.origin = R * cloud.origin + T.block<3, 1>(0, 3);
  const Eigen::Matrix3f Rf = R.cast<float>();
  parallel_for(cloud.size(), 1 << 15, [&](std::size_t begin, std::size_t end) {
    for (std::size_t i = begin; i < end; ++i) {
      cloud.points[i] = Rf * cloud.points[i];
      if (!cloud.normals.empty()) cloud.normals[i] = Rf * cloud.normals[i];
    }
  });
  if (cloud.sensor_pose) cloud.sensor_pose = T * *cloud.sensor_pose;
}

PointCloud merge_clouds(const std::vector<const PointCloud*>& clouds, std::vector<std::string>* dropped) {
  PointCloud out;
  std::vector<const PointCloud*> inputs;
  for (const PointCloud* c : clouds) {
    if (c == nullptr) throw std::invalid_argument("merge_clouds: null cloud");
    c->check_consistent();
    if (!c->empty()) inputs.push_back(c);
  }
  if (inputs.empty()) return out;
  out.origin = inputs.front()->origin;
  std::size_t total = 0;
  for (const PointCloud* c : inputs) total += c->size();
  const auto all_have = [&](auto member) {
    return std::all_of(inputs.begin(), inputs.end(), [&](const PointCloud* c) { return !(c->*member).empty(); });
  };
  const auto any_has = [&](auto member) {
    return std::any_of(inputs.begin(), inputs.end(), [&](const PointCloud* c) { return !(c->*member).empty(); });
  };
  out.points.reserve(total);
  for (const PointCloud* c : inputs) {
    const Eigen::Vector3d offset = c->origin - out.origin;
    for (const auto& p : c->points) out.points.push_back((p.cast<double>() + offset).cast<float>());
  }
  const auto concat = [&](auto member, const char* name) {
    if (all_have(member)) {
      auto& target = out.*member;
      target.reserve(total);
      for (const PointCloud* c : inputs) target.insert(target.end(), (c->*member).begin(), (c->*member).end());
    } else if (any_has(member) && dropped != nullptr) {
      dropped->push_back(name);
    }
  };
  concat(&PointCloud::normals, "normals");
  concat(&PointCloud::colors, "colors");
  concat(&PointCloud::intensity, "intensity");
  concat(&PointCloud::classification, "classification");
  concat(&PointCloud::return_number, "return_number");
  concat(&PointCloud::number_of_returns, "number_of_returns");
  for (const ScalarField& field : inputs.front()->scalar_fields) {
    const bool everywhere = std::all_of(inputs.begin(), inputs.end(), [&](const PointCloud* c) {
      return c->scalar_field(field.name) != nullptr;
    });
    if (!everywhere) {
      if (dropped != nullptr) dropped->push_back(field.name);
      continue;
    }
    ScalarField& merged = out.add_scalar_field(field.name);
    merged.values.reserve(total);
    for (const PointCloud* c : inputs) {
      const auto& v = c->scalar_field(field.name)->values;
      merged.values.insert(merged.values.end(), v.begin(), v.end());
    }
  }
  return out;
}

}  // namespace verdant
