// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <string>

#include "verdant/common/point_cloud.hpp"
#include "verdant/common/progress.hpp"
#include "verdant/preprocess/ground_filter.hpp"
#include "verdant/surface/mesh.hpp"

namespace verdant::surface {

enum class TerrainGround {
  kAuto,        // the cloud's ground class where it has one, else the ground filter
  kClassified,  // the ASPRS ground class (2); an error when no point has it
  kFilter,      // the ground filter (SMRF), whatever the cloud's classes say
  kAll,         // every point (a cloud that is already bare earth)
};

struct TerrainOptions {
  // Grid step. 0: twice the median spacing of the ground points, so that most cells hold data.
  double resolution_m = 0.0;
  TerrainGround ground = TerrainGround::kAuto;
  preprocess::GroundFilterOptions ground_filter;
  // Cells without data are filled (harmonic interpolation) when within this distance of data;
  // farther ones stay holes, so the mesh does not claim ground nobody measured. 0: 5 cells.
  // Gaps open to the grid's edge (beyond the survey) are filled only within the data's support,
  // two point spacings (at least one cell), whatever this says. Negative: fill every gap.
  double max_gap_m = 0.0;
  // Weight lambda of the membrane (sum over grid edges of (z_i - z_j)^2) against the data term
  // (sum over points of the squared error of the bilinear surface, one unit per point). Gaps
  // satisfy Laplace's equation whatever lambda is. 0 fits the data alone.
  double smoothing = 1.0;
  int colour_neighbours = 8;
};

struct TerrainReport {
  std::size_t ground_points = 0;
  std::string ground_source;  // "classification", "ground filter", "all points"
  double resolution_m = 0.0;
  std::size_t width = 0, height = 0;  // grid cells
  std::size_t data_cells = 0, filled_cells = 0, empty_cells = 0;
  std::size_t split_vertices = 0;  // copies made where regions touched at a corner
  int solver_iterations = 0;
  bool solver_converged = false;
  double elapsed_ms = 0.0;
};

// A 2.5-D terrain mesh: heights on a grid of nodes fitted by least squares to the ground points
// through bilinear interpolation with a membrane regulariser, gaps near data filled by Laplace's
// equation, two triangles per cell split along the flatter diagonal, and vertex colours from
// the ground points. Throws std::invalid_argument for an empty cloud, fewer
// than 3 ground points, bad options, or a grid over 20 million cells (with the resolution that
// would fit). `ground`, when given, receives the points the terrain was made of (to measure it
// against them).
TriangleMesh terrain_mesh(const PointCloud& cloud, const TerrainOptions& options, TerrainReport& report,
                          const ProgressCallback& progress = {}, PointCloud* ground = nullptr);

}  // namespace verdant::surface
