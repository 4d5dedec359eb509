// SPDX-License-Identifier: GPL-3.0-or-later
// Screened Poisson surface reconstruction (Kazhdan & Hoppe, "Screened Poisson Surface
// Reconstruction", ACM TOG 2013; the paper's Eqs. 4-6).
//
// The indicator chi minimises Eq. 4, E = int |V - grad chi|^2 + alpha_d sum_p a_p (chi(p) - 1/2)^2,
// with V the points' inward normals splatted into the basis (so chi is about 1 inside and 0
// outside) and a_p the area a point stands for (its local spacing squared), the paper's
// S(P) / sum w with w = 1. The basis at depth d is the trilinear hat functions of the nodes of a
// grid of 2^d cells over the unit cube the points are scaled into, which makes the result
// independent of the cloud's scale (Eq. 6) by construction. Minimising gives the finite-element
// system (L + alpha_d S) x = b of Eq. 5, with L the stiffness, S the screening mass at the
// points and b_i = int V . grad B_i.
//
// Sparsity: the base depth is a full grid; at every finer depth only the nodes round the samples
// (the corners of the cells that hold points and one ring more, as an octree refined round every
// sample) are unknowns, and the nodes around them keep the value the coarser solution gives
// them. That is a cascadic multigrid (Bornemann & Deuflhard 1996, the solver of
// Kazhdan & Hoppe): the coarse solution starts each finer depth, conjugate gradients relax it.
// The function is then defined at every node of the finest grid (solved, or interpolated from
// coarser depths), so marching cubes on that one grid gives a surface without cracks.
#include "verdant/surface/screened_poisson.hpp"

#include <pcl/surface/marching_cubes.h>
#include <tsl/robin_map.h>
#include <tsl/robin_set.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <fstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "verdant/common/errors.hpp"
#include "verdant/common/kdtree.hpp"
#include "verdant/common/parallel.hpp"
#include "verdant/preprocess/normals.hpp"

namespace verdant::surface {

namespace {

// A node (or a cell, by its lowest corner) as three 16-bit grid coordinates; depth <= 12 keeps
// every coordinate below 2^13, so an edge key (node * 3 + axis) fits too.
using Key = std::uint64_t;
constexpr int kMaxDepth = 12;
constexpr int kBaseDepth = 5;

Key pack(int x, int y, int z) {
  return (static_cast<Key>(x) << 32) | (static_cast<Key>(y) << 16) | static_cast<Key>(z);
}
std::array<int, 3> unpack(Key k) {
  return {static_cast<int>(k >> 32), static_cast<int>((k >> 16) & 0xffff), static_cast<int>(k & 0xffff)};
}

struct KeyHash {
  std::size_t operator()(Key k) const {
    k ^= k >> 33;
    k *= 0xff51afd7ed558ccdULL;
    k ^= k >> 33;
    return static_cast<std::size_t>(k);
  }
};
template <typename V>
using KeyMap = tsl::robin_map<Key, V, KeyHash>;
using KeySet = tsl::robin_set<Key, KeyHash>;

// One depth of the hierarchy: its nodes (unknowns first, then the fixed ring) and their values.
struct Level {
  int depth = 0;
  int n = 0;  // cells per axis; nodes run 0..n
  KeyMap<std::uint32_t> slot;
  std::vector<Key> keys;
  std::vector<double> x;
  std::vector<Eigen::Vector3d> w;  // W of the splatted normals at every slot (see b below)
  std::size_t unknowns = 0;

  std::uint32_t add(Key k, double value) {
    const auto [it, inserted] = slot.try_emplace(k, static_cast<std::uint32_t>(keys.size()));
    if (inserted) {
      keys.push_back(k);
      x.push_back(value);
    }
    return it->second;
  }
};

// Where the unknowns of a level sit, by brick of 4^3 nodes: the first slot of the brick's nodes
// and which of its nodes there are. Finding a neighbour is then one probe per brick (and the
// 27 neighbours of a node lie in one to eight bricks) instead of one hash probe per node. Needs
// each brick's nodes in consecutive slots in bit order, as the band lists them.
class BrickIndex {
 public:
  // Builds the index of slots [0, count) of `keys`; false when they are not in brick order.
  bool build(const std::vector<Key>& keys, std::size_t count) {
    bricks_.clear();
    Key current = ~Key{0};
    Entry* entry = nullptr;
    int last_bit = -1;
    for (std::size_t i = 0; i < count; ++i) {
      const auto c = unpack(keys[i]);
      const Key b = pack(c[0] >> 2, c[1] >> 2, c[2] >> 2);
      const int bit = (c[0] & 3) + 4 * (c[1] & 3) + 16 * (c[2] & 3);
      if (b != current) {
        const auto [it, inserted] = bricks_.try_emplace(b, Entry{static_cast<std::uint32_t>(i), 0});
        if (!inserted) return false;  // the brick came before: not contiguous
        entry = &it.value();
        current = b;
        last_bit = -1;
      }
      if (bit <= last_bit) return false;
      entry->mask |= std::uint64_t{1} << bit;
      last_bit = bit;
    }
    return true;
  }
  // The slot of node (x, y, z), or -1 when it is not one of the indexed nodes. `cache` holds the
  // last brick looked up, for the run of neighbours that fall in it.
  struct Cache {
    Key brick = ~Key{0};
    std::uint32_t offset = 0;
    std::uint64_t mask = 0;
  };
  std::int64_t find(int x, int y, int z, Cache& cache) const {
    const Key b = pack(x >> 2, y >> 2, z >> 2);
    if (b != cache.brick) {
      const auto it = bricks_.find(b);
      cache.brick = b;
      cache.offset = it == bricks_.end() ? 0 : it->second.offset;
      cache.mask = it == bricks_.end() ? 0 : it->second.mask;
    }
    const int bit = (x & 3) + 4 * (y & 3) + 16 * (z & 3);
    if (!((cache.mask >> bit) & 1)) return -1;
    return cache.offset + __builtin_popcountll(cache.mask & ((std::uint64_t{1} << bit) - 1));
  }

