// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Core>
#include <cstddef>

#include "verdant/common/point_cloud.hpp"
#include "verdant/common/progress.hpp"

namespace verdant::preprocess {

struct VoxelGridOptions {
  double voxel_size_m = 0.05;            // edge of a cubic voxel, in the cloud's units
  std::size_t min_points_per_voxel = 1;  // voxels with fewer points are dropped (sparse noise)
  // Only the points and their normals, no other attribute (for a registration's target, which
  // reads nothing else): the colours' means were a fifteenth of a colour Kinect frame's grid.
  bool geometry_only = false;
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

struct NestedGrids {
  Buffer<Eigen::Vector3f> fine;    // voxel_grid's points at fine_m, to the bit, in its order
  Buffer<Eigen::Vector3f> coarse;  // voxel_grid's voxels at 2 * fine_m, in its order
};

// The points' voxel grids at `fine_m` and at twice that from one sort, for a registration's
// source, which needs both (the fine stage's and the coarse one's). A coarse voxel is the union
// of 2 x 2 x 2 fine ones (the keys nest exactly: 1 / (2 f) is half of 1 / f in floating point),
// so its centroid comes from its fine voxels' sums: the same voxels as voxel_grid's at 2 * fine_m
// and the same centroids up to the last bits of the sums, which add in another order. Points
// only, every voxel kept. Throws as voxel_grid does.
NestedGrids nested_voxel_grids(const Buffer<Eigen::Vector3f>& points, double fine_m);

}  // namespace verdant::preprocess
