// SPDX-License-Identifier: GPL-3.0-or-later
// Synthetic scenes with known poses for the registration tests, and the pose errors of issue 4:
// dT = inverse(T_gt) * T_est, its rotation angle and translation length.
#pragma once

#include <Eigen/Geometry>
#include <cmath>
#include <random>

#include "verdant/common/point_cloud.hpp"

namespace verdant::test {

// A 2 m x 2 m patch of rolling ground with a mound: curved in every direction, so every degree
// of freedom is constrained (a plane would leave three free).
inline float terrain_height(float x, float y) {
  return 0.15f * std::sin(2.1f * x) * std::cos(1.7f * y) +
         0.12f * std::exp(-((x - 0.3f) * (x - 0.3f) + (y + 0.2f) * (y + 0.2f)) / 0.05f);
}

inline PointCloud terrain(std::size_t n, unsigned seed, float x_min = -1.0f, float x_max = 1.0f,
                          float noise_m = 0.0f) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> ux(x_min, x_max), uy(-1.0f, 1.0f);
  std::normal_distribution<float> noise(0.0f, noise_m > 0 ? noise_m : 1.0f);
  PointCloud cloud;
  for (std::size_t i = 0; i < n; ++i) {
    const float x = ux(rng), y = uy(rng);
    cloud.points.emplace_back(x, y, terrain_height(x, y) + (noise_m > 0 ? noise(rng) : 0.0f));
  }
  return cloud;
}

inline Eigen::Matrix4d pose(double angle_deg, const Eigen::Vector3d& axis, const Eigen::Vector3d& t) {
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T.block<3, 3>(0, 0) = Eigen::AngleAxisd(angle_deg * M_PI / 180.0, axis.normalized()).toRotationMatrix();
  T.block<3, 1>(0, 3) = t;
  return T;
}

// The cloud moved by T (absolute coordinates: origin + point), keeping its origin.
inline PointCloud transformed(const PointCloud& cloud, const Eigen::Matrix4d& T) {
  PointCloud out = cloud;
  for (auto& p : out.points) {
    const Eigen::Vector3d a = cloud.origin + p.cast<double>();
    p = (T.block<3, 3>(0, 0) * a + T.block<3, 1>(0, 3) - cloud.origin).cast<float>();
  }
  return out;
}

inline double rotation_error_deg(const Eigen::Matrix4d& truth, const Eigen::Matrix4d& estimate) {
  const Eigen::Matrix4d dT = truth.inverse() * estimate;
  return std::acos(std::clamp((dT.block<3, 3>(0, 0).trace() - 1.0) / 2.0, -1.0, 1.0)) * 180.0 / M_PI;
}

inline double translation_error_m(const Eigen::Matrix4d& truth, const Eigen::Matrix4d& estimate) {
  return (truth.inverse() * estimate).block<3, 1>(0, 3).norm();
}

}  // namespace verdant::test