 private:
  struct Entry {
    std::uint32_t offset;
    std::uint64_t mask;
  };
  tsl::robin_map<Key, Entry, KeyHash> bricks_;
};

// A point scaled into the unit cube, with its normal, area and the depth it splats at.
struct Sample {
  Eigen::Vector3d q;
  Eigen::Vector3d n;
  double area;
  int depth;
};

// Trilinear weights of q in its cell at depth d: the cell's lowest corner and the 8 weights,
// corner c at offset (c & 1, c >> 1 & 1, c >> 2 & 1).
struct CellWeights {
  std::array<int, 3> cell;
  std::array<double, 8> w;
};
CellWeights cell_weights(const Eigen::Vector3d& q, int n) {
  CellWeights out;
  std::array<double, 3> f{};
  for (int a = 0; a < 3; ++a) {
    const double g = q[a] * n;
    const int c = std::clamp(static_cast<int>(std::floor(g)), 0, n - 1);
    out.cell[a] = c;
    f[a] = g - c;
  }
  for (int c = 0; c < 8; ++c) {
    out.w[c] = ((c & 1) ? f[0] : 1 - f[0]) * ((c & 2) ? f[1] : 1 - f[1]) * ((c & 4) ? f[2] : 1 - f[2]);
  }
  return out;
}

// 1-D integrals of hat functions with spacing h on [0, n h]: mass int B_i B_j and stiffness
// int B_i' B_j', for j - i = e in {-1, 0, 1}; a node on the boundary has half its support.
double mass_1d(int i, int e, int n, double h) {
  if (e != 0) return h / 6.0;
  return (i == 0 || i == n) ? h / 3.0 : 2.0 * h / 3.0;
}
double stiffness_1d(int i, int e, int n, double h) {
  if (e != 0) return -1.0 / h;
  return (i == 0 || i == n) ? 1.0 / h : 2.0 / h;
}

int offset_index(int ex, int ey, int ez) { return (ex + 1) + 3 * (ey + 1) + 9 * (ez + 1); }

double available_memory() {
  std::ifstream meminfo("/proc/meminfo");
  std::string name;
  double kib = 0.0;
  std::string unit;
  while (meminfo >> name >> kib >> unit) {
    if (name == "MemAvailable:") return kib * 1024.0;
  }
  return 8.0 * 1024.0 * 1024.0 * 1024.0;  // no /proc: assume a small machine
}

struct Frame {
  Eigen::Vector3d corner;  // of the unit cube, in the cloud's (relative) coordinates
  double size = 1.0;       // edge of the cube in metres
};

Frame frame_of(const std::vector<Eigen::Vector3d>& points, double scale) {
  Eigen::Vector3d lo = points.front(), hi = points.front();
  for (const auto& p : points) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  Frame f;
  f.size = (hi - lo).maxCoeff() * scale;
  f.corner = 0.5 * (lo + hi) - Eigen::Vector3d::Constant(0.5 * f.size);
  return f;
}

// The splat depth of each point: the finest whose cells hold about `samples_per_node` points
// at the point's local spacing s, i.e. the cell edge h with (h / s)^2 >= samples_per_node.
int splat_depth(double spacing, double samples_per_node, int depth) {
  const double h_needed = spacing * std::sqrt(std::max(samples_per_node, 1e-6));
  const double finest = std::ldexp(1.0, -depth);
  if (h_needed <= finest) return depth;
  const int coarser = static_cast<int>(std::ceil(std::log2(h_needed / finest)));
  return std::max(std::min(kBaseDepth, depth), depth - coarser);
}

// The band of a depth: the corners of the cells that hold points and one ring round them, as
// bricks of 4^3 nodes with one bit each (by the brick's lowest node / 4), which costs a few
// bytes per node however large the band.
KeyMap<std::uint64_t> band_bricks(const std::vector<Sample>& samples, int depth) {
  const int n = 1 << depth;
  std::vector<Key> cells(samples.size());
  for (std::size_t i = 0; i < samples.size(); ++i) {
    const auto cw = cell_weights(samples[i].q, n);
    cells[i] = pack(cw.cell[0], cw.cell[1], cw.cell[2]);
  }
  std::sort(cells.begin(), cells.end());
  cells.erase(std::unique(cells.begin(), cells.end()), cells.end());
  KeyMap<std::uint64_t> bricks;
  for (Key k : cells) {
    const auto c = unpack(k);
    std::array<int, 3> lo{}, hi{};
    for (std::size_t a = 0; a < 3; ++a) {
      lo[a] = std::max(c[a] - 1, 0);
      hi[a] = std::min(c[a] + 2, n);
    }
    for (int bz = lo[2] >> 2; bz <= hi[2] >> 2; ++bz)
      for (int by = lo[1] >> 2; by <= hi[1] >> 2; ++by)
        for (int bx = lo[0] >> 2; bx <= hi[0] >> 2; ++bx) {
          std::uint64_t mask = 0;
          for (int z = std::max(lo[2], 4 * bz); z <= std::min(hi[2], 4 * bz + 3); ++z)
            for (int y = std::max(lo[1], 4 * by); y <= std::min(hi[1], 4 * by + 3); ++y)
              for (int x = std::max(lo[0], 4 * bx); x <= std::min(hi[0], 4 * bx + 3); ++x)
                mask |= std::uint64_t{1} << ((x & 3) + 4 * (y & 3) + 16 * (z & 3));
          bricks[pack(bx, by, bz)] |= mask;
        }
  }
  return bricks;
}

// The memory a reconstruction needs, from the size of the finest band, counted in its bricks so
// that the count costs little even where the real thing would not fit. Everything a finest node
// brings (maps, values, 27 neighbours and coefficients, the solver's vectors, the coarser
// depths, the extraction's cells) came to 500-570 bytes measured on the bunny at depths 8 and
// 9; 600 keeps to the safe side.
double estimate_memory(const KeyMap<std::uint64_t>& finest_bricks, std::size_t samples) {
  double nodes = 0.0;
  for (const auto& [k, mask] : finest_bricks) nodes += __builtin_popcountll(mask);
  return nodes * 600.0 + static_cast<double>(samples) * 160.0;
}

double estimate_memory(const std::vector<Sample>& samples, int depth) {
  return estimate_memory(band_bricks(samples, depth), samples.size());
}

std::vector<Sample> make_samples(const std::vector<Eigen::Vector3d>& points, const std::vector<Eigen::Vector3d>& normals,
                                 const std::vector<double>& spacing, const Frame& frame, double samples_per_node,
                                 int depth) {
  std::vector<Sample> out(points.size());
  for (std::size_t i = 0; i < points.size(); ++i) {
    const double s = spacing[i] / frame.size;
    // Duplicate points have no spacing of their own; a tenth of a finest cell keeps them
    // counted without letting them dominate.
    const double area_edge = std::max(s, 0.1 * std::ldexp(1.0, -depth));
    out[i] = {(points[i] - frame.corner) / frame.size, normals[i], area_edge * area_edge,
              splat_depth(s, samples_per_node, depth)};
  }
  return out;
}

// The two-scale relation of the hats (a coarse hat is the fine hats weighted 1/2, 1, 1/2): calls
// f(x, y, z) for the coarser nodes a node lies between, one along an axis where its coordinate
// is even and two where it is odd, x outermost (a fixed order, so that a node two cells share
// sums alike in both); returns how many, each weighing 1 / that.
template <typename F>
int for_each_parent(int x, int y, int z, F&& f) {
  const int xs[2] = {x >> 1, (x + 1) >> 1}, ys[2] = {y >> 1, (y + 1) >> 1}, zs[2] = {z >> 1, (z + 1) >> 1};
  const int nx = (x & 1) + 1, ny = (y & 1) + 1, nz = (z & 1) + 1;
  for (int a = 0; a < nx; ++a)
    for (int b = 0; b < ny; ++b)
      for (int c = 0; c < nz; ++c) f(xs[a], ys[b], zs[c]);
  return nx * ny * nz;
}

double value_at(const std::vector<Level>& levels, std::size_t li, int x, int y, int z);

// chi at a node of level `li` (li > 0) from the coarser depth alone: the trilinear interpolation
// of the coarser nodes around it, which is what the coarser hat basis equals there.
double from_coarser(const std::vector<Level>& levels, std::size_t li, int x, int y, int z) {
  // Spelled out rather than through for_each_parent: this recursion is the hot path of the
  // start values, and through the lambda the solving phase measured 30 % slower (bunny, depth 8).
  const int xs[2] = {x >> 1, (x + 1) >> 1}, ys[2] = {y >> 1, (y + 1) >> 1}, zs[2] = {z >> 1, (z + 1) >> 1};
  const int nx = (x & 1) + 1, ny = (y & 1) + 1, nz = (z & 1) + 1;
  double sum = 0.0;
  for (int a = 0; a < nx; ++a)
    for (int b = 0; b < ny; ++b)
      for (int c = 0; c < nz; ++c) sum += value_at(levels, li - 1, xs[a], ys[b], zs[c]);
  return sum / (nx * ny * nz);
}

// The value of chi at a node of level `li` (index into `levels`): its own where it has one, else
// from the coarser depth. The base level holds every node (a Dirichlet boundary's are 0).
double value_at(const std::vector<Level>& levels, std::size_t li, int x, int y, int z) {
  const Level& level = levels[li];
  const auto it = level.slot.find(pack(x, y, z));
  if (it != level.slot.end()) return level.x[it->second];
  return li == 0 ? 0.0 : from_coarser(levels, li, x, y, z);
}

// W_l at a node: the splats of depth l there plus W_{l-1} interpolated (the two-scale
// relation). A level's own slots have it
// stored once their level is set up; other nodes are worked out from the coarser depths.
Eigen::Vector3d carried_field(const std::vector<Level>& levels, const std::vector<KeyMap<Eigen::Vector3d>>& field,
                              std::size_t li, int x, int y, int z, bool stored = true) {
  const Key k = pack(x, y, z);
  if (stored) {
    const auto at = levels[li].slot.find(k);
    if (at != levels[li].slot.end() && at->second < levels[li].w.size()) return levels[li].w[at->second];
  }
  Eigen::Vector3d w = Eigen::Vector3d::Zero();
  const auto own = field[li].find(k);
  if (own != field[li].end()) w = own->second;
  if (li > 0) {
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    const int count = for_each_parent(x, y, z, [&](int px, int py, int pz) {
      sum += carried_field(levels, field, li - 1, px, py, pz);
    });
    w += sum / count;
  }
  return w;
}

// Jacobi-preconditioned conjugate gradients on the rows of one level, started from x.
struct Rows {
  std::vector<std::array<std::int32_t, 27>> neighbour;  // slot, or -1 outside the grid
  std::vector<std::array<float, 27>> coef;
};

PoissonDepthReport solve_level(Level& level, const Rows& rows, const std::vector<double>& rhs,
                               const ScreenedPoissonOptions& options, int max_iterations,
                               ProgressReporter& progress, double done, double share) {
  const std::size_t m = level.unknowns;
  PoissonDepthReport report;
  report.depth = level.depth;
  report.unknowns = m;
  if (m == 0) {
    report.converged = true;
    return report;
  }
  // The fixed nodes enter through rhs; the unknowns' part of A is applied here.
  const auto apply = [&](const std::vector<double>& v, std::vector<double>& out) {
#pragma omp parallel for schedule(static)
    for (std::size_t i = 0; i < m; ++i) {
      double sum = 0.0;
      const auto& nb = rows.neighbour[i];
      const auto& cf = rows.coef[i];
      for (int k = 0; k < 27; ++k) {
        const std::int32_t j = nb[k];
        if (j >= 0 && static_cast<std::size_t>(j) < m) sum += static_cast<double>(cf[k]) * v[static_cast<std::size_t>(j)];
      }
      out[i] = sum;
    }
  };
  std::vector<double> x(level.x.begin(), level.x.begin() + static_cast<std::ptrdiff_t>(m));
  std::vector<double> r(m), z(m), p(m), ap(m), inv_diag(m);
  for (std::size_t i = 0; i < m; ++i) inv_diag[i] = 1.0 / static_cast<double>(rows.coef[i][13]);
  apply(x, ap);
  double rhs_norm = 0.0, rz = 0.0, r_norm = 0.0;
  for (std::size_t i = 0; i < m; ++i) {
    r[i] = rhs[i] - ap[i];
    z[i] = r[i] * inv_diag[i];
    p[i] = z[i];
    rz += r[i] * z[i];
    rhs_norm += rhs[i] * rhs[i];
    r_norm += r[i] * r[i];
  }
  rhs_norm = std::sqrt(rhs_norm);
  const double scale = rhs_norm > 0.0 ? rhs_norm : 1.0;
  int it = 0;
  double relative = std::sqrt(r_norm) / scale;
  while (relative > options.tolerance && it < max_iterations) {
    apply(p, ap);
    double pap = 0.0;
    for (std::size_t i = 0; i < m; ++i) pap += p[i] * ap[i];
    if (!(pap > 0.0)) break;  // A is positive definite; a breakdown means round-off has won
    const double step = rz / pap;
    double rz_next = 0.0;
    r_norm = 0.0;
    for (std::size_t i = 0; i < m; ++i) {
      x[i] += step * p[i];
      r[i] -= step * ap[i];
      z[i] = r[i] * inv_diag[i];
      rz_next += r[i] * z[i];
      r_norm += r[i] * r[i];
    }
    const double beta = rz_next / rz;
    rz = rz_next;
    for (std::size_t i = 0; i < m; ++i) p[i] = z[i] + beta * p[i];
    ++it;
    relative = std::sqrt(r_norm) / scale;
    // Esc reaches the solver between iterations (the reporter calls back at most every 50 ms).
    progress.update(done + share * std::min(1.0, static_cast<double>(it) / max_iterations));
  }
  std::copy(x.begin(), x.end(), level.x.begin());
  report.iterations = it;
  report.relative_residual = relative;
  report.converged = relative <= options.tolerance;
  return report;
}

// One cell of the extraction, by its lowest corner at its depth, with its corner values in the
// order (c & 1, c >> 1 & 1, c >> 2 & 1).
struct Cell {
  std::array<int, 3> at;
  std::array<double, 8> v;
};

// The share of neighbouring points (8 nearest, on a sample of the cloud) whose normals point
// against each other: near 0 for consistently oriented normals, near 1/2 for random signs.
double normal_disagreement(const PointCloud& cloud) {
  const KdTree tree(cloud.points);
  const std::size_t step = std::max<std::size_t>(1, cloud.size() / 20000);
  std::size_t pairs = 0, against = 0;
  std::array<std::uint32_t, 9> index{};
  std::array<float, 9> d2{};
  for (std::size_t i = 0; i < cloud.size(); i += step) {
    const std::size_t found = tree.knn(cloud.points[i], 9, index.data(), d2.data());
    for (std::size_t k = 1; k < found; ++k) {
      ++pairs;
      if (cloud.normals[i].dot(cloud.normals[index[k]]) < 0.0f) ++against;
    }
  }
  return pairs ? static_cast<double>(against) / static_cast<double>(pairs) : 0.0;
}

}  // namespace

double screened_poisson_memory(const PointCloud& cloud, int depth, double samples_per_node, double scale) {
  if (cloud.size() < 2) return 0.0;
  std::vector<Eigen::Vector3d> points(cloud.size()), normals(cloud.size(), Eigen::Vector3d::Zero());
  for (std::size_t i = 0; i < cloud.size(); ++i) points[i] = cloud.points[i].cast<double>();
  const Buffer<float> s = local_spacing(cloud);
  const std::vector<double> spacing(s.begin(), s.end());
  const Frame frame = frame_of(points, scale);
  return estimate_memory(make_samples(points, normals, spacing, frame, samples_per_node, depth), depth);
}

TriangleMesh screened_poisson(const PointCloud& input, const ScreenedPoissonOptions& options,
                              ScreenedPoissonReport& report, const ProgressCallback& progress) {
  const auto start = std::chrono::steady_clock::now();
  report = {};
  input.check_consistent();
  const int depth = options.depth;
  if (depth < 2 || depth > kMaxDepth) {
    throw std::invalid_argument("screened Poisson depth must be 2 to " + std::to_string(kMaxDepth) + ", not " +
                                std::to_string(depth));
  }
  if (!(options.samples_per_node > 0.0) || !(options.screening >= 0.0) || !(options.scale >= 1.0) ||
      options.max_iterations < 1 || !(options.tolerance > 0.0) || options.colour_neighbours < 1) {
    throw std::invalid_argument(
        "screened Poisson options: samples per node must be > 0, screening >= 0, scale >= 1, "
        "iterations >= 1, tolerance > 0 and colour neighbours >= 1");
  }
  ProgressReporter reporter(progress);
  auto last = start;
  const auto lap = [&last] {
    const auto now = std::chrono::steady_clock::now();
    const double ms = std::chrono::duration<double, std::milli>(now - last).count();
    last = now;
    return ms;
  };

  // Normals: the cloud's where every point has one, else PCA normals, propagated.
  PointCloud estimated;
  const PointCloud* cloud = &input;
  const auto estimate = [&] {
    estimated = input;
    preprocess::NormalOptions o;
    o.orientation = preprocess::NormalOrientation::kPropagate;
    preprocess::estimate_normals(estimated, o);
    cloud = &estimated;
    report.normals_estimated = true;
  };
  bool complete = input.has_normals();
  if (complete) {
    for (const auto& n : input.normals) complete = complete && n.squaredNorm() > 0.5f;
  }
  if (!complete && input.size() >= 3) estimate();
  if (!report.normals_estimated && input.size() >= 32) {
    // Normals that disagree with their neighbours' (half of them flipped, say) would turn the
    // indicator inside out in patches; such a cloud gets propagated normals instead.
    const double disagree = normal_disagreement(input);
    if (disagree > 0.2) {
      estimate();
      report.normals_reoriented = true;
    }
  }
  std::vector<Eigen::Vector3d> points, normals;
  points.reserve(cloud->size());
  normals.reserve(cloud->size());
  for (std::size_t i = 0; i < cloud->size() && cloud->has_normals(); ++i) {
    const Eigen::Vector3f& n = cloud->normals[i];
    if (n.squaredNorm() < 0.5f) continue;  // a degenerate neighbourhood: no direction to give
    if (!cloud->points[i].allFinite() || !n.allFinite()) continue;  // no place to put it
    points.push_back(cloud->points[i].cast<double>());
    normals.push_back(n.cast<double>().normalized());
  }
  report.points_used = points.size();
  if (points.size() < 32) {
    throw std::invalid_argument("screened Poisson needs at least 32 points with normals; the cloud has " +
                                std::to_string(points.size()) + " of " + std::to_string(input.size()) +
                                " points with one");
  }
  // Points on a plane (or a line) enclose nothing: the indicator has no inside to find.
  {
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (const auto& p : points) mean += p;
    mean /= static_cast<double>(points.size());
    Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
    for (const auto& p : points) cov += (p - mean) * (p - mean).transpose();
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov / static_cast<double>(points.size()));
    const auto ev = eig.eigenvalues();
    if (!(ev[2] > 0.0) || std::sqrt(std::max(ev[0], 0.0)) < 1e-4 * std::sqrt(ev[2])) {
      throw std::invalid_argument(
          "the points lie on a plane or a line, so a closed surface cannot be fitted round them; "
          "use --method terrain for flat ground");
    }
  }

