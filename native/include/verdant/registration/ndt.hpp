// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Core>
#include <vector>

#include "verdant/common/point_cloud.hpp"
#include "verdant/common/progress.hpp"
#include "verdant/registration/target.hpp"
#include "verdant/registration/types.hpp"

namespace verdant::registration {

// The Normal Distributions Transform, point-to-distribution (Magnusson 2009, "The
// three-dimensional normal-distributions transform", ch. 6): the target becomes one Gaussian per
// occupied voxel and the source is moved by Newton steps on the sum of their likelihoods.
// Coarse-to-fine: each resolution starts from the last one's result, so large voxels give the
// wide basin and small ones the precision.
struct NdtOptions {
  std::vector<double> resolutions_m = {};  // coarse to fine; empty: derived from the target size
  double outlier_ratio = 0.55;             // Magnusson's p_outlier
  std::size_t min_points_per_voxel = 6;
  // Levels coarser than the finest see the source on a voxel grid of resolution / this (about
  // this many samples across each target voxel); 0 keeps every source point at every level.
  double source_points_per_voxel = 4.0;
  Convergence convergence = {30, 1e-5, 1e-5, 1e-7};
};

RegistrationResult ndt(const Buffer<Eigen::Vector3f>& source, const Target& target,
                       const Eigen::Matrix4d& initial, const NdtOptions& options,
                       const ProgressCallback& progress = {});

// Resolutions from 1/4 of the extent down to `finest_m` by halving. The extent is the target's,
// or the source's when that is smaller: a cell wider than the source holds it in one Gaussian,
// whose gradient pulls the whole source toward the cell's mean wherever that lies (a walk of a
// few metres onto a park-wide survey would otherwise start on 12 m cells and leave its basin).
std::vector<double> default_resolutions(const Target& target, double finest_m,
                                        const Buffer<Eigen::Vector3f>* source = nullptr);

}  // namespace verdant::registration
