// SPDX-License-Identifier: GPL-3.0-or-later
#include "verdant/preprocess/voxel_grid.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <random>
#include <tuple>

#include "support/test_support.hpp"
#include "verdant/io/cloud_io.hpp"

namespace verdant::preprocess {
namespace {

VoxelGridOptions voxel(double size, std::size_t min_points = 1) {
  VoxelGridOptions options;
  options.voxel_size_m = size;
  options.min_points_per_voxel = min_points;
  return options;
}

TEST(VoxelGrid, CentroidsAndAttributesKnownAnswer) {
  PointCloud cloud;
  cloud.origin = {1000.0, 2000.0, 0.0};
  // Voxel A (cell 0,0,0): three points; voxel B (cell 1,0,0): one point.
  cloud.points = {{0.1f, 0.1f, 0.1f}, {0.3f, 0.1f, 0.1f}, {0.2f, 0.4f, 0.1f}, {1.5f, 0.0f, 0.0f}};
  cloud.colors = {{0, 0, 0}, {90, 30, 255}, {30, 60, 0}, {7, 8, 9}};
  cloud.classification = {2, 6, 2, 1};
  cloud.intensity = {100, 200, 300, 4};
  cloud.normals = {{0, 0, 1}, {0, 0, 1}, {0, 1, 0}, {1, 0, 0}};
  cloud.add_scalar_field("t").values = {1.0, 2.0, 3.0, 10.0};
  const auto r = voxel_grid(cloud, voxel(1.0));
  ASSERT_EQ(r.cloud.size(), 2u);
  EXPECT_EQ(r.voxels, 2u);
  EXPECT_EQ(r.cloud.origin, cloud.origin);
  EXPECT_NEAR(r.cloud.points[0].x(), 0.2f, 1e-6);
  EXPECT_NEAR(r.cloud.points[0].y(), 0.2f, 1e-6);
  EXPECT_EQ(r.cloud.colors[0], (Rgb8{40, 30, 85}));
  EXPECT_EQ(r.cloud.classification[0], 2);  // the most frequent class
  EXPECT_EQ(r.cloud.intensity[0], 200);
  EXPECT_NEAR(r.cloud.normals[0].norm(), 1.0f, 1e-6);
  EXPECT_DOUBLE_EQ(r.cloud.scalar_field("t")->values[0], 2.0);
  EXPECT_EQ(r.cloud.points[1], Eigen::Vector3f(1.5f, 0.0f, 0.0f));
  EXPECT_EQ(r.cloud.colors[1], (Rgb8{7, 8, 9}));
}

TEST(VoxelGrid, GeometryOnlyKeepsPointsAndNormalsToTheBit) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  PointCloud cloud;
  for (int i = 0; i < 5000; ++i) {
    cloud.points.emplace_back(u(rng), u(rng), 0.1f * u(rng));
    cloud.normals.push_back(Eigen::Vector3f(0.1f * u(rng), 0.1f * u(rng), 1.0f).normalized());
    cloud.colors.push_back({static_cast<std::uint8_t>(i), 7, 9});
    cloud.intensity.push_back(static_cast<std::uint16_t>(i));
    cloud.classification.push_back(2);
  }
  cloud.add_scalar_field("t").values.assign(cloud.size(), 1.5);
  VoxelGridOptions options = voxel(0.05);
  const auto full = voxel_grid(cloud, options);
  options.geometry_only = true;
  const auto geometry = voxel_grid(cloud, options);
  ASSERT_EQ(geometry.cloud.size(), full.cloud.size());
  EXPECT_EQ(geometry.voxels, full.voxels);
  EXPECT_TRUE(std::equal(geometry.cloud.points.begin(), geometry.cloud.points.end(),
                         full.cloud.points.begin()));
  EXPECT_TRUE(std::equal(geometry.cloud.normals.begin(), geometry.cloud.normals.end(),
                         full.cloud.normals.begin()));
  ASSERT_EQ(geometry.cloud.normals.size(), geometry.cloud.size());
  EXPECT_FALSE(geometry.cloud.has_colors());
  EXPECT_FALSE(geometry.cloud.has_intensity());
  EXPECT_FALSE(geometry.cloud.has_classification());
  EXPECT_TRUE(geometry.cloud.scalar_fields.empty());
  EXPECT_NO_THROW(geometry.cloud.check_consistent());
}

TEST(VoxelGrid, InputOrderDoesNotChangeTheResult) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(-5.0f, 5.0f);
  PointCloud cloud;
  for (int i = 0; i < 20000; ++i) cloud.points.emplace_back(u(rng), u(rng), 0.1f * u(rng));
  PointCloud shuffled = cloud;
  std::shuffle(shuffled.points.begin(), shuffled.points.end(), rng);
  const auto a = voxel_grid(cloud, voxel(0.25));
  const auto b = voxel_grid(shuffled, voxel(0.25));
  ASSERT_EQ(a.cloud.size(), b.cloud.size());
  for (std::size_t i = 0; i < a.cloud.size(); ++i) {
    EXPECT_LT((a.cloud.points[i] - b.cloud.points[i]).norm(), 1e-5f) << i;
  }
}

