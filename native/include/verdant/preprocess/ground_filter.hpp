// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "verdant/common/point_cloud.hpp"
#include "verdant/common/progress.hpp"

namespace verdant::preprocess {

// Simple Morphological Filter (SMRF; Pingel, Clarke & McBride 2013, "An improved simple
// morphological filter for the terrain classification of airborne LIDAR data"). Defaults are the
// paper's (and PDAL's) for urban and park scenes; lengths are in the cloud's units (metres after
// ingest).
struct GroundFilterOptions {
  double cell_m = 1.0;                 // grid cell of the minimum surface
  double slope = 0.15;                 // largest ground slope, rise over run
  double max_window_m = 18.0;          // radius of the largest opening: objects up to ~2x this go
  double elevation_threshold_m = 0.5;  // height above the terrain still called ground
  double elevation_scalar = 1.25;      // extra tolerance per unit of local terrain slope
};

struct GroundFilterResult {
  std::vector<std::uint8_t> ground;  // per point: 1 ground, 0 not
  std::size_t ground_points = 0;
  std::size_t non_ground_points = 0;
  // The provisional terrain model the points were tested against: row-major, row r and column
  // c at x0 + (c + 0.5) * cell, y0 + (r + 0.5) * cell (absolute coordinates).
  std::vector<float> dem;  // heights relative to the cloud's origin z
  std::size_t width = 0, height = 0;
  Eigen::Vector2d grid_origin = Eigen::Vector2d::Zero();  // x0, y0
  double cell_m = 0.0;
  double elapsed_ms = 0.0;
};

// Labels each point ground or not. Throws std::invalid_argument for bad options or a grid too
// large for memory (more than 100 million cells: use a larger cell or tile the cloud).
GroundFilterResult ground_filter(const PointCloud& cloud, const GroundFilterOptions& options = {},
                                 const ProgressCallback& progress = {});

}  // namespace verdant::preprocess
