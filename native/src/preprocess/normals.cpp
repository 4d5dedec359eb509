// SPDX-License-Identifier: GPL-3.0-or-later
#include "verdant/preprocess/normals.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <stdexcept>

#include "common/grid_knn.hpp"
#include "verdant/common/memory.hpp"
#include "verdant/common/parallel.hpp"
#include "preprocess/pca.hpp"

namespace verdant::preprocess {
namespace {

// Consistent orientation by propagation along a minimum spanning tree of the k-nearest-neighbour
// graph with edge cost 1 - |n_i . n_j| (Hoppe et al. 1992, "Surface reconstruction from
// unorganized points"): neighbours with parallel normals are visited first, so flips do not
// jump across sharp edges. Each connected piece starts from its highest point, oriented up.
std::size_t propagate(PointCloud& cloud, const ScratchVector<std::uint32_t>& neighbours,
                      std::size_t k, const Eigen::Vector3f& up, std::size_t& components) {
  const std::size_t n = cloud.size();
  std::vector<std::uint8_t> visited(n, 0);
  std::vector<std::uint32_t> order(n);
  for (std::size_t i = 0; i < n; ++i) order[i] = static_cast<std::uint32_t>(i);
  std::sort(order.begin(), order.end(), [&](std::uint32_t a, std::uint32_t b) {
    return cloud.points[a].dot(up) > cloud.points[b].dot(up);
  });
  // The frontier, by cost quantised to 1/1023 in a bucket queue: Prim's order up to ties of a
  // thousandth (which cannot decide an orientation), at O(1) a push and a pop instead of a
  // binary heap's log n. On a million points with 16 neighbours the heap's 16 M pushes and pops
  // were two thirds of the normals' time.
  constexpr std::size_t kLevels = 1024;
  std::vector<std::vector<std::uint32_t>> buckets(kLevels);
  std::size_t lowest = kLevels, queued = 0;
  const auto push = [&](float cost, std::uint32_t t) {
    const auto b = std::min(kLevels - 1, static_cast<std::size_t>(cost * static_cast<float>(kLevels - 1) + 0.5f));
    buckets[b].push_back(t);
    lowest = std::min(lowest, b);
    ++queued;
  };
  const auto pop = [&] {
    while (buckets[lowest].empty()) ++lowest;
    const std::uint32_t t = buckets[lowest].back();
    buckets[lowest].pop_back();
    --queued;
    return t;
  };
  std::vector<std::uint32_t> parent(n, 0);
  std::size_t flipped = 0;
  components = 0;
  for (std::uint32_t seed : order) {
    if (visited[seed] || cloud.normals[seed].squaredNorm() == 0.0f) continue;
    ++components;
    if (cloud.normals[seed].dot(up) < 0.0f) {
      cloud.normals[seed] = -cloud.normals[seed];
      ++flipped;
    }
    visited[seed] = 1;
    auto push_neighbours = [&](std::uint32_t i) {
      const Eigen::Vector3f& ni = cloud.normals[i];
      for (std::size_t j = 0; j < k; ++j) {
        const std::uint32_t t = neighbours[i * k + j];
        if (t == i || visited[t] || cloud.normals[t].squaredNorm() == 0.0f) continue;
        parent[t] = i;
        push(1.0f - std::abs(ni.dot(cloud.normals[t])), t);
      }
    };
    push_neighbours(seed);
    while (queued > 0) {
      const std::uint32_t t = pop();
      if (visited[t]) continue;
      visited[t] = 1;
      // The cheapest edge into t may be older than the latest parent written; orient t against
      // whichever visited neighbour holds the most parallel normal.
      std::uint32_t best = parent[t];
      float best_dot = std::abs(cloud.normals[best].dot(cloud.normals[t]));
      for (std::size_t j = 0; j < k; ++j) {
        const std::uint32_t s = neighbours[t * k + j];
        if (s == t || !visited[s] || s == t) continue;
        const float d = std::abs(cloud.normals[s].dot(cloud.normals[t]));
        if (d > best_dot && cloud.normals[s].squaredNorm() > 0.0f) {
          best = s;
          best_dot = d;
        }
      }
      if (cloud.normals[best].dot(cloud.normals[t]) < 0.0f) {
        cloud.normals[t] = -cloud.normals[t];
        ++flipped;
      }
      push_neighbours(t);
    }
  }
  return flipped;
}

}  // namespace

NormalResult estimate_normals(PointCloud& cloud, const NormalOptions& options,
                              const ProgressCallback& progress_callback) {
  const auto start = std::chrono::steady_clock::now();
  cloud.check_consistent();
  if (options.k_neighbours < 3) {
    throw std::invalid_argument("normals need at least 3 neighbours (k_neighbours >= 3)");
  }
  if (!std::isfinite(options.max_radius_m) || options.max_radius_m < 0.0) {
    throw std::invalid_argument("max_radius_m must be finite and not negative");
  }
  NormalOrientation orientation = options.orientation;
  if (orientation == NormalOrientation::kAuto) {
    orientation =
        cloud.sensor_pose ? NormalOrientation::kTowardSensor : NormalOrientation::kPropagate;
  }
  if (orientation == NormalOrientation::kTowardSensor && !cloud.sensor_pose) {
    throw std::invalid_argument(
        "the cloud has no sensor pose to orient the normals toward; use "
        "orientation 'up' or 'propagate'");
  }
  if (orientation == NormalOrientation::kUp &&
      (!options.up.allFinite() || options.up.norm() == 0.0)) {
    throw std::invalid_argument("the 'up' direction must be a finite non-zero vector");
  }
  for (const auto& p : cloud.points) {
    if (!p.allFinite())
      throw std::invalid_argument("the cloud has non-finite points; remove them first");
  }
  NormalResult result;
  const std::size_t n = cloud.size();
  cloud.normals.assign(n, Eigen::Vector3f::Zero());
  if (n == 0) return result;
  const std::size_t k = std::min(options.k_neighbours, n);
  const bool keep_neighbours = orientation == NormalOrientation::kPropagate;
  ScratchVector<std::uint32_t> neighbours(keep_neighbours ? n * k : 0);
  Buffer<double> curvature(options.store_curvature ? n : 0, 0.0);
  // All k-neighbourhoods at once through a grid (common/grid_knn.hpp): the neighbours a KD-tree
  // finds, in cell order, so that consecutive neighbourhoods share memory.
  GridKnn knn(cloud.points.data(), n, k);
  const auto& order = knn.order();
  const float max_sq = static_cast<float>(options.max_radius_m * options.max_radius_m);
  ProgressReporter progress(progress_callback);
  std::vector<std::uint8_t> degenerate(n, 0);
  const auto point_at = [&](std::uint32_t s) -> const Eigen::Vector3f& {
    return knn.sorted_point(s);
  };
  knn.for_each(
      [&](std::size_t s, const std::uint32_t* idx, const float* dist, std::size_t found) {
        const std::size_t i = order[s];
        if (max_sq > 0.0f) {
          while (found > 0 && dist[found - 1] > max_sq) --found;
        }
        if (keep_neighbours) {
          for (std::size_t j = 0; j < k; ++j) {
            neighbours[i * k + j] = j < found ? order[idx[j]] : static_cast<std::uint32_t>(i);
          }
        }
        Eigen::Vector3f normal;
        double c = 0.0;
        if (!pca_normal(point_at, idx, found, cloud.points[i], options.centre, normal, &c)) {
          degenerate[i] = 1;  // a line, or a single repeated point, has no plane
          return;
        }
        cloud.normals[i] = normal;
        if (options.store_curvature) curvature[i] = c;
      },
      /*sorted=*/keep_neighbours || max_sq > 0.0f, &progress);

  for (auto d : degenerate) result.degenerate += d;
  result.estimated = n - result.degenerate;

  switch (orientation) {
    case NormalOrientation::kTowardSensor: {
      const Eigen::Vector3f sensor =
          (cloud.sensor_pose->block<3, 1>(0, 3) - cloud.origin).cast<float>();
      for (std::size_t i = 0; i < n; ++i) {
        if (cloud.normals[i].dot(sensor - cloud.points[i]) < 0.0f) {
          cloud.normals[i] = -cloud.normals[i];
          ++result.flipped;
        }
      }
      result.orientation = "sensor";
      break;
    }
    case NormalOrientation::kUp: {
      const Eigen::Vector3f up = options.up.normalized().cast<float>();
      for (auto& normal : cloud.normals) {
        if (normal.dot(up) < 0.0f) {
          normal = -normal;
          ++result.flipped;
        }
      }
      result.orientation = "up";
      break;
    }
    case NormalOrientation::kPropagate:
      result.flipped =
          propagate(cloud, neighbours, k, options.up.normalized().cast<float>(), result.components);
      result.orientation = "propagate";
      break;
    default:
      result.orientation = "none";
  }
  if (options.store_curvature) {
    ScalarField* existing = nullptr;
    for (auto& f : cloud.scalar_fields)
      if (f.name == "curvature") existing = &f;
    if (existing == nullptr) existing = &cloud.add_scalar_field("curvature");
    existing->values = std::move(curvature);
  }
  progress.finish();
  result.elapsed_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  return result;
}

}  // namespace verdant::preprocess
