// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <utility>
#include <vector>

namespace verdant {

// |a - b|^2 summed in the order the KD-tree's metric sums it, so that a distance computed outside
// the tree (a hint's, a walk's) equals the tree's own to the last bit.
inline float tree_squared_distance(const Eigen::Vector3f& a, const Eigen::Vector3f& b) {
  float sum = 0.0f;
  for (int d = 0; d < 3; ++d) {
    const float diff = a[d] - b[d];
    sum += diff * diff;
  }
  return sum;
}

// A static 3-D KD-tree over float points (nanoflann underneath; the header keeps it out of the
// public API). The tree refers to `points` and must not outlive them. Queries are const and
// safe from many threads at once.
class KdTree {
 public:
  KdTree(const Eigen::Vector3f* points, std::size_t count, std::size_t leaf_size = 16);
  template <typename A>
  explicit KdTree(const std::vector<Eigen::Vector3f, A>& points, std::size_t leaf_size = 16)
      : KdTree(points.data(), points.size(), leaf_size) {}
  ~KdTree();
  KdTree(const KdTree&) = delete;
  KdTree& operator=(const KdTree&) = delete;

  std::size_t size() const;

  // The k nearest points to `query` (the query itself included when it is a tree point), sorted
  // by distance. Writes min(k, size()) entries and returns how many.
  std::size_t knn(const Eigen::Vector3f& query, std::size_t k, std::uint32_t* indices,
                  float* squared_distances) const;
  // The same, searching first within `bound` (squared): when k points lie that close (a guess
  // from a neighbouring query's k-th distance) the tree prunes far more; when fewer do, the
  // search runs again unbounded. The answer is knn()'s either way.
  std::size_t knn(const Eigen::Vector3f& query, std::size_t k, std::uint32_t* indices,
                  float* squared_distances, float bound) const;

  // Every point within `radius` of `query`, sorted by distance when `sorted`.
  void radius(const Eigen::Vector3f& query, float radius,
              std::vector<std::pair<std::uint32_t, float>>& out, bool sorted = true) const;

  // Index and squared distance of the nearest point; the tree must not be empty.
  std::pair<std::uint32_t, float> nearest(const Eigen::Vector3f& query) const;
  // The same, faster when `hint` (a point index, e.g. the last answer for a query that moved a
  // little) is close: its distance bounds the search. An out-of-range hint is ignored.
  std::pair<std::uint32_t, float> nearest(const Eigen::Vector3f& query, std::uint32_t hint) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace verdant
