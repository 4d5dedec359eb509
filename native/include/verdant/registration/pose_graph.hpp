// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <string>
#include <vector>

namespace verdant::registration {

// One relative measurement: the pose of node `to` in node `from`'s frame, T_from_to (what a
// registration of cloud `to` onto cloud `from` returns as T_target_source), with its
// information about `pivot` (absolute coordinates of `from`'s frame), as RegistrationResult
// gives them.
struct PoseGraphEdge {
  std::size_t from = 0;
  std::size_t to = 0;
  Eigen::Matrix4d T_from_to = Eigen::Matrix4d::Identity();
  Eigen::Matrix<double, 6, 6> information = Eigen::Matrix<double, 6, 6>::Identity();
  Eigen::Vector3d pivot = Eigen::Vector3d::Zero();
};

struct PoseGraphOptions {
  int max_iterations = 100;
  // Edges whose whitened error exceeds this many standard deviations are down-weighted (Huber),
  // so one wrong loop closure cannot bend the whole trajectory.
  double huber_sigma = 3.0;
  std::size_t fixed_node = 0;  // the node that defines the world frame
};

struct PoseGraphResult {
  std::vector<Eigen::Matrix4d> poses;  // T_world_node
  bool converged = false;
  std::string stop_reason;
  int iterations = 0;
  double initial_cost = 0.0;  // sum of squared whitened edge errors
  double final_cost = 0.0;
  std::vector<double> edge_sigmas;  // each edge's whitened error at the end, in sigmas
};

// Levenberg-Marquardt over the poses (Kummerle et al. 2011, "g2o", with the error of edge ij
// e = log(T_i^-1 T_j T_ij^-1) taken about the edge's pivot). Throws std::invalid_argument for
// edges naming missing nodes, non-rigid transforms or a graph whose nodes are not all connected
// to the fixed node.
PoseGraphResult optimize_pose_graph(const std::vector<Eigen::Matrix4d>& initial_poses,
                                    const std::vector<PoseGraphEdge>& edges,
                                    const PoseGraphOptions& options = {});

}  // namespace verdant::registration
