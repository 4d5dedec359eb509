// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <cstddef>

#include "verdant/common/point_cloud.hpp"
#include "verdant/common/progress.hpp"

namespace verdant::preprocess {

struct VoxelGridOptions {
  double voxel_size_m = 0.05;            // edge of a cubic voxel, in the cloud's units
  std::size_t min_points_per_voxel = 1;  // voxels with fewer points are dropped (sparse noise)
};

struct VoxelGridResult {
  PointCloud cloud;  // one point per kept voxel, in the order of the voxel keys (deterministic)
  std::size_t input_points = 0;
  std::size_t voxels = 0;          // occupied voxels
  std::size_t dropped_voxels = 0;  // below min_points_per_voxel
  double elapsed_ms = 0.0;
};

// Voxel-grid downsampling (the paper's Fig. 1 step): each occupied voxel becomes the centroid of
// its points. Every attribute follows: normals are averaged and renormalised, colours,
// intensities and scalar fields averaged, the class is the voxel's most frequent class, the
// return number and count those of the voxel's first point. Throws std::invalid_argument for a
// voxel size that is not finite and positive, or so small that the grid would exceed 2^21
// voxels per axis.
VoxelGridResult voxel_grid(const PointCloud& cloud, const VoxelGridOptions& options = {},
                           const ProgressCallback& progress = {});

}  // namespace verdant::preprocess
