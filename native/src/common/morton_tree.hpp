// SPDX-License-Identifier: GPL-3.0-or-later
// A bounding-box tree over points that are already in Morton order, for nearest and k-nearest
// queries. A registration target is sorted along the Z-order curve anyway (so that the queries
// of nearby source points touch nearby memory); splitting each range where its Morton keys first
// differ (the top bit of first XOR last, as in Karras 2012, "Maximizing parallelism in the
// construction of BVHs, octrees, and k-d trees") gives an octree-like hierarchy without moving a
// point, so the tree costs one pass over the points. nanoflann's KD-tree, which it replaces for
// the registration target, spent 95 M instructions building over the 68,000 points of a Kinect
// frame's 5 mm grid, serially, a seventh of a whole registration.
//
// Answers are exact: a box's distance never exceeds that of a point inside it (the same float
// operations, each monotonic), so pruning by it loses nothing; the tree only decides how fast.
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <utility>
#include <vector>

namespace verdant {

class MortonTree {
 public:
  // `points` sorted by their Morton keys `keys` (ascending, as morton_order gives them with
  // sorted_keys). The tree refers to `points` and must not outlive them; the keys are only read
  // here. Queries are const and safe from many threads at once. Leaves of 64 (at most 256): a
  // leaf's scan runs four points to an instruction and costs less than the box tests of the
  // levels it saves (a Kinect frame's 5 mm grid, 68,700 points: the 16 nearest of 11,400 of its
  // points 12.0 ms at leaves of 16, 9.5 at 48, 9.2-9.6 at 64, 8.9-9.4 at 96 to 256; the nearest
  // of 11,400 queries 6.4, 5.5, 5.4 and 5.3-5.6 ms).
  MortonTree(const Eigen::Vector3f* points, const std::uint64_t* keys, std::size_t count,
             std::size_t leaf_size = 64);

  std::size_t size() const { return count_; }

  // The k nearest points to `query`, nearest first, the query itself included when it is a tree
  // point. Only points closer than `bound` (squared) are searched first; when fewer than k are,
  // the search runs again without it, so the answer never depends on the bound. `start`, a
  // point near the query (the query itself when it is a tree point), only speeds the search.
  // Writes min(k, size()) entries and returns how many.
  std::size_t knn(const Eigen::Vector3f& query, std::size_t k, std::uint32_t* indices, float* squared_distances,
                  float bound = std::numeric_limits<float>::infinity(),
                  std::uint32_t start = std::numeric_limits<std::uint32_t>::max()) const;

  // Index and squared distance of the nearest point, starting from `hint` (the last answer of a
  // query that moved a little: its distance prunes most of the tree); an out-of-range hint is
  // ignored. A tie keeps the hint. The tree must not be empty. With a finite `bound` (squared),
  // only points nearer than it are looked for: when there is none, the answer is the index
  // kNone and the bound itself (a query far from every point then costs a few box tests instead
  // of a search across the tree). A NaN bound is none.
  static constexpr std::uint32_t kNone = std::numeric_limits<std::uint32_t>::max();
  std::pair<std::uint32_t, float> nearest(
      const Eigen::Vector3f& query, std::uint32_t hint = kNone,
      float bound = std::numeric_limits<float>::infinity()) const;

 private:
  struct Node {
    Eigen::Vector3f lo;
    std::uint32_t begin;
    Eigen::Vector3f hi;
    std::uint32_t end;
    std::uint32_t left;  // the first of two consecutive children; 0 for a leaf (the root is 0)
  };
  struct Deferred {
    float distance;  // the node's box's, when it was deferred
    std::uint32_t node;
  };
  // Fills node `self`, whose range starts at its `begin`, up to `end`.
  void build(std::uint32_t self, std::uint32_t end, const std::uint64_t* keys, int depth);
  // Fills the search stack for a descent from the root, or from the leaf holding `start` when
  // it is a point index; returns its height.
  int seed(const Eigen::Vector3f& query, std::uint32_t start, float worst, Deferred* stack) const;
  // Calls leaf(begin, end) for every leaf whose box is nearer than `worst`, nearest first as
  // far as the boxes tell; `leaf` may lower `worst`.
  template <typename Leaf>
  void traverse(const Eigen::Vector3f& query, std::uint32_t start, const float& worst, Leaf&& leaf) const;
  std::size_t search(const Eigen::Vector3f& query, std::size_t k, std::uint32_t* indices, float* distances,
                     float bound, std::size_t found, std::uint32_t start) const;

  // Squared distances from `query` to the points begin..end of a leaf, into `out`: from the
  // coordinates by axis, so that the loop runs four or eight points to an instruction.
  void leaf_distances(const Eigen::Vector3f& query, std::uint32_t begin, std::uint32_t end,
                      float* out) const;

  const Eigen::Vector3f* points_;
  std::size_t count_;
  std::size_t leaf_;
  std::vector<Node> nodes_;
  std::vector<float> axes_;  // x of every point, then y, then z (the leaves' scans read these)
};

}  // namespace verdant
