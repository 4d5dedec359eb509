// SPDX-License-Identifier: GPL-3.0-or-later
#include "verdant/registration/pose_graph.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <numeric>
#include <stdexcept>

#include "verdant/registration/target.hpp"

namespace verdant::registration {
namespace {

using Vector6d = Eigen::Matrix<double, 6, 1>;
using Matrix6d = Eigen::Matrix<double, 6, 6>;

// [rotation vector, translation] of E about `pivot`: E moves x to R (x - p) + p + v.
Vector6d error_about(const Eigen::Matrix4d& E, const Eigen::Vector3d& pivot) {
  const Eigen::AngleAxisd aa(Eigen::Matrix3d(E.block<3, 3>(0, 0)));
  Vector6d e;
  e.head<3>() = aa.angle() * aa.axis();
  e.tail<3>() = E.block<3, 1>(0, 3) + E.block<3, 3>(0, 0) * pivot - pivot;
  return e;
}

// T exp(delta) with the perturbation about the node's own frame: rotation then translation.
Eigen::Matrix4d perturbed(const Eigen::Matrix4d& T, const Vector6d& delta) {
  Eigen::Matrix4d D = Eigen::Matrix4d::Identity();
  const double angle = delta.head<3>().norm();
  if (angle > 0) D.block<3, 3>(0, 0) = Eigen::AngleAxisd(angle, delta.head<3>() / angle).toRotationMatrix();
  D.block<3, 1>(0, 3) = delta.tail<3>();
  return T * D;
}

Vector6d edge_error(const std::vector<Eigen::Matrix4d>& poses, const PoseGraphEdge& edge,
                    const Eigen::Matrix4d& measured_inverse) {
  return error_about(poses[edge.from].inverse() * poses[edge.to] * measured_inverse, edge.pivot);
}

double huber_weight(double sigmas, double threshold) { return sigmas <= threshold ? 1.0 : threshold / sigmas; }

}  // namespace

PoseGraphResult optimize_pose_graph(const std::vector<Eigen::Matrix4d>& initial_poses,
                                    const std::vector<PoseGraphEdge>& edges, const PoseGraphOptions& options) {
  const std::size_t n = initial_poses.size();
  if (n == 0) throw std::invalid_argument("the pose graph has no nodes");
  if (options.fixed_node >= n) throw std::invalid_argument("the fixed node is not in the graph");
  for (const auto& T : initial_poses) check_rigid(T, "a node's pose");
  // Connectivity to the fixed node: an unconnected node's pose would be arbitrary.
  std::vector<std::size_t> parent(n);
  std::iota(parent.begin(), parent.end(), 0);
  const auto find = [&](std::size_t i) {
    while (parent[i] != i) i = parent[i] = parent[parent[i]];
    return i;
  };
  for (const auto& e : edges) {
    if (e.from >= n || e.to >= n || e.from == e.to) {
      throw std::invalid_argument("a pose-graph edge names a missing node or joins a node to itself");
    }
    check_rigid(e.T_from_to, "an edge's transform");
    if (!e.information.allFinite() || !e.pivot.allFinite()) throw std::invalid_argument("an edge's information is not finite");
    parent[find(e.from)] = find(e.to);
  }
  for (std::size_t i = 0; i < n; ++i) {
    if (find(i) != find(options.fixed_node)) {
      throw std::invalid_argument("node " + std::to_string(i) + " has no chain of edges to the fixed node");
    }
  }

  PoseGraphResult result;
  result.poses = initial_poses;
  std::vector<Eigen::Matrix4d> measured_inverse;
  std::vector<Matrix6d> information;
  for (const auto& e : edges) {
    measured_inverse.push_back(e.T_from_to.inverse());
    // Symmetrise and floor: a flat overlap leaves zero eigenvalues, which LM's damping covers.
    information.push_back(0.5 * (e.information + e.information.transpose()));
  }
  const auto cost_of = [&](const std::vector<Eigen::Matrix4d>& poses, std::vector<double>* sigmas) {
    double cost = 0.0;
    for (std::size_t k = 0; k < edges.size(); ++k) {
      const Vector6d err = edge_error(poses, edges[k], measured_inverse[k]);
      const double chi2 = std::max(0.0, err.dot(information[k] * err));
      const double s = std::sqrt(chi2);
      if (sigmas != nullptr) sigmas->push_back(s);
      // Huber's rho on the whitened norm.
      cost += s <= options.huber_sigma ? chi2 : 2.0 * options.huber_sigma * s - options.huber_sigma * options.huber_sigma;
    }
    return cost;
  };
  double cost = cost_of(result.poses, nullptr);
  result.initial_cost = cost;
  double lambda = 1e-4;
  const std::size_t dim = 6 * n;
  const double h = 1e-6;
  result.stop_reason = "iteration cap (" + std::to_string(options.max_iterations) + ") reached";
  for (int iteration = 0; iteration < options.max_iterations; ++iteration) {
    Eigen::MatrixXd H = Eigen::MatrixXd::Zero(static_cast<Eigen::Index>(dim), static_cast<Eigen::Index>(dim));
    Eigen::VectorXd b = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(dim));
    for (std::size_t k = 0; k < edges.size(); ++k) {
      const PoseGraphEdge& e = edges[k];
      const Vector6d err = edge_error(result.poses, e, measured_inverse[k]);
      const double sigmas = std::sqrt(std::max(0.0, err.dot(information[k] * err)));
      const Matrix6d W = huber_weight(sigmas, options.huber_sigma) * information[k];
      // Jacobians by central differences: exact to 1e-9 here and free of SE(3) Jacobian algebra.
      Matrix6d Ji, Jj;
      for (int c = 0; c < 6; ++c) {
        Vector6d d = Vector6d::Zero();
        d[c] = h;
        auto poses = result.poses;
        poses[e.from] = perturbed(result.poses[e.from], d);
        const Vector6d plus_i = edge_error(poses, e, measured_inverse[k]);
        poses[e.from] = perturbed(result.poses[e.from], -d);
        const Vector6d minus_i = edge_error(poses, e, measured_inverse[k]);
        poses[e.from] = result.poses[e.from];
        poses[e.to] = perturbed(result.poses[e.to], d);
        const Vector6d plus_j = edge_error(poses, e, measured_inverse[k]);
        poses[e.to] = perturbed(result.poses[e.to], -d);
        const Vector6d minus_j = edge_error(poses, e, measured_inverse[k]);
        Ji.col(c) = (plus_i - minus_i) / (2 * h);
        Jj.col(c) = (plus_j - minus_j) / (2 * h);
      }
      const auto i = static_cast<Eigen::Index>(6 * e.from), j = static_cast<Eigen::Index>(6 * e.to);
      H.block<6, 6>(i, i) += Ji.transpose() * W * Ji;
      H.block<6, 6>(j, j) += Jj.transpose() * W * Jj;
      H.block<6, 6>(i, j) += Ji.transpose() * W * Jj;
      H.block<6, 6>(j, i) += Jj.transpose() * W * Ji;
      b.segment<6>(i) -= Ji.transpose() * W * err;
      b.segment<6>(j) -= Jj.transpose() * W * err;
    }
    // The fixed node: its rows and columns become the identity with no gradient.
    const auto f = static_cast<Eigen::Index>(6 * options.fixed_node);
    H.middleRows(f, 6).setZero();
    H.middleCols(f, 6).setZero();
    H.block<6, 6>(f, f).setIdentity();
    b.segment<6>(f).setZero();
    bool improved = false;
    for (int attempt = 0; attempt < 10 && !improved; ++attempt) {
      Eigen::MatrixXd damped = H;
      damped.diagonal() += lambda * (H.diagonal().array().abs() + 1e-9).matrix();
      const Eigen::VectorXd delta = damped.ldlt().solve(b);
      if (!delta.allFinite()) break;
      auto trial = result.poses;
      for (std::size_t node = 0; node < n; ++node) {
        trial[node] = perturbed(result.poses[node], delta.segment<6>(static_cast<Eigen::Index>(6 * node)));
      }
      const double trial_cost = cost_of(trial, nullptr);
      if (trial_cost < cost) {
        const double relative = (cost - trial_cost) / std::max(cost, 1e-300);
        result.poses = trial;
        cost = trial_cost;
        lambda = std::max(lambda / 3.0, 1e-9);
        improved = true;
        result.iterations = iteration + 1;
        if (relative < 1e-10 || delta.norm() < 1e-10) {
          result.converged = true;
          result.stop_reason = "converged: the cost stopped changing";
        }
      } else {
        lambda *= 10.0;
      }
    }
    if (!improved) {
      // No damped step lowers the cost: at a minimum (or it could not move at all).
      result.converged = true;
      result.stop_reason = "converged: no step lowers the cost";
      result.iterations = iteration + 1;
      break;
    }
    if (result.converged) break;
  }
  result.final_cost = cost;
  cost_of(result.poses, &result.edge_sigmas);
  return result;
}

}  // namespace verdant::registration
