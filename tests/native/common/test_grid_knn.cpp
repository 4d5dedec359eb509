// SPDX-License-Identifier: GPL-3.0-or-later
// The grid's all-points k nearest neighbours against a KD-tree's, point by point, on clouds
// that exercise each of its paths: dense blocks, wider blocks for sparse patches, the tree for
// outliers far from everything, and the tree alone for small or coincident clouds.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <memory>
#include <random>
#include <vector>

#include "common/grid_knn.hpp"
#include "support/test_support.hpp"
#include "verdant/common/kdtree.hpp"
#include "verdant/io/cloud_io.hpp"

namespace verdant {
namespace {

using Points = std::vector<Eigen::Vector3f>;

// Every point's k squared distances from the grid equal the tree's (indices may differ only
// where distances tie), the indices point at points at those distances, the point itself is
// among them, and they are sorted when asked. Returns how many points were checked.
std::size_t expect_same_as_tree(const Points& points, std::size_t k, bool sorted = true) {
  GridKnn grid(points.data(), points.size(), k);
  const KdTree tree(points);
  const std::size_t kk = std::min(k, points.size());
  std::vector<std::size_t> seen(points.size(), 0);
  std::atomic<std::size_t> bad{0};  // the visitor runs on every core
  grid.for_each(
      [&](std::size_t s, const std::uint32_t* idx, const float* dist, std::size_t found) {
        const std::uint32_t i = grid.order()[s];
        ++seen[i];
        std::vector<std::uint32_t> ti(kk);
        std::vector<float> td(kk);
        const std::size_t tf = tree.knn(points[i], kk, ti.data(), td.data());
        std::vector<float> ours(dist, dist + found);
        if (!sorted) std::sort(ours.begin(), ours.end());
        // Float distances summed in another order differ in the last bits.
        const auto close = [](float a, float b) { return std::abs(a - b) <= 1e-5f * b + 1e-12f; };
        bool self = false;
        for (std::size_t j = 0; j < found; ++j) {
          const Eigen::Vector3f& p = grid.sorted_point(idx[j]);
          if (!close(dist[j], (p - points[i]).squaredNorm())) ++bad;
          self |= grid.order()[idx[j]] == i || dist[j] == 0.0f;
        }
        bool same = found == tf;
        for (std::size_t j = 0; same && j < found; ++j) same = close(ours[j], td[j]);
        if (!same || !self) ++bad;
      },
      sorted);
  EXPECT_EQ(bad.load(), 0u);
  for (std::size_t c : seen) EXPECT_EQ(c, 1u);
  return points.size();
}

// The grid after one walk over every point, for its counters.
std::unique_ptr<GridKnn> walked(const Points& points, std::size_t k) {
  auto grid = std::make_unique<GridKnn>(points.data(), points.size(), k);
  grid->for_each([](std::size_t, const std::uint32_t*, const float*, std::size_t) {});
  return grid;
}

TEST(GridKnn, MatchesTheTreeOnAVolume) {
  std::mt19937 rng(1);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  Points points(30000);
  for (auto& p : points) p = {u(rng), u(rng), u(rng)};
  expect_same_as_tree(points, 16);
  expect_same_as_tree(points, 8, /*sorted=*/false);
  const auto grid = walked(points, 16);
  EXPECT_GT(grid->cell(), 0.0f);  // the grid, not the tree, answered
  EXPECT_EQ(grid->tree_searches(), 0u);
  EXPECT_LT(grid->wide_searches(), points.size() / 5);
}

TEST(GridKnn, MatchesTheTreeOnASurfaceWhoseDensityChanges) {
  // A rolling surface 20 m across whose density falls 100-fold from one side to the other:
  // the cell suits the middle, so both ends take the wider blocks.
  std::mt19937 rng(2);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  Points points;
  while (points.size() < 40000) {
    const float x = 20 * u(rng), y = 20 * u(rng);
    if (u(rng) > std::pow(0.01f, x / 20.0f)) continue;
    points.emplace_back(x, y, 0.3f * std::sin(x) * std::cos(0.5f * y));
  }
  const auto grid = walked(points, 12);
  EXPECT_GT(grid->wide_searches(), 0u);
  expect_same_as_tree(points, 12);
}

TEST(GridKnn, OutliersFarFromEverythingAreAnsweredExactly) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  Points points(20000);
  for (auto& p : points) p = {u(rng), u(rng), 0.01f * u(rng)};
  for (int i = 0; i < 20; ++i) points.emplace_back(50.0f + 10 * u(rng), -40.0f, 30.0f * u(rng));
  const auto grid = walked(points, 10);
  EXPECT_GE(grid->tree_searches(), 1u);  // beyond every block the grid searches
  expect_same_as_tree(points, 10);
}

TEST(GridKnn, TerrestrialScanWhoseDensityFallsWithRangeGoesToTheTree) {
  // A scanner on a tripod sees the ground with a density falling as 1 / r^2 from 0.5 to 30 m:
  // no one cell suits it, so the tree answers every point.
  std::mt19937 rng(6);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  Points points;
  for (int i = 0; i < 60000; ++i) {
    const float r = 0.5f * std::pow(60.0f, u(rng)), a = 6.2831853f * u(rng);
    points.emplace_back(r * std::cos(a), r * std::sin(a), 0.002f * u(rng));
  }
  const auto grid = walked(points, 16);
  EXPECT_EQ(grid->cell(), 0.0f);
  EXPECT_EQ(grid->tree_searches(), points.size());
  expect_same_as_tree(points, 16);
}

TEST(GridKnn, CrowdedCellsGoToTheTree) {
  // A uniform lawn with a dense clump (a shrub scanned close up, 100 times denser) on 5 % of
  // the points: the cell suits the lawn; the clump's blocks are too full to scan.
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  Points points;
  for (int i = 0; i < 57000; ++i) points.emplace_back(40 * u(rng), 40 * u(rng), 0.01f * u(rng));
  for (int i = 0; i < 3000; ++i) points.emplace_back(20 + 0.8f * u(rng), 20 + 0.8f * u(rng), u(rng));
  const auto grid = walked(points, 16);
  EXPECT_GT(grid->cell(), 0.0f);
  EXPECT_GT(grid->tree_searches(), 1000u);
  EXPECT_LT(grid->tree_searches(), 10000u);
  expect_same_as_tree(points, 16);
}

TEST(GridKnn, DuplicatedPointsTieWithoutLosingAny) {
  // Every point four times over: the distances still match, zeros first.
  std::mt19937 rng(4);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  Points points;
  for (int i = 0; i < 8000; ++i) {
    const Eigen::Vector3f p(u(rng), u(rng), u(rng));
    for (int c = 0; c < 4; ++c) points.push_back(p);
  }
  expect_same_as_tree(points, 6);
}

TEST(GridKnn, SmallCoincidentOrShortCloudsUseTheTree) {
  Points few = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  EXPECT_EQ(expect_same_as_tree(few, 16), 3u);  // k larger than the cloud: all three
  Points same(10000, Eigen::Vector3f(1, 2, 3));  // no spacing to size a cell from
  GridKnn grid(same.data(), same.size(), 4);
  std::atomic<std::size_t> calls{0};  // the visitor runs on every core
  grid.for_each([&](std::size_t, const std::uint32_t*, const float* dist, std::size_t found) {
    ++calls;
    EXPECT_EQ(found, 4u);
    EXPECT_EQ(dist[3], 0.0f);
  });
  EXPECT_EQ(calls.load(), same.size());
  EXPECT_EQ(grid.tree_searches(), same.size());
  Points none;
  GridKnn empty(none.data(), 0, 8);
  empty.for_each([&](std::size_t, const std::uint32_t*, const float*, std::size_t) { FAIL(); });
}

TEST(GridKnn, ExceptionFromTheVisitorReachesTheCaller) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  Points points(20000);
  for (auto& p : points) p = {u(rng), u(rng), u(rng)};
  GridKnn grid(points.data(), points.size(), 8);
  EXPECT_THROW(grid.for_each([&](std::size_t s, const std::uint32_t*, const float*, std::size_t) {
    if (s == 1234) throw std::runtime_error("stop");
  }),
               std::runtime_error);
}

TEST(GridKnnRealData, MatchesTheTreeOnAKinectFrame) {
  VERDANT_SHARED_FILE(path, "pcl-test/table_scene_mug_stereo_textured.pcd");
  const PointCloud cloud = io::read_cloud(path).cloud;
  Points points(cloud.points.begin(), cloud.points.end());
  EXPECT_GT(expect_same_as_tree(points, 16), 100000u);
}

}  // namespace
}  // namespace verdant
