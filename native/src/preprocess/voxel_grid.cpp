// SPDX-License-Identifier: GPL-3.0-or-later
// Voxel grid: keys in parallel, one LSD radix sort of (key, index) over only the bits the grid
// needs, then the runs of equal keys reduced in parallel. No hash map and no comparison sort,
// which is where PCL's VoxelGrid (std::sort) and Open3D (unordered_map) spend their time.
#include "verdant/preprocess/voxel_grid.hpp"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "verdant/common/memory.hpp"
#include "verdant/common/parallel.hpp"

namespace verdant::preprocess {
namespace {

constexpr int kAxisBits = 21;  // three axes in one 63-bit key
constexpr std::uint64_t kAxisLimit = std::uint64_t{1} << kAxisBits;

// LSD radix sort of 64-bit words on bits [low, low + bits). Stable, so equal keys keep their
// input order. As few passes as digits of at most 14 bits allow (16,384 counters stay in L2):
// each pass reads and writes every word, and on these machines memory bandwidth is the cost
// (a 28-bit key in two passes of 14 bits took 9.4 ms on 990k words, in three of 11 12.8 ms).
void radix_sort(ScratchVector<std::uint64_t>& words, int low, int bits) {
  const int passes = std::max(1, (bits + 13) / 14);
  const int digit = (bits + passes - 1) / passes;
  const std::size_t buckets = std::size_t{1} << digit;
  ScratchVector<std::uint64_t> scratch(words.size());
  std::vector<std::size_t> count(buckets);
  for (int shift = low; shift < low + bits; shift += digit) {
    std::fill(count.begin(), count.end(), 0);
    for (const std::uint64_t w : words) ++count[(w >> shift) & (buckets - 1)];
    std::size_t sum = 0;
    for (auto& c : count) {
      const std::size_t n = c;
      c = sum;
      sum += n;
    }
    for (const std::uint64_t w : words) scratch[count[(w >> shift) & (buckets - 1)]++] = w;
    words.swap(scratch);
  }
}

int bits_for(std::uint64_t n) {
  int bits = 0;
  while ((std::uint64_t{1} << bits) < n) ++bits;
  return std::max(bits, 1);
}

// The points' bounding box (point_box); throws for a non-finite point.
std::pair<Eigen::Vector3f, Eigen::Vector3f> bounds_of(const Eigen::Vector3f* points,
                                                      std::size_t n) {
  const PointBox box = point_box(points, n);
  if (!box.finite)
    throw std::invalid_argument("the cloud has non-finite points; remove them first");
  return {box.lo, box.hi};
}

// Voxels along each axis of a grid of edge v from lo over the box, and the bits of each axis's
// part of a key (x above y above z).
struct Keys {
  std::array<std::uint64_t, 3> dims{};
  int bx = 0, by = 0, bz = 0;
  int bits() const { return bx + by + bz; }
  std::uint64_t pack(std::uint64_t x, std::uint64_t y, std::uint64_t z) const {
    return (x << (by + bz)) | (y << bz) | z;
  }
};

Keys keys_for(const Eigen::Vector3f& lo, const Eigen::Vector3f& hi, double v) {
  Keys keys;
  for (int k = 0; k < 3; ++k) {
    const double cells = std::floor((static_cast<double>(hi[k]) - lo[k]) / v) + 1.0;
    if (cells > static_cast<double>(kAxisLimit)) {
      throw std::invalid_argument(
          "voxel size " + std::to_string(v) + " is too small for the cloud's extent of " +
          std::to_string(static_cast<double>(hi[k]) - lo[k]) + " along " +
          std::string(1, "xyz"[k]) + " (it would make " +
          std::to_string(static_cast<long long>(cells)) +
          " voxels; at most 2097152); use a larger voxel or crop the cloud");
    }
    keys.dims[static_cast<std::size_t>(k)] = static_cast<std::uint64_t>(cells);
  }
  keys.bx = bits_for(keys.dims[0]);
  keys.by = bits_for(keys.dims[1]);
  keys.bz = bits_for(keys.dims[2]);
  return keys;
}

// The voxel of p along axis k: truncation is the floor, as p - lo >= 0.
std::uint64_t cell_of(const Eigen::Vector3f& p, const Eigen::Vector3f& lo, double inv, const Keys& keys, int k) {
  const auto c = static_cast<std::uint64_t>((static_cast<double>(p[k]) - lo[k]) * inv);
  return std::min<std::uint64_t>(c, keys.dims[static_cast<std::size_t>(k)] - 1);
}

void check_voxel(double v) {
  if (!std::isfinite(v) || v <= 0.0) {
    throw std::invalid_argument("voxel size must be finite and positive, got " + std::to_string(v));
  }
}

void check_key_bits(const Keys& keys, int index_bits, double v, std::size_t n) {
  // One 64-bit word per point, the voxel key above the point index: half the memory traffic of
  // (key, index) pairs. A grid of more than 2^(64 - index bits) voxels does not fit.
  if (keys.bits() + index_bits > 64) {
    throw std::invalid_argument("voxel size " + std::to_string(v) + " makes a grid of 2^" +
                                std::to_string(keys.bits()) + " voxels for " + std::to_string(n) +
                                " points, more than one pass can key; use a larger "
                                "voxel or split the cloud into tiles");
  }
}

// One 64-bit word per point, its voxel's key above its index, on every core: what the radix sort
// orders.
ScratchVector<std::uint64_t> keyed_words(const Eigen::Vector3f* points, std::size_t n, const Eigen::Vector3f& lo,
                                         double v, const Keys& keys, int index_bits) {
  ScratchVector<std::uint64_t> words(n);
  const double inv = 1.0 / v;
  parallel_for(n, 1 << 16, [&](std::size_t begin, std::size_t end) {
    for (std::size_t i = begin; i < end; ++i) {
      const Eigen::Vector3f& p = points[i];
      const std::uint64_t key =
          keys.pack(cell_of(p, lo, inv, keys, 0), cell_of(p, lo, inv, keys, 1), cell_of(p, lo, inv, keys, 2));
      words[i] = (key << index_bits) | i;
    }
  });
  return words;
}

}  // namespace

VoxelGridResult voxel_grid(const PointCloud& cloud, const VoxelGridOptions& options,
                           const ProgressCallback& progress_callback) {
  const auto start = std::chrono::steady_clock::now();
  cloud.check_consistent();
  const double v = options.voxel_size_m;
  check_voxel(v);
  if (options.min_points_per_voxel == 0) {
    throw std::invalid_argument("min_points_per_voxel must be at least 1");
  }
  VoxelGridResult result;
  result.input_points = cloud.size();
  result.cloud.origin = cloud.origin;
  result.cloud.sensor_pose = cloud.sensor_pose;
  if (cloud.empty()) return result;
  if (cloud.size() >= std::numeric_limits<std::uint32_t>::max()) {
    throw std::invalid_argument("voxel_grid takes at most 4 billion points");
  }

  const auto box = bounds_of(cloud.points.data(), cloud.size());
  // The sorted words are walked in a few parts a core (below).
  const std::size_t parts = static_cast<std::size_t>(std::max(1, worker_count())) * 4;
  const std::size_t part = (cloud.size() + parts - 1) / parts;
  const Eigen::Vector3f lo = box.first, hi = box.second;
  const Keys keys = keys_for(lo, hi, v);

  ProgressReporter progress(progress_callback);
  const std::size_t n = cloud.size();
  const int key_bits = keys.bits();
  const int index_bits = bits_for(n);
  check_key_bits(keys, index_bits, v, n);
  const std::uint64_t index_mask = (std::uint64_t{1} << index_bits) - 1;
  ScratchVector<std::uint64_t> words = keyed_words(cloud.points.data(), n, lo, v, keys, index_bits);
  progress.update(0.3);
  radix_sort(words, index_bits, key_bits);
  progress.update(0.6);

  // Runs of equal keys are the voxels; only those with enough points are kept. The sorted words
  // are walked in parts on both cores, each part taking the runs that start in it, twice: once
  // to count the kept runs (so each part knows where its output begins), once to reduce them.
  const auto key_at = [&](std::size_t i) { return words[i] >> index_bits; };
  // Calls f(begin, end) for each run starting in part t, in order.
  const auto runs_in = [&](std::size_t t, auto&& f) {
    const std::size_t e = std::min(n, (t + 1) * part);
    std::size_t i = t * part;
    while (i > 0 && i < e && key_at(i) == key_at(i - 1)) ++i;  // a run from the part before
    while (i < e) {
      std::size_t j = i + 1;
      while (j < n && key_at(j) == key_at(i)) ++j;
      f(i, j);
      i = j;
    }
  };
  std::vector<std::size_t> part_voxels(parts, 0), part_kept(parts + 1, 0);
  parallel_for(parts, 1, [&](std::size_t begin, std::size_t end) {
    for (std::size_t t = begin; t < end; ++t) {
      std::size_t voxels = 0, kept = 0;  // locals: the parts' counters share a cache line
      runs_in(t, [&](std::size_t i, std::size_t j) {
        ++voxels;
        kept += j - i >= options.min_points_per_voxel ? 1 : 0;
      });
      part_voxels[t] = voxels;
      part_kept[t + 1] = kept;
    }
  });
  for (std::size_t t = 0; t < parts; ++t) {
    result.voxels += part_voxels[t];
    part_kept[t + 1] += part_kept[t];  // now: kept runs before part t + 1
  }
  const std::size_t m = part_kept[parts];
  result.dropped_voxels = result.voxels - m;
  auto index_at = [&](std::size_t j) { return static_cast<std::uint32_t>(words[j] & index_mask); };

  PointCloud& out = result.cloud;
  resize_huge(out.points, m);
  const bool attributes = !options.geometry_only;
  const bool normals = cloud.has_normals(), colors = attributes && cloud.has_colors();
  const bool intensity = attributes && cloud.has_intensity();
  const bool classes = attributes && cloud.has_classification();
  const bool returns = attributes && !cloud.return_number.empty();
  const bool counts = attributes && !cloud.number_of_returns.empty();
  const std::size_t fields = attributes ? cloud.scalar_fields.size() : 0;
  if (normals) resize_huge(out.normals, m);
  if (colors) resize_huge(out.colors, m);
  if (intensity) resize_huge(out.intensity, m);
  if (classes) resize_huge(out.classification, m);
  if (returns) resize_huge(out.return_number, m);
  if (counts) resize_huge(out.number_of_returns, m);
  for (std::size_t f = 0; f < fields; ++f) {
    out.scalar_fields.push_back({cloud.scalar_fields[f].name, {}});
    resize_huge(out.scalar_fields.back().values, m);
  }

  parallel_for(parts, 1, [&](std::size_t part_begin, std::size_t part_end) {
    std::array<std::uint32_t, 256> class_count{};
    for (std::size_t t = part_begin; t < part_end; ++t) {
      std::size_t o = part_kept[t];
      runs_in(t, [&](std::size_t a, std::size_t b) {
        if (b - a < options.min_points_per_voxel) return;
        // On clouds in random order every point is a cache miss; fetch a few points ahead.
        constexpr std::size_t kAhead = 24;
        if (b + kAhead < n) {
          const std::uint32_t ahead = index_at(b + kAhead);
          __builtin_prefetch(&cloud.points[ahead]);
          if (colors) __builtin_prefetch(&cloud.colors[ahead]);
        }
        const double count = static_cast<double>(b - a);
        Eigen::Vector3d sum = Eigen::Vector3d::Zero();
        for (std::size_t j = a; j < b; ++j) sum += cloud.points[index_at(j)].cast<double>();
        out.points[o] = (sum / count).cast<float>();
        const std::uint32_t first = index_at(a);
        if (normals) {
          Eigen::Vector3f normal = Eigen::Vector3f::Zero();
          for (std::size_t j = a; j < b; ++j) normal += cloud.normals[index_at(j)];
          const float norm = normal.norm();
          out.normals[o] = norm > 0.0f ? Eigen::Vector3f(normal / norm) : Eigen::Vector3f::Zero();
        }
        if (colors) {
          std::array<double, 3> c{};
          for (std::size_t j = a; j < b; ++j) {
            const Rgb8& rgb = cloud.colors[index_at(j)];
            c[0] += rgb.r;
            c[1] += rgb.g;
            c[2] += rgb.b;
          }
          // Means of bytes are in [0, 255]: adding 0.5 and truncating rounds them.
          out.colors[o] = {static_cast<std::uint8_t>(c[0] / count + 0.5),
                           static_cast<std::uint8_t>(c[1] / count + 0.5),
                           static_cast<std::uint8_t>(c[2] / count + 0.5)};
        }
        if (intensity) {
          double s = 0.0;
          for (std::size_t j = a; j < b; ++j) s += cloud.intensity[index_at(j)];
          out.intensity[o] = static_cast<std::uint16_t>(s / count + 0.5);
        }
        if (classes) {
          // The most frequent class; ties go to the smaller code, so the result is deterministic.
          for (std::size_t j = a; j < b; ++j) ++class_count[cloud.classification[index_at(j)]];
          std::uint8_t best = 0;
          for (std::size_t j = a; j < b; ++j) {
            const std::uint8_t c = cloud.classification[index_at(j)];
            if (class_count[c] > class_count[best] ||
                (class_count[c] == class_count[best] && c < best)) {
              best = c;
            }
          }
          out.classification[o] = best;
          for (std::size_t j = a; j < b; ++j) class_count[cloud.classification[index_at(j)]] = 0;
        }
        if (returns) out.return_number[o] = cloud.return_number[first];
        if (counts) out.number_of_returns[o] = cloud.number_of_returns[first];
        for (std::size_t f = 0; f < fields; ++f) {
          double s = 0.0;
          for (std::size_t j = a; j < b; ++j) s += cloud.scalar_fields[f].values[index_at(j)];
          out.scalar_fields[f].values[o] = s / count;
        }
        ++o;
      });
    }
  });
  progress.finish();
  result.elapsed_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  return result;
}

NestedGrids nested_voxel_grids(const Buffer<Eigen::Vector3f>& points, double fine_m) {
  check_voxel(fine_m);
  NestedGrids grids;
  const std::size_t n = points.size();
  if (n == 0) return grids;
  if (n >= std::numeric_limits<std::uint32_t>::max()) {
    throw std::invalid_argument("nested_voxel_grids takes at most 4 billion points");
  }
  const auto box = bounds_of(points.data(), n);
  const Eigen::Vector3f lo = box.first, hi = box.second;
  const Keys fine = keys_for(lo, hi, fine_m);
  const Keys coarse = keys_for(lo, hi, 2.0 * fine_m);
  const int index_bits = bits_for(n);
  check_key_bits(fine, index_bits, fine_m, n);

  // The fine grid exactly as voxel_grid makes it: keys, one stable sort, a centroid per run.
  const std::uint64_t index_mask = (std::uint64_t{1} << index_bits) - 1;
  ScratchVector<std::uint64_t> words = keyed_words(points.data(), n, lo, fine_m, fine, index_bits);
  radix_sort(words, index_bits, fine.bits());
  std::vector<std::uint32_t> starts;  // where each fine voxel's run begins, then n
  for (std::size_t i = 0; i < n; ++i) {
    if (i == 0 || (words[i] >> index_bits) != (words[i - 1] >> index_bits)) starts.push_back(static_cast<std::uint32_t>(i));
  }
  const std::size_t m = starts.size();
  starts.push_back(static_cast<std::uint32_t>(n));
  ScratchVector<Eigen::Vector3d> sums(m);
  resize_huge(grids.fine, m);
  parallel_for(m, 4096, [&](std::size_t begin, std::size_t end) {
    for (std::size_t c = begin; c < end; ++c) {
      Eigen::Vector3d sum = Eigen::Vector3d::Zero();
      for (std::size_t j = starts[c]; j < starts[c + 1]; ++j) sum += points[words[j] & index_mask].cast<double>();
      sums[c] = sum;
      grids.fine[c] = (sum / static_cast<double>(starts[c + 1] - starts[c])).cast<float>();
    }
  });

  // The coarse voxels: each fine voxel's key halved along every axis (the voxel of 2 f holding
  // it: trunc(2 y) / 2 = trunc(y), and voxel_grid's clamp at the far edge agrees, as the fine
  // grid's last voxel halves to the coarse grid's), sorted stably, and the runs' sums added.
  const int fine_bits = bits_for(m);
  ScratchVector<std::uint64_t> cells(m);
  const std::uint64_t z_mask = (std::uint64_t{1} << fine.bz) - 1, y_mask = (std::uint64_t{1} << fine.by) - 1;
  for (std::size_t c = 0; c < m; ++c) {
    const std::uint64_t key = words[starts[c]] >> index_bits;
    const std::uint64_t x = key >> (fine.by + fine.bz), y = (key >> fine.bz) & y_mask, z = key & z_mask;
    const std::uint64_t halved = coarse.pack(std::min(x >> 1, coarse.dims[0] - 1), std::min(y >> 1, coarse.dims[1] - 1),
                                             std::min(z >> 1, coarse.dims[2] - 1));
    cells[c] = (halved << fine_bits) | c;
  }
  radix_sort(cells, fine_bits, coarse.bits());
  const std::uint64_t cell_mask = (std::uint64_t{1} << fine_bits) - 1;
  reserve_huge(grids.coarse, m / 2 + 1);
  for (std::size_t a = 0; a < m;) {
    std::size_t b = a + 1;
    while (b < m && (cells[b] >> fine_bits) == (cells[a] >> fine_bits)) ++b;
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    std::size_t count = 0;
    for (std::size_t j = a; j < b; ++j) {
      const std::size_t c = cells[j] & cell_mask;
      sum += sums[c];
      count += starts[c + 1] - starts[c];
    }
    grids.coarse.push_back((sum / static_cast<double>(count)).cast<float>());
    a = b;
  }
  return grids;
}

}  // namespace verdant::preprocess