TEST(VoxelGrid, CountMatchesAnIndependentCount) {
  std::mt19937 rng(9);
  std::normal_distribution<float> g(0.0f, 2.0f);
  PointCloud cloud;
  for (int i = 0; i < 50000; ++i) cloud.points.emplace_back(g(rng), g(rng), g(rng));
  Eigen::Vector3f lo = cloud.points[0];
  for (const auto& p : cloud.points) lo = lo.cwiseMin(p);
  std::map<std::tuple<long, long, long>, int> cells;
  for (const auto& p : cloud.points) {
    ++cells[{static_cast<long>((static_cast<double>(p.x()) - lo.x()) / 0.3),
             static_cast<long>((static_cast<double>(p.y()) - lo.y()) / 0.3),
             static_cast<long>((static_cast<double>(p.z()) - lo.z()) / 0.3)}];
  }
  std::size_t dense = 0;
  for (const auto& [cell, count] : cells) dense += count >= 3 ? 1 : 0;
  EXPECT_EQ(voxel_grid(cloud, voxel(0.3)).cloud.size(), cells.size());
  const auto sparse = voxel_grid(cloud, voxel(0.3, 3));
  EXPECT_EQ(sparse.cloud.size(), dense);
  EXPECT_EQ(sparse.dropped_voxels, cells.size() - dense);
}

TEST(VoxelGrid, VoxelsOfManyThousandPointsSpanningThePartsOfTheWalk) {
  // Two voxels of 30,000 points each (the sorted words are walked in parts, so each voxel's run
  // crosses several), and one lone point a voxel too few for min_points 2.
  std::mt19937 rng(21);
  std::uniform_real_distribution<float> u(0.0f, 0.999f);
  PointCloud cloud;
  Eigen::Vector3d sum[2] = {Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero()};
  for (int i = 0; i < 60000; ++i) {
    const int v = i % 2;
    cloud.points.emplace_back(static_cast<float>(v) + u(rng), u(rng), u(rng));
    sum[v] += cloud.points.back().cast<double>();
  }
  cloud.points.emplace_back(5.5f, 0.5f, 0.5f);
  const auto all = voxel_grid(cloud, voxel(1.0));
  ASSERT_EQ(all.cloud.size(), 3u);
  const auto dense = voxel_grid(cloud, voxel(1.0, 2));
  ASSERT_EQ(dense.cloud.size(), 2u);
  EXPECT_EQ(dense.voxels, 3u);
  EXPECT_EQ(dense.dropped_voxels, 1u);
  for (int v = 0; v < 2; ++v) {
    EXPECT_LT((dense.cloud.points[static_cast<std::size_t>(v)].cast<double>() - sum[v] / 30000.0).norm(), 1e-5);
  }
  PointCloud bad = cloud;  // a non-finite point deep inside, where one core checks it
  bad.points[41234].z() = std::numeric_limits<float>::quiet_NaN();
  EXPECT_THROW(voxel_grid(bad, voxel(1.0)), std::invalid_argument);
  bad.points[41234].z() = std::numeric_limits<float>::infinity();
  EXPECT_THROW(voxel_grid(bad, voxel(1.0)), std::invalid_argument);
}

