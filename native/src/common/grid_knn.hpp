// SPDX-License-Identifier: GPL-3.0-or-later
// The k nearest neighbours of every point of a cloud at once, through a uniform grid instead of
// one KD-tree descent per point. The points are sorted by cell, cells in Z-order; each cell
// gathers the candidates of its 27 neighbouring cells once, and every point in it picks its k
// nearest among them. A result is exact when the k-th distance does not exceed the distance from
// the point to the border of the searched block (nothing outside can be closer). A point that
// fails the test (a sparse patch) searches blocks of 5, 9, 17 and 33 cells a side; one that fails
// them all (an outlier far from everything), or whose block holds far more points than the cell
// was sized for (the near field of a terrestrial scan), is answered by a KD-tree, built only if
// some point needs it. So the answer is a KD-tree's on any cloud (up to the order of equal
// distances); the grid only decides how fast it comes, and the cell is set from the cloud's own
// spacing so that nearly every point passes the first test.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <mutex>
#include <utility>
#include <vector>

#include "common/voxel_hash.hpp"
#include "verdant/common/kdtree.hpp"
#include "verdant/common/memory.hpp"
#include "verdant/common/parallel.hpp"

namespace verdant {

class GridKnn {
 public:
  // Sorts the points by cell for neighbourhoods of k. Keeps its own copy of them in that order.
  GridKnn(const Eigen::Vector3f* points, std::size_t n, std::size_t k);

  std::size_t size() const { return order_.size(); }
  // order()[s]: the input index of the point at sorted position s.
  const std::vector<std::uint32_t>& order() const { return order_; }
  const Eigen::Vector3f& sorted_point(std::size_t s) const { return sorted_[s]; }
  float cell() const { return cell_; }
  // Points a wider block answered, and those the KD-tree did (after a for_each).
  std::size_t wide_searches() const { return wide_; }
  std::size_t tree_searches() const { return tree_searches_; }

  // Calls visit(s, indices, squared_distances, found) for every sorted position s, from every
  // core: `indices` are sorted positions of the min(k, n) nearest points (s itself among them
  // at distance 0), nearest first when `sorted` (else in no order, which saves a sort for
  // callers that only sum over them). An exception from `visit` stops the walk and is rethrown.
  template <typename Visit>
  void for_each(Visit&& visit, bool sorted = true, ProgressReporter* progress = nullptr);

 private:
  struct Cell {
    std::uint32_t begin, end;
    Eigen::Vector3i coords;
  };
  // The cells of one block: ranges of sorted positions, whose coordinates are contiguous in
  // the per-axis arrays, so that distances vectorise.
  struct Block {
    std::vector<std::pair<std::uint32_t, std::uint32_t>> ranges;
    std::size_t count = 0;
    std::vector<std::pair<float, std::uint32_t>> kept;
    Eigen::Vector3f lo, hi;  // the block's box
  };
  void gather(const Cell& cell, int ring, Block& block) const;
  // The k nearest of q within the block (nearest first when `sorted`), or false when the block
  // cannot be sure of them. `guess2`: a guess at the k-th squared distance (only the speed
  // depends on it).
  bool select(const Eigen::Vector3f& q, float guess2, Block& block, bool sorted,
              std::uint32_t* idx, float* dist) const;
  const KdTree& tree();  // built on first use, once

  std::size_t k_;
  float cell_ = 0.0f;
  float radius_ = 0.0f;  // the typical k-th neighbour distance
  Eigen::Vector3f origin_ = Eigen::Vector3f::Zero();
  bool grid_ = false;  // false: every query goes to the KD-tree (small or unsuitable clouds)
  std::vector<std::uint32_t> order_;
  ScratchVector<Eigen::Vector3f> sorted_;
  std::vector<float> xs_, ys_, zs_;  // the sorted points again, an array per axis
  std::vector<Cell> cells_;
  VoxelHash lookup_;
  std::once_flag tree_once_;
  std::unique_ptr<KdTree> tree_;
  std::size_t wide_ = 0, tree_searches_ = 0;
};

template <typename Visit>
void GridKnn::for_each(Visit&& visit, bool sorted, ProgressReporter* progress) {
  const std::size_t n = size();
  const std::size_t k = std::min(k_, n);
  wide_ = tree_searches_ = 0;
  if (n == 0 || k == 0) return;
  if (!grid_) {
    const KdTree& t = tree();
    parallel_for(
        n, 2048,
        [&](std::size_t begin, std::size_t end) {
          std::vector<std::uint32_t> idx(k);
          std::vector<float> dist(k);
          for (std::size_t s = begin; s < end; ++s) {
            visit(s, idx.data(), dist.data(), t.knn(sorted_[s], k, idx.data(), dist.data()));
          }
        },
        progress);
    tree_searches_ = n;
    return;
  }
  std::atomic<std::size_t> wide{0}, by_tree{0};
  // A block this full means a cell far too small for the density there: the tree bounds the
  // cost. (On a lawn with dense clumps on a tenth of its points, 8 k to no limit at all made no
  // measurable difference; the guard is for clumps far denser still.)
  const std::size_t max_candidates = 64 * k;
  parallel_for(
      cells_.size(), 256,
      [&](std::size_t begin, std::size_t end) {
        Block near, far;
        std::vector<std::uint32_t> idx(k), missed;
        std::vector<float> dist(k);
        std::size_t wide_here = 0, tree_here = 0;
        float guess2 = radius_ * radius_;
        for (std::size_t c = begin; c < end; ++c) {
          const Cell& cell = cells_[c];
          gather(cell, 1, near);
          missed.clear();
          // Far denser than the cell was sized for (the near field of a terrestrial scan):
          // scanning the block would cost more than descending the tree.
          const bool crowded = near.count > max_candidates;
          for (std::uint32_t s = cell.begin; s < cell.end && crowded; ++s) missed.push_back(s);
          for (std::uint32_t s = cell.begin; s < cell.end && !crowded; ++s) {
            // Neighbouring points see about the same density: the last k-th distance, a
            // little widened, is the first guess at this one's.
            if (select(sorted_[s], 1.44f * guess2, near, sorted, idx.data(), dist.data())) {
              guess2 = *std::max_element(dist.begin(), dist.end());
              visit(static_cast<std::size_t>(s), idx.data(), dist.data(), k);
            } else {
              missed.push_back(s);
            }
          }
          // Sparser surroundings: blocks of 5, 9, 17 and 33 cells a side, then the tree.
          for (int ring = 2; ring <= 16 && !missed.empty() && !crowded; ring *= 2) {
            gather(cell, ring, far);
            if (far.count > 4 * max_candidates) break;
            std::size_t still = 0;
            for (const std::uint32_t s : missed) {
              if (select(sorted_[s], std::numeric_limits<float>::infinity(), far, sorted,
                         idx.data(), dist.data())) {
                ++wide_here;
                visit(static_cast<std::size_t>(s), idx.data(), dist.data(), k);
              } else {
                missed[still++] = s;
              }
            }
            missed.resize(still);
          }
          for (const std::uint32_t s : missed) {
            ++tree_here;
            visit(static_cast<std::size_t>(s), idx.data(), dist.data(),
                  tree().knn(sorted_[s], k, idx.data(), dist.data()));
          }
        }
        wide += wide_here;
        by_tree += tree_here;
      },
      progress);
  wide_ = wide;
  tree_searches_ = by_tree;
}

}  // namespace verdant
