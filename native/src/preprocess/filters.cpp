// SPDX-License-Identifier: GPL-3.0-or-later
#include "verdant/preprocess/filters.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <stdexcept>
#include <string>

#include "common/grid_knn.hpp"
#include "verdant/common/parallel.hpp"

namespace verdant::preprocess {
namespace {

double since(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
      .count();
}

void count(FilterResult& r) {
  r.kept = 0;
  for (auto k : r.keep) r.kept += k;
  r.removed = r.keep.size() - r.kept;
}

void require_finite(const PointCloud& cloud) {
  cloud.check_consistent();
  for (const auto& p : cloud.points) {
    if (!p.allFinite())
      throw std::invalid_argument("the cloud has non-finite points; remove them first");
  }
}

}  // namespace

void apply_mask(PointCloud& cloud, const std::vector<std::uint8_t>& keep) {
  if (keep.size() != cloud.size()) {
    throw std::invalid_argument("mask has " + std::to_string(keep.size()) + " entries for " +
                                std::to_string(cloud.size()) + " points");
  }
  std::vector<std::size_t> indices;
  indices.reserve(cloud.size());
  for (std::size_t i = 0; i < keep.size(); ++i)
    if (keep[i]) indices.push_back(i);
  if (indices.size() != cloud.size()) cloud.select(indices);
}

FilterResult statistical_outliers(const PointCloud& cloud, const StatisticalOutlierOptions& options,
                                  const ProgressCallback& progress_callback) {
  const auto start = std::chrono::steady_clock::now();
  require_finite(cloud);
  if (options.k_neighbours < 1) throw std::invalid_argument("k_neighbours must be at least 1");
  if (!std::isfinite(options.std_ratio) || options.std_ratio < 0) {
    throw std::invalid_argument("std_ratio must be finite and not negative");
  }
  FilterResult result;
  const std::size_t n = cloud.size();
  result.keep.assign(n, 1);
  if (n <= options.k_neighbours) {
    count(result);
    return result;  // too few points to tell an outlier from the rest
  }
  std::vector<double> mean_distance(n);
  const std::size_t k = options.k_neighbours + 1;  // the point itself is among them
  GridKnn knn(cloud.points.data(), n, k);
  ProgressReporter progress(progress_callback);
  knn.for_each(
      [&](std::size_t s, const std::uint32_t*, const float* dist, std::size_t found) {
        // One of the distances is the point's own zero, so the sum is over its neighbours.
        double sum = 0.0;
        for (std::size_t j = 0; j < found; ++j) sum += std::sqrt(static_cast<double>(dist[j]));
        mean_distance[knn.order()[s]] = found > 1 ? sum / static_cast<double>(found - 1) : 0.0;
      },
      /*sorted=*/false, &progress);
  double mu = 0.0;
  for (double d : mean_distance) mu += d;
  mu /= static_cast<double>(n);
  double var = 0.0;
  for (double d : mean_distance) var += (d - mu) * (d - mu);
  const double sigma = std::sqrt(var / static_cast<double>(n - 1));
  const double limit = mu + options.std_ratio * sigma;
  for (std::size_t i = 0; i < n; ++i) result.keep[i] = mean_distance[i] <= limit ? 1 : 0;
  count(result);
  progress.finish();
  result.elapsed_ms = since(start);
  return result;
}

FilterResult radius_outliers(const PointCloud& cloud, const RadiusOutlierOptions& options,
                             const ProgressCallback& progress_callback) {
  const auto start = std::chrono::steady_clock::now();
  require_finite(cloud);
  if (!std::isfinite(options.radius_m) || options.radius_m <= 0) {
    throw std::invalid_argument("radius_m must be finite and positive");
  }
  FilterResult result;
  const std::size_t n = cloud.size();
  result.keep.assign(n, 0);
  if (n == 0) return result;
  // k nearest with k = min_neighbours + 1 decides as well as a full radius search, and costs a
  // fixed amount however dense the cloud is.
  const std::size_t k = options.min_neighbours + 1;
  const float r2 = static_cast<float>(options.radius_m * options.radius_m);
  GridKnn knn(cloud.points.data(), n, k);
  ProgressReporter progress(progress_callback);
  knn.for_each(
      [&](std::size_t s, const std::uint32_t*, const float* dist, std::size_t found) {
        result.keep[knn.order()[s]] = found == k && *std::max_element(dist, dist + found) <= r2;
      },
      /*sorted=*/false, &progress);
  if (options.min_neighbours == 0) std::fill(result.keep.begin(), result.keep.end(), 1);
  count(result);
  progress.finish();
  result.elapsed_ms = since(start);
  return result;
}

FilterResult crop_box(const PointCloud& cloud, const CropBox& box) {
  const auto start = std::chrono::steady_clock::now();
  require_finite(cloud);
  if ((box.min.array() > box.max.array()).any() || box.min.hasNaN() || box.max.hasNaN()) {
    throw std::invalid_argument("crop box: min must not exceed max on any axis");
  }
  FilterResult result;
  result.keep.resize(cloud.size());
  // Compare in the cloud's own frame: the box moves by the origin once, in float64.
  const Eigen::Vector3d lo = box.min - cloud.origin, hi = box.max - cloud.origin;
  parallel_for(cloud.size(), 1 << 16, [&](std::size_t begin, std::size_t end) {
    for (std::size_t i = begin; i < end; ++i) {
      const Eigen::Vector3d p = cloud.points[i].cast<double>();
      result.keep[i] = (p.array() >= lo.array()).all() && (p.array() <= hi.array()).all() ? 1 : 0;
    }
  });
  count(result);
  result.elapsed_ms = since(start);
  return result;
}

FilterResult crop_polygon(const PointCloud& cloud, const CropPolygon& polygon) {
  const auto start = std::chrono::steady_clock::now();
  require_finite(cloud);
  if (polygon.rings.empty() || polygon.rings[0].size() < 3) {
    throw std::invalid_argument("crop polygon needs an outline of at least 3 vertices");
  }
  for (const auto& ring : polygon.rings) {
    for (const auto& v : ring)
      if (!v.allFinite()) throw std::invalid_argument("crop polygon has a non-finite vertex");
  }
  // Rings relative to the cloud's origin, so the test runs in the points' own frame.
  std::vector<std::vector<Eigen::Vector2d>> rings = polygon.rings;
  for (auto& ring : rings)
    for (auto& v : ring) v -= cloud.origin.head<2>();
  const double z_lo = polygon.z_min - cloud.origin.z(), z_hi = polygon.z_max - cloud.origin.z();
  FilterResult result;
  result.keep.resize(cloud.size());
  parallel_for(cloud.size(), 1 << 14, [&](std::size_t begin, std::size_t end) {
    for (std::size_t i = begin; i < end; ++i) {
      const double x = cloud.points[i].x(), y = cloud.points[i].y(), z = cloud.points[i].z();
      bool inside = false;
      // Even-odd crossing test (W. R. Franklin, PNPOLY) over every ring.
      for (const auto& ring : rings) {
        for (std::size_t a = 0, b = ring.size() - 1; a < ring.size(); b = a++) {
          if ((ring[a].y() > y) != (ring[b].y() > y) &&
              x < (ring[b].x() - ring[a].x()) * (y - ring[a].y()) / (ring[b].y() - ring[a].y()) +
                      ring[a].x()) {
            inside = !inside;
          }
        }
      }
      result.keep[i] = inside && z >= z_lo && z <= z_hi ? 1 : 0;
    }
  });
  count(result);
  result.elapsed_ms = since(start);
  return result;
}

}  // namespace verdant::preprocess
