// SPDX-License-Identifier: GPL-3.0-or-later
// The KD-tree's bounded searches against its plain ones: a bound or a hint only changes how
// fast the answer comes, never the answer.
#include "verdant/common/kdtree.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <vector>

namespace verdant {
namespace {

std::vector<Eigen::Vector3f> random_points(std::size_t n, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  std::vector<Eigen::Vector3f> points(n);
  for (auto& p : points) p = {u(rng), u(rng), 0.1f * u(rng)};
  return points;
}

TEST(KdTree, BoundedKnnIsThePlainKnnWhateverTheBound) {
  const auto points = random_points(5000, 3);
  const KdTree tree(points);
  const std::size_t k = 16;
  std::vector<std::uint32_t> plain_idx(k), bounded_idx(k);
  std::vector<float> plain(k), bounded(k);
  for (std::size_t i = 0; i < points.size(); i += 7) {
    const Eigen::Vector3f q = points[i] + Eigen::Vector3f(0.003f, -0.002f, 0.001f);
    ASSERT_EQ(tree.knn(q, k, plain_idx.data(), plain.data()), k);
    // Far too tight (the search runs again), exactly the k-th distance (that point is not
    // strictly inside: again), loose, and the bounds that mean none at all.
    for (const float bound : {1e-9f, plain[k - 1], 4.0f * plain[k - 1], 100.0f,
                              std::numeric_limits<float>::infinity(), std::numeric_limits<float>::quiet_NaN(),
                              0.0f, -1.0f}) {
      ASSERT_EQ(tree.knn(q, k, bounded_idx.data(), bounded.data(), bound), k) << bound;
      for (std::size_t j = 0; j < k; ++j) {
        EXPECT_EQ(bounded[j], plain[j]) << "point " << i << ", bound " << bound << ", neighbour " << j;
      }
    }
  }
}

TEST(KdTree, BoundedKnnOnFewerPointsThanKReturnsThemAll) {
  const auto points = random_points(5, 4);
  const KdTree tree(points);
  std::vector<std::uint32_t> idx(8);
  std::vector<float> dist(8);
  EXPECT_EQ(tree.knn(points[0], 8, idx.data(), dist.data(), 1e-6f), 5u);
  EXPECT_EQ(dist[0], 0.0f);
}

TEST(KdTree, NearestWithAHintIsTheNearest) {
  const auto points = random_points(3000, 5);
  const KdTree tree(points);
  std::mt19937 rng(6);
  std::uniform_int_distribution<std::uint32_t> any(0, static_cast<std::uint32_t>(points.size() - 1));
  for (std::size_t i = 0; i < points.size(); i += 5) {
    const Eigen::Vector3f q = points[i] + Eigen::Vector3f(0.01f, 0.004f, -0.002f);
    const auto plain = tree.nearest(q);
    // A good hint, a bad one and one out of range.
    for (const std::uint32_t hint : {static_cast<std::uint32_t>(i), any(rng), std::numeric_limits<std::uint32_t>::max()}) {
      EXPECT_EQ(tree.nearest(q, hint).second, plain.second) << "query " << i << ", hint " << hint;
    }
  }
}

}  // namespace
}  // namespace verdant
