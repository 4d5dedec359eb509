// SPDX-License-Identifier: GPL-3.0-or-later
#include "verdant/common/kdtree.hpp"

#include <nanoflann.hpp>

#include <cmath>
#include <stdexcept>

namespace verdant {

struct PointAdaptor {
  const Eigen::Vector3f* points;
  std::size_t count;
  std::size_t kdtree_get_point_count() const { return count; }
  float kdtree_get_pt(std::size_t i, std::size_t dim) const {
    return points[i][static_cast<int>(dim)];
  }
  template <class Box>
  bool kdtree_get_bbox(Box&) const {
    return false;
  }
};

using Index = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<float, PointAdaptor>,
                                                  PointAdaptor, 3, std::uint32_t>;

struct KdTree::Impl {
  PointAdaptor adaptor;
  Index index;
  Impl(const Eigen::Vector3f* points, std::size_t count, std::size_t leaf)
      : adaptor{points, count}, index(3, adaptor, nanoflann::KDTreeSingleIndexAdaptorParams(leaf)) {
    if (count >= std::numeric_limits<std::uint32_t>::max()) {
      throw std::invalid_argument("the KD-tree holds at most 4 billion points");
    }
    index.buildIndex();
  }
};

KdTree::KdTree(const Eigen::Vector3f* points, std::size_t count, std::size_t leaf_size)
    : impl_(std::make_unique<Impl>(points, count, leaf_size)) {}

KdTree::~KdTree() = default;

std::size_t KdTree::size() const { return impl_->adaptor.count; }

std::size_t KdTree::knn(const Eigen::Vector3f& query, std::size_t k, std::uint32_t* indices,
                        float* squared_distances) const {
  if (k == 0 || size() == 0) return 0;
  nanoflann::KNNResultSet<float, std::uint32_t> result(k);
  result.init(indices, squared_distances);
  impl_->index.findNeighbors(result, query.data(), nanoflann::SearchParams());
  return result.size();
}

std::size_t KdTree::knn(const Eigen::Vector3f& query, std::size_t k, std::uint32_t* indices,
                        float* squared_distances, float bound) const {
  if (k == 0 || size() == 0) return 0;
  if (k <= size() && bound > 0 && std::isfinite(bound)) {
    nanoflann::KNNResultSet<float, std::uint32_t> result(k);
    result.init(indices, squared_distances);
    // Until k points are found the last slot is the bound: only closer points enter.
    squared_distances[k - 1] = bound;
    impl_->index.findNeighbors(result, query.data(), nanoflann::SearchParams());
    if (result.size() == k) return k;
  }
  return knn(query, k, indices, squared_distances);
}

void KdTree::radius(const Eigen::Vector3f& query, float radius,
                    std::vector<std::pair<std::uint32_t, float>>& out, bool sorted) const {
  out.clear();
  if (size() == 0) return;
  nanoflann::SearchParams params;
  params.sorted = sorted;
  // nanoflann takes the squared radius for the L2 metric.
  impl_->index.radiusSearch(query.data(), radius * radius, out, params);
}

std::pair<std::uint32_t, float> KdTree::nearest(const Eigen::Vector3f& query, std::uint32_t hint) const {
  if (hint >= size()) return nearest(query);
  std::uint32_t index = hint;
  const Eigen::Vector3f& p = impl_->adaptor.points[hint];
  // The tree's own sum, so that the answer does not depend on the hint to the last bit.
  const float hint_distance = tree_squared_distance(query, p);
  float distance = hint_distance;
  // The hint's distance bounds the search from the start, so the tree prunes most branches.
  nanoflann::KNNResultSet<float, std::uint32_t> result(1);
  result.init(&index, &distance);
  result.addPoint(hint_distance, hint);
  impl_->index.findNeighbors(result, query.data(), nanoflann::SearchParams());
  return {index, distance};
}

std::pair<std::uint32_t, float> KdTree::nearest(const Eigen::Vector3f& query) const {
  if (size() == 0) throw std::logic_error("nearest() on an empty KD-tree");
  std::uint32_t index = 0;
  float distance = 0.0f;
  knn(query, 1, &index, &distance);
  return {index, distance};
}

}  // namespace verdant
