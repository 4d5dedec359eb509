// SPDX-License-Identifier: GPL-3.0-or-later
#include "verdant/registration/pose_graph.hpp"

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <Eigen/SparseCholesky>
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

Vector6d edge_error(const Eigen::Matrix4d& from, const Eigen::Matrix4d& to,
                    const PoseGraphEdge& edge, const Eigen::Matrix4d& measured_inverse) {
  return error_about(from.inverse() * to * measured_inverse, edge.pivot);
}

Vector6d edge_error(const std::vector<Eigen::Matrix4d>& poses, const PoseGraphEdge& edge,
                    const Eigen::Matrix4d& measured_inverse) {
  return edge_error(poses[edge.from], poses[edge.to], edge, measured_inverse);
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
    // An information matrix is J^T J of some registration: a negative eigenvalue would reward
    // error along it.
    const Eigen::SelfAdjointEigenSolver<Matrix6d> spectrum(
        0.5 * (e.information + e.information.transpose()), Eigen::EigenvaluesOnly);
    if (spectrum.eigenvalues().minCoeff() <
        -1e-9 * std::max(1.0, spectrum.eigenvalues().cwiseAbs().maxCoeff())) {
      throw std::invalid_argument(
          "an edge's information matrix has a negative eigenvalue; it must be positive "
          "semi-definite (J^T J of a registration)");
    }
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
  // The normal equations are sparse: a node's block meets only the nodes it shares an edge with
  // (a chain and its loops). Solved densely, a 200-frame walk's graph of 1,200 unknowns took 1.3 s
  // of the sequence's 4.5, and the cost grows with the cube of the frames.
  const auto fixed = static_cast<Eigen::Index>(options.fixed_node);
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> solver;
  bool analysed = false;
  std::vector<Eigen::Triplet<double>> entries;
  for (int iteration = 0; iteration < options.max_iterations; ++iteration) {
    entries.clear();
    Eigen::VectorXd b = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(dim));
    const auto add_block = [&](Eigen::Index r, Eigen::Index c, const Matrix6d& block) {
      for (int u = 0; u < 6; ++u)
        for (int v = 0; v < 6; ++v) entries.emplace_back(6 * r + u, 6 * c + v, block(u, v));
    };
    for (std::size_t k = 0; k < edges.size(); ++k) {
      const PoseGraphEdge& e = edges[k];
      const Eigen::Matrix4d& from = result.poses[e.from];
      const Eigen::Matrix4d& to = result.poses[e.to];
      const Vector6d err = edge_error(from, to, e, measured_inverse[k]);
      const double sigmas = std::sqrt(std::max(0.0, err.dot(information[k] * err)));
      const Matrix6d W = huber_weight(sigmas, options.huber_sigma) * information[k];
      // Jacobians by central differences: exact to 1e-9 here and free of SE(3) Jacobian algebra.
      Matrix6d Ji, Jj;
      for (int c = 0; c < 6; ++c) {
        Vector6d d = Vector6d::Zero();
        d[c] = h;
        Ji.col(c) = (edge_error(perturbed(from, d), to, e, measured_inverse[k]) -
                     edge_error(perturbed(from, -d), to, e, measured_inverse[k])) /
                    (2 * h);
        Jj.col(c) = (edge_error(from, perturbed(to, d), e, measured_inverse[k]) -
                     edge_error(from, perturbed(to, -d), e, measured_inverse[k])) /
                    (2 * h);
      }
      // The fixed node's rows and columns stay out: they become the identity with no gradient.
      const auto i = static_cast<Eigen::Index>(e.from), j = static_cast<Eigen::Index>(e.to);
      if (i != fixed) {
        add_block(i, i, Ji.transpose() * W * Ji);
        b.segment<6>(6 * i) -= Ji.transpose() * W * err;
      }
      if (j != fixed) {
        add_block(j, j, Jj.transpose() * W * Jj);
        b.segment<6>(6 * j) -= Jj.transpose() * W * err;
      }
      if (i != fixed && j != fixed) {
        add_block(i, j, Ji.transpose() * W * Jj);
        add_block(j, i, Jj.transpose() * W * Ji);
      }
    }
    add_block(fixed, fixed, Matrix6d::Identity());
    Eigen::SparseMatrix<double> H(static_cast<Eigen::Index>(dim), static_cast<Eigen::Index>(dim));
    H.setFromTriplets(entries.begin(), entries.end());  // duplicates summed
    if (!analysed) {
      solver.analyzePattern(H);  // the pattern is the edges', the same every iteration
      analysed = true;
    }
    const Eigen::VectorXd diagonal = H.diagonal();
    bool improved = false;
    bool solved = false;  // some damped system was factored and gave a finite step
    for (int attempt = 0; attempt < 10 && !improved; ++attempt) {
      Eigen::SparseMatrix<double> damped = H;
      // Every diagonal entry is stored (each node has an edge, the fixed one its identity).
      damped.diagonal() += lambda * (diagonal.array().abs() + 1e-9).matrix();
      solver.factorize(damped);
      if (solver.info() != Eigen::Success) {
        lambda *= 10.0;  // not positive definite at this damping: damp more
        continue;
      }
      const Eigen::VectorXd delta = solver.solve(b);
      if (!delta.allFinite()) break;
      solved = true;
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
    if (!improved && !solved) {
      // Not a minimum found but a system that could not be solved: the poses are the last iterate.
      result.stop_reason =
          "the damped normal equations could not be solved (not positive definite, "
          "or a step that is not finite): check the edges' information matrices";
      result.iterations = iteration + 1;
      break;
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
