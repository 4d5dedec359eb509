// SPDX-License-Identifier: GPL-3.0-or-later
// The PCA normal of one neighbourhood (paper Eq. 7), shared by estimate_normals and the
// registration target, which estimates normals only where they are used.
#pragma once

#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>

#include "verdant/preprocess/normals.hpp"

namespace verdant::preprocess {

// The smallest eigenpair of a symmetric positive semi-definite 3x3 matrix, without the
// trigonometry of the closed form or the other two eigenvectors: lambda by Newton's method on
// the characteristic polynomial from 0 (below its smallest root the polynomial is convex and
// decreasing, so the iterates climb to the root without overshooting), the eigenvector as the
// longest cross product of two rows of C - lambda I. False when that eigenvalue is not simple
// (the rows span less than a plane), for the caller to use the full solver.
inline bool smallest_eigenpair(const Eigen::Matrix3d& C, double& lambda, Eigen::Vector3d& v) {
  const double c2 = C.trace();
  if (!(c2 > 0.0)) return false;
  const double c1 = C(0, 0) * C(1, 1) - C(0, 1) * C(0, 1) + C(0, 0) * C(2, 2) -
                    C(0, 2) * C(0, 2) + C(1, 1) * C(2, 2) - C(1, 2) * C(1, 2);
  const double c0 = C.determinant();
  lambda = 0.0;
  for (int it = 0; it < 64; ++it) {
    const double p = ((-lambda + c2) * lambda - c1) * lambda + c0;
    const double dp = (-3.0 * lambda + 2.0 * c2) * lambda - c1;
    if (!(dp < 0.0)) break;  // a double root: Newton stalls, the solver decides
    const double step = p / dp;
    lambda -= step;
    if (std::abs(step) <= 1e-15 * c2) break;
  }
  lambda = std::max(lambda, 0.0);
  Eigen::Matrix3d M = C;
  M.diagonal().array() -= lambda;
  const Eigen::Vector3d a = M.row(0).cross(M.row(1)), b = M.row(0).cross(M.row(2)),
                        c = M.row(1).cross(M.row(2));
  const double na = a.squaredNorm(), nb = b.squaredNorm(), nc = c.squaredNorm();
  const double best = std::max({na, nb, nc});
  // |cross| ~ (l1 - l0)(l2 - l0): too small and the direction is noise.
  if (!(best > 1e-12 * c2 * c2 * c2 * c2)) return false;
  v = (na == best ? a : nb == best ? b : c) / std::sqrt(best);
  return true;
}

// Normal and curvature l0 / (l0 + l1 + l2) of the points `idx[0..found)` around `p0`, and where
// their centroid lies from the query (`offset`). Returns false for a neighbourhood without a
// plane (fewer than 3 points, a line, a repeated point).
template <typename PointAt>
bool pca_normal(const PointAt& point_at, const std::uint32_t* idx, std::size_t found,
                const Eigen::Vector3f& query, PcaCentre centre, Eigen::Vector3f& normal,
                double* curvature = nullptr, Eigen::Vector3d* offset = nullptr) {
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
  if (offset != nullptr) *offset = mean;
  Eigen::Matrix3d covariance = second / static_cast<double>(found);
  if (centre == PcaCentre::kCentroid) covariance -= mean * mean.transpose();
  double lambda0 = 0.0;
  Eigen::Vector3d smallest;
  if (smallest_eigenpair(covariance, lambda0, smallest)) {
    normal = smallest.cast<float>();
    if (curvature != nullptr) *curvature = lambda0 / covariance.trace();
    return true;
  }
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
