// SPDX-License-Identifier: GPL-3.0-or-later
// SMRF (Pingel et al. 2013): a minimum-elevation surface, progressive morphological openings with
// growing disks that flag cells standing above the opened surface by more than slope x radius,
// a provisional DEM from the unflagged cells, and a per-point test against that DEM with a
// tolerance that grows with the local slope.
#include "verdant/preprocess/ground_filter.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <deque>
#include <limits>
#include <stdexcept>
#include <string>

#include "verdant/common/parallel.hpp"

namespace verdant::preprocess {
namespace {

constexpr float kEmpty = std::numeric_limits<float>::quiet_NaN();
constexpr std::size_t kMaxCells = 100'000'000;

struct Grid {
  std::size_t w = 0, h = 0;
  std::vector<float> z;
  float& at(std::size_t c, std::size_t r) { return z[r * w + c]; }
  float at(std::size_t c, std::size_t r) const { return z[r * w + c]; }
};

// Fills empty (NaN) cells outward from the filled ones, each with the mean of its already-filled
// 8-neighbours, in breadth-first order: deterministic, and exact where only single cells are
// missing.
void inpaint(Grid& g) {
  std::vector<std::uint8_t> filled(g.z.size());
  std::deque<std::size_t> queue;
  for (std::size_t i = 0; i < g.z.size(); ++i) {
    filled[i] = std::isnan(g.z[i]) ? 0 : 1;
  }
  auto enqueue_neighbours = [&](std::size_t i, std::vector<std::uint8_t>& queued) {
    const std::size_t c = i % g.w, r = i / g.w;
    for (int dr = -1; dr <= 1; ++dr) {
      for (int dc = -1; dc <= 1; ++dc) {
        const long nc = static_cast<long>(c) + dc, nr = static_cast<long>(r) + dr;
        if (nc < 0 || nr < 0 || nc >= static_cast<long>(g.w) || nr >= static_cast<long>(g.h))
          continue;
        const std::size_t j = static_cast<std::size_t>(nr) * g.w + static_cast<std::size_t>(nc);
        if (!filled[j] && !queued[j]) {
          queued[j] = 1;
          queue.push_back(j);
        }
      }
    }
  };
  std::vector<std::uint8_t> queued(g.z.size(), 0);
  for (std::size_t i = 0; i < g.z.size(); ++i)
    if (filled[i]) enqueue_neighbours(i, queued);
  while (!queue.empty()) {
    const std::size_t i = queue.front();
    queue.pop_front();
    const std::size_t c = i % g.w, r = i / g.w;
    double sum = 0.0;
    int count = 0;
    for (int dr = -1; dr <= 1; ++dr) {
      for (int dc = -1; dc <= 1; ++dc) {
        const long nc = static_cast<long>(c) + dc, nr = static_cast<long>(r) + dr;
        if (nc < 0 || nr < 0 || nc >= static_cast<long>(g.w) || nr >= static_cast<long>(g.h))
          continue;
        const std::size_t j = static_cast<std::size_t>(nr) * g.w + static_cast<std::size_t>(nc);
        if (filled[j]) {
          sum += g.z[j];
          ++count;
        }
      }
    }
    g.z[i] = static_cast<float>(sum / count);
    filled[i] = 1;
    enqueue_neighbours(i, queued);
  }
}

// Sliding minimum (or maximum) over [x - w, x + w] of each row (van Herk / Gil-Werman, O(1) per
// cell whatever w).
template <typename Op>
void sliding(const float* in, float* out, std::size_t n, std::size_t w, Op op, float identity,
             std::vector<float>& fwd, std::vector<float>& bwd) {
  const std::size_t block = 2 * w + 1;
  const std::size_t padded = ((n + 2 * w + block - 1) / block) * block;
  fwd.assign(padded, identity);
  bwd.assign(padded, identity);
  auto value = [&](std::size_t p) { return p >= w && p - w < n ? in[p - w] : identity; };
  for (std::size_t p = 0; p < padded; ++p) {
    fwd[p] = p % block == 0 ? value(p) : op(fwd[p - 1], value(p));
  }
  for (std::size_t p = padded; p-- > 0;) {
    bwd[p] = (p + 1) % block == 0 || p + 1 == padded ? value(p) : op(bwd[p + 1], value(p));
  }
  for (std::size_t x = 0; x < n; ++x) {
    // The window [x, x + 2w] of the padded row holds in[x - w .. x + w].
    out[x] = op(bwd[x], fwd[x + 2 * w]);
  }
}

// Erosion (min) or dilation (max) with a disk of radius r cells, as row runs of half-width
// floor(sqrt(r^2 - dy^2)).
template <typename Op>
Grid morph(const Grid& g, int r, Op op, float identity) {
  std::vector<std::size_t> half(static_cast<std::size_t>(r) + 1);
  for (int dy = 0; dy <= r; ++dy) {
    half[static_cast<std::size_t>(dy)] =
        static_cast<std::size_t>(std::floor(std::sqrt(static_cast<double>(r * r - dy * dy))));
  }
  // rows[k][y * w + x]: the run minimum of row y with half-width half[k].
  std::vector<std::vector<float>> runs(half.size(), std::vector<float>(g.z.size()));
  parallel_for(g.h, 16, [&](std::size_t begin, std::size_t end) {
    std::vector<float> fwd, bwd;
    for (std::size_t y = begin; y < end; ++y) {
      for (std::size_t k = 0; k < half.size(); ++k) {
        sliding(&g.z[y * g.w], &runs[k][y * g.w], g.w, half[k], op, identity, fwd, bwd);
      }
    }
  });
  Grid out{g.w, g.h, std::vector<float>(g.z.size())};
  parallel_for(g.h, 16, [&](std::size_t begin, std::size_t end) {
    for (std::size_t y = begin; y < end; ++y) {
      for (std::size_t x = 0; x < g.w; ++x) {
        float v = identity;
        for (int dy = -r; dy <= r; ++dy) {
          const long yy = static_cast<long>(y) + dy;
          if (yy < 0 || yy >= static_cast<long>(g.h)) continue;
          v = op(
              v,
              runs[static_cast<std::size_t>(std::abs(dy))][static_cast<std::size_t>(yy) * g.w + x]);
        }
        out.z[y * g.w + x] = v;
      }
    }
  });
  return out;
}

Grid opening(const Grid& g, int r) {
  const float inf = std::numeric_limits<float>::infinity();
  auto min_op = [](float a, float b) { return std::min(a, b); };
  auto max_op = [](float a, float b) { return std::max(a, b); };
  return morph(morph(g, r, min_op, inf), r, max_op, -inf);
}

}  // namespace

GroundFilterResult ground_filter(const PointCloud& cloud, const GroundFilterOptions& options,
                                 const ProgressCallback& progress_callback) {
  const auto start = std::chrono::steady_clock::now();
  cloud.check_consistent();
  auto positive = [](double v) { return std::isfinite(v) && v > 0.0; };
  if (!positive(options.cell_m) || !positive(options.max_window_m) || !positive(options.slope) ||
      !(std::isfinite(options.elevation_threshold_m) && options.elevation_threshold_m >= 0) ||
      !(std::isfinite(options.elevation_scalar) && options.elevation_scalar >= 0)) {
    throw std::invalid_argument(
        "ground filter: cell, window and slope must be positive, the "
        "threshold and scalar not negative");
  }
  GroundFilterResult result;
  result.cell_m = options.cell_m;
  const std::size_t n = cloud.size();
  result.ground.assign(n, 0);
  if (n == 0) return result;
  Eigen::Vector3f lo = cloud.points.front(), hi = lo;
  for (const auto& p : cloud.points) {
    if (!p.allFinite())
      throw std::invalid_argument("the cloud has non-finite points; remove them first");
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  const double cell = options.cell_m;
  Grid grid;
  grid.w = static_cast<std::size_t>(std::floor((static_cast<double>(hi.x()) - lo.x()) / cell)) + 1;
  grid.h = static_cast<std::size_t>(std::floor((static_cast<double>(hi.y()) - lo.y()) / cell)) + 1;
  if (static_cast<double>(grid.w) * static_cast<double>(grid.h) > static_cast<double>(kMaxCells)) {
    throw std::invalid_argument("ground filter: a " + std::to_string(cell) + " cell makes a " +
                                std::to_string(grid.w) + " x " + std::to_string(grid.h) +
                                " grid; use a larger cell or tile the cloud");
  }
  grid.z.assign(grid.w * grid.h, kEmpty);
  auto cell_of = [&](const Eigen::Vector3f& p) {
    const auto c = std::min(grid.w - 1,
                            static_cast<std::size_t>((static_cast<double>(p.x()) - lo.x()) / cell));
    const auto r = std::min(grid.h - 1,
                            static_cast<std::size_t>((static_cast<double>(p.y()) - lo.y()) / cell));
    return r * grid.w + c;
  };
  for (const auto& p : cloud.points) {
    float& z = grid.z[cell_of(p)];
    if (std::isnan(z) || p.z() < z) z = p.z();
  }
  ProgressReporter progress(progress_callback);
  inpaint(grid);
  progress.update(0.1);

  // Progressive openings: a cell that the opening of radius r lowers by more than slope * r *
  // cell stands on something that is not terrain.
  const int radius_cells = std::max(1, static_cast<int>(std::ceil(options.max_window_m / cell)));
  std::vector<std::uint8_t> object(grid.z.size(), 0);
  Grid surface = grid;
  for (int r = 1; r <= radius_cells; ++r) {
    Grid opened = opening(surface, r);
    const float threshold = static_cast<float>(options.slope * r * cell);
    for (std::size_t i = 0; i < surface.z.size(); ++i) {
      if (surface.z[i] - opened.z[i] > threshold) object[i] = 1;
    }
    surface = std::move(opened);
    progress.update(0.1 + 0.7 * r / radius_cells);
  }

  // Provisional DEM: the minimum surface where it is terrain, filled in where it is not.
  Grid dem = grid;
  for (std::size_t i = 0; i < dem.z.size(); ++i)
    if (object[i]) dem.z[i] = kEmpty;
  bool any_ground = false;
  for (float z : dem.z) any_ground |= !std::isnan(z);
  if (!any_ground) dem = grid;  // everything flagged: fall back to the minimum surface
  inpaint(dem);

  // Each point against the DEM, bilinear between cell centres, with a tolerance that grows with
  // the DEM's local gradient.
  auto dem_at = [&](double x, double y) {
    const double fx = std::clamp((x - lo.x()) / cell - 0.5, 0.0, static_cast<double>(dem.w - 1));
    const double fy = std::clamp((y - lo.y()) / cell - 0.5, 0.0, static_cast<double>(dem.h - 1));
    const auto c0 = static_cast<std::size_t>(fx), r0 = static_cast<std::size_t>(fy);
    const std::size_t c1 = std::min(c0 + 1, dem.w - 1), r1 = std::min(r0 + 1, dem.h - 1);
    const double tx = fx - static_cast<double>(c0), ty = fy - static_cast<double>(r0);
    return (1 - ty) * ((1 - tx) * dem.at(c0, r0) + tx * dem.at(c1, r0)) +
           ty * ((1 - tx) * dem.at(c0, r1) + tx * dem.at(c1, r1));
  };
  std::vector<float> gradient(dem.z.size());
  for (std::size_t r = 0; r < dem.h; ++r) {
    for (std::size_t c = 0; c < dem.w; ++c) {
      const std::size_t cl = c > 0 ? c - 1 : c, cr = std::min(c + 1, dem.w - 1);
      const std::size_t rl = r > 0 ? r - 1 : r, rr = std::min(r + 1, dem.h - 1);
      const double gx =
          cr > cl ? (dem.at(cr, r) - dem.at(cl, r)) / (static_cast<double>(cr - cl) * cell) : 0.0;
      const double gy =
          rr > rl ? (dem.at(c, rr) - dem.at(c, rl)) / (static_cast<double>(rr - rl) * cell) : 0.0;
      gradient[r * dem.w + c] = static_cast<float>(std::hypot(gx, gy));
    }
  }
  parallel_for(n, 1 << 15, [&](std::size_t begin, std::size_t end) {
    for (std::size_t i = begin; i < end; ++i) {
      const Eigen::Vector3f& p = cloud.points[i];
      const double height = p.z() - dem_at(p.x(), p.y());
      const double tolerance =
          options.elevation_threshold_m + options.elevation_scalar * gradient[cell_of(p)];
      result.ground[i] = std::abs(height) <= tolerance ? 1 : 0;
    }
  });
  for (auto g : result.ground) result.ground_points += g;
  result.non_ground_points = n - result.ground_points;
  result.dem = std::move(dem.z);
  result.width = dem.w;
  result.height = dem.h;
  result.grid_origin = cloud.origin.head<2>() + Eigen::Vector2d(lo.x(), lo.y());
  progress.finish();
  result.elapsed_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  return result;
}

}  // namespace verdant::preprocess
