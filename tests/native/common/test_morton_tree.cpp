// SPDX-License-Identifier: GPL-3.0-or-later
// The Morton tree's nearest and k nearest against brute force and against nanoflann's KD-tree,
// distance for distance: on a known grid, on clouds with duplicates and outliers, with hints and
// bounds that must not change the answer, on degenerate clouds and on a real Kinect frame.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "common/morton_tree.hpp"
#include "support/test_support.hpp"
#include "verdant/common/kdtree.hpp"
#include "verdant/common/spatial_order.hpp"
#include "verdant/io/cloud_io.hpp"

namespace verdant {
namespace {

using Points = std::vector<Eigen::Vector3f>;

// The points in Morton order with their keys, as a registration target holds them.
struct Sorted {
  Points points;
  std::vector<std::uint64_t> keys;
  explicit Sorted(const Points& input) {
    const std::vector<std::uint32_t> order = morton_order(input.data(), input.size(), &keys);
    for (const std::uint32_t i : order) points.push_back(input[i]);
  }
};

std::vector<float> brute_force(const Points& points, const Eigen::Vector3f& q, std::size_t k) {
  std::vector<float> d;
  for (const auto& p : points) d.push_back(tree_squared_distance(q, p));
  std::sort(d.begin(), d.end());
  d.resize(std::min(k, d.size()));
  return d;
}

// Every answer's distances equal brute force's (indices may differ among equal distances, and
// must name points at those distances).
void expect_knn_exact(const MortonTree& tree, const Points& points, const Eigen::Vector3f& q, std::size_t k,
                      float bound = std::numeric_limits<float>::infinity()) {
  std::vector<std::uint32_t> idx(k);
  std::vector<float> dist(k);
  const std::size_t found = tree.knn(q, k, idx.data(), dist.data(), bound);
  const std::vector<float> truth = brute_force(points, q, k);
  ASSERT_EQ(found, truth.size());
  for (std::size_t j = 0; j < found; ++j) {
    ASSERT_EQ(dist[j], truth[j]) << "neighbour " << j << " of " << k << ", bound " << bound;
    ASSERT_EQ(tree_squared_distance(q, points[idx[j]]), dist[j]);
  }
}

TEST(MortonTree, KnownGridNeighbours) {
  // A 10 x 10 x 10 lattice at 1 m: the nearest of a lattice point is itself, then its six face
  // neighbours at 1 m, then twelve edge neighbours at sqrt(2).
  Points input;
  for (int x = 0; x < 10; ++x)
    for (int y = 0; y < 10; ++y)
      for (int z = 0; z < 10; ++z) input.emplace_back(float(x), float(y), float(z));
  const Sorted s(input);
  const MortonTree tree(s.points.data(), s.keys.data(), s.points.size(), 4);
  std::uint32_t idx[19];
  float dist[19];
  ASSERT_EQ(tree.knn({4, 5, 6}, 19, idx, dist), 19u);
  EXPECT_EQ(dist[0], 0.0f);
  EXPECT_EQ(s.points[idx[0]], Eigen::Vector3f(4, 5, 6));
  for (int j = 1; j <= 6; ++j) EXPECT_EQ(dist[j], 1.0f) << j;
  for (int j = 7; j < 19; ++j) EXPECT_EQ(dist[j], 2.0f) << j;
  const auto [nearest, d2] = tree.nearest({4.2f, 5.1f, 5.8f});
  EXPECT_EQ(s.points[nearest], Eigen::Vector3f(4, 5, 6));
  EXPECT_NEAR(d2, 0.09f, 1e-6f);
  // A query outside the lattice: its corner.
  EXPECT_EQ(s.points[tree.nearest({-3, -3, 12}).first], Eigen::Vector3f(0, 0, 9));
}

TEST(MortonTree, MatchesBruteForceOnSurfacesWithDuplicatesAndOutliers) {
  std::mt19937 rng(21);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  Points input;
  for (int i = 0; i < 6000; ++i) {
    const float x = u(rng), y = u(rng);
    input.emplace_back(x, y, 0.2f * std::sin(3.0f * x) + 0.002f * u(rng));  // a rough surface
  }
  for (int i = 0; i < 300; ++i) input.push_back(input[static_cast<std::size_t>(i) * 7]);  // exact duplicates
  for (int i = 0; i < 20; ++i) input.emplace_back(50.0f * u(rng), 50.0f * u(rng), 50.0f * u(rng));  // far outliers
  const Sorted s(input);
  for (const std::size_t leaf : {1, 3, 16, 64, 256, 1000}) {  // 1000: taken as the largest, 256
    const MortonTree tree(s.points.data(), s.keys.data(), s.points.size(), leaf);
    for (std::size_t i = 0; i < s.points.size(); i += 37) {
      const Eigen::Vector3f q = s.points[i] + Eigen::Vector3f(0.01f * u(rng), 0.01f * u(rng), 0.05f * u(rng));
      expect_knn_exact(tree, s.points, q, 1);
      expect_knn_exact(tree, s.points, q, 16);
      expect_knn_exact(tree, s.points, s.points[i], 16);  // the query itself is a point
    }
    for (int i = 0; i < 50; ++i) {
      expect_knn_exact(tree, s.points, {30.0f * u(rng), 30.0f * u(rng), 30.0f * u(rng)}, 4);
    }
  }
}

TEST(MortonTree, HintsAndBoundsNeverChangeTheAnswer) {
  std::mt19937 rng(22);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  Points input(5000);
  for (auto& p : input) p = {u(rng), u(rng), 0.1f * u(rng)};
  const Sorted s(input);
  const MortonTree tree(s.points.data(), s.keys.data(), s.points.size());
  std::uniform_int_distribution<std::uint32_t> any(0, static_cast<std::uint32_t>(s.points.size() - 1));
  for (std::size_t i = 0; i < s.points.size(); i += 11) {
    const Eigen::Vector3f q = s.points[i] + Eigen::Vector3f(0.003f, -0.002f, 0.001f);
    const float truth = brute_force(s.points, q, 1)[0];
    const auto own = static_cast<std::uint32_t>(i);
    for (const std::uint32_t hint : {own, any(rng), std::numeric_limits<std::uint32_t>::max()}) {
      const auto [j, d] = tree.nearest(q, hint);
      ASSERT_EQ(d, truth) << "hint " << hint;
      ASSERT_EQ(tree_squared_distance(q, s.points[j]), d);
    }
    std::uint32_t idx[16];
    float dist[16];
    ASSERT_EQ(tree.knn(q, 16, idx, dist), 16u);
    // Far too tight (searched again), exactly the k-th distance (not strictly inside: again),
    // loose, and the bounds that mean none.
    for (const float bound : {1e-9f, dist[15], 4.0f * dist[15], std::numeric_limits<float>::infinity(),
                              std::numeric_limits<float>::quiet_NaN(), 0.0f, -1.0f}) {
      expect_knn_exact(tree, s.points, q, 16, bound);
    }
    // Starting from the leaf of the query's own point, of a random one, or of none.
    const std::vector<float> truth16 = brute_force(s.points, q, 16);
    for (const std::uint32_t start : {own, any(rng), std::numeric_limits<std::uint32_t>::max()}) {
      ASSERT_EQ(tree.knn(q, 16, idx, dist, 2.0f * truth16[15], start), 16u);
      for (std::size_t j = 0; j < 16; ++j) ASSERT_EQ(dist[j], truth16[j]) << "start " << start << ", neighbour " << j;
    }
  }
  // A tie keeps the hint: two coincident points, either may be the answer it was given.
  const Points twins = {{0, 0, 0}, {1, 1, 1}, {1, 1, 1}, {2, 2, 2}};
  const Sorted t(twins);
  const MortonTree small(t.points.data(), t.keys.data(), t.points.size(), 1);
  std::size_t twins_seen = 0;
  for (std::uint32_t j = 0; j < 4; ++j) {
    if (t.points[j] != Eigen::Vector3f(1, 1, 1)) continue;
    EXPECT_EQ(small.nearest({1.1f, 1, 1}, j).first, j);
    ++twins_seen;
  }
  EXPECT_EQ(twins_seen, 2u);
}

TEST(MortonTree, NearestWithinABoundIsExactOrNone) {
  // Within a bound the answer is brute force's nearest; beyond it (strictly nearer is asked, so
  // a point exactly at the bound is beyond) it is kNone and the bound, from any hint. A NaN
  // bound is none; nothing is nearer than 0.
  std::mt19937 rng(23);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  Points input(4000);
  for (auto& p : input) p = {u(rng), u(rng), 0.05f * u(rng)};  // a slab: queries off it are far
  const Sorted s(input);
  const MortonTree tree(s.points.data(), s.keys.data(), s.points.size());
  std::uniform_int_distribution<std::uint32_t> any(0,
                                                   static_cast<std::uint32_t>(s.points.size() - 1));
  const float inf = std::numeric_limits<float>::infinity();
  std::size_t none = 0, found = 0;
  for (int i = 0; i < 400; ++i) {
    const Eigen::Vector3f q(1.2f * u(rng), 1.2f * u(rng), 0.6f * u(rng));
    const float truth = brute_force(s.points, q, 1)[0];
    for (const float bound : {1e-9f, 0.5f * truth, truth, std::nextafter(truth, inf), 4.0f * truth,
                              0.01f, inf, std::numeric_limits<float>::quiet_NaN(), 0.0f}) {
      for (const std::uint32_t hint : {any(rng), MortonTree::kNone}) {
        const auto [j, d] = tree.nearest(q, hint, bound);
        if (truth < bound || std::isnan(bound)) {
          ASSERT_EQ(d, truth) << "bound " << bound << ", hint " << hint;
          ASSERT_LT(j, s.points.size());
          ASSERT_EQ(tree_squared_distance(q, s.points[j]), d);
          ++found;
        } else {
          ASSERT_EQ(j, MortonTree::kNone) << "bound " << bound << ", truth " << truth;
          ASSERT_EQ(d, bound);
          ++none;
        }
      }
    }
  }
  EXPECT_GT(none, 1000u);
  EXPECT_GT(found, 1000u);
}

TEST(MortonTree, DegenerateClouds) {
  // One point, k past the size, every point the same, a line, and keys that are not sorted.
  const Points one = {{1, 2, 3}};
  const Sorted s1(one);
  const MortonTree single(s1.points.data(), s1.keys.data(), 1);
  std::uint32_t idx[8];
  float dist[8];
  EXPECT_EQ(single.knn({0, 0, 0}, 8, idx, dist), 1u);
  EXPECT_EQ(dist[0], 14.0f);
  EXPECT_EQ(single.nearest({0, 0, 0}).first, 0u);
  EXPECT_EQ(single.knn({0, 0, 0}, 0, idx, dist), 0u);

  const Points same(1000, Eigen::Vector3f(5, 5, 5));
  const Sorted s2(same);
  const MortonTree flat(s2.points.data(), s2.keys.data(), same.size(), 4);
  EXPECT_EQ(flat.knn({5, 5, 6}, 8, idx, dist), 8u);
  for (int j = 0; j < 8; ++j) EXPECT_EQ(dist[j], 1.0f);

  Points line;
  for (int i = 0; i < 500; ++i) line.emplace_back(0.01f * float(i), 0, 0);
  const Sorted s3(line);
  const MortonTree rod(s3.points.data(), s3.keys.data(), line.size(), 2);
  expect_knn_exact(rod, s3.points, {1.234f, 0.5f, 0}, 5);

  // Keys out of order make a poorer tree, never a wrong one.
  std::vector<std::uint64_t> shuffled(s3.keys.rbegin(), s3.keys.rend());
  const MortonTree odd(s3.points.data(), shuffled.data(), line.size(), 2);
  expect_knn_exact(odd, s3.points, {1.234f, 0.5f, 0}, 5);

  const MortonTree empty(nullptr, nullptr, 0);
  EXPECT_EQ(empty.knn({0, 0, 0}, 3, idx, dist), 0u);
  EXPECT_THROW(empty.nearest({0, 0, 0}), std::logic_error);
}

TEST(MortonTreeRealData, MatchesTheKdTreeOnAKinectFrame) {
  VERDANT_SHARED_FILE(path, "pcl-test/table_scene_mug_stereo_textured.pcd");
  const PointCloud cloud = io::read_cloud(path).cloud;
  const Points input(cloud.points.begin(), cloud.points.end());
  const Sorted s(input);
  const MortonTree tree(s.points.data(), s.keys.data(), s.points.size());
  const KdTree oracle(s.points);
  std::uint32_t a[16], b[16];
  float da[16], db[16];
  std::size_t checked = 0;
  for (std::size_t i = 0; i < s.points.size(); i += 97) {
    const Eigen::Vector3f q = s.points[i] + Eigen::Vector3f(0.002f, -0.001f, 0.003f);
    ASSERT_EQ(tree.knn(q, 16, a, da), oracle.knn(q, 16, b, db));
    for (int j = 0; j < 16; ++j) ASSERT_EQ(da[j], db[j]) << "point " << i << ", neighbour " << j;
    ASSERT_EQ(tree.nearest(q, static_cast<std::uint32_t>(i)).second, oracle.nearest(q).second);
    ++checked;
  }
  EXPECT_GT(checked, 1000u);
}

}  // namespace
}  // namespace verdant
