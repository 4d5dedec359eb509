// SPDX-License-Identifier: GPL-3.0-or-later
// Site zones from a scan: the scene matrix M (paper Section II.B) labelled from a cloud's ground
// and objects, and the existing trees found in it.
#pragma once

#include <array>
#include <vector>

#include "verdant/common/point_cloud.hpp"
#include "verdant/common/progress.hpp"
#include "verdant/layout/layout.hpp"
#include "verdant/preprocess/ground_filter.hpp"

namespace verdant::site {

struct ClassifyOptions {
  double cell_m = 0.0;                      // 0: twice the mean point spacing, at least 0.25 m
  double object_height_m = 2.0;             // above the terrain: a building or a tree
  double building_roughness_m = 0.25;       // RMS of a roof's top about its plane
  double building_max_ground_share = 0.35;  // share of its cells that also hold ground returns
  double min_building_m2 = 15.0;
  double steep_slope = 0.5;        // rise over run (1:2) beyond which nothing is planted
  double path_half_width_m = 1.6;  // paved strips narrower than twice this are paths
  double min_water_m2 = 4.0;       // smaller gaps in the returns are not ponds
  // Open water with returns: ground flat to water_rms_m about a plane through water_window_m
  // round each cell, that plane within water_slope of level, joined into a sheet of at least
  // min_open_water_m2 whose heights span at most water_band_m (5th to 95th percentile).
  double water_rms_m = 0.02;  // 0: off
  double water_window_m = 3.0;
  double water_slope = 0.005;
  double min_open_water_m2 = 50.0;
  double water_band_m = 0.15;
  double green_index = 0.04;       // excess green (2G - R - B) / (R + G + B) of lawn
  // Not green and of low saturation ((max - min) / max of RGB): asphalt, concrete, gravel.
  // Browner ground (bare soil) stays plantable.
  double grey_saturation = 0.3;
  preprocess::GroundFilterOptions ground;  // when the cloud carries no ground class
};

struct DetectedTree {
  double x = 0.0, y = 0.0;  // absolute
  double height_m = 0.0;
  double crown_diameter_m = 0.0;
};

struct ClassifyResult {
  layout::ZoneRaster zones;  // origin absolute
  std::vector<DetectedTree> trees;
  bool ground_from_file = false;  // the cloud's class 2, else the ground filter
  bool colour_used = false;
  std::size_t buildings = 0;
  double elapsed_ms = 0.0;
};

// Labels the cloud's footprint: ground cells become lawn, path, paving, road, water or steep by
// colour, slope and width; objects above the terrain become buildings (a planar top, no ground
// returns beneath) or trees (found as crown-height maxima, each with its crown), whose drip
// lines are marked as root protection (zone tree). Cells without returns that the data
// surrounds are water (the beam reflects off it); beyond the data, outside. Throws
// std::invalid_argument for an empty cloud.
ClassifyResult classify_site(const PointCloud& cloud, const ClassifyOptions& options = {},
                             const ProgressCallback& progress = {});

}  // namespace verdant::site
