// SPDX-License-Identifier: GPL-3.0-or-later
#include "common/morton_tree.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "verdant/common/kdtree.hpp"  // tree_squared_distance: every index sums distances alike

namespace verdant {
namespace {

// Squared distance from q to the box: per axis the gap outside [lo, hi], summed in the order
// tree_squared_distance sums a point's. For a point p in the box, fl(lo - q) <= fl(p - q) on an
// axis where q < lo (rounding is monotonic), and so on for the squares and the sum: the box
// never claims more than its points' distances, so pruning by it is exact.
inline float box_distance(const Eigen::Vector3f& lo, const Eigen::Vector3f& hi, const Eigen::Vector3f& q) {
  float sum = 0.0f;
  for (int d = 0; d < 3; ++d) {
    const float gap = std::max(std::max(lo[d] - q[d], q[d] - hi[d]), 0.0f);
    sum += gap * gap;
  }
  return sum;
}

// Splits on key bits take one of the 63 bits each, midpoint splits of equal keys at most 32
// levels more (past 64 levels every split is a midpoint, whatever the keys): a descent's stack
// of deferred siblings never exceeds the depth.
constexpr int kKeyDepth = 64;
constexpr int kStack = 128;
// A leaf's distances go to the stack.
constexpr std::size_t kMaxLeaf = 256;

}  // namespace

MortonTree::MortonTree(const Eigen::Vector3f* points, const std::uint64_t* keys, std::size_t count,
                       std::size_t leaf_size)
    : points_(points), count_(count), leaf_(std::clamp<std::size_t>(leaf_size, 1, kMaxLeaf)) {
  if (count >= std::numeric_limits<std::uint32_t>::max()) {
    throw std::invalid_argument("the Morton tree holds at most 4 billion points");
  }
  if (count == 0) return;
  axes_.resize(3 * count);
  for (std::size_t i = 0; i < count; ++i) {
    axes_[i] = points[i].x();
    axes_[count + i] = points[i].y();
    axes_[2 * count + i] = points[i].z();
  }
  nodes_.reserve(2 * (count / leaf_ + 1));
  nodes_.emplace_back();
  nodes_[0].begin = 0;
  build(0, static_cast<std::uint32_t>(count), keys, 0);
}

void MortonTree::build(std::uint32_t self, std::uint32_t end, const std::uint64_t* keys, int depth) {
  // `self` is the node; its range starts where the caller says (nodes_[self].begin).
  const std::uint32_t begin = nodes_[self].begin;
  nodes_[self].end = end;
  if (end - begin <= leaf_) {
    Eigen::Vector3f lo = points_[begin], hi = lo;
    for (std::uint32_t i = begin + 1; i < end; ++i) {
      lo = lo.cwiseMin(points_[i]);
      hi = hi.cwiseMax(points_[i]);
    }
    nodes_[self].lo = lo;
    nodes_[self].hi = hi;
    nodes_[self].left = 0;
    return;
  }
  std::uint32_t split = begin + (end - begin) / 2;
  const std::uint64_t differ = keys[begin] ^ keys[end - 1];
  if (differ != 0 && depth < kKeyDepth) {
    // Sorted keys share every bit above the highest one where the first and last differ; the
    // range's points with that bit clear come first.
    const std::uint64_t bit = std::uint64_t{1} << (63 - __builtin_clzll(differ));
    const std::uint64_t* at = std::partition_point(keys + begin, keys + end,
                                                   [bit](std::uint64_t key) { return (key & bit) == 0; });
    const auto by_key = static_cast<std::uint32_t>(at - keys);
    if (by_key > begin && by_key < end) split = by_key;  // unsorted keys cannot empty a side
  }
  const auto left = static_cast<std::uint32_t>(nodes_.size());
  nodes_.emplace_back();
  nodes_.emplace_back();
  nodes_[self].left = left;
  nodes_[left].begin = begin;
  nodes_[left + 1].begin = split;
  build(left, split, keys, depth + 1);
  build(left + 1, end, keys, depth + 1);
  nodes_[self].lo = nodes_[left].lo.cwiseMin(nodes_[left + 1].lo);
  nodes_[self].hi = nodes_[left].hi.cwiseMax(nodes_[left + 1].hi);
}

int MortonTree::seed(const Eigen::Vector3f& query, std::uint32_t start, float worst, Deferred* stack) const {
  int top = 0;
  if (start >= count_) {
    stack[top++] = {box_distance(nodes_[0].lo, nodes_[0].hi, query), 0};
    return top;
  }
  // From the root down to the leaf holding `start` (a point near the answer: the query itself,
  // or the last match), deferring each sibling on the way with its box's distance. The leaf is
  // searched first and the siblings from the deepest up, so the bound is tight before the far
  // boxes are even looked at: about half the box tests of a descent from the root.
  std::uint32_t node = 0;
  while (nodes_[node].left != 0) {
    const std::uint32_t left = nodes_[node].left;
    const bool in_left = start < nodes_[left].end;
    const Node& sibling = nodes_[in_left ? left + 1 : left];
    const float d = box_distance(sibling.lo, sibling.hi, query);
    if (d < worst) stack[top++] = {d, in_left ? left + 1 : left};
    node = in_left ? left : left + 1;
  }
  stack[top++] = {box_distance(nodes_[node].lo, nodes_[node].hi, query), node};
  return top;
}

void MortonTree::leaf_distances(const Eigen::Vector3f& query, std::uint32_t begin,
                                std::uint32_t end, float* out) const {
  const float* x = axes_.data() + begin;
  const float* y = x + count_;
  const float* z = y + count_;
  const float qx = query.x(), qy = query.y(), qz = query.z();
  // The sum in tree_squared_distance's order (x, then y, then z), so the same bits.
  for (std::uint32_t j = 0; j < end - begin; ++j) {
    const float dx = qx - x[j], dy = qy - y[j], dz = qz - z[j];
    out[j] = dx * dx + dy * dy + dz * dz;
  }
}

template <typename Leaf>
void MortonTree::traverse(const Eigen::Vector3f& query, std::uint32_t start, const float& worst, Leaf&& leaf) const {
  // `worst` is the caller's, tightened by `leaf` as it keeps points.
  Deferred stack[kStack];
  int top = seed(query, start, worst, stack);
  while (top > 0) {
    const Deferred next = stack[--top];
    if (!(next.distance < worst)) continue;
    const Node& node = nodes_[next.node];
    if (node.left == 0) {
      leaf(node.begin, node.end);
      continue;
    }
    const Node& a = nodes_[node.left];
    const Node& b = nodes_[node.left + 1];
    const float da = box_distance(a.lo, a.hi, query), db = box_distance(b.lo, b.hi, query);
    // The nearer child is popped first; the farther waits, and is dropped if the kept ones
    // have come closer by then.
    const bool a_first = da <= db;
    const float far_distance = a_first ? db : da;
    const float near_distance = a_first ? da : db;
    if (far_distance < worst) stack[top++] = {far_distance, a_first ? node.left + 1 : node.left};
    if (near_distance < worst) stack[top++] = {near_distance, a_first ? node.left : node.left + 1};
  }
}

std::size_t MortonTree::search(const Eigen::Vector3f& query, std::size_t k, std::uint32_t* indices,
                               float* distances, float bound, std::size_t found, std::uint32_t start) const {
  // A point enters when strictly closer than the worst kept once k are kept (the first `found`
  // may be there already: a hint), or than the bound before.
  float worst = found == k ? distances[k - 1] : bound;
  float scratch[kMaxLeaf];
  std::uint32_t entrants[kMaxLeaf];
  traverse(query, start, worst, [&](std::uint32_t begin, std::uint32_t end) {
    leaf_distances(query, begin, end, scratch);
    // The leaf's points under the bound as it stood, listed without a branch (which mispredicted
    // at every fifth point), then inserted: the bound only tightens meanwhile.
    std::uint32_t m = 0;
    for (std::uint32_t j = 0; j < end - begin; ++j) {
      entrants[m] = j;
      m += scratch[j] < worst ? 1 : 0;
    }
    for (std::uint32_t e = 0; e < m; ++e) {
      const std::uint32_t i = begin + entrants[e];
      const float d = scratch[entrants[e]];
      if (!(d < worst)) continue;
      std::size_t j = found < k ? found++ : k - 1;
      for (; j > 0 && distances[j - 1] > d; --j) {
        distances[j] = distances[j - 1];
        indices[j] = indices[j - 1];
      }
      distances[j] = d;
      indices[j] = i;
      if (found == k) worst = distances[k - 1];
    }
  });
  return found;
}

std::size_t MortonTree::knn(const Eigen::Vector3f& query, std::size_t k, std::uint32_t* indices,
                            float* squared_distances, float bound, std::uint32_t start) const {
  if (k == 0 || count_ == 0) return 0;
  const std::size_t wanted = std::min(k, count_);
  if (bound > 0 && std::isfinite(bound) &&
      search(query, wanted, indices, squared_distances, bound, 0, start) == wanted) {
    return wanted;
  }
  return search(query, wanted, indices, squared_distances, std::numeric_limits<float>::infinity(), 0, start);
}

std::pair<std::uint32_t, float> MortonTree::nearest(const Eigen::Vector3f& query,
                                                    std::uint32_t hint, float bound) const {
  if (count_ == 0) throw std::logic_error("nearest() on an empty Morton tree");
  if (std::isnan(bound)) bound = std::numeric_limits<float>::infinity();  // no bound, as knn()
  // search() for k = 1 without its insertion: the registration's correspondences call this
  // more than anything else.
  std::uint32_t best = 0;
  float worst = bound;
  bool found = false;
  if (hint < count_) {
    const float d = tree_squared_distance(query, points_[hint]);
    if (d < bound || !std::isfinite(bound)) {
      best = hint;  // kept from the start: a tie keeps it
      worst = d;
      found = true;
    }
  }
  float scratch[kMaxLeaf];
  traverse(query, hint, worst, [&](std::uint32_t begin, std::uint32_t end) {
    leaf_distances(query, begin, end, scratch);
    for (std::uint32_t i = begin; i < end; ++i) {
      const float d = scratch[i - begin];
      if (d < worst) {
        worst = d;
        best = i;
        found = true;
      }
    }
  });
  if (!found && std::isfinite(bound)) return {kNone, bound};
  // Nothing is nearer than infinity (a query at infinity, or NaN): any point is as near.
  if (!found) worst = tree_squared_distance(query, points_[best]);
  return {best, worst};
}

}  // namespace verdant
