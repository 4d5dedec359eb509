// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <string>

#include "verdant/common/point_cloud.hpp"
#include "verdant/surface/mesh.hpp"

namespace verdant::surface {

// The paper's comparisons (Fig. 9), each through the library that users know it from. The cloud
// needs normals for Poisson and greedy projection (ingest --normals estimate); clouds without
// them get PCA normals (16 neighbours, propagated orientation) first, and the report says so.

struct ComparisonReport {
  std::string method;
  bool normals_estimated = false;
  double elapsed_ms = 0.0;
};

// Plain Poisson (Kazhdan, Bolitho & Hoppe 2006) by CGAL's Poisson_reconstruction_function over
// a Delaunay refinement, with CGAL's defaults (spacing from 6 neighbours; surface angle 20 deg,
// radius 30 and distance 0.375 spacings). Throws std::invalid_argument for fewer than 30 points
// and verdant::Error when CGAL fails (its surface mesher asserts on some open clouds).
TriangleMesh poisson_cgal(const PointCloud& cloud, ComparisonReport& report);

// Greedy projection triangulation (Marton, Rusu & Beetz 2009) by PCL: search radius 3 local
// spacings (0: automatic), mu 2.5, 100 neighbours, angles 10-120 degrees, 45 degree surface
// angle, normals not required consistent.
TriangleMesh greedy_projection_pcl(const PointCloud& cloud, double search_radius_m, ComparisonReport& report);

// Ball pivoting's family (a rolling ball over the points): CGAL's advancing front surface
// reconstruction (Cohen-Steiner & Da 2004), which grows the surface from the Delaunay
// triangulation by the same plausibility of a ball resting on three points, without normals.
TriangleMesh advancing_front_cgal(const PointCloud& cloud, ComparisonReport& report);

}  // namespace verdant::surface