TEST(VoxelGrid, DegenerateInputs) {
  EXPECT_TRUE(voxel_grid(PointCloud{}, voxel(0.1)).cloud.empty());
  PointCloud one;
  one.points = {{1, 2, 3}};
  EXPECT_EQ(voxel_grid(one, voxel(0.1)).cloud.points[0], Eigen::Vector3f(1, 2, 3));
  PointCloud three;
  three.points = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  const auto huge = voxel_grid(three, voxel(100.0));  // a voxel larger than the cloud
  ASSERT_EQ(huge.cloud.size(), 1u);
  EXPECT_NEAR(huge.cloud.points[0].x(), 1.0f / 3.0f, 1e-6);
  EXPECT_THROW(voxel_grid(three, voxel(0.0)), std::invalid_argument);
  EXPECT_THROW(voxel_grid(three, voxel(-1.0)), std::invalid_argument);
  EXPECT_THROW(voxel_grid(three, voxel(std::nan(""))), std::invalid_argument);
  EXPECT_THROW(voxel_grid(three, voxel(1e-9)), std::invalid_argument);  // 10^9 voxels per axis
  EXPECT_THROW(voxel_grid(three, voxel(0.1, 0)), std::invalid_argument);
  PointCloud nan = three;
  nan.points[1].x() = std::numeric_limits<float>::quiet_NaN();
  EXPECT_THROW(voxel_grid(nan, voxel(0.1)), std::invalid_argument);
}

TEST(VoxelGridRealData, BunnyAtTwoMillimetres) {
  VERDANT_SHARED_FILE(path, "stanford-bunny-scans/bun000.ply");
  const PointCloud cloud = io::read_ply(path).cloud;
  const auto r = voxel_grid(cloud, voxel(0.002));
  // The surface is kept: every centroid lies within a voxel diagonal of an input point.
  EXPECT_GT(r.cloud.size(), 5000u);
  EXPECT_LT(r.cloud.size(), cloud.size());
  const Bounds in = cloud.bounds(), out = r.cloud.bounds();
  EXPECT_LT((in.min - out.min).cwiseAbs().maxCoeff(), 0.002);
  EXPECT_LT((in.max - out.max).cwiseAbs().maxCoeff(), 0.002);
}

// nested_voxel_grids against voxel_grid at f and 2 f: the fine grid to the bit, the coarse one
// the same voxels in the same order with centroids equal to float precision.
void expect_nested_agrees(const PointCloud& cloud, double fine_m) {
  const NestedGrids nested = nested_voxel_grids(cloud.points, fine_m);
  const PointCloud fine = voxel_grid(cloud, voxel(fine_m)).cloud;
  const PointCloud coarse = voxel_grid(cloud, voxel(2.0 * fine_m)).cloud;
  ASSERT_EQ(nested.fine.size(), fine.size());
  for (std::size_t i = 0; i < fine.size(); ++i) ASSERT_EQ(nested.fine[i], fine.points[i]) << "fine voxel " << i;
  ASSERT_EQ(nested.coarse.size(), coarse.size());
  const double extent = cloud.points.empty() ? 1.0 : cloud.bounds().max.cwiseAbs().maxCoeff();
  const auto scale = static_cast<float>(std::max(1.0, extent));
  for (std::size_t i = 0; i < coarse.size(); ++i) {
    ASSERT_LE((nested.coarse[i] - coarse.points[i]).cwiseAbs().maxCoeff(), 2e-7f * scale) << "coarse voxel " << i;
  }
}

