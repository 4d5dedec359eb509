// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <cstddef>
#include <string>
#include <utility>
#include <vector>

#include "verdant/common/point_cloud.hpp"
#include "verdant/common/progress.hpp"
#include "verdant/surface/mesh.hpp"

namespace verdant::surface {

// Screened Poisson surface reconstruction (Kazhdan & Hoppe 2013; the paper's Eqs. 4-6), our
// own: the energy of Eq. 4 discretised with trilinear finite elements on a sparse hierarchy of
// grids (a full grid at the base depth, then at each finer depth only the band of nodes the data
// reaches), solved by a cascadic multigrid (each depth starts from the coarser solution and is
// relaxed by conjugate gradients), the iso-surface taken by marching cubes on the finest grid,
// where every cell is the same size, so no cracks open between depths.

enum class PoissonBoundary { kNeumann, kDirichlet };

// How far the surface is kept from the data. kAuto removes the triangles that reach farther from
// every input point than the local sampling explains (twice the local point spacing, the
// support mesh_quality measures): open scans lose the bubbles and skirts Poisson closes them
// with, and nothing needs tuning to the scan's density.
enum class PoissonTrim { kAuto, kNone };

struct ScreenedPoissonOptions {
  int depth = 8;                   // finest depth: 2^depth cells across the scaled bounding cube
  double samples_per_node = 1.5;   // sparse points splat at a depth whose cells hold this many
  double screening = 4.0;          // alpha of Eq. 4 (0: plain Poisson)
  double scale = 1.1;              // the cube is this much larger than the bounding box
  PoissonBoundary boundary = PoissonBoundary::kNeumann;  // the paper: Neumann where data is missing
  PoissonTrim trim = PoissonTrim::kAuto;
  int colour_neighbours = 8;       // k of the colour mapping (Section II.A)
  int max_iterations = 200;        // conjugate-gradient iterations per depth at most
  double tolerance = 1e-6;         // relative residual that ends a depth's iterations
  // A depth that would need more memory than this is refused, with the estimate, before
  // anything is allocated (0: what the machine has available now).
  double max_memory_bytes = 0.0;
};

struct PoissonDepthReport {
  int depth = 0;
  std::size_t unknowns = 0;   // nodes solved for at this depth
  int iterations = 0;
  double relative_residual = 0.0;
  bool converged = false;
};

struct ScreenedPoissonReport {
  bool normals_estimated = false;
  // The cloud's normals disagreed with their neighbours' (more than a fifth of the pairs point
  // against each other), so propagated PCA normals replaced them.
  bool normals_reoriented = false;
  // Every normal pointed inward (the far field came out inside): the triangles were turned to
  // face out.
  bool inward_normals_flipped = false;
  std::size_t points_used = 0;   // points with a normal
  double iso_value = 0.0;
  double cell_size_m = 0.0;      // edge of a finest cell
  double estimated_memory_bytes = 0.0;
  std::vector<PoissonDepthReport> depths;
  bool converged = false;        // every depth reached the tolerance
  std::size_t triangles_before_trim = 0;
  std::size_t triangles_trimmed = 0;
  std::vector<std::pair<std::string, double>> phase_ms;  // where the time went
  double elapsed_ms = 0.0;
};

// Reconstructs the surface of `cloud`. Clouds without normals (or with some missing), and clouds
// whose normals point against their neighbours', get PCA normals of 16 neighbours with
// propagated orientation first; normals that all point inward give the same surface, faced
// out. The report says which happened.
// Throws std::invalid_argument for fewer than 32 points with normals, points that span no volume
// (all on a plane or a line: a closed surface cannot enclose them; use --method terrain), depth
// outside 2..12 or other bad options, and verdant::Error for a depth above what memory allows
// (with the estimate and the depth that fits). Vertices are coloured from the cloud when it has
// colours, and carry their confidence.
TriangleMesh screened_poisson(const PointCloud& cloud, const ScreenedPoissonOptions& options,
                              ScreenedPoissonReport& report, const ProgressCallback& progress = {});

// The memory a reconstruction of `cloud` at `depth` is estimated to need, in bytes.
double screened_poisson_memory(const PointCloud& cloud, int depth, double samples_per_node = 1.5,
                               double scale = 1.1);

}  // namespace verdant::surface
