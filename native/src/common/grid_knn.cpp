// SPDX-License-Identifier: GPL-3.0-or-later
#include "common/grid_knn.hpp"

#include <cmath>
#include <limits>

#include "verdant/common/spatial_order.hpp"

namespace verdant {
namespace {

// A cheap deterministic scramble of an index, so that the spacing sample below is spread over
// the cloud whatever its storage order (a stride would alias with scan lines).
std::uint32_t scramble(std::uint32_t x) {
  x ^= x >> 16;
  x *= 0x7feb352du;
  x ^= x >> 15;
  x *= 0x846ca68bu;
  x ^= x >> 16;
  return x;
}

// The radius that holds k points round a typical point: the median distance from sampled
// points to their nearest neighbour in a 1/k subsample of the cloud (a k-th neighbour in the
// whole cloud is, on average, a first neighbour in a 1/k thinning, in any dimension). Zero when
// the density varies too much for one cell size to suit most points: the 90th percentile of the
// 4th-neighbour distance in the thinning over its 10th is about 2 on a uniform surface, 2 to 3.5
// on airborne LiDAR and Kinect frames, and 20 or more on a terrestrial scan, whose density falls
// with the square of the range (there the grid scanned far too many points near the scanner and
// searched far too wide away from it: 5.4 s against the tree's 1 s on a million points).
float typical_knn_radius(const Eigen::Vector3f* points, std::size_t n, std::size_t k) {
  std::vector<Eigen::Vector3f> subsample, queries;
  for (std::size_t i = 0; i < n; ++i) {
    const std::uint32_t h = scramble(static_cast<std::uint32_t>(i));
    if (h % k == 0) {
      subsample.push_back(points[i]);
    } else if (h % 256 == 1) {
      queries.push_back(points[i]);
    }
  }
  if (subsample.size() < 8 || queries.size() < 8) return 0.0f;
  const KdTree tree(subsample);
  std::vector<float> d(queries.size()), d4(queries.size());
  for (std::size_t q = 0; q < queries.size(); ++q) {
    std::uint32_t idx[4];
    float dist[4];
    const std::size_t found = tree.knn(queries[q], 4, idx, dist);
    d[q] = std::sqrt(dist[0]);
    d4[q] = std::sqrt(dist[found - 1]);
  }
  std::sort(d4.begin(), d4.end());
  constexpr float kMaxSpread = 6.0f;
  const float low = d4[d4.size() / 10], high = d4[d4.size() * 9 / 10];
  if (!(high <= kMaxSpread * low)) return 0.0f;
  std::nth_element(d.begin(), d.begin() + static_cast<long>(d.size() / 2), d.end());
  return d[d.size() / 2];
}

}  // namespace

GridKnn::GridKnn(const Eigen::Vector3f* points, std::size_t n, std::size_t k) : k_(k) {
  if (n >= std::numeric_limits<std::uint32_t>::max()) {
    throw std::invalid_argument("the neighbour search holds at most 4 billion points");
  }
  if (n == 0 || k == 0) return;
  Eigen::Vector3f lo = points[0], hi = lo;
  for (std::size_t i = 0; i < n; ++i) {
    lo = lo.cwiseMin(points[i]);
    hi = hi.cwiseMax(points[i]);
  }
  // Below a few thousand points the grid's set-up costs more than the tree's descents.
  const float radius = n >= 4096 && k <= n / 64 ? typical_knn_radius(points, n, k) : 0.0f;
  const float extent = (hi - lo).maxCoeff();
  // Cell coordinates must fit the hash's 20 bits per axis with a ring to spare.
  grid_ = radius > 0.0f && std::isfinite(radius) && extent / radius < float((1 << 20) - 4);
  if (!grid_) {
    // The tree alone, over the points in Morton order: its leaves and consecutive queries then
    // touch nearby memory, which more than halves the time on clouds in scan or random order.
    order_ = morton_order(points, n);
    resize_huge(sorted_, n);
    for (std::size_t s = 0; s < n; ++s) sorted_[s] = points[order_[s]];
    return;
  }
  // With the cell at 1.6 typical k-th neighbour distances the 27-cell block holds the k nearest
  // of 96 % of the points of the 990k-point drone survey, and that was the fastest of 1.0 to 2.5
  // (smaller cells miss more, larger ones scan more).
  radius_ = radius;
  cell_ = 1.6f * radius;
  origin_ = lo;
  const double per_cell = 1.0 / static_cast<double>(cell_);
  std::vector<std::uint64_t> keys;
  order_ = morton_order(points, n, lo, per_cell, &keys);
  resize_huge(sorted_, n);
  xs_.resize(n);
  ys_.resize(n);
  zs_.resize(n);
  parallel_for(n, 1 << 16, [&](std::size_t begin, std::size_t end) {
    for (std::size_t s = begin; s < end; ++s) {
      sorted_[s] = points[order_[s]];
      xs_[s] = sorted_[s].x();
      ys_[s] = sorted_[s].y();
      zs_[s] = sorted_[s].z();
    }
  });
  // Runs of equal keys are the cells; their coordinates from the first point's position, the
  // same computation the key came from.
  for (std::size_t s = 0; s < n;) {
    std::size_t e = s + 1;
    while (e < n && keys[e] == keys[s]) ++e;
    const Eigen::Vector3d q = (points[order_[s]] - lo).cast<double>() * per_cell;
    cells_.push_back({static_cast<std::uint32_t>(s), static_cast<std::uint32_t>(e),
                      q.array().floor().cast<int>().matrix()});
    s = e;
  }
  lookup_ = VoxelHash(cells_.size());
  for (std::size_t c = 0; c < cells_.size(); ++c) {
    lookup_.insert(VoxelHash::pack(cells_[c].coords), static_cast<std::uint32_t>(c));
  }
}

void GridKnn::gather(const Cell& cell, int ring, Block& block) const {
  block.ranges.clear();
  std::size_t total = 0;
  for (int dz = -ring; dz <= ring; ++dz) {
    for (int dy = -ring; dy <= ring; ++dy) {
      for (int dx = -ring; dx <= ring; ++dx) {
        const std::uint32_t other = lookup_.find(cell.coords + Eigen::Vector3i(dx, dy, dz));
        if (other == VoxelHash::kMissing) continue;
        block.ranges.emplace_back(cells_[other].begin, cells_[other].end);
        total += cells_[other].end - cells_[other].begin;
      }
    }
  }
  block.count = total;
  if (block.kept.size() < total) block.kept.resize(total);
  block.lo = origin_ + (cell.coords.array() - ring).cast<float>().matrix() * cell_;
  block.hi = block.lo + Eigen::Vector3f::Constant(static_cast<float>(2 * ring + 1) * cell_);
}

bool GridKnn::select(const Eigen::Vector3f& q, float guess2, Block& block, bool sorted,
                     std::uint32_t* idx, float* dist) const {
  const std::size_t k = std::min(k_, size());
  if (block.count < k) return false;
  // Only what lies within the block's border from q is certain: no closer point is outside.
  const float margin = std::min((q - block.lo).minCoeff(), (block.hi - q).minCoeff());
  const float certain = margin * margin;
  const float qx = q.x(), qy = q.y(), qz = q.z();
  // The candidates within a limit, kept branch-free; when k of them are, their k smallest are
  // the answer, since every point nearer than the limit is among them. A guess at the k-th
  // distance keeps few; when it falls short, the certain radius is tried.
  auto* kept = block.kept.data();
  std::size_t count = 0;
  for (const float limit : {std::min(guess2, certain), certain}) {
    count = 0;
    for (const auto& [begin, end] : block.ranges) {
      const float* x = &xs_[begin];
      const float* y = &ys_[begin];
      const float* z = &zs_[begin];
      for (std::uint32_t j = 0; j < end - begin; ++j) {
        const float ex = x[j] - qx, ey = y[j] - qy, ez = z[j] - qz;
        const float d2 = ex * ex + ey * ey + ez * ez;
        kept[count] = {d2, begin + j};
        count += d2 <= limit ? 1 : 0;
      }
    }
    if (count >= k || !(guess2 < certain)) break;
  }
  if (count < k) return false;
  if (count > k) std::nth_element(kept, kept + (k - 1), kept + count);
  if (sorted) std::sort(kept, kept + k);
  for (std::size_t j = 0; j < k; ++j) {
    dist[j] = kept[j].first;
    idx[j] = kept[j].second;
  }
  return true;
}

const KdTree& GridKnn::tree() {
  std::call_once(tree_once_, [&] { tree_ = std::make_unique<KdTree>(sorted_, 32); });
  return *tree_;
}

}  // namespace verdant
