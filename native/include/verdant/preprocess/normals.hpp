// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <string>

#include "verdant/common/point_cloud.hpp"
#include "verdant/common/progress.hpp"

namespace verdant::preprocess {

enum class NormalOrientation {
  kAuto,          // toward the sensor when the cloud knows its pose, else propagated
  kNone,          // as PCA gives them (sign arbitrary)
  kTowardSensor,  // flip so each normal faces the sensor position (cloud.sensor_pose)
  kUp,            // flip so each normal has a non-negative component along `up` (terrain)
  kPropagate,     // consistent over a minimum spanning tree of the neighbour graph (Hoppe 1992)
};

// Where the covariance of Eq. 7 is centred. The paper centres it on the query point p0; the
// usual PCA (and PCL, Open3D) centre it on the neighbourhood's centroid, which is unbiased on
// curved surfaces and at borders. The centroid is the default; the paper's form is an option.
enum class PcaCentre { kCentroid, kQueryPoint };

struct NormalOptions {
  std::size_t k_neighbours = 16;  // k of Eq. 7, the query point included
  double max_radius_m = 0.0;      // > 0: neighbours farther than this are left out
  NormalOrientation orientation = NormalOrientation::kAuto;
  Eigen::Vector3d up = Eigen::Vector3d::UnitZ();
  PcaCentre centre = PcaCentre::kCentroid;
  bool store_curvature = false;  // adds the scalar field "curvature" = l0 / (l0 + l1 + l2)
};

struct NormalResult {
  std::size_t estimated = 0;
  std::size_t degenerate = 0;  // fewer than 3 neighbours, or all on a line: zero normal
  std::size_t flipped = 0;
  std::string orientation;     // what was done: "sensor", "up", "propagate" or "none"
  std::size_t components = 0;  // propagation: separate pieces of the neighbour graph
  double elapsed_ms = 0.0;
};

// PCA normals (paper Eq. 7: the eigenvector of the smallest eigenvalue of the neighbourhood
// covariance), written into cloud.normals, in parallel over all cores.
NormalResult estimate_normals(PointCloud& cloud, const NormalOptions& options = {},
                              const ProgressCallback& progress = {});

}  // namespace verdant::preprocess
