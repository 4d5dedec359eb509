// SPDX-License-Identifier: GPL-3.0-or-later
// SAC-IA with PCL's feature estimators: the paper's coarse-registration comparisons. Internal to
// native/src/registration.
#pragma once

#include <Eigen/Core>
#include <string>

#include "verdant/common/point_cloud.hpp"
#include "verdant/registration/pipeline.hpp"

namespace verdant::registration {

struct SacIaResult {
  Eigen::Matrix4d T_target_source = Eigen::Matrix4d::Identity();  // local (target) frame
  std::string stop_reason;
};

// `source` is already in the target's local frame; `target` is the full target cloud.
SacIaResult sac_ia(const PointCloud& source, const PointCloud& target, const Eigen::Vector3d& target_origin,
                   Method method, double voxel_m, const SacIaOptions& options, const Eigen::Matrix4d& initial);

}  // namespace verdant::registration