  const Frame frame = frame_of(points, options.scale);
  // The points used, as floats, with their local spacing; their KD-tree serves the trimming
  // and, when every point of the cloud was used, the colours too.
  PointCloud used;
  used.points.resize(points.size());
  for (std::size_t i = 0; i < points.size(); ++i) used.points[i] = points[i].cast<float>();
  const Buffer<float> used_spacing = local_spacing(used);
  const std::vector<double> spacing(used_spacing.begin(), used_spacing.end());
  const std::vector<Sample> samples = make_samples(points, normals, spacing, frame, options.samples_per_node, depth);
  report.cell_size_m = frame.size * std::ldexp(1.0, -depth);
  // The finest band's bricks: the memory estimate now, the finest depth's unknowns later.
  KeyMap<std::uint64_t> finest_bricks = band_bricks(samples, depth);
  report.estimated_memory_bytes = estimate_memory(finest_bricks, samples.size());
  const double budget = options.max_memory_bytes > 0.0 ? options.max_memory_bytes : 0.8 * available_memory();
  if (report.estimated_memory_bytes > budget) {
    int fits = depth;
    while (fits > 2 && estimate_memory(samples, fits) > budget) --fits;
    throw Error("screened Poisson at depth " + std::to_string(depth) + " would need about " +
                std::to_string(static_cast<long long>(report.estimated_memory_bytes / 1048576.0)) +
                " MiB and " + std::to_string(static_cast<long long>(budget / 1048576.0)) +
                " MiB are available; use --depth " + std::to_string(fits) + " or less, or thin the cloud");
  }
  report.phase_ms.push_back({"normals and spacing", lap()});
  reporter.update(0.05);

