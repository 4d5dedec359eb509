// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Core>
#include <map>
#include <string>
#include <vector>

#include "verdant/common/point_cloud.hpp"
#include "verdant/common/progress.hpp"

namespace verdant::registration {

// When an iterative method may stop. `converged` is reported only when one of these tests
// passed, never because the iteration cap was reached (unlike PCL's NDT).
struct Convergence {
  int max_iterations = 50;
  double translation_eps_m = 1e-5;  // last step moved the source less than this ...
  double rotation_eps_rad = 1e-6;   // ... and turned it less than this
  double relative_error_eps = 1e-6;  // or the error changed by less than this fraction
};

// What a registration found and how much to trust it (the paper's Fig. 7/8 metrics among them).
struct RegistrationResult {
  Eigen::Matrix4d T_target_source = Eigen::Matrix4d::Identity();
  bool converged = false;
  std::string stop_reason;  // "converged (...)", "iteration cap", "no overlap", ...
  int iterations = 0;
  bool no_overlap = false;  // a stage found nothing of the source near the target
  // The share of the source the fine stage kept at its last step: k of Eq. 2 as given, or as
  // FICP estimated it (auto_overlap); 1 for plain ICP; 0 where no fine stage ran.
  double overlap = 0.0;
  // Evaluated at the end over the source points with a target neighbour within the inlier
  // distance: their share (fitness), RMS distance and per-axis RMS.
  double fitness = 0.0;
  double inlier_rmse_m = 0.0;
  Eigen::Vector3d rmse_xyz_m = Eigen::Vector3d::Zero();
  double inlier_distance_m = 0.0;  // the distance used for the three above
  // PCL's getFitnessScore: mean squared nearest-neighbour distance of the source points.
  double mean_squared_distance_m2 = 0.0;
  // MSAC score within one voxel (see alignment_score): compares poses of the same pair where
  // the fitness cannot, as it rewards closeness to the surface and not mere nearness.
  double alignment_score = 0.0;
  // Ill-conditioning of the final alignment (Zhang et al. 2016): directions the data do not
  // constrain, e.g. sliding along flat terrain.
  bool degenerate = false;
  std::vector<std::string> weak_directions;  // "translation along (0.00, 0.00, 1.00)", ...
  double condition_number = 0.0;
  // Information (inverse covariance) of the transform for a small rotation w and translation v
  // about `information_pivot` (absolute target coordinates: the inliers' centroid), order
  // [w, v]: the point-to-plane normal equations over the inliers, per unit residual variance.
  Eigen::Matrix<double, 6, 6> information = Eigen::Matrix<double, 6, 6>::Zero();
  Eigen::Vector3d information_pivot = Eigen::Vector3d::Zero();
  std::map<std::string, double> timings_ms;  // per stage and "total"
  std::vector<std::string> stages;           // what ran, in order, with each stage's outcome
};

}  // namespace verdant::registration
