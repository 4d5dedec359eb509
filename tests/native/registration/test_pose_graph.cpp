// SPDX-License-Identifier: GPL-3.0-or-later
#include "verdant/registration/pose_graph.hpp"

#include <gtest/gtest.h>

#include <Eigen/LU>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "registration/clouds.hpp"

namespace verdant::registration {
namespace {

using test::pose;
using test::rotation_error_deg;
using test::translation_error_m;

// A ring of six poses: each step turns 60 degrees about z and moves 1 m.
std::vector<Eigen::Matrix4d> ring() {
  std::vector<Eigen::Matrix4d> truth;
  for (int k = 0; k < 6; ++k) truth.push_back(pose(60.0 * k, Eigen::Vector3d::UnitZ(), {std::cos(k) - 1.0, std::sin(k), 0.0}));
  return truth;
}

PoseGraphEdge edge(std::size_t from, std::size_t to, const Eigen::Matrix4d& T, double weight) {
  PoseGraphEdge e;
  e.from = from;
  e.to = to;
  e.T_from_to = T;
  e.information = Eigen::Matrix<double, 6, 6>::Identity() * weight;
  return e;
}

TEST(PoseGraph, ExactEdgesReproduceTheTruthFromADriftedStart) {
  const auto truth = ring();
  std::vector<PoseGraphEdge> edges;
  for (std::size_t k = 1; k < truth.size(); ++k) edges.push_back(edge(k - 1, k, truth[k - 1].inverse() * truth[k], 100));
  edges.push_back(edge(0, 5, truth[5], 100));
  std::vector<Eigen::Matrix4d> start = truth;
  for (std::size_t k = 1; k < start.size(); ++k) start[k] = start[k] * pose(3.7, {1.0, -2.0, 3.0}, {0.05, 0.02, -0.03});
  const auto r = optimize_pose_graph(start, edges);
  ASSERT_TRUE(r.converged) << r.stop_reason;
  for (std::size_t k = 0; k < truth.size(); ++k) {
    EXPECT_LT(rotation_error_deg(truth[k], r.poses[k]), 1e-4) << k;  // acos's resolution
    EXPECT_LT(translation_error_m(truth[k], r.poses[k]), 1e-6) << k;
  }
  EXPECT_LT(r.final_cost, 1e-12);
}

TEST(PoseGraph, ALoopClosureSpreadsTheDriftOverTheChain) {
  const auto truth = ring();
  const Eigen::Matrix4d drift = pose(1.0, Eigen::Vector3d::UnitZ(), {0.02, 0.0, 0.0});
  std::vector<PoseGraphEdge> edges;
  std::vector<Eigen::Matrix4d> chained{truth[0]};
  for (std::size_t k = 1; k < truth.size(); ++k) {
    const Eigen::Matrix4d measured = truth[k - 1].inverse() * truth[k] * drift;
    edges.push_back(edge(k - 1, k, measured, 100));
    chained.push_back(chained.back() * measured);
  }
  edges.push_back(edge(0, 5, truth[5], 1000));
  const auto r = optimize_pose_graph(chained, edges);
  ASSERT_TRUE(r.converged) << r.stop_reason;
  EXPECT_LT(rotation_error_deg(truth[5], r.poses[5]), 0.5 * rotation_error_deg(truth[5], chained[5]));
  EXPECT_LT(translation_error_m(truth[5], r.poses[5]), 0.5 * translation_error_m(truth[5], chained[5]));
  EXPECT_LT(r.final_cost, r.initial_cost);
}

TEST(PoseGraph, OneWrongLoopClosureIsDownWeighted) {
  const auto truth = ring();
  std::vector<PoseGraphEdge> edges;
  for (std::size_t k = 1; k < truth.size(); ++k) edges.push_back(edge(k - 1, k, truth[k - 1].inverse() * truth[k], 1e4));
  edges.push_back(edge(0, 2, truth[2] * pose(20.0, Eigen::Vector3d::UnitZ(), {0.5, 0.0, 0.0}), 1e4));  // a false match
  edges.push_back(edge(0, 5, truth[5], 1e4));
  edges.push_back(edge(1, 4, truth[1].inverse() * truth[4], 1e4));
  const auto r = optimize_pose_graph(truth, edges);
  PoseGraphOptions least_squares;
  least_squares.huber_sigma = std::numeric_limits<double>::infinity();
  const auto plain = optimize_pose_graph(truth, edges, least_squares);
  // Huber's kernel bounds the false edge's pull to a constant: it bends the ring far less than
  // under least squares, and its error stands out.
  EXPECT_LT(rotation_error_deg(truth[2], r.poses[2]), 0.5 * rotation_error_deg(truth[2], plain.poses[2]));
  EXPECT_GT(r.edge_sigmas[5], 3.0);
}

TEST(PoseGraph, ALongWalkAboutAFixedNodeInTheMiddleReachesTheTruth) {
  // 1,000 poses, 6,000 unknowns (a long RGB-D sequence's graph): a chain and a loop every tenth
  // frame, each node started off by its own small error, node 500 held.
  std::vector<Eigen::Matrix4d> truth;
  for (int k = 0; k < 1000; ++k) {
    truth.push_back(
        pose(0.3 * k, Eigen::Vector3d::UnitZ(), {0.05 * k, std::sin(0.02 * k), 0.001 * k}));
  }
  std::vector<PoseGraphEdge> edges;
  for (std::size_t k = 1; k < truth.size(); ++k) {
    edges.push_back(edge(k - 1, k, truth[k - 1].inverse() * truth[k], 100));
    if (k >= 10 && k % 10 == 0)
      edges.push_back(edge(k - 10, k, truth[k - 10].inverse() * truth[k], 100));
  }
  std::vector<Eigen::Matrix4d> start = truth;
  for (std::size_t k = 0; k < start.size(); ++k) {
    if (k != 500)
      start[k] =
          start[k] * pose(0.5 * std::sin(k), {1.0, 2.0, -1.0}, {0.01 * std::cos(k), 0.01, -0.005});
  }
  PoseGraphOptions options;
  options.fixed_node = 500;
  const auto r = optimize_pose_graph(start, edges, options);
  ASSERT_TRUE(r.converged) << r.stop_reason;
  EXPECT_EQ(r.poses[500], truth[500]);
  for (std::size_t k = 0; k < truth.size(); k += 37) {
    EXPECT_LT(rotation_error_deg(truth[k], r.poses[k]), 1e-4) << k;
    EXPECT_LT(translation_error_m(truth[k], r.poses[k]), 1e-6) << k;
  }
}

TEST(PoseGraph, BadGraphsGetAClearError) {
  const auto truth = ring();
  std::vector<PoseGraphEdge> edges{edge(0, 1, truth[1], 1)};
  EXPECT_THROW(optimize_pose_graph({truth[0], truth[1], truth[2]}, edges), std::invalid_argument);  // node 2 alone
  EXPECT_THROW(optimize_pose_graph({truth[0]}, edges), std::invalid_argument);                        // node 1 missing
  Eigen::Matrix4d sheared = truth[1];
  sheared(0, 1) += 0.3;
  EXPECT_THROW(optimize_pose_graph({truth[0], truth[1]}, {edge(0, 1, sheared, 1)}), std::invalid_argument);
  // An information matrix with a negative eigenvalue would reward error along it.
  PoseGraphEdge negative = edge(0, 1, truth[1], 1);
  negative.information(2, 2) = -1.0;
  EXPECT_THROW(optimize_pose_graph({truth[0], truth[1]}, {negative}), std::invalid_argument);
}

TEST(PoseGraph, NormalEquationsThatCannotBeSolvedAreNotConvergence) {
  // Information so large (1e308) that the normal equations overflow: no step can be taken, and the
  // result says so instead of calling the start a minimum.
  const auto truth = ring();
  std::vector<Eigen::Matrix4d> start{
      truth[0], truth[1] * pose(2.0, Eigen::Vector3d::UnitZ(), {0.1, 0.0, 0.0})};
  const auto r = optimize_pose_graph(start, {edge(0, 1, truth[0].inverse() * truth[1], 1e308)});
  EXPECT_FALSE(r.converged);
  EXPECT_NE(r.stop_reason.find("could not be solved"), std::string::npos) << r.stop_reason;
  EXPECT_TRUE(r.poses[1].isApprox(start[1]));
}

}  // namespace
}  // namespace verdant::registration