  const int base = std::min(kBaseDepth, depth);
  const std::size_t level_count = static_cast<std::size_t>(depth - base + 1);

  // The nodes each depth above the base solves for: the corners of the cells that hold points
  // and one ring round them (where b lives), as an octree refined round every sample.
  std::vector<std::vector<Key>> band(level_count);
  for (std::size_t li = 1; li < level_count; ++li) {
    const KeyMap<std::uint64_t> bricks =
        li + 1 == level_count ? std::move(finest_bricks) : band_bricks(samples, base + static_cast<int>(li));
    std::vector<std::pair<Key, std::uint64_t>> sorted(bricks.begin(), bricks.end());
    // Brick by brick in a fixed order (the same answer every run), which also keeps the nodes
    // of a neighbourhood close together in memory for the solver.
    std::sort(sorted.begin(), sorted.end());
    std::size_t count = 0;
    for (const auto& [k, mask] : sorted) count += static_cast<std::size_t>(__builtin_popcountll(mask));
    band[li].reserve(count);
    for (const auto& [k, mask] : sorted) {
      const auto b = unpack(k);
      for (std::uint64_t bits = mask; bits != 0; bits &= bits - 1) {
        const int bit = __builtin_ctzll(bits);
        band[li].push_back(pack(4 * b[0] + (bit & 3), 4 * b[1] + ((bit >> 2) & 3), 4 * b[2] + (bit >> 4)));
      }
    }
  }

  // V: each point's inward normal times its area, splatted at its own depth into the hat basis
  // (coefficient = a_p n_p B_j(p) / int B_j).
  std::vector<KeyMap<Eigen::Vector3d>> field(level_count);
  for (const auto& s : samples) {
    const std::size_t li = static_cast<std::size_t>(s.depth - base);
    const int n = 1 << s.depth;
    const double h3 = std::pow(1.0 / n, 3);
    const auto cw = cell_weights(s.q, n);
    for (int c = 0; c < 8; ++c) {
      const Key k = pack(cw.cell[0] + (c & 1), cw.cell[1] + ((c >> 1) & 1), cw.cell[2] + ((c >> 2) & 1));
      field[li].try_emplace(k, Eigen::Vector3d::Zero()).first.value() -= s.n * (s.area * cw.w[c] / h3);
    }
  }

