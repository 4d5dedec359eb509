// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <limits>
#include <vector>

#include "verdant/common/point_cloud.hpp"
#include "verdant/common/progress.hpp"

namespace verdant::preprocess {

// What a filter kept, as a mask over the input; apply it with apply_mask.
struct FilterResult {
  std::vector<std::uint8_t> keep;  // 1 = kept
  std::size_t kept = 0;
  std::size_t removed = 0;
  double elapsed_ms = 0.0;
};

// Keeps the points whose flag is set, every attribute with them.
void apply_mask(PointCloud& cloud, const std::vector<std::uint8_t>& keep);

struct StatisticalOutlierOptions {
  std::size_t k_neighbours = 8;
  double std_ratio = 2.0;  // a point goes when its mean neighbour distance exceeds mu + ratio*sigma
};

// Statistical outlier removal (Rusu et al. 2008, as PCL's StatisticalOutlierRemoval): the mean
// distance of each point to its k nearest neighbours is compared with the mean and standard
// deviation of those distances over the cloud.
FilterResult statistical_outliers(const PointCloud& cloud,
                                  const StatisticalOutlierOptions& options = {},
                                  const ProgressCallback& progress = {});

struct RadiusOutlierOptions {
  double radius_m = 0.05;
  std::size_t min_neighbours = 4;  // the point itself not counted
};

// Radius outlier removal: a point goes when fewer than min_neighbours others lie within radius.
FilterResult radius_outliers(const PointCloud& cloud, const RadiusOutlierOptions& options = {},
                             const ProgressCallback& progress = {});

// Crop to an axis-aligned box in absolute coordinates (float64, the cloud's origin applied).
struct CropBox {
  Eigen::Vector3d min = Eigen::Vector3d::Constant(-std::numeric_limits<double>::infinity());
  Eigen::Vector3d max = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
};
FilterResult crop_box(const PointCloud& cloud, const CropBox& box);

// Crop to a polygon in the x-y plane (absolute coordinates, any orientation, even-odd rule so
// holes given as separate rings work), optionally between two heights.
struct CropPolygon {
  std::vector<std::vector<Eigen::Vector2d>> rings;  // the first is the outline; more are holes
  double z_min = -std::numeric_limits<double>::infinity();
  double z_max = std::numeric_limits<double>::infinity();
};
FilterResult crop_polygon(const PointCloud& cloud, const CropPolygon& polygon);

}  // namespace verdant::preprocess
