// SPDX-License-Identifier: GPL-3.0-or-later
#include "verdant/common/spatial_order.hpp"

#include <algorithm>
#include <array>
#include <limits>
#include <stdexcept>

#include "verdant/common/memory.hpp"
#include "verdant/common/parallel.hpp"

namespace verdant {
namespace {

// Spreads the low 21 bits of v so that there are two zero bits between each.
std::uint64_t spread(std::uint64_t v) {
  v &= 0x1fffff;
  v = (v | v << 32) & 0x1f00000000ffffULL;
  v = (v | v << 16) & 0x1f0000ff0000ffULL;
  v = (v | v << 8) & 0x100f00f00f00f00fULL;
  v = (v | v << 4) & 0x10c30c30c30c30c3ULL;
  v = (v | v << 2) & 0x1249249249249249ULL;
  return v;
}

}  // namespace

std::vector<std::uint32_t> morton_order(const Eigen::Vector3f* points, std::size_t n,
                                        std::vector<std::uint64_t>* sorted_keys) {
  if (sorted_keys != nullptr) sorted_keys->clear();
  if (n == 0) return {};
  Eigen::Vector3f lo = points[0], hi = lo;
  for (std::size_t i = 0; i < n; ++i) {
    lo = lo.cwiseMin(points[i]);
    hi = hi.cwiseMax(points[i]);
  }
  const float extent = std::max((hi - lo).maxCoeff(), 1e-30f);
  return morton_order(points, n, lo, static_cast<double>((1u << 21) - 1) / extent, sorted_keys);
}

std::vector<std::uint32_t> morton_order(const Eigen::Vector3f* points, std::size_t n,
                                        const Eigen::Vector3f& origin, double per_cell,
                                        std::vector<std::uint64_t>* sorted_keys) {
  if (n >= std::numeric_limits<std::uint32_t>::max()) {
    throw std::invalid_argument("morton_order takes at most 4 billion points");
  }
  std::vector<std::uint32_t> order;
  resize_huge(order, n);
  if (sorted_keys != nullptr) sorted_keys->clear();
  if (n == 0) return order;
  struct Entry {
    std::uint64_t key;
    std::uint32_t index;
  };
  ScratchVector<Entry> entries(n), scratch(n);
  std::vector<std::uint64_t> top(static_cast<std::size_t>(worker_count()) * 8, 0);
  parallel_for(n, 1 << 16, [&](std::size_t begin, std::size_t end) {
    std::uint64_t any = 0;
    for (std::size_t i = begin; i < end; ++i) {
      const Eigen::Vector3d q = ((points[i] - origin).cast<double>() * per_cell);
      entries[i] = {spread(static_cast<std::uint64_t>(q.x())) << 2 |
                        spread(static_cast<std::uint64_t>(q.y())) << 1 |
                        spread(static_cast<std::uint64_t>(q.z())),
                    static_cast<std::uint32_t>(i)};
      any |= entries[i].key;
    }
    top[static_cast<std::size_t>(omp_get_thread_num()) * 8] |= any;
  });
  std::uint64_t any = 0;
  for (std::uint64_t t : top) any |= t;
  // LSD radix sort, 16 bits a pass, over the bits some key uses: stable, so equal keys keep
  // the input order.
  constexpr std::size_t kBuckets = 1 << 16;
  ScratchVector<std::size_t> count(kBuckets);  // half a megabyte: kept for the next call
  for (int shift = 0; shift < 63 && (any >> shift) != 0; shift += 16) {
    std::fill(count.begin(), count.end(), 0);
    for (const Entry& e : entries) ++count[(e.key >> shift) & (kBuckets - 1)];
    std::size_t sum = 0;
    for (auto& c : count) {
      const std::size_t m = c;
      c = sum;
      sum += m;
    }
    for (const Entry& e : entries) scratch[count[(e.key >> shift) & (kBuckets - 1)]++] = e;
    entries.swap(scratch);
  }
  for (std::size_t i = 0; i < n; ++i) order[i] = entries[i].index;
  if (sorted_keys != nullptr) {
    resize_huge(*sorted_keys, n);
    for (std::size_t i = 0; i < n; ++i) (*sorted_keys)[i] = entries[i].key;
  }
  return order;
}

}  // namespace verdant