  // b_i = int V . grad B_i at every depth. With W_l the splats of depths <= l carried to depth l
  // by the two-scale relation of the hats (a coarse hat is the fine hats weighted 1/2, 1, 1/2)
  // and G_l the stencil int B_j grad B_i, b_l = G_l W_l + R_l, where R_l = P^T (G_{l+1} V_{l+1} +
  // R_{l+1}) brings in the finer splats by the transpose of that relation: exactly the b of the
  // finest depth restricted, without carrying coarse splats to depths that do not need them.
  const auto stencil = [](int ex, int ey, int ez, int n) {
    // int B_{i+e} grad B_i: along an axis -e / 2, across it the mass (2h/3, or h/6 one off).
    const double h = 1.0 / n, m0 = 2.0 * h / 3.0, m1 = h / 6.0;
    const double mx = ex ? m1 : m0, my = ey ? m1 : m0, mz = ez ? m1 : m0;
    return Eigen::Vector3d(-0.5 * ex * my * mz, -0.5 * ey * mx * mz, -0.5 * ez * mx * my);
  };
  std::vector<KeyMap<double>> rhs_field(level_count);
  for (std::size_t li = level_count - 1; li > 0; --li) {
    // F = G_l V_l + R_l, then R_{l-1} = P^T F.
    const int n = 1 << (base + static_cast<int>(li));
    KeyMap<double> f = rhs_field[li];
    for (const auto& [k, v] : field[li]) {
      const auto j = unpack(k);
      for (int ez = -1; ez <= 1; ++ez)
        for (int ey = -1; ey <= 1; ++ey)
          for (int ex = -1; ex <= 1; ++ex) {
            const int x = j[0] - ex, y = j[1] - ey, z = j[2] - ez;
            if (x < 0 || y < 0 || z < 0 || x > n || y > n || z > n) continue;
            f[pack(x, y, z)] += stencil(ex, ey, ez, n).dot(v);
          }
    }
    const int coarse_n = n / 2;
    for (const auto& [k, b] : f) {
      const auto c = unpack(k);
      const int nx = (c[0] & 1) + 1, ny = (c[1] & 1) + 1, nz = (c[2] & 1) + 1;
      const double w = 1.0 / (nx * ny * nz);
      for_each_parent(c[0], c[1], c[2], [&](int px, int py, int pz) {
        if (px <= coarse_n && py <= coarse_n && pz <= coarse_n) rhs_field[li - 1][pack(px, py, pz)] += w * b;
      });
    }
  }
  report.phase_ms.push_back({"splatting", lap()});
  reporter.update(0.15);

