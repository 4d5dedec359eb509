// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <vector>

namespace verdant {

// A permutation of the points along a Morton (Z-order) curve over their bounding box, at
// 21 bits per axis. Neighbours in space end up near each other in memory, which is what makes
// KD-tree queries and neighbourhood loops cache-friendly on clouds stored in scan or random
// order. Deterministic: ties keep the input order. `sorted_keys`, when given, receives each
// sorted point's Morton key.
std::vector<std::uint32_t> morton_order(const Eigen::Vector3f* points, std::size_t count,
                                        std::vector<std::uint64_t>* sorted_keys = nullptr);
// The same over the cells of a grid: the cell of p is floor((p - origin) * per_cell) on each
// axis (21 bits at most, not negative), and points of one cell end up together. `sorted_keys`,
// when given, receives each sorted point's Morton key (equal keys: the same cell).
std::vector<std::uint32_t> morton_order(const Eigen::Vector3f* points, std::size_t count,
                                        const Eigen::Vector3f& origin, double per_cell,
                                        std::vector<std::uint64_t>* sorted_keys = nullptr);
template <typename A>
std::vector<std::uint32_t> morton_order(const std::vector<Eigen::Vector3f, A>& points) {
  return morton_order(points.data(), points.size());
}

}  // namespace verdant
