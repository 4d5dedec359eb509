// SPDX-License-Identifier: GPL-3.0-or-later
// The PCA normal of one neighbourhood (paper Eq. 7), shared by estimate_normals and the
// registration target, which estimates normals only where they are used.
#pragma once

#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <cstddef>
#include <cstdint>

#include "verdant/preprocess/normals.hpp"

namespace verdant::preprocess {

// Normal and curvature l0 / (l0 + l1 + l2) of the points `idx[0..found)` around `p0`. Returns
// false for a neighbourhood without a plane (fewer than 3 points, a line, a repeated point).
template <typename PointAt>
bool pca_normal(const PointAt& point_at, const std::uint32_t* idx, std::size_t found,
                const Eigen::Vector3f& query, PcaCentre centre, Eigen::Vector3f& normal,
                double* curvature = nullptr) {
  if (found < 3) return false;
  // In double, relative to the query point for conditioning.
  const Eigen::Vector3d p0 = query.cast<double>();
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  Eigen::Matrix3d second = Eigen::Matrix3d::Zero();
  for (std::size_t j = 0; j < found; ++j) {
    const Eigen::Vector3d d = point_at(idx[j]).template cast<double>() - p0;
    mean += d;
    second.noalias() += d * d.transpose();
  }
  mean /= static_cast<double>(found);
  Eigen::Matrix3d covariance = second / static_cast<double>(found);
  if (centre == PcaCentre::kCentroid) covariance -= mean * mean.transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> solver;
  solver.computeDirect(covariance);
  const Eigen::Vector3d lambda = solver.eigenvalues();  // ascending
  const double total = lambda.sum();
  if (!(total > 0.0) || lambda[1] <= 1e-12 * total) return false;
  normal = solver.eigenvectors().col(0).normalized().cast<float>();
  if (curvature != nullptr) *curvature = std::max(0.0, lambda[0]) / total;
  return true;
}

}  // namespace verdant::preprocess