  // The cascade, coarse to fine.
  const bool dirichlet = options.boundary == PoissonBoundary::kDirichlet;
  std::vector<Level> levels(level_count);
  std::vector<BrickIndex> unknown_index(level_count);  // the unknowns of each depth but the base
  std::vector<char> by_brick(level_count, 0);
  report.converged = true;
  for (std::size_t li = 0; li < level_count; ++li) {
    Level& level = levels[li];
    level.depth = base + static_cast<int>(li);
    level.n = 1 << level.depth;
    const int n = level.n;
    const double h = 1.0 / n;
    const auto on_boundary = [n](int x, int y, int z) {
      return x == 0 || y == 0 || z == 0 || x == n || y == n || z == n;
    };
    const auto start_value = [&](int x, int y, int z) {
      return li == 0 ? 0.0 : from_coarser(levels, li, x, y, z);
    };
    // Unknowns: every node at the base (but a Dirichlet boundary), else the band.
    if (li == 0) {
      for (int z = 0; z <= n; ++z)
        for (int y = 0; y <= n; ++y)
          for (int x = 0; x <= n; ++x) {
            if (!(dirichlet && on_boundary(x, y, z))) level.add(pack(x, y, z), 0.0);
          }
    } else {
      level.keys.reserve(band[li].size() * 3 / 2);
      level.x.reserve(band[li].size() * 3 / 2);
      for (Key k : band[li]) {
        const auto c = unpack(k);
        if (!(dirichlet && on_boundary(c[0], c[1], c[2]))) level.add(k, 0.0);
      }
      std::vector<Key>().swap(band[li]);
    }
    level.unknowns = level.keys.size();
    const std::size_t m = level.unknowns;

    // Rows: the 27 neighbours and the stiffness of each. The neighbours outside the unknowns
    // (the fixed ring) are gathered first, in parallel, then added in one sorted pass, so the
    // slots are the same on any number of threads.
    Rows rows;
    rows.neighbour.resize(m);
    rows.coef.resize(m);
    constexpr std::int32_t kMissing = -2;
    constexpr std::size_t kRowGrain = 4096;
    std::vector<std::vector<Key>> missing((m + kRowGrain - 1) / kRowGrain);
    BrickIndex& unknowns = unknown_index[li];
    by_brick[li] = li > 0 && unknowns.build(level.keys, m);
    parallel_for(m, kRowGrain, [&](std::size_t begin, std::size_t end) {
      auto& ring = missing[begin / kRowGrain];
      BrickIndex::Cache cache;
      for (std::size_t i = begin; i < end; ++i) {
        const auto c = unpack(level.keys[i]);
        for (int ez = -1; ez <= 1; ++ez)
          for (int ey = -1; ey <= 1; ++ey)
            for (int ex = -1; ex <= 1; ++ex) {
              const auto k = static_cast<std::size_t>(offset_index(ex, ey, ez));
              const int x = c[0] + ex, y = c[1] + ey, z = c[2] + ez;
              if (x < 0 || y < 0 || z < 0 || x > n || y > n || z > n) {
                rows.neighbour[i][k] = -1;
                rows.coef[i][k] = 0.0f;
                continue;
              }
              std::int64_t slot = -1;
              if (by_brick[li]) {
                slot = unknowns.find(x, y, z, cache);
              } else {
                const auto it = level.slot.find(pack(x, y, z));
                if (it != level.slot.end()) slot = it->second;
              }
              if (slot >= 0) {
                rows.neighbour[i][k] = static_cast<std::int32_t>(slot);
              } else {
                rows.neighbour[i][k] = kMissing;
                ring.push_back(pack(x, y, z));
              }
              const double mx = mass_1d(c[0], ex, n, h), my = mass_1d(c[1], ey, n, h), mz = mass_1d(c[2], ez, n, h);
              rows.coef[i][k] = static_cast<float>(stiffness_1d(c[0], ex, n, h) * my * mz +
                                                   mx * stiffness_1d(c[1], ey, n, h) * mz +
                                                   mx * my * stiffness_1d(c[2], ez, n, h));
            }
      }
      // A ring node is the neighbour of several unknowns: each chunk keeps it once.
      std::sort(ring.begin(), ring.end());
      ring.erase(std::unique(ring.begin(), ring.end()), ring.end());
    });
    {
      std::vector<Key> ring;
      for (auto& part : missing) {
        ring.insert(ring.end(), part.begin(), part.end());
        std::vector<Key>().swap(part);
      }
      std::sort(ring.begin(), ring.end());
      ring.erase(std::unique(ring.begin(), ring.end()), ring.end());
      for (Key k : ring) level.add(k, 0.0);
    }
    // Start values: the coarser solution at every slot (the unknowns' first guess, the fixed
    // ring's value), 0 on a Dirichlet boundary.
    parallel_for(level.keys.size(), 4096, [&](std::size_t begin, std::size_t end) {
      for (std::size_t i = begin; i < end; ++i) {
        const auto c = unpack(level.keys[i]);
        level.x[i] = (dirichlet && on_boundary(c[0], c[1], c[2])) ? 0.0 : start_value(c[0], c[1], c[2]);
      }
    });
    parallel_for(m, kRowGrain, [&](std::size_t begin, std::size_t end) {
      for (std::size_t i = begin; i < end; ++i) {
        const auto c = unpack(level.keys[i]);
        for (std::size_t k = 0; k < 27; ++k) {
          if (rows.neighbour[i][k] != kMissing) continue;
          const int ex = static_cast<int>(k % 3) - 1, ey = static_cast<int>(k / 3 % 3) - 1, ez = static_cast<int>(k / 9) - 1;
          rows.neighbour[i][k] = static_cast<std::int32_t>(level.slot.find(pack(c[0] + ex, c[1] + ey, c[2] + ez))->second);
        }
      }
    });
    std::vector<double> rhs(m, 0.0);
    for (std::size_t i = 0; i < m; ++i) {
      const auto it = rhs_field[li].find(level.keys[i]);
      if (it != rhs_field[li].end()) rhs[i] = it->second;
    }
    KeyMap<double>().swap(rhs_field[li]);
    // b's G_l W_l part, through the rows' neighbours: W at every slot (unknown or fixed ring)
    // first, then the 27-point stencil int B_{i+e} grad B_i applied.
    {
      std::vector<Eigen::Vector3d> w(level.keys.size());
      parallel_for(level.keys.size(), 4096, [&](std::size_t begin, std::size_t end) {
        for (std::size_t i = begin; i < end; ++i) {
          const auto c = unpack(level.keys[i]);
          w[i] = carried_field(levels, field, li, c[0], c[1], c[2], false);
        }
      });
      level.w = std::move(w);
    }
    {
      std::array<Eigen::Vector3d, 27> gradient;
      const double m0 = 2.0 * h / 3.0, m1 = h / 6.0;
      for (int ez = -1; ez <= 1; ++ez)
        for (int ey = -1; ey <= 1; ++ey)
          for (int ex = -1; ex <= 1; ++ex) {
            const double mx = ex ? m1 : m0, my = ey ? m1 : m0, mz = ez ? m1 : m0;
            gradient[static_cast<std::size_t>(offset_index(ex, ey, ez))] =
                Eigen::Vector3d(-0.5 * ex * my * mz, -0.5 * ey * mx * mz, -0.5 * ez * mx * my);
          }
      parallel_for(m, 4096, [&](std::size_t begin, std::size_t end) {
        for (std::size_t i = begin; i < end; ++i) {
          double b = 0.0;
          for (std::size_t k = 0; k < 27; ++k) {
            const std::int32_t j = rows.neighbour[i][k];
            if (j >= 0) b += gradient[k].dot(level.w[static_cast<std::size_t>(j)]);
          }
          rhs[i] += b;
        }
      });
    }

    // Screening (Eq. 4's second term) at this depth's basis: the weight grows as 2^d, as in
    // Kazhdan & Hoppe, so the balance with the gradient term is the same at every depth.
    if (options.screening > 0.0) {
      const double alpha = options.screening * n;
      for (const auto& s : samples) {
        const auto cw = cell_weights(s.q, n);
        std::array<std::int64_t, 8> row{};
        for (int c = 0; c < 8; ++c) {
          const auto it = level.slot.find(pack(cw.cell[0] + (c & 1), cw.cell[1] + ((c >> 1) & 1), cw.cell[2] + ((c >> 2) & 1)));
          row[static_cast<std::size_t>(c)] =
              (it != level.slot.end() && it->second < m) ? static_cast<std::int64_t>(it->second) : -1;
        }
        for (int a = 0; a < 8; ++a) {
          const std::int64_t i = row[static_cast<std::size_t>(a)];
          if (i < 0) continue;
          const double wa = alpha * s.area * cw.w[static_cast<std::size_t>(a)];
          rhs[static_cast<std::size_t>(i)] += wa * 0.5;
          for (int b = 0; b < 8; ++b) {
            const int k = offset_index((b & 1) - (a & 1), ((b >> 1) & 1) - ((a >> 1) & 1), ((b >> 2) & 1) - ((a >> 2) & 1));
            const double add = wa * cw.w[static_cast<std::size_t>(b)];
            auto& coef = rows.coef[static_cast<std::size_t>(i)][static_cast<std::size_t>(k)];
            coef = static_cast<float>(coef + add);
          }
        }
      }
    }
    // The fixed neighbours' part of every row moves to the right-hand side.
    for (std::size_t i = 0; i < m; ++i) {
      for (int k = 0; k < 27; ++k) {
        const std::int32_t j = rows.neighbour[i][static_cast<std::size_t>(k)];
        if (j >= 0 && static_cast<std::size_t>(j) >= m) {
          rhs[i] -= static_cast<double>(rows.coef[i][static_cast<std::size_t>(k)]) * level.x[static_cast<std::size_t>(j)];
        }
      }
    }
    // The base is solved from nothing and is small; finer depths start close to their answer.
    const int iterations = li == 0 ? std::max(options.max_iterations, 4 * n) : options.max_iterations;
    const double done = 0.15 + 0.55 * static_cast<double>(li) / static_cast<double>(level_count);
    PoissonDepthReport depth_report =
        solve_level(level, rows, rhs, options, iterations, reporter, done, 0.55 / static_cast<double>(level_count));
    report.converged = report.converged && depth_report.converged;
    report.depths.push_back(depth_report);
    reporter.update(0.15 + 0.55 * static_cast<double>(li + 1) / static_cast<double>(level_count));
  }

  std::vector<KeyMap<Eigen::Vector3d>>().swap(field);
  for (auto& level : levels) std::vector<Eigen::Vector3d>().swap(level.w);
  report.phase_ms.push_back({"solving", lap()});

  // The iso-value: the area-weighted mean of chi at the points (Kazhdan & Hoppe).
  const Level& finest = levels.back();
  const int n = finest.n;
  {
    double sum = 0.0, weight = 0.0;
    for (const auto& s : samples) {
      const auto cw = cell_weights(s.q, n);
      double v = 0.0;
      for (int c = 0; c < 8; ++c) {
        v += cw.w[static_cast<std::size_t>(c)] *
             value_at(levels, level_count - 1, cw.cell[0] + (c & 1), cw.cell[1] + ((c >> 1) & 1), cw.cell[2] + ((c >> 2) & 1));
      }
      sum += s.area * v;
      weight += s.area;
    }
    report.iso_value = sum / weight;
  }
  const double iso = report.iso_value;
  // Far outside the data chi should be below the iso-value. When all eight corners of the cube
  // are above it, every normal pointed inward: the surface is right, only its faces turn round.
  {
    int inside = 0;
    const int bn = levels.front().n;
    for (int c = 0; c < 8; ++c) {
      inside += value_at(levels, 0, (c & 1) * bn, ((c >> 1) & 1) * bn, ((c >> 2) & 1) * bn) > iso;
    }
    report.inward_normals_flipped = inside == 8;
  }