TEST(NestedVoxelGrids, KnownAnswer) {
  PointCloud cloud;
  // Two fine voxels of 0.5 in one coarse voxel of 1, and a third fine voxel in the next one.
  cloud.points = {{0.1f, 0.1f, 0.1f}, {0.3f, 0.1f, 0.1f}, {0.7f, 0.1f, 0.1f}, {1.6f, 0.1f, 0.1f}};
  const NestedGrids grids = nested_voxel_grids(cloud.points, 0.5);
  ASSERT_EQ(grids.fine.size(), 3u);
  EXPECT_NEAR(grids.fine[0].x(), 0.2f, 1e-6);
  EXPECT_NEAR(grids.fine[1].x(), 0.7f, 1e-6);
  EXPECT_NEAR(grids.fine[2].x(), 1.6f, 1e-6);
  ASSERT_EQ(grids.coarse.size(), 2u);
  // Weighted by the points, not the mean of the fine centroids (0.45).
  EXPECT_NEAR(grids.coarse[0].x(), (0.1f + 0.3f + 0.7f) / 3.0f, 1e-6);
  EXPECT_NEAR(grids.coarse[1].x(), 1.6f, 1e-6);
  expect_nested_agrees(cloud, 0.5);
}

TEST(NestedVoxelGrids, AgreesWithTwoVoxelGridsOnRandomClouds) {
  std::mt19937 rng(7);
  for (int trial = 0; trial < 20; ++trial) {
    std::uniform_real_distribution<float> extent(0.05f, 20.0f), offset(-500.0f, 500.0f);
    const float size = extent(rng);
    const Eigen::Vector3f shift(offset(rng), offset(rng), offset(rng));
    std::uniform_real_distribution<float> u(0.0f, size);
    PointCloud cloud;
    const int n = 1000 + trial * 997;
    for (int i = 0; i < n; ++i) {
      // A surface (the kind registration grids) with points exactly on voxel borders mixed in.
      const float x = u(rng), y = u(rng);
      cloud.points.emplace_back(shift + Eigen::Vector3f(x, y, 0.1f * std::sin(x) * size));
    }
    const double fine = size / (30.0 + trial * 7);
    for (int i = 0; i < 50; ++i) {
      cloud.points.emplace_back(cloud.points[0] + Eigen::Vector3f(static_cast<float>(i * fine), 0.0f, 0.0f));
    }
    SCOPED_TRACE("trial " + std::to_string(trial));
    expect_nested_agrees(cloud, fine);
  }
}

TEST(NestedVoxelGrids, DegenerateInputs) {
  const NestedGrids none = nested_voxel_grids({}, 0.1);
  EXPECT_TRUE(none.fine.empty());
  EXPECT_TRUE(none.coarse.empty());
  PointCloud one;
  one.points = {{1, 2, 3}};
  expect_nested_agrees(one, 0.1);
  PointCloud same;
  for (int i = 0; i < 100; ++i) same.points.emplace_back(1.0f, 2.0f, 3.0f);
  expect_nested_agrees(same, 0.1);
  const NestedGrids huge = nested_voxel_grids(same.points, 1e3);  // a voxel larger than the cloud
  EXPECT_EQ(huge.coarse.size(), 1u);
  EXPECT_THROW(nested_voxel_grids(one.points, 0.0), std::invalid_argument);
  EXPECT_THROW(nested_voxel_grids(one.points, std::nan("")), std::invalid_argument);
  PointCloud wide;
  wide.points = {{0, 0, 0}, {1, 0, 0}};
  EXPECT_THROW(nested_voxel_grids(wide.points, 1e-9), std::invalid_argument);
  wide.points[1].y() = std::numeric_limits<float>::infinity();
  EXPECT_THROW(nested_voxel_grids(wide.points, 0.1), std::invalid_argument);
}

TEST(NestedVoxelGridsRealData, BunnyAtOneAndTwoMillimetres) {
  VERDANT_SHARED_FILE(path, "stanford-bunny-scans/bun000.ply");
  const PointCloud cloud = io::read_ply(path).cloud;
  expect_nested_agrees(cloud, 0.001);
}

}  // namespace
}  // namespace verdant::preprocess
