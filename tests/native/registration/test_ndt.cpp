// SPDX-License-Identifier: GPL-3.0-or-later
#include "verdant/registration/ndt.hpp"

#include <gtest/gtest.h>

#include <stdexcept>

#include "registration/clouds.hpp"

namespace verdant::registration {
namespace {

using test::pose;
using test::rotation_error_deg;
using test::terrain;
using test::transformed;
using test::translation_error_m;

TEST(Ndt, ConvergesFromALargeInitialError) {
  // 20 degrees and 15 cm on 2 m of ground: outside ICP's basin, inside the coarse levels'.
  const PointCloud target = terrain(20000, 11);
  const Eigen::Matrix4d truth = pose(20.0, {0.3, 0.2, 1.0}, {0.15, -0.1, 0.05});
  const PointCloud source = transformed(terrain(20000, 12), truth.inverse());
  const Target index(target);
  const auto r = ndt(to_target_frame(source, index.origin()), index, Eigen::Matrix4d::Identity(), NdtOptions());
  EXPECT_TRUE(r.converged) << r.stop_reason;
  // NDT's own precision is a fraction of its finest voxel; the fine stage does the rest.
  EXPECT_LT(rotation_error_deg(truth, r.T_target_source), 0.5);
  EXPECT_LT(translation_error_m(truth, r.T_target_source), 0.01);
  EXPECT_GE(r.stages.size(), 2u);
}

TEST(Ndt, StartingAtTheAnswerStaysThere) {
  const PointCloud target = terrain(10000, 13);
  const Target index(target);
  const auto r = ndt(to_target_frame(target, index.origin()), index, Eigen::Matrix4d::Identity(), NdtOptions());
  EXPECT_TRUE(r.converged) << r.stop_reason;
  EXPECT_LT(rotation_error_deg(Eigen::Matrix4d::Identity(), r.T_target_source), 0.05);
  EXPECT_LT(translation_error_m(Eigen::Matrix4d::Identity(), r.T_target_source), 1e-3);
}

TEST(Ndt, NoVoxelWithEnoughPointsIsNotConvergence) {
  // Ten points spread 1 m apart: no voxel of 5 cm holds six of them.
  PointCloud sparse;
  for (int i = 0; i < 10; ++i) sparse.points.emplace_back(static_cast<float>(i), 0.5f * static_cast<float>(i % 3), 0.0f);
  const Target index(sparse);
  NdtOptions o;
  o.resolutions_m = {0.05};
  const auto r = ndt(to_target_frame(sparse, index.origin()), index, Eigen::Matrix4d::Identity(), o);
  EXPECT_FALSE(r.converged);
  ASSERT_EQ(r.stages.size(), 1u);
  EXPECT_NE(r.stages[0].find("no voxel with enough points"), std::string::npos);
}

TEST(Ndt, RejectsBadOptions) {
  const PointCloud target = terrain(1000, 14);
  const Target index(target);
  const auto source = to_target_frame(target, index.origin());
  NdtOptions o;
  o.resolutions_m = {0.1, 0.0};
  EXPECT_THROW(ndt(source, index, Eigen::Matrix4d::Identity(), o), std::invalid_argument);
  o = NdtOptions();
  o.outlier_ratio = 1.0;
  EXPECT_THROW(ndt(source, index, Eigen::Matrix4d::Identity(), o), std::invalid_argument);
  o = NdtOptions();
  o.resolutions_m = {1e-9};  // 2 m at a nanometre overflows the voxel keys
  EXPECT_THROW(ndt(source, index, Eigen::Matrix4d::Identity(), o), std::invalid_argument);
}

TEST(Ndt, DefaultResolutionsGoCoarseToFine) {
  const PointCloud target = terrain(2000, 15);
  const Target index(target);
  const auto levels = default_resolutions(index, 0.05);
  ASSERT_GE(levels.size(), 2u);
  EXPECT_DOUBLE_EQ(levels.back(), 0.05);
  for (std::size_t i = 1; i < levels.size(); ++i) EXPECT_LT(levels[i], levels[i - 1]);
  EXPECT_NEAR(levels.front(), 0.5, 0.01);  // a quarter of the 2 m extent
}

}  // namespace
}  // namespace verdant::registration