  // Cells that hold a finer depth's unknowns are where chi is not the trilinear interpolation
  // of their corners, so they are opened whatever their corners say; any other cell holds the
  // surface only if its corners straddle the iso-value.
  std::vector<KeySet> refined(level_count);
  for (std::size_t li = level_count - 1; li > 0; --li) {
    const Level& level = levels[li];
    for (std::size_t i = 0; i < level.unknowns; ++i) {
      const auto c = unpack(level.keys[i]);
      const int coarse_n = level.n / 2;
      const int x0 = (c[0] - 1) >> 1, y0 = (c[1] - 1) >> 1, z0 = (c[2] - 1) >> 1;
      const int x1 = c[0] >> 1, y1 = c[1] >> 1, z1 = c[2] >> 1;
      for (int x = std::max(x0, 0); x <= std::min(x1, coarse_n - 1); ++x)
        for (int y = std::max(y0, 0); y <= std::min(y1, coarse_n - 1); ++y)
          for (int z = std::max(z0, 0); z <= std::min(z1, coarse_n - 1); ++z) refined[li - 1].insert(pack(x, y, z));
    }
    if (li + 1 < level_count) {
      for (Key k : refined[li]) {
        const auto c = unpack(k);
        refined[li - 1].insert(pack(c[0] >> 1, c[1] >> 1, c[2] >> 1));
      }
    }
  }

  std::vector<Cell> cells;
  {
    const Level& b = levels.front();
    const int bn = b.n;
    const auto node_value = [&](int x, int y, int z) { return value_at(levels, 0, x, y, z); };
    for (int z = 0; z < bn; ++z)
      for (int y = 0; y < bn; ++y)
        for (int x = 0; x < bn; ++x) {
          Cell cell{{x, y, z}, {}};
          for (int c = 0; c < 8; ++c) cell.v[static_cast<std::size_t>(c)] = node_value(x + (c & 1), y + ((c >> 1) & 1), z + ((c >> 2) & 1));
          cells.push_back(cell);
        }
  }
  const auto straddles = [iso](const Cell& cell) {
    bool below = false, above = false;
    for (double v : cell.v) (v < iso ? below : above) = true;
    return below && above;
  };
  for (std::size_t li = 0; li + 1 < level_count; ++li) {
    const Level& child_level = levels[li + 1];
    const BrickIndex& child_index = unknown_index[li + 1];
    const bool child_brick = by_brick[li + 1] != 0;
    // Outputs by chunk, joined in chunk order: the same cells in the same order on any number
    // of threads, so the mesh is the same too.
    constexpr std::size_t kCellGrain = 1024;
    std::vector<std::vector<Cell>> parts((cells.size() + kCellGrain - 1) / kCellGrain);
    parallel_for(cells.size(), kCellGrain, [&](std::size_t begin, std::size_t end) {
      auto& out = parts[begin / kCellGrain];
      BrickIndex::Cache cache;
      for (std::size_t ci = begin; ci < end; ++ci) {
        const Cell& cell = cells[ci];
        if (!straddles(cell) && !refined[li].count(pack(cell.at[0], cell.at[1], cell.at[2]))) continue;
        // The 27 nodes of the children: their own value where the finer depth has one, else the
        // trilinear interpolation of this cell's corners, summed in one fixed order so that a
        // node shared with a neighbouring cell gets the same value bit for bit.
        std::array<double, 27> v{};
        for (int oz = 0; oz < 3; ++oz)
          for (int oy = 0; oy < 3; ++oy)
            for (int ox = 0; ox < 3; ++ox) {
              const int x = 2 * cell.at[0] + ox, y = 2 * cell.at[1] + oy, z = 2 * cell.at[2] + oz;
              // Only the unknowns differ from the interpolation: the fixed ring was set to it.
              std::int64_t slot = -1;
              if (child_brick) {
                slot = child_index.find(x, y, z, cache);
              } else {
                const auto it = child_level.slot.find(pack(x, y, z));
                if (it != child_level.slot.end() && it->second < child_level.unknowns) slot = it->second;
              }
              double value;
              if (slot >= 0) {
                value = child_level.x[static_cast<std::size_t>(slot)];
              } else {
                // The offsets within the cell have the same parents as the grid's nodes: the
                // cell's corners.
                double sum = 0.0;
                const int count = for_each_parent(ox, oy, oz, [&](int px, int py, int pz) {
                  sum += cell.v[static_cast<std::size_t>(px + 2 * py + 4 * pz)];
                });
                value = sum / count;
              }
              v[static_cast<std::size_t>(ox + 3 * oy + 9 * oz)] = value;
            }
        for (int c = 0; c < 8; ++c) {
          const int cx = c & 1, cy = (c >> 1) & 1, cz = (c >> 2) & 1;
          Cell child{{2 * cell.at[0] + cx, 2 * cell.at[1] + cy, 2 * cell.at[2] + cz}, {}};
          for (int k = 0; k < 8; ++k) {
            child.v[static_cast<std::size_t>(k)] =
                v[static_cast<std::size_t>((cx + (k & 1)) + 3 * (cy + ((k >> 1) & 1)) + 9 * (cz + ((k >> 2) & 1)))];
          }
          out.push_back(child);
        }
      }
    });
    cells.clear();
    for (auto& part : parts) cells.insert(cells.end(), part.begin(), part.end());
  }
  reporter.update(0.8);

  // Marching cubes on the finest cells, by PCL's tables (Lorensen & Cline 1987, Bourke's
  // tables). PCL numbers the corners 0 (0,0,0), 1 (1,0,0), 2 (1,0,1), 3 (0,0,1), 4 (0,1,0),
  // 5 (1,1,0), 6 (1,1,1), 7 (0,1,1). A vertex is named by its edge: lower node * 3 + axis.
  static constexpr int kPclCorner[8][3] = {{0, 0, 0}, {1, 0, 0}, {1, 0, 1}, {0, 0, 1},
                                           {0, 1, 0}, {1, 1, 0}, {1, 1, 1}, {0, 1, 1}};
  static constexpr int kEdge[12][2] = {{0, 1}, {1, 2}, {2, 3}, {3, 0}, {4, 5}, {5, 6},
                                       {6, 7}, {7, 4}, {0, 4}, {1, 5}, {2, 6}, {3, 7}};
  struct EdgeVertex {
    Key key;
    float t;
  };
  constexpr std::size_t kMarchGrain = 4096;
  const std::size_t march_chunks = (cells.size() + kMarchGrain - 1) / kMarchGrain;
  std::vector<std::vector<EdgeVertex>> part_vertices(march_chunks);
  std::vector<std::vector<std::array<Key, 3>>> part_triangles(march_chunks);
  parallel_for(cells.size(), kMarchGrain, [&](std::size_t begin, std::size_t end) {
    auto& verts = part_vertices[begin / kMarchGrain];
    auto& tris = part_triangles[begin / kMarchGrain];
    for (std::size_t ci = begin; ci < end; ++ci) {
      const Cell& cell = cells[ci];
      std::array<double, 8> value{};
      int index = 0;
      for (int c = 0; c < 8; ++c) {
        const auto* o = kPclCorner[c];
        value[static_cast<std::size_t>(c)] = cell.v[static_cast<std::size_t>(o[0] + 2 * o[1] + 4 * o[2])];
        if (value[static_cast<std::size_t>(c)] < iso) index |= 1 << c;
      }
      if (pcl::edgeTable[index] == 0) continue;
      std::array<Key, 12> edge_key{};
      for (int e = 0; e < 12; ++e) {
        if (!(pcl::edgeTable[index] & (1u << e))) continue;
        int a = kEdge[e][0], b = kEdge[e][1];
        const auto* oa = kPclCorner[a];
        const auto* ob = kPclCorner[b];
        // Always from the lower end, so the two cells sharing the edge compute the same t.
        if (oa[0] + oa[1] + oa[2] > ob[0] + ob[1] + ob[2]) std::swap(a, b);
        const auto* lo = kPclCorner[a];
        const auto* hi = kPclCorner[b];
        const int axis = hi[0] != lo[0] ? 0 : (hi[1] != lo[1] ? 1 : 2);
        const double va = value[static_cast<std::size_t>(a)], vb = value[static_cast<std::size_t>(b)];
        const double t = std::clamp((iso - va) / (vb - va), 0.0, 1.0);
        const Key node = pack(cell.at[0] + lo[0], cell.at[1] + lo[1], cell.at[2] + lo[2]);
        edge_key[static_cast<std::size_t>(e)] = node * 3 + static_cast<Key>(axis);
        verts.push_back({edge_key[static_cast<std::size_t>(e)], static_cast<float>(t)});
      }
      for (int i = 0; pcl::triTable[index][i] != -1; i += 3) {
        // Bourke's triangles face the corners below the iso-value (outside, chi < iso);
        // listed as they come they wind inward, so two are swapped to face out.
        tris.push_back({edge_key[static_cast<std::size_t>(pcl::triTable[index][i])],
                        edge_key[static_cast<std::size_t>(pcl::triTable[index][i + 2])],
                        edge_key[static_cast<std::size_t>(pcl::triTable[index][i + 1])]});
      }
    }
  });
  std::vector<EdgeVertex> all_vertices;
  for (auto& part : part_vertices) {
    all_vertices.insert(all_vertices.end(), part.begin(), part.end());
    std::vector<EdgeVertex>().swap(part);
  }
  std::sort(all_vertices.begin(), all_vertices.end(), [](const EdgeVertex& a, const EdgeVertex& b) { return a.key < b.key; });
  all_vertices.erase(std::unique(all_vertices.begin(), all_vertices.end(),
                                 [](const EdgeVertex& a, const EdgeVertex& b) { return a.key == b.key; }),
                     all_vertices.end());
  const auto vertex_of = [&](Key k) {
    const auto it = std::lower_bound(all_vertices.begin(), all_vertices.end(), k,
                                     [](const EdgeVertex& v, Key key) { return v.key < key; });
    return static_cast<std::uint32_t>(it - all_vertices.begin());
  };

  TriangleMesh mesh;
  mesh.origin = input.origin;
  mesh.vertices.resize(all_vertices.size());
  const double h = 1.0 / n;
  parallel_for(all_vertices.size(), 8192, [&](std::size_t begin, std::size_t end) {
    for (std::size_t i = begin; i < end; ++i) {
      const Key node = all_vertices[i].key / 3;
      const int axis = static_cast<int>(all_vertices[i].key % 3);
      const auto c = unpack(node);
      Eigen::Vector3d q(c[0] * h, c[1] * h, c[2] * h);
      q[axis] += all_vertices[i].t * h;
      mesh.vertices[i] = (frame.corner + q * frame.size).cast<float>();
    }
  });
  for (const auto& part : part_triangles) {
    for (const auto& t : part) {
      const std::array<std::uint32_t, 3> tri{vertex_of(t[0]), vertex_of(t[1]), vertex_of(t[2])};
      if (tri[0] == tri[1] || tri[1] == tri[2] || tri[0] == tri[2]) continue;  // an edge cut at a node
      if (report.inward_normals_flipped) {
        mesh.triangles.push_back({tri[0], tri[2], tri[1]});
      } else {
        mesh.triangles.push_back(tri);
      }
    }
  }
  report.triangles_before_trim = mesh.triangles.size();
  report.phase_ms.push_back({"marching cubes", lap()});
  reporter.update(0.9);

  const KdTree tree(used.points);
  if (options.trim == PoissonTrim::kAuto && !mesh.triangles.empty()) {
    // A triangle stays if its corners and its centre all lie within twice the local point
    // spacing of the nearest point: the data's support as mesh_quality measures it, so what is
    // kept is surface the sampling explains, whatever the scan's density.
    const auto supported = [&](const Eigen::Vector3f& at) {
      const auto [i, d2] = tree.nearest(at);
      const double limit = 2.0 * spacing[i];
      return static_cast<double>(d2) <= limit * limit;
    };
    std::vector<std::uint8_t> vertex_ok(mesh.vertices.size(), 0);
    parallel_for(mesh.vertices.size(), 4096, [&](std::size_t begin, std::size_t end) {
      for (std::size_t v = begin; v < end; ++v) vertex_ok[v] = supported(mesh.vertices[v]);
    });
    std::vector<std::uint8_t> keep(mesh.triangles.size(), 0);
    parallel_for(mesh.triangles.size(), 4096, [&](std::size_t begin, std::size_t end) {
      for (std::size_t t = begin; t < end; ++t) {
        const auto& tri = mesh.triangles[t];
        if (!vertex_ok[tri[0]] || !vertex_ok[tri[1]] || !vertex_ok[tri[2]]) continue;
        keep[t] = supported((mesh.vertices[tri[0]] + mesh.vertices[tri[1]] + mesh.vertices[tri[2]]) / 3.0f);
      }
    });
    Buffer<std::array<std::uint32_t, 3>> kept;
    kept.reserve(mesh.triangles.size());
    for (std::size_t t = 0; t < mesh.triangles.size(); ++t) {
      if (keep[t]) kept.push_back(mesh.triangles[t]);
    }
    report.triangles_trimmed = mesh.triangles.size() - kept.size();
    // Drop the vertices no triangle uses any more.
    std::vector<std::uint32_t> remap(mesh.vertices.size(), UINT32_MAX);
    Buffer<Eigen::Vector3f> vertices;
    for (auto& tri : kept) {
      for (auto& v : tri) {
        if (remap[v] == UINT32_MAX) {
          remap[v] = static_cast<std::uint32_t>(vertices.size());
          vertices.push_back(mesh.vertices[v]);
        }
        v = remap[v];
      }
    }
    mesh.vertices = std::move(vertices);
    mesh.triangles = std::move(kept);
  }
  if (!mesh.triangles.empty()) {
    split_nonmanifold_vertices(mesh);
    if (points.size() == cloud->size()) {
      colour_from_cloud(mesh, *cloud, tree, used_spacing, options.colour_neighbours, cloud->has_colors());
    } else {
      colour_from_cloud(mesh, *cloud, options.colour_neighbours, cloud->has_colors());
    }
  }
  report.phase_ms.push_back({"trimming and colour", lap()});
  reporter.finish();
  report.elapsed_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  return mesh;
}

}  // namespace verdant::surface
