// SPDX-License-Identifier: GPL-3.0-or-later
// The planting layout (paper Section II.B): the inner heuristic places planting polygons on the
// scene matrix (Eqs. 8-10), plants fill them under the canopy rules of Fig. 4, species follow
// the plant-sequence score (Eqs. 11-12), and an outer particle swarm (Kennedy & Eberhart 1995)
// refines polygon positions, rotations and communities on Eq. 13 plus penalties.
#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <numeric>
#include <random>
#include <stdexcept>
#include <string>
#include <unordered_map>

#include "verdant/common/errors.hpp"
#include "verdant/layout/layout.hpp"

namespace verdant::layout {

namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kPenalty = 1000.0;  // per violated rule: a feasible layout always wins
// The terms of a plant's score (Eq. 11), each in 0..1 and lower is better: q1 the share of its
// neighbours of its own species (monotony), q2 one minus its knowledge-network score, q3 0.5
// when its polygon's community does not list it, q4 the room it leaves unused, weighted so
// that a smaller crown costs less than a species foreign to the community.
constexpr double kFitWeight = 0.25;
constexpr double kClassRatio = 0.75;
constexpr int kLookAhead = 48;

using Clock = std::chrono::steady_clock;
double ms_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

// sqrt of the sum, not std::hypot: no overflow is possible at site scales and hypot was a
// fifth of the layout's time.
double dist(Vec2 a, Vec2 b) {
  const double dx = a.x - b.x, dy = a.y - b.y;
  return std::sqrt(dx * dx + dy * dy);
}

// ---------------------------------------------------------------------------------------------
// The scoring grid: the zone raster resampled to the score cell. A coarse cell is layout area
// only when every zone cell whose centre it holds is lawn, so a polygon kept off non-layout
// coarse cells stays off non-layout zone cells.
struct Grid {
  double x0 = 0, y0 = 0, cell = 1;
  int w = 0, h = 0;
  std::vector<std::uint8_t> layout;  // 1: lawn (A)
  std::vector<float> free_m;         // distance from the cell centre to the nearest B cell
  double lawn_m2 = 0;

  bool inside(int c, int r) const { return c >= 0 && r >= 0 && c < w && r < h; }
  std::size_t index(int c, int r) const {
    return static_cast<std::size_t>(r) * static_cast<std::size_t>(w) + static_cast<std::size_t>(c);
  }
  Vec2 centre(int c, int r) const { return {x0 + (c + 0.5) * cell, y0 + (r + 0.5) * cell}; }
};

// Squared Euclidean distance transform of one line (Felzenszwalb & Huttenlocher 2012): the
// lower envelope of the parabolas rooted at each sample.
void edt_1d(const std::vector<double>& f, std::vector<double>& d, std::vector<int>& v,
            std::vector<double>& z, int n) {
  const auto at = [](const std::vector<double>& a, int i) {
    return a[static_cast<std::size_t>(i)];
  };
  int k = 0;
  v[0] = 0;
  z[0] = -kInf;
  z[1] = kInf;
  for (int q = 1; q < n; ++q) {
    const auto meet = [&](int p) {
      return ((at(f, q) + q * static_cast<double>(q)) - (at(f, p) + p * static_cast<double>(p))) /
             (2.0 * (q - p));
    };
    double s = meet(v[static_cast<std::size_t>(k)]);
    while (s <= at(z, k)) {
      --k;
      s = meet(v[static_cast<std::size_t>(k)]);
    }
    ++k;
    v[static_cast<std::size_t>(k)] = q;
    z[static_cast<std::size_t>(k)] = s;
    z[static_cast<std::size_t>(k) + 1] = kInf;
  }
  k = 0;
  for (int q = 0; q < n; ++q) {
    while (at(z, k + 1) < q) ++k;
    const int p = v[static_cast<std::size_t>(k)];
    d[static_cast<std::size_t>(q)] = (q - p) * static_cast<double>(q - p) + at(f, p);
  }
}

Grid make_grid(const ZoneRaster& zones, double cell) {
  Grid g;
  g.cell = std::max(cell, zones.cell_size_m);
  g.x0 = zones.origin_x;
  g.y0 = zones.origin_y;
  g.w = std::max(1, static_cast<int>(std::ceil(zones.width * zones.cell_size_m / g.cell)));
  g.h = std::max(1, static_cast<int>(std::ceil(zones.height * zones.cell_size_m / g.cell)));
  const std::size_t n = static_cast<std::size_t>(g.w) * static_cast<std::size_t>(g.h);
  std::vector<int> lawn(n, 0), other(n, 0);
  for (int r = 0; r < zones.height; ++r) {
    const int gr = std::min(g.h - 1, static_cast<int>((r + 0.5) * zones.cell_size_m / g.cell));
    for (int c = 0; c < zones.width; ++c) {
      const int gc = std::min(g.w - 1, static_cast<int>((c + 0.5) * zones.cell_size_m / g.cell));
      (zones.at(c, r) == static_cast<std::uint8_t>(Zone::Lawn) ? lawn : other)[g.index(gc, gr)]++;
    }
  }
  g.layout.assign(n, 0);
  for (std::size_t i = 0; i < n; ++i) g.layout[i] = (lawn[i] > 0 && other[i] == 0) ? 1 : 0;
  g.lawn_m2 =
      static_cast<double>(std::count(g.layout.begin(), g.layout.end(), 1)) * g.cell * g.cell;

  // Distance to the nearest non-layout cell; beyond the raster counts as non-layout.
  const int W = g.w + 2, H = g.h + 2;
  std::vector<double> f(static_cast<std::size_t>(W) * H), d;
  for (int r = 0; r < H; ++r) {
    for (int c = 0; c < W; ++c) {
      const bool b = !g.inside(c - 1, r - 1) || !g.layout[g.index(c - 1, r - 1)];
      f[static_cast<std::size_t>(r) * W + c] = b ? 0.0 : 1e20;
    }
  }
  const int m = std::max(W, H);
  std::vector<double> line(static_cast<std::size_t>(m)), out(static_cast<std::size_t>(m)),
      z(static_cast<std::size_t>(m) + 1);
  std::vector<int> v(static_cast<std::size_t>(m));
  for (int c = 0; c < W; ++c) {
    for (int r = 0; r < H; ++r)
      line[static_cast<std::size_t>(r)] = f[static_cast<std::size_t>(r) * W + c];
    edt_1d(line, out, v, z, H);
    for (int r = 0; r < H; ++r)
      f[static_cast<std::size_t>(r) * W + c] = out[static_cast<std::size_t>(r)];
  }
  for (int r = 0; r < H; ++r) {
    for (int c = 0; c < W; ++c)
      line[static_cast<std::size_t>(c)] = f[static_cast<std::size_t>(r) * W + c];
    edt_1d(line, out, v, z, W);
    for (int c = 0; c < W; ++c)
      f[static_cast<std::size_t>(r) * W + c] = out[static_cast<std::size_t>(c)];
  }
  g.free_m.assign(n, 0.0f);
  for (int r = 0; r < g.h; ++r) {
    for (int c = 0; c < g.w; ++c) {
      g.free_m[g.index(c, r)] =
          static_cast<float>(std::sqrt(f[static_cast<std::size_t>(r + 1) * W + (c + 1)]) * g.cell);
    }
  }
  return g;
}

// ---------------------------------------------------------------------------------------------
// Polygon shapes and their cell masks.

bool point_in(const Ring& ring, Vec2 p) {
  bool in = false;
  const std::size_t n = ring.size();
  for (std::size_t i = 0, j = n - 1; i < n; j = i++) {
    const Vec2& a = ring[i];
    const Vec2& b = ring[j];
    if ((a.y > p.y) != (b.y > p.y) && p.x < (b.x - a.x) * (p.y - a.y) / (b.y - a.y) + a.x) in = !in;
  }
  return in;
}

double edge_distance(const Ring& ring, Vec2 p) {
  double best = kInf;
  const std::size_t n = ring.size();
  for (std::size_t i = 0, j = n - 1; i < n; j = i++) {
    const Vec2 a = ring[j], b = ring[i];
    const double ex = b.x - a.x, ey = b.y - a.y;
    const double len2 = ex * ex + ey * ey;
    double t = len2 > 0 ? ((p.x - a.x) * ex + (p.y - a.y) * ey) / len2 : 0.0;
    t = std::clamp(t, 0.0, 1.0);
    const double dx = p.x - (a.x + t * ex), dy = p.y - (a.y + t * ey);
    best = std::min(best, dx * dx + dy * dy);
  }
  return std::sqrt(best);
}

Ring rotate(const Ring& ring, double angle) {
  // Eq. 9: each vertex turned about the polygon's centre g (the local origin here).
  const double c = std::cos(angle), s = std::sin(angle);
  Ring out(ring.size());
  for (std::size_t i = 0; i < ring.size(); ++i) {
    out[i] = {ring[i].x * c - ring[i].y * s, ring[i].x * s + ring[i].y * c};
  }
  return out;
}

struct Offset {
  std::int32_t dc, dr;
};

struct Shape {
  Ring local;  // centred on the origin
  double area = 0, r_in = 0, r_out = 0;
  PolygonType type = PolygonType::Blank;
  std::vector<std::vector<Offset>> mask;   // cells per rotation, relative to the centre cell
  std::vector<std::vector<Offset>> halo;   // cells within the gap outside it, per rotation
  std::vector<std::vector<Offset>> probe;  // cells under its vertices and edge midpoints
};

double ring_area(const Ring& r) {
  double a = 0;
  for (std::size_t i = 0, j = r.size() - 1; i < r.size(); j = i++)
    a += r[j].x * r[i].y - r[i].x * r[j].y;
  return 0.5 * a;
}

// A natural bed outline: a star-shaped blob (a few low harmonics on a stretched circle) scaled
// to the wanted area. Star-shaped about its centre, so always simple.
Ring blob(std::mt19937_64& rng, double area) {
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const int n = 20;
  const double stretch = 1.0 + 0.8 * u(rng);
  const double amp[3] = {0.12 * u(rng), 0.09 * u(rng), 0.06 * u(rng)};
  const double phase[3] = {2 * kPi * u(rng), 2 * kPi * u(rng), 2 * kPi * u(rng)};
  Ring r(n);
  for (int i = 0; i < n; ++i) {
    const double t = 2 * kPi * i / n;
    double rad = 1.0;
    for (int k = 0; k < 3; ++k) rad += amp[k] * std::cos((k + 2) * t + phase[k]);
    r[static_cast<std::size_t>(i)] = {rad * std::cos(t) * std::sqrt(stretch),
                                      rad * std::sin(t) / std::sqrt(stretch)};
  }
  const double scale = std::sqrt(area / std::abs(ring_area(r)));
  for (Vec2& v : r) v = {v.x * scale, v.y * scale};
  return r;
}

double segment_distance2(Vec2 p, Vec2 a, Vec2 b) {
  const double ex = b.x - a.x, ey = b.y - a.y;
  const double len2 = ex * ex + ey * ey;
  const double t =
      len2 > 0 ? std::clamp(((p.x - a.x) * ex + (p.y - a.y) * ey) / len2, 0.0, 1.0) : 0.0;
  const double dx = p.x - (a.x + t * ex), dy = p.y - (a.y + t * ey);
  return dx * dx + dy * dy;
}

// Masks of every rotation: the cells the polygon covers any part of (its inside by scanlines,
// plus every cell within half a cell diagonal of an edge), the halo of cells within the gap
// outside it, and probe cells under its vertices and edge midpoints. Work grows with the
// polygon's rows and perimeter, not its area times its edges.
void build_masks(Shape& s, int rotations, double cell, double gap) {
  s.mask.assign(static_cast<std::size_t>(rotations), {});
  s.halo.assign(static_cast<std::size_t>(rotations), {});
  s.probe.assign(static_cast<std::size_t>(rotations), {});
  const double half_diagonal = cell * 0.70711;
  const int reach = static_cast<int>(std::ceil((s.r_out + gap) / cell)) + 2;
  const int side = 2 * reach + 1;
  std::vector<std::uint8_t> state(static_cast<std::size_t>(side) * static_cast<std::size_t>(side));
  std::vector<double> crossings;
  for (int k = 0; k < rotations; ++k) {
    std::fill(state.begin(), state.end(), 0);
    const auto at = [&](int dc, int dr) -> std::uint8_t& {
      return state[static_cast<std::size_t>(dr + reach) * static_cast<std::size_t>(side) +
                   static_cast<std::size_t>(dc + reach)];
    };
    const Ring ring = rotate(s.local, 2 * kPi * k / rotations);
    const std::size_t n = ring.size();
    for (int dr = -reach; dr <= reach; ++dr) {  // inside: cell centres between crossings
      const double y = dr * cell;
      crossings.clear();
      for (std::size_t i = 0, j = n - 1; i < n; j = i++) {
        const Vec2 a = ring[i], b = ring[j];
        if ((a.y > y) != (b.y > y))
          crossings.push_back(a.x + (y - a.y) * (b.x - a.x) / (b.y - a.y));
      }
      std::sort(crossings.begin(), crossings.end());
      for (std::size_t c = 0; c + 1 < crossings.size(); c += 2) {
        const int c0 = std::max(-reach, static_cast<int>(std::ceil(crossings[c] / cell)));
        const int c1 = std::min(reach, static_cast<int>(std::floor(crossings[c + 1] / cell)));
        for (int dc = c0; dc <= c1; ++dc) at(dc, dr) = 1;
      }
    }
    for (std::size_t i = 0, j = n - 1; i < n; j = i++) {  // the edges' neighbourhoods
      const Vec2 a = ring[j], b = ring[i];
      const double r = gap + half_diagonal;
      const int c0 =
          std::max(-reach, static_cast<int>(std::floor((std::min(a.x, b.x) - r) / cell)));
      const int c1 = std::min(reach, static_cast<int>(std::ceil((std::max(a.x, b.x) + r) / cell)));
      const int r0 =
          std::max(-reach, static_cast<int>(std::floor((std::min(a.y, b.y) - r) / cell)));
      const int r1 = std::min(reach, static_cast<int>(std::ceil((std::max(a.y, b.y) + r) / cell)));
      for (int dr = r0; dr <= r1; ++dr) {
        for (int dc = c0; dc <= c1; ++dc) {
          std::uint8_t& v = at(dc, dr);
          if (v == 1) continue;
          const double d2 = segment_distance2({dc * cell, dr * cell}, a, b);
          if (d2 <= half_diagonal * half_diagonal) {
            v = 1;
          } else if (d2 <= r * r) {
            v = 2;
          }
        }
      }
      for (const Vec2 q : {b, Vec2{0.5 * (a.x + b.x), 0.5 * (a.y + b.y)}}) {
        s.probe[static_cast<std::size_t>(k)].push_back(
            {static_cast<std::int32_t>(std::lround(q.x / cell)),
             static_cast<std::int32_t>(std::lround(q.y / cell))});
      }
    }
    for (int dr = -reach; dr <= reach; ++dr) {
      for (int dc = -reach; dc <= reach; ++dc) {
        const std::uint8_t v = at(dc, dr);
        if (v == 1) s.mask[static_cast<std::size_t>(k)].push_back({dc, dr});
        if (v == 2) s.halo[static_cast<std::size_t>(k)].push_back({dc, dr});
      }
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Plant slots inside one polygon, in its own frame: variable-radius blue noise (dart throwing
// grown from active points, after Bridson 2007) so the planting looks grown, not gridded.

struct Slot {
  Vec2 local;
  double radius = 0;  // the room for a crown: the largest crown of its size class
  int drawn = -1;     // the size class it was made for
  Layer layer = Layer::Tree;
  double turn = 0;  // rotation of the instanced asset
};

struct Pool {
  std::vector<int> species;
  std::vector<double> crown;
  std::vector<double> share;  // normalised within the layer
  double max_crown = 0;
  // Plants drawn so far per entry: drawing follows the deficit against the shares, so the
  // realised mix keeps the shares of Q (and with them the diversity rule) to within a plant.
  std::vector<int> drawn;
  int total = 0;
  bool empty() const { return species.empty(); }
  // Draws an entry whose crown is at most `crown_limit`; species.size() when none is. With
  // `behind_only`, only entries still behind their share qualify: in a bed too narrow for the
  // broad crowns, the narrow ones would otherwise take every room and break the mix (and with
  // it the 10-20-30 rule); a room no such entry can take is left to the other layers.
  std::size_t draw(std::mt19937_64& rng, double crown_limit = kInf,
                   bool behind_only = false) const {
    std::uniform_real_distribution<double> u(0.0, 1.0);
    double sum = 0;
    thread_local std::vector<double> weight;
    weight.resize(species.size());
    std::size_t last = species.size();
    for (std::size_t e = 0; e < species.size(); ++e) {
      // The share, raised for species behind their share and lowered for those ahead: the
      // mix stays close to Q without always drawing the one broad crown that fits nowhere.
      const double expected = share[e] * (total + 1);
      const double behind = std::clamp((expected - drawn[e]) / (expected + 1.0), -0.45, 1.0);
      const bool eligible = crown[e] <= crown_limit && (!behind_only || drawn[e] < expected);
      weight[e] = eligible ? share[e] * (1.0 + 2.0 * behind) : 0.0;
      if (weight[e] > 0) last = e;
      sum += weight[e];
    }
    if (last == species.size()) return last;
    double x = u(rng) * sum;
    for (std::size_t e = 0; e < species.size(); ++e) {
      x -= weight[e];
      if (x <= 0 && weight[e] > 0) return e;
    }
    return last;
  }
  void count(std::size_t entry) {
    ++drawn[entry];
    ++total;
  }
};

// A uniform bucket grid over a bounded region, rebuilt in O(n) (counting sort).
class Buckets {
 public:
  void build(const std::vector<Vec2>& points, double cell) {
    cell_ = std::max(cell, 1e-6);
    n_ = points.size();
    if (points.empty()) {
      w_ = h_ = 0;
      return;
    }
    x0_ = y0_ = kInf;
    double x1 = -kInf, y1 = -kInf;
    for (const Vec2& p : points) {
      x0_ = std::min(x0_, p.x);
      y0_ = std::min(y0_, p.y);
      x1 = std::max(x1, p.x);
      y1 = std::max(y1, p.y);
    }
    w_ = static_cast<int>((x1 - x0_) / cell_) + 1;
    h_ = static_cast<int>((y1 - y0_) / cell_) + 1;
    start_.assign(static_cast<std::size_t>(w_) * h_ + 1, 0);
    cell_of_.resize(points.size());
    for (std::size_t i = 0; i < points.size(); ++i) {
      cell_of_[i] = index(points[i]);
      ++start_[cell_of_[i] + 1];
    }
    std::partial_sum(start_.begin(), start_.end(), start_.begin());
    items_.resize(points.size());
    std::vector<std::size_t> fill(start_.begin(), start_.end() - 1);
    for (std::size_t i = 0; i < points.size(); ++i)
      items_[fill[cell_of_[i]]++] = static_cast<int>(i);
  }
  template <typename F>
  void near(Vec2 p, double reach, F&& f) const {
    if (w_ == 0) return;
    const int c0 = std::max(0, static_cast<int>(std::floor((p.x - reach - x0_) / cell_)));
    const int c1 = std::min(w_ - 1, static_cast<int>(std::floor((p.x + reach - x0_) / cell_)));
    const int r0 = std::max(0, static_cast<int>(std::floor((p.y - reach - y0_) / cell_)));
    const int r1 = std::min(h_ - 1, static_cast<int>(std::floor((p.y + reach - y0_) / cell_)));
    for (int r = r0; r <= r1; ++r) {
      for (int c = c0; c <= c1; ++c) {
        const std::size_t b = static_cast<std::size_t>(r) * w_ + c;
        for (std::size_t k = start_[b]; k < start_[b + 1]; ++k) f(items_[k]);
      }
    }
  }

 private:
  std::size_t index(Vec2 p) const {
    const int c = std::clamp(static_cast<int>((p.x - x0_) / cell_), 0, w_ - 1);
    const int r = std::clamp(static_cast<int>((p.y - y0_) / cell_), 0, h_ - 1);
    return static_cast<std::size_t>(r) * w_ + c;
  }
  double cell_ = 1, x0_ = 0, y0_ = 0;
  int w_ = 0, h_ = 0;
  std::size_t n_ = 0;
  std::vector<std::size_t> start_, cell_of_;
  std::vector<int> items_;
};

// Fills `ring` with slots of one layer. Crowns stay inside the polygon, apart from each other
// by `spacing` x the sum of their radii, and clear of every blocker crown (Fig. 4: shrubs never
// under a tree canopy).
void fill_layer(const Ring& ring, double r_out, Pool& pool, Layer layer, double spacing,
                const std::vector<Slot>& blockers, std::vector<Slot>& out, std::mt19937_64& rng) {
  if (pool.empty()) return;
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::vector<Slot> mine;
  std::vector<Vec2> blocker_points;
  double blocker_max = 0;
  for (const Slot& b : blockers) {
    blocker_points.push_back(b.local);
    blocker_max = std::max(blocker_max, b.radius);
  }
  Buckets blocked;
  blocked.build(blocker_points, std::max(pool.max_crown + blocker_max, 0.25));
  // Own slots: a growing bucket grid (rebuilt lazily would cost more than this small map).
  const double cell = std::max(2.0 * pool.max_crown * spacing, 0.25);
  std::unordered_map<std::int64_t, std::vector<int>> hash;
  const auto key = [&](Vec2 p) {
    return (static_cast<std::int64_t>(std::floor(p.x / cell)) << 32) ^
           (static_cast<std::int64_t>(std::floor(p.y / cell)) & 0xffffffff);
  };
  const auto fits = [&](Vec2 p, double crown) {
    if (p.x * p.x + p.y * p.y > r_out * r_out || !point_in(ring, p) ||
        edge_distance(ring, p) < crown) {
      return false;
    }
    const std::int64_t cx = static_cast<std::int64_t>(std::floor(p.x / cell));
    const std::int64_t cy = static_cast<std::int64_t>(std::floor(p.y / cell));
    for (std::int64_t dy = -1; dy <= 1; ++dy) {
      for (std::int64_t dx = -1; dx <= 1; ++dx) {
        const auto it = hash.find(((cx + dx) << 32) ^ ((cy + dy) & 0xffffffff));
        if (it == hash.end()) continue;
        for (int j : it->second) {
          const Slot& o = mine[static_cast<std::size_t>(j)];
          if (dist(p, o.local) < (crown + o.radius) * spacing) return false;
        }
      }
    }
    bool ok = true;
    blocked.near(p, crown + blocker_max, [&](int j) {
      const Slot& b = blockers[static_cast<std::size_t>(j)];
      if (ok && dist(p, b.local) < crown + b.radius) ok = false;
    });
    return ok;
  };
  std::vector<int> active;
  const auto add = [&](Vec2 p, std::size_t entry) {
    pool.count(entry);
    mine.push_back({p, pool.crown[entry], pool.species[entry], layer, 2 * kPi * u(rng)});
    hash[key(p)].push_back(static_cast<int>(mine.size()) - 1);
    active.push_back(static_cast<int>(mine.size()) - 1);
  };
  const int tries = 24;
  // Seed sites: a lattice over the polygon with each point's room to the outline, so a seed
  // is drawn among the points where its crown fits instead of by luck in the bounding box
  // (a narrow bed has little area where a broad crown fits, and it is that area that counts).
  // About 400 points, whatever the polygon's size.
  struct Site {
    Vec2 p;
    double room;
  };
  std::vector<Site> sites;
  {
    const double area = std::abs(ring_area(ring));
    const double step = std::max(0.1, std::sqrt(area / 400.0));
    const int n = static_cast<int>(std::ceil(r_out / step));
    const double jitter = u(rng);
    for (int r = -n; r <= n; ++r) {
      for (int c = -n; c <= n; ++c) {
        const Vec2 p{(c + 0.5 * jitter) * step, (r + 0.5 * jitter) * step};
        if (p.x * p.x + p.y * p.y > r_out * r_out || !point_in(ring, p)) continue;
        sites.push_back({p, edge_distance(ring, p)});
      }
    }
  }
  double widest = 0;
  for (const Site& st : sites) widest = std::max(widest, st.room);
  const bool narrow = widest < pool.max_crown;
  std::vector<std::size_t> roomy;
  // Seeds anywhere in the polygon, again and again, so pockets cut off by blockers fill too.
  for (int round = 0; round < 6; ++round) {
    for (int attempt = 0; attempt < 40; ++attempt) {
      const std::size_t e = pool.draw(rng, widest, narrow);
      if (e >= pool.species.size()) break;  // no crown of this layer fits the polygon
      roomy.clear();
      for (std::size_t k = 0; k < sites.size(); ++k) {
        if (sites[k].room >= pool.crown[e]) roomy.push_back(k);
      }
      const Vec2 p =
          sites[roomy[static_cast<std::size_t>(u(rng) * static_cast<double>(roomy.size())) %
                      roomy.size()]]
              .p;
      if (fits(p, pool.crown[e])) {
        add(p, e);
        break;
      }
    }
    while (!active.empty()) {
      const std::size_t pick =
          static_cast<std::size_t>(u(rng) * static_cast<double>(active.size())) % active.size();
      const Slot a = mine[static_cast<std::size_t>(active[pick])];
      bool grew = false;
      for (int t = 0; t < tries && !grew; ++t) {
        const std::size_t e = pool.draw(rng, widest, narrow);
        if (e >= pool.species.size()) break;
        const double gap = (a.radius + pool.crown[e]) * spacing;
        const double d = gap * (1.0 + 0.5 * u(rng));
        const double angle = 2 * kPi * u(rng);
        const Vec2 p{a.local.x + d * std::cos(angle), a.local.y + d * std::sin(angle)};
        if (fits(p, pool.crown[e])) {
          add(p, e);
          grew = true;
        }
      }
      if (!grew) {
        active[pick] = active.back();
        active.pop_back();
      }
    }
  }
  out.insert(out.end(), mine.begin(), mine.end());
}

// ---------------------------------------------------------------------------------------------
// A layout state: where each polygon is and which community it holds. Plants follow their
// polygon rigidly, so moving a polygon never breaks a canopy rule inside it.

struct Pose {
  int c = 0, r = 0;  // centre cell on the scoring grid
  int k = 0;         // rotation index into Omega
  int community = -1;
};

struct Problem {
  const Grid* grid = nullptr;
  const std::vector<SpeciesSpec>* species = nullptr;
  const LayoutOptions* options = nullptr;
  std::vector<Shape> shapes;
  std::vector<std::vector<Slot>> slots;    // per polygon
  std::vector<std::pair<int, int>> order;  // (polygon, slot) in assignment order
  std::vector<int> target;                 // plants of each species the mix asks for
  // Candidates for a slot, by (size class, community + 1): species that fit the slot,
  // sorted by their static part of T_score (q2 + q3 + q4).
  std::vector<std::vector<std::pair<double, int>>> candidates;
  int communities = 0;
  double max_crown = 0;
  std::vector<Pose> base;  // the heuristic's poses: where a polygon goes back when a move fails
  // Per layer: species by crown, largest first, for the feasibility test of the assignment.
  std::array<std::vector<int>, 2> by_crown;
  std::vector<int> crown_rank;  // position of each species in its layer's by_crown
  double min_area = 0;          // the heuristic shrinks a polygon no further than this
  std::size_t requested = 0;    // shapes[0, requested) are asked for, the rest a reserve
  double target_area = 0;       // the reserve is drawn on until the beds cover this much
  int shrunk = 0;               // polygons the heuristic shrank to find room
  int added = 0;                // reserve polygons placed to make up the fill

  std::size_t list_index(int drawn, int community) const {
    return static_cast<std::size_t>(drawn) * static_cast<std::size_t>(communities + 1) +
           static_cast<std::size_t>(community + 1);
  }
};

// Counts per cell are small (a cell lies in a few polygons' halos at most), so 16 bits keep the
// grids of a 100 ha site in cache where 32 bits did not.
using Count = std::uint16_t;

struct Workspace {
  std::vector<Count> occupancy, halo;
  std::vector<Pose> poses;                      // after repair
  std::array<std::vector<int>, 2> avail, need;  // per layer, along by_crown
  std::vector<int> slack_prefix_min, slack_suffix_min;
  std::vector<std::size_t> touched;
  std::vector<Vec2> world;
  std::vector<int> assigned;  // species per plant, in `order`
  std::vector<double> q;
  std::vector<int> remaining;
  Buckets buckets;
  std::vector<double> f;
  // The candidate lists re-sorted by static cost plus the state's species priorities.
  std::vector<std::vector<std::pair<double, int>>> lists;
};

// Eqs. 8-9: a point of a polygon's own frame, turned with it and moved to its centre.
Vec2 place(const Pose& pose, Vec2 local, const Grid& g, int rotations) {
  const double a = 2 * kPi * pose.k / rotations;
  const double c = std::cos(a), s = std::sin(a);
  const Vec2 centre = g.centre(pose.c, pose.r);
  return {centre.x + local.x * c - local.y * s, centre.y + local.x * s + local.y * c};
}

struct PolygonCounts {
  int cells = 0, on_layout = 0, on_b = 0, overlap = 0, gap = 0;
};

double polygon_score(const PolygonCounts& n, const std::array<double, 5>& w) {
  // Eq. 10, per cell so that polygons of every size compare.
  if (n.cells == 0) return 0.0;
  return (w[0] * n.cells + w[1] * n.on_layout + w[2] * n.on_b + w[3] * n.overlap + w[4] * n.gap) /
         n.cells;
}

template <typename Occ, typename Halo>
PolygonCounts count_cells(const Grid& g, const std::vector<Offset>& mask, int c, int r, Occ&& occ,
                          Halo&& halo) {
  PolygonCounts n;
  for (const Offset& o : mask) {
    const int cc = c + o.dc, rr = r + o.dr;
    ++n.cells;
    if (!g.inside(cc, rr) || !g.layout[g.index(cc, rr)]) {
      ++n.on_b;
      continue;
    }
    ++n.on_layout;
    const std::size_t i = g.index(cc, rr);
    if (occ(i) > 0) {
      ++n.overlap;
    } else if (halo(i) > 0) {
      ++n.gap;
    }
  }
  return n;
}

void paint(const Grid& g, const std::vector<Offset>& cells, int c, int r, std::vector<Count>& grid,
           std::vector<std::size_t>& touched) {
  for (const Offset& o : cells) {
    const int cc = c + o.dc, rr = r + o.dr;
    if (!g.inside(cc, rr)) continue;
    const std::size_t i = g.index(cc, rr);
    if (grid[i] == 0) touched.push_back(i);
    if (grid[i] < std::numeric_limits<Count>::max()) ++grid[i];
  }
}

double stddev(const std::vector<double>& x, double mean) {
  if (x.size() < 2) return 0.0;
  double s = 0;
  for (double v : x) s += (v - mean) * (v - mean);
  return std::sqrt(s / static_cast<double>(x.size() - 1));
}

// Evaluates a state: polygon scores (Eq. 10), species assignment along the plant sequence
// (Eqs. 11-12) and the objective J = S (Eq. 13) - mean F + mean T_score + penalties. A polygon
// whose proposed pose would cover non-layout cells or another polygon goes back to its heuristic
// pose (a repair, so the swarm explores feasible layouts); only when that fails too does the
// state pay the penalty. The repaired poses are left in ws.poses.
ObjectiveParts evaluate(const Problem& p, const std::vector<Pose>& proposed,
                        const std::vector<double>& priority, Workspace& ws,
                        int* over_quota = nullptr) {
  const Grid& g = *p.grid;
  const LayoutOptions& opt = *p.options;
  const int rotations = opt.rotations;
  const std::size_t m = proposed.size();
  ws.occupancy.resize(g.layout.size(), 0);
  ws.halo.resize(g.layout.size(), 0);
  ws.touched.clear();
  ws.poses = proposed;
  ObjectiveParts parts;
  const auto occ = [&](std::size_t j) { return ws.occupancy[j]; };
  const auto none = [](std::size_t) { return 0; };
  for (std::size_t i = 0; i < m; ++i) {
    const auto fits = [&](const Pose& pose) {
      const PolygonCounts n = count_cells(g, p.shapes[i].mask[static_cast<std::size_t>(pose.k)],
                                          pose.c, pose.r, occ, none);
      return n.on_b == 0 && n.overlap == 0;
    };
    if (!fits(ws.poses[i])) {
      Pose back = p.base[i];
      back.community = ws.poses[i].community;
      if (fits(back)) {
        ws.poses[i] = back;
      } else {
        ++parts.violations;
      }
    }
    const Pose& pose = ws.poses[i];
    paint(g, p.shapes[i].mask[static_cast<std::size_t>(pose.k)], pose.c, pose.r, ws.occupancy,
          ws.touched);
  }
  for (std::size_t i = 0; i < m; ++i) {
    const Pose& pose = ws.poses[i];
    paint(g, p.shapes[i].halo[static_cast<std::size_t>(pose.k)], pose.c, pose.r, ws.halo,
          ws.touched);
  }
  ws.f.assign(m, 0.0);
  double f_sum = 0;
  for (std::size_t i = 0; i < m; ++i) {
    const Pose& pose = ws.poses[i];
    // Own cells count once in the occupancy: another polygon is there when it exceeds 1.
    const PolygonCounts n = count_cells(
        g, p.shapes[i].mask[static_cast<std::size_t>(pose.k)], pose.c, pose.r,
        [&](std::size_t j) { return static_cast<int>(ws.occupancy[j]) - 1; },
        [&](std::size_t j) { return static_cast<int>(ws.halo[j]); });
    ws.f[i] = polygon_score(n, opt.weights);
    f_sum += ws.f[i];
  }
  for (std::size_t i : ws.touched) {
    ws.occupancy[i] = 0;
    ws.halo[i] = 0;
  }
  parts.mean_polygon_score = m ? f_sum / static_cast<double>(m) : 0.0;
  const std::vector<Pose>& poses = ws.poses;

  // Plants in site coordinates, in the assignment order.
  const std::size_t n = p.order.size();
  ws.world.resize(n);
  for (std::size_t j = 0; j < n; ++j) {
    const auto [poly, slot] = p.order[j];
    ws.world[j] =
        place(poses[static_cast<std::size_t>(poly)],
              p.slots[static_cast<std::size_t>(poly)][static_cast<std::size_t>(slot)].local, g,
              rotations);
  }
  ws.buckets.build(ws.world, 3.0 * std::max(p.max_crown, 0.25));
  // The plants of the same layer within three crown radii of plant j (q1's neighbourhood).
  const auto neighbours_of = [&](std::size_t j, const Slot& slot, auto&& f) {
    ws.buckets.near(ws.world[j], 3.0 * slot.radius, [&](int o) {
      const std::size_t k = static_cast<std::size_t>(o);
      if (k == j) return;
      const auto [other_poly, other_slot] = p.order[k];
      const Slot& other =
          p.slots[static_cast<std::size_t>(other_poly)][static_cast<std::size_t>(other_slot)];
      if (other.layer == slot.layer && dist(ws.world[j], ws.world[k]) <= 3.0 * slot.radius) f(k);
    });
  };
  // The order in which the greedy assignment prefers species is q2 + q3 + q4 plus a priority
  // per species (0 in the heuristic): the outer PSO moves the priorities so that the best
  // species are not used up in the first rooms of the sequence, clumped together, while the
  // plants' own T_scores (Eq. 11) stay as they are.
  if (!priority.empty()) {
    ws.lists.resize(p.candidates.size());
    for (std::size_t l = 0; l < p.candidates.size(); ++l) {
      auto& list = ws.lists[l];
      list = p.candidates[l];
      for (auto& [cost, s] : list) cost += priority[static_cast<std::size_t>(s)];
      std::stable_sort(list.begin(), list.end());
    }
  }
  const auto& lists = priority.empty() ? p.candidates : ws.lists;
  ws.assigned.assign(n, -1);
  ws.q.assign(n, 0.0);
  ws.remaining = p.target;
  int over = 0;
  for (int layer = 0; layer < 2; ++layer) {
    const auto& order = p.by_crown[static_cast<std::size_t>(layer)];
    auto& avail = ws.avail[static_cast<std::size_t>(layer)];
    auto& need = ws.need[static_cast<std::size_t>(layer)];
    avail.assign(order.size(), 0);
    need.assign(order.size(), 0);
    int cumulative = 0;
    for (std::size_t u = 0; u < order.size(); ++u) {
      cumulative += p.target[static_cast<std::size_t>(order[u])];
      need[u] = cumulative;  // plants with crowns this large or larger still to place
    }
    for (const auto& [poly, k] : p.order) {
      const Slot& slot = p.slots[static_cast<std::size_t>(poly)][static_cast<std::size_t>(k)];
      if (static_cast<int>(slot.layer) != layer) continue;
      for (std::size_t u = 0; u < order.size(); ++u) {
        if ((*p.species)[static_cast<std::size_t>(order[u])].crown_radius_m <= slot.radius + 1e-12)
          ++avail[u];
      }
    }
  }
  std::vector<std::pair<int, int>> seen;  // (species, count) among assigned neighbours
  for (std::size_t j = 0; j < n; ++j) {
    const auto [poly, slot_index] = p.order[j];
    const Slot& slot =
        p.slots[static_cast<std::size_t>(poly)][static_cast<std::size_t>(slot_index)];
    const int community = poses[static_cast<std::size_t>(poly)].community;
    seen.clear();
    int neighbours = 0;
    neighbours_of(j, slot, [&](std::size_t o) {
      if (ws.assigned[o] < 0) return;
      ++neighbours;
      const int s = ws.assigned[o];
      auto it = std::find_if(seen.begin(), seen.end(), [&](const auto& e) { return e.first == s; });
      if (it == seen.end())
        seen.emplace_back(s, 1);
      else
        ++it->second;
    });
    const auto monotony = [&](int s) {
      if (neighbours == 0) return 0.0;
      for (const auto& e : seen)
        if (e.first == s) return static_cast<double>(e.second) / neighbours;
      return 0.0;
    };
    // Hall's condition for nested rooms: after this slot, the plants left with crowns of at
    // least c must not outnumber the rooms left that hold c. A species keeps it when the slack
    // before it stays >= 0 and from it on >= -1 (choosing it removes one plant from those).
    const std::size_t layer = static_cast<std::size_t>(slot.layer);
    const auto& by_crown = p.by_crown[layer];
    auto& avail = ws.avail[layer];
    auto& need = ws.need[layer];
    const std::size_t S = by_crown.size();
    for (std::size_t u = 0; u < S; ++u) {
      if ((*p.species)[static_cast<std::size_t>(by_crown[u])].crown_radius_m <= slot.radius + 1e-12)
        --avail[u];
    }
    ws.slack_prefix_min.assign(S + 1, std::numeric_limits<int>::max());
    ws.slack_suffix_min.assign(S + 1, std::numeric_limits<int>::max());
    for (std::size_t u = 0; u < S; ++u) {
      ws.slack_prefix_min[u + 1] = std::min(ws.slack_prefix_min[u], avail[u] - need[u]);
    }
    for (std::size_t u = S; u-- > 0;) {
      ws.slack_suffix_min[u] = std::min(ws.slack_suffix_min[u + 1], avail[u] - need[u]);
    }
    const auto feasible = [&](int s) {
      const std::size_t pos = static_cast<std::size_t>(p.crown_rank[static_cast<std::size_t>(s)]);
      return ws.slack_prefix_min[pos] >= 0 && ws.slack_suffix_min[pos] >= -1;
    };
    // q1 (monotony) >= 0, so the walk along the list sorted by its static cost can stop early.
    const auto& list = lists[p.list_index(slot.drawn, community)];
    int best = -1;
    double best_cost = kInf;
    for (const auto& [fixed, s] : list) {
      if (fixed >= best_cost) break;
      if (ws.remaining[static_cast<std::size_t>(s)] <= 0 || !feasible(s)) continue;
      const double cost = fixed + monotony(s);
      if (cost < best_cost) {
        best_cost = cost;
        best = s;
      }
    }
    if (best < 0) {  // every fitting species is used up: exceed the share of the best one
      ++over;
      for (const auto& [fixed, s] : list) {
        const double cost = fixed + monotony(s);
        if (cost < best_cost) {
          best_cost = cost;
          best = s;
        }
      }
    }
    ws.assigned[j] = best;
    --ws.remaining[static_cast<std::size_t>(best)];
    for (std::size_t u = static_cast<std::size_t>(p.crown_rank[static_cast<std::size_t>(best)]);
         u < S; ++u)
      --need[u];
  }
  // Eq. 11 with every neighbour known, and Eq. 12's sum.
  double q_sum = 0;
  const auto& sp = *p.species;
  for (std::size_t j = 0; j < n; ++j) {
    const auto [poly, slot_index] = p.order[j];
    const Slot& slot =
        p.slots[static_cast<std::size_t>(poly)][static_cast<std::size_t>(slot_index)];
    const int s = ws.assigned[j];
    int same = 0, all = 0;
    neighbours_of(j, slot, [&](std::size_t o) {
      ++all;
      same += ws.assigned[o] == s;
    });
    const SpeciesSpec& spec = sp[static_cast<std::size_t>(s)];
    const int community = poses[static_cast<std::size_t>(poly)].community;
    const bool member = community < 0 || std::find(spec.communities.begin(), spec.communities.end(),
                                                   community) != spec.communities.end();
    const double q1 = all ? static_cast<double>(same) / all : 0.0;
    const double q2 = 1.0 - spec.score;
    const double q3 = member ? 0.0 : 0.5;
    const double q4 = kFitWeight * (slot.radius - spec.crown_radius_m) / slot.radius;
    ws.q[j] = q1 + q2 + q3 + q4;
    q_sum += ws.q[j];
  }
  parts.seq = q_sum;
  parts.mean_plant_q = n ? q_sum / static_cast<double>(n) : 0.0;
  parts.s = opt.lambda1 * stddev(ws.q, parts.mean_plant_q) +
            opt.lambda2 * stddev(ws.f, parts.mean_polygon_score);
  // Every term is >= 0 and 0 is ideal: S (uneven quality), the mean plant score (Eq. 11, lower
  // is better) and how far the polygons fall short of the best score a polygon can have
  // (omega_1 + omega_2: all on lawn, clear of the others).
  const double best_f = opt.weights[0] + opt.weights[1];
  const double shortfall = best_f > 0 ? (best_f - parts.mean_polygon_score) / best_f : 0.0;
  parts.objective = parts.s + parts.mean_plant_q + shortfall + kPenalty * parts.violations;
  if (over_quota != nullptr) *over_quota = over;
  return parts;
}

// ---------------------------------------------------------------------------------------------
// The inner heuristic (Eqs. 8-10): polygons, largest first, tried at cell positions visited in
// rings outward from the scene centre O; within the first ring that has room and the next two
// (the hierarchy), every rotation of Omega is scored and the best kept, then refined by one
// cell. A position is free of non-layout area when its distance to B exceeds the polygon's
// circumradius, and clear of other polygons when their circles are apart: only near the edge
// are cells counted.

struct Candidate {
  int c, r;
  double d;  // from O
};

// Max over a fixed array with point updates, and "the first index from i whose value is at
// least x" in O(log n): the traversal jumps over positions too tight for the current polygon
// instead of stepping through them, so its work does not grow with the area already planted.
class MaxTree {
 public:
  explicit MaxTree(std::size_t n) : size_(1) {
    while (size_ < n) size_ <<= 1;
    t_.assign(2 * size_, -std::numeric_limits<float>::infinity());
  }
  void set(std::size_t i, float v) {
    i += size_;
    t_[i] = v;
    for (i >>= 1; i >= 1; i >>= 1) t_[i] = std::max(t_[2 * i], t_[2 * i + 1]);
  }
  float max() const { return t_[1]; }
  // size() when there is none.
  std::size_t first_at_least(std::size_t from, float x) const { return find(1, 0, size_, from, x); }

 private:
  std::size_t find(std::size_t node, std::size_t lo, std::size_t hi, std::size_t from,
                   float x) const {
    if (hi <= from || t_[node] < x) return size_;
    if (hi - lo == 1) return lo;
    const std::size_t mid = (lo + hi) / 2;
    const std::size_t left = find(2 * node, lo, mid, from, x);
    return left != size_ ? left : find(2 * node + 1, mid, hi, from, x);
  }
  std::size_t size_;
  std::vector<float> t_;
};

std::vector<Pose> heuristic(Problem& p, std::vector<int>& dropped, ProgressReporter& progress) {
  const Grid& g = *p.grid;
  const LayoutOptions& opt = *p.options;
  const int rotations = opt.rotations;
  // O: the centre of the lawn (the scene's layout area).
  double ox = 0, oy = 0, count = 0;
  for (int r = 0; r < g.h; ++r) {
    for (int c = 0; c < g.w; ++c) {
      if (g.layout[g.index(c, r)]) {
        ox += c;
        oy += r;
        ++count;
      }
    }
  }
  ox /= count;
  oy /= count;
  // Candidate centres every 2 m (the coarse level of the traversal; the best is refined cell
  // by cell afterwards).
  const int stride = std::max(1, static_cast<int>(std::round(2.0 / g.cell)));
  std::vector<Candidate> positions;
  for (int r = 0; r < g.h; r += stride) {
    for (int c = 0; c < g.w; c += stride) {
      if (g.layout[g.index(c, r)]) positions.push_back({c, r, std::hypot(c - ox, r - oy)});
    }
  }
  std::stable_sort(positions.begin(), positions.end(),
                   [](const Candidate& a, const Candidate& b) { return a.d < b.d; });

  const std::size_t m = p.shapes.size();
  // The requested polygons largest first, then the reserve, largest first, drawn on only
  // while the beds cover less than the fill target (shrunk beds leave room for more).
  const std::size_t requested = std::min(p.requested, m);
  std::vector<std::size_t> by_size(m);
  std::iota(by_size.begin(), by_size.end(), 0);
  const auto larger = [&](std::size_t a, std::size_t b) {
    return p.shapes[a].area > p.shapes[b].area;
  };
  std::stable_sort(by_size.begin(), by_size.begin() + static_cast<std::ptrdiff_t>(requested),
                   larger);
  std::stable_sort(by_size.begin() + static_cast<std::ptrdiff_t>(requested), by_size.end(), larger);
  double placed_area = 0;
  std::vector<Pose> poses(m);
  std::vector<bool> placed(m, false);
  std::vector<Count> occupancy(g.layout.size(), 0), halo(g.layout.size(), 0);
  std::vector<std::size_t> touched;
  double r_max = 0;
  for (const Shape& s : p.shapes) r_max = std::max(r_max, s.r_out);
  std::vector<Vec2> centres;
  std::vector<int> owners;
  // Placed polygons in a coarse hash, for the circle tests.
  const double hcell = 2.0 * r_max + opt.gap_m + g.cell;
  std::unordered_map<std::int64_t, std::vector<int>> hash;
  const auto hkey = [&](double x, double y) {
    return (static_cast<std::int64_t>(std::floor(x / hcell)) << 32) ^
           (static_cast<std::int64_t>(std::floor(y / hcell)) & 0xffffffff);
  };
  double failed_r_in = kInf;
  // What each position has taught: the largest inscribed radius its visit could still accept
  // (it only shrinks as polygons are placed: the distance to B plus a cell, or the room left by
  // the placed polygons' inscribed disks, each as the visit tests it) and the smallest inscribed
  // radius that found no rotation there. The traversal skips a position that cannot hold the
  // current polygon by either. (With a cell of slack on the polygons' room too, a position a
  // little too tight was visited, and refused, by every polygon of that size: on 100 ha half a
  // million visits.)
  std::vector<float> room(positions.size(), std::numeric_limits<float>::infinity());
  std::vector<float> failed(positions.size(), std::numeric_limits<float>::infinity());
  // A position can take a polygon of inscribed radius r when r <= room and r < 0.95 x the
  // radius that failed there (tried again only for one 5 % narrower).
  MaxTree eligible(positions.size());
  const auto key = [&](std::size_t k) {
    if (occupancy[g.index(positions[k].c, positions[k].r)] > 0)
      return -std::numeric_limits<float>::infinity();
    return std::min(room[k], 0.95f * failed[k] * 0.99999f);
  };
  for (std::size_t k = 0; k < positions.size(); ++k) eligible.set(k, key(k));
  const int ring_width = std::max(1, static_cast<int>(std::round(2.0 / g.cell)));
  // A polygon that finds no room is shrunk and tried again, down to the smallest bed the
  // polygons were drawn with: on a lawn cut up by paths and root protection zones the beds
  // then follow the room there is instead of leaving it empty.
  const auto shrink = [&](Shape& s, double factor) {
    factor = std::max(factor, std::sqrt(p.min_area / s.area));
    if (!(factor < 1.0 - 1e-9)) return false;
    for (Vec2& v : s.local) v = {v.x * factor, v.y * factor};
    s.area *= factor * factor;
    s.r_in *= factor;
    s.r_out *= factor;
    build_masks(s, rotations, g.cell, opt.gap_m);
    return true;
  };
  constexpr double kShrink = 0.85;
  for (std::size_t order = 0; order < m; ++order) {
    progress.update(0.3 * static_cast<double>(order) / static_cast<double>(m));
    const std::size_t i = by_size[order];
    Shape& shape = p.shapes[i];
    const bool reserve = order >= requested;
    if (reserve) {
      if (placed_area >= p.target_area) break;
      if (shape.mask.empty()) build_masks(shape, rotations, g.cell, opt.gap_m);
    }
    const double drawn_area = shape.area;
    for (;;) {
      if (shape.r_in >= failed_r_in) {  // a larger polygon found no room: neither will this one
        if (shrink(shape, std::min(kShrink, 0.95 * failed_r_in / shape.r_in))) continue;
        if (!reserve) dropped.push_back(static_cast<int>(i));
        break;
      }
      double best_score = -kInf;
      Pose best;
      int first_ring = -1;
      int feasible_positions = 0;
      const float need = static_cast<float>(shape.r_in);
      for (std::size_t k = eligible.first_at_least(0, need); k < positions.size();
           k = eligible.first_at_least(k + 1, need)) {
        const Candidate& cand = positions[k];
        const int ring = static_cast<int>(cand.d) / ring_width;
        // The hierarchy: the first ring with room and the next two, at most kLookAhead feasible
        // positions of them (rings grow with the site; the work per polygon must not).
        if (first_ring >= 0 && (ring > first_ring + 2 || feasible_positions >= kLookAhead)) break;
        const std::size_t cell = g.index(cand.c, cand.r);
        if (occupancy[cell] > 0) {
          eligible.set(k, key(k));
          continue;
        }
        const double free_b = g.free_m[cell];
        if (free_b < shape.r_in - g.cell) {  // non-layout area inside: infeasible
          room[k] = static_cast<float>(free_b + g.cell);
          eligible.set(k, key(k));
          continue;
        }
        const Vec2 here = g.centre(cand.c, cand.r);
        bool clear = true;
        // Room here: no more than the distance to B, nor to the inscribed disk of any placed
        // polygon (which lies inside it).
        double free_room = free_b;
        const int64_t hx = static_cast<int64_t>(std::floor(here.x / hcell));
        const int64_t hy = static_cast<int64_t>(std::floor(here.y / hcell));
        for (int64_t dy = -1; dy <= 1; ++dy) {
          for (int64_t dx = -1; dx <= 1; ++dx) {
            const auto it = hash.find(((hx + dx) << 32) ^ ((hy + dy) & 0xffffffff));
            if (it == hash.end()) continue;
            for (int j : it->second) {
              const double d = dist(here, centres[static_cast<std::size_t>(j)]);
              const Shape& other =
                  p.shapes[static_cast<std::size_t>(owners[static_cast<std::size_t>(j)])];
              free_room = std::min(free_room, d - other.r_in);
              if (d < shape.r_out + other.r_out + opt.gap_m + 2 * g.cell) clear = false;
            }
          }
        }
        room[k] = static_cast<float>(free_room);
        if (free_room < shape.r_in) {
          eligible.set(k, key(k));
          continue;
        }
        bool any_rotation = false;
        const bool free_of_b = free_b >= shape.r_out + 1.5 * g.cell;
        for (int rot = 0; rot < rotations; ++rot) {
          double score;
          if (!(free_of_b && clear)) {
            // Cheap rejection first: a vertex or edge midpoint on B or on another polygon.
            bool hit = false;
            for (const Offset& o : shape.probe[static_cast<std::size_t>(rot)]) {
              const int cc = cand.c + o.dc, rr = cand.r + o.dr;
              if (!g.inside(cc, rr) || !g.layout[g.index(cc, rr)] ||
                  occupancy[g.index(cc, rr)] > 0) {
                hit = true;
                break;
              }
            }
            if (hit) continue;
          }
          if (free_of_b && clear) {
            score = opt.weights[0] + opt.weights[1];  // every cell on lawn, none near others
          } else {
            const PolygonCounts n = count_cells(
                g, shape.mask[static_cast<std::size_t>(rot)], cand.c, cand.r,
                [&](std::size_t j) { return occupancy[j]; },
                [&](std::size_t j) { return halo[j]; });
            if (n.on_b > 0 || n.overlap > 0) continue;  // the rules: never on B, never overlapping
            score = polygon_score(n, opt.weights);
          }
          any_rotation = true;
          if (first_ring < 0) first_ring = ring;
          if (score > best_score) {
            best_score = score;
            best = {cand.c, cand.r, rot, -1};
          }
          if (free_of_b && clear) break;  // every rotation scores the same here
        }
        if (!any_rotation) {
          failed[k] = std::min(failed[k], static_cast<float>(shape.r_in));
          eligible.set(k, key(k));
        }
        feasible_positions += any_rotation;
      }
      if (first_ring < 0) {
        failed_r_in = std::min(failed_r_in, shape.r_in);
        // Straight to the widest room any position may still have, when that is narrower.
        if (shrink(shape, std::min(kShrink, eligible.max() / shape.r_in))) continue;
        if (!reserve) dropped.push_back(static_cast<int>(i));
        break;
      }
      // Refinement: the cells around the best and the rotations beside its own (nothing to gain
      // where it already scores the most a polygon can).
      if (best_score < opt.weights[0] + opt.weights[1] - 1e-12) {
        const Pose base = best;
        for (int dr = -stride; dr <= stride; ++dr) {
          for (int dc = -stride; dc <= stride; ++dc) {
            for (int turn = -1; turn <= 1; ++turn) {
              const int c = base.c + dc, r = base.r + dr;
              const int rot = ((base.k + turn) % rotations + rotations) % rotations;
              if (!g.inside(c, r) || (dc == 0 && dr == 0 && turn == 0)) continue;
              const PolygonCounts n = count_cells(
                  g, shape.mask[static_cast<std::size_t>(rot)], c, r,
                  [&](std::size_t j) { return occupancy[j]; },
                  [&](std::size_t j) { return halo[j]; });
              if (n.on_b > 0 || n.overlap > 0) continue;
              const double score = polygon_score(n, opt.weights);
              if (score > best_score + 1e-12) {
                best_score = score;
                best = {c, r, rot, -1};
              }
            }
          }
        }
      }
      poses[i] = best;
      placed[i] = true;
      paint(g, shape.mask[static_cast<std::size_t>(best.k)], best.c, best.r, occupancy, touched);
      paint(g, shape.halo[static_cast<std::size_t>(best.k)], best.c, best.r, halo, touched);
      const Vec2 centre = g.centre(best.c, best.r);
      centres.push_back(centre);
      owners.push_back(static_cast<int>(i));
      hash[hkey(centre.x, centre.y)].push_back(static_cast<int>(centres.size()) - 1);
      if (shape.area < drawn_area) ++p.shrunk;
      p.added += reserve;
      placed_area += shape.area;
      break;
    }
  }
  std::vector<Pose> kept;
  std::vector<Shape> shapes;
  for (std::size_t i = 0; i < m; ++i) {
    if (placed[i]) {
      kept.push_back(poses[i]);
      shapes.push_back(std::move(p.shapes[i]));
    }
  }
  p.shapes = std::move(shapes);
  return kept;
}

}  // namespace

LayoutResult plan_layout(const ZoneRaster& zones, const std::vector<SpeciesSpec>& species,
                         const LayoutOptions& options) {
  const auto t0 = Clock::now();
  zones.validate();
  const LayoutOptions& opt = options;
  if (opt.rotations < 1 || opt.rotations > 360) {
    throw std::invalid_argument("rotations must be 1..360");
  }
  if (!(opt.fill_fraction > 0.0 && opt.fill_fraction <= 1.0)) {
    throw std::invalid_argument("fill fraction must be in (0, 1]");
  }
  if (!(opt.score_cell_m > 0.0) || !(opt.gap_m >= 0.0) || !(opt.tree_spacing >= 1.0) ||
      !(opt.shrub_spacing >= 1.0)) {
    throw std::invalid_argument(
        "score cell must be positive, the gap non-negative and spacings "
        "at least 1 (crowns may touch, never overlap)");
  }
  double type_sum = 0;
  for (double t : opt.type_probability) {
    if (!(t >= 0.0)) throw std::invalid_argument("polygon type probabilities must be >= 0");
    type_sum += t;
  }
  if (!(type_sum > 0)) throw std::invalid_argument("polygon type probabilities are all zero");
  if (opt.particles < 2 || opt.max_iterations < 0 || opt.patience < 1 || !(opt.tolerance >= 0)) {
    throw std::invalid_argument(
        "PSO needs at least 2 particles, a patience of at least 1 and a "
        "non-negative tolerance");
  }
  if (!(opt.priority_range >= 0.0)) {
    throw std::invalid_argument(
        "the species priority range must be >= 0 (0 keeps the heuristic's species order)");
  }
  if (opt.communities < 0) throw std::invalid_argument("communities must be >= 0");
  if (!(opt.max_species_share > 0.0 && opt.max_species_share <= 1.0)) {
    throw std::invalid_argument("max species share must be in (0, 1]");
  }
  for (std::size_t s = 0; s < species.size(); ++s) {
    const SpeciesSpec& sp = species[s];
    if (!(sp.crown_radius_m > 0.0) || !std::isfinite(sp.crown_radius_m) || !(sp.share > 0.0) ||
        !(sp.score >= 0.0 && sp.score <= 1.0)) {
      throw std::invalid_argument("species " + std::to_string(s) + " (" + sp.name +
                                  "): crown radius and share must be positive and the score in "
                                  "0..1");
    }
    for (int c : sp.communities) {
      if (c < 0 || c >= opt.communities) {
        throw std::invalid_argument("species " + sp.name + " names community " + std::to_string(c) +
                                    " of " + std::to_string(opt.communities));
      }
    }
  }

  ProgressReporter progress(opt.progress);
  LayoutResult result;
  const Grid grid = make_grid(zones, opt.score_cell_m);
  if (grid.lawn_m2 <= 0.0) {
    throw Error(
        "the site has no lawn to plant (no cell labelled lawn, or none that a "
        "planting cell can cover whole); check the zones");
  }
  std::mt19937_64 rng(opt.seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);

  Problem problem;
  problem.grid = &grid;
  problem.species = &species;
  problem.options = &opt;
  problem.communities = opt.communities;

  // Polygons P with their types (Fig. 4) and sizes.
  const double mean_area = opt.mean_polygon_area_m2 > 0
                               ? opt.mean_polygon_area_m2
                               : std::clamp(grid.lawn_m2 / 150.0, 60.0, 600.0);
  const int m =
      std::max(1, static_cast<int>(std::round(opt.fill_fraction * grid.lawn_m2 / mean_area)));
  result.polygons_requested = m;
  problem.min_area = 0.25 * mean_area;
  problem.requested = static_cast<std::size_t>(m);
  problem.target_area = opt.fill_fraction * grid.lawn_m2;
  // The reserve: twice as many again, for the room that shrunk beds leave.
  const int drawn = 3 * m;
  std::lognormal_distribution<double> size(std::log(mean_area) - 0.08, 0.4);
  for (int i = 0; i < drawn; ++i) {
    Shape s;
    s.area = std::clamp(size(rng), 0.25 * mean_area, 4.0 * mean_area);
    s.local = blob(rng, s.area);
    s.r_out = 0;
    for (const Vec2& v : s.local) s.r_out = std::max(s.r_out, std::hypot(v.x, v.y));
    s.r_in = edge_distance(s.local, {0, 0});
    double pick = u(rng) * type_sum;
    int type = 0;
    while (type < 3 && pick >= opt.type_probability[static_cast<std::size_t>(type)]) {
      pick -= opt.type_probability[static_cast<std::size_t>(type)];
      ++type;
    }
    s.type = static_cast<PolygonType>(type);
    problem.shapes.push_back(std::move(s));
  }
#pragma omp parallel for schedule(dynamic, 4)
  for (int i = 0; i < m; ++i) {
    build_masks(problem.shapes[static_cast<std::size_t>(i)], opt.rotations, grid.cell, opt.gap_m);
  }
  std::vector<int> dropped;
  std::vector<Pose> poses = heuristic(problem, dropped, progress);
  result.polygons_dropped = static_cast<int>(dropped.size());
  result.polygons_shrunk = problem.shrunk;
  result.polygons_added = problem.added;
  if (poses.empty()) {
    throw Error("no planting polygon fits on the lawn (the smallest, " +
                std::to_string(static_cast<int>(mean_area * 0.25)) +
                " m2, found no room); "
                "give a smaller mean polygon area or check the zones");
  }
  result.heuristic_ms = ms_since(t0);

  // Plants in each polygon, in its own frame.
  const auto t_plants = Clock::now();
  // Size classes: each layer's species grouped by crown, largest first, a class holding crowns
  // down to kClassRatio of its largest. Slots are made for a class, with the room of its
  // largest crown, so any species of the class (or a smaller one) may take them: that is the
  // freedom the plant sequence (Eq. 12) and the communities work in.
  struct SizeClass {
    Layer layer;
    double room;
    std::vector<int> members;
    double share = 0;
  };
  std::vector<SizeClass> classes;
  for (const Layer layer : {Layer::Tree, Layer::Shrub}) {
    std::vector<int> members;
    for (std::size_t s = 0; s < species.size(); ++s) {
      if (species[s].layer == layer) members.push_back(static_cast<int>(s));
    }
    std::stable_sort(members.begin(), members.end(), [&](int a, int b) {
      return species[static_cast<std::size_t>(a)].crown_radius_m >
             species[static_cast<std::size_t>(b)].crown_radius_m;
    });
    for (int sidx : members) {
      const SpeciesSpec& sp = species[static_cast<std::size_t>(sidx)];
      if (classes.empty() || classes.back().layer != layer ||
          sp.crown_radius_m < kClassRatio * classes.back().room) {
        classes.push_back({layer, sp.crown_radius_m, {}, 0.0});
      }
      classes.back().members.push_back(sidx);
      classes.back().share += sp.share;
    }
  }
  Pool trees, shrubs;
  for (std::size_t k = 0; k < classes.size(); ++k) {
    Pool& pool = classes[k].layer == Layer::Tree ? trees : shrubs;
    pool.species.push_back(static_cast<int>(k));
    pool.crown.push_back(classes[k].room);
    pool.share.push_back(classes[k].share);
    pool.drawn.push_back(0);
    pool.max_crown = std::max(pool.max_crown, classes[k].room);
    problem.max_crown = std::max(problem.max_crown, classes[k].room);
  }
  for (Pool* pool : {&trees, &shrubs}) {
    double total = 0;
    for (double x : pool->share) total += x;
    for (double& x : pool->share) x /= total;
  }
  const std::size_t kept = poses.size();
  problem.slots.assign(kept, {});
  // A tree bed that ends up with no tree (none the mix still wants fits it, or the species cap
  // took them) becomes a shrub bed rather than an empty one.
  const auto as_shrub_bed = [&](Shape& shape, std::vector<Slot>& out, std::mt19937_64& rng) {
    shape.type = PolygonType::Shrub;
    fill_layer(shape.local, shape.r_out, shrubs, Layer::Shrub, opt.shrub_spacing, {}, out, rng);
  };
  // Sequential, so the deficit drawing sees every plant before it (same seed, same plants).
  for (std::size_t i = 0; i < kept; ++i) {
    std::mt19937_64 local(opt.seed ^ (0x9e3779b97f4a7c15ULL * (i + 1)));
    Shape& shape = problem.shapes[i];
    std::vector<Slot>& out = problem.slots[i];
    switch (shape.type) {
      case PolygonType::Tree:
        fill_layer(shape.local, shape.r_out, trees, Layer::Tree, opt.tree_spacing, {}, out, local);
        if (out.empty()) as_shrub_bed(shape, out, local);
        break;
      case PolygonType::Shrub:
        fill_layer(shape.local, shape.r_out, shrubs, Layer::Shrub, opt.shrub_spacing, {}, out,
                   local);
        break;
      case PolygonType::Mixed: {
        // Trees set apart so that shrubs can grow in the light between them.
        fill_layer(shape.local, shape.r_out, trees, Layer::Tree, opt.tree_spacing * 1.8, {}, out,
                   local);
        const std::vector<Slot> canopy = out;
        if (canopy.empty()) shape.type = PolygonType::Shrub;  // what it holds: shrubs alone
        fill_layer(shape.local, shape.r_out, shrubs, Layer::Shrub, opt.shrub_spacing, canopy, out,
                   local);
        break;
      }
      case PolygonType::Blank:
        break;
    }
  }
  // The 10 of 10-20-30, where the layer has species enough to meet it: no class keeps more rooms
  // than its species may fill, max(1, share x the layer's plants) each. The smallest crowns fit
  // the gaps every broader draw leaves, and no assignment can move their excess to a smaller
  // species (a park's one palm came to 17 % of its trees). The last rooms drawn go first, and
  // the layer's total falls with them, so the count is settled again until it holds. Counting
  // against the finished layer, not while drawing, keeps every room the rule allows (a cap on
  // the running count cost a 4 ha park 8 of its 28 trees, where none broke the rule).
  {
    std::vector<std::vector<std::uint8_t>> drop(kept);
    for (std::size_t i = 0; i < kept; ++i) drop[i].assign(problem.slots[i].size(), 0);
    for (const Layer layer : {Layer::Tree, Layer::Shrub}) {
      int layer_species = 0;
      for (const SpeciesSpec& sp : species) layer_species += sp.layer == layer ? 1 : 0;
      if (opt.max_species_share * layer_species < 1.0) continue;
      std::vector<std::vector<std::pair<std::size_t, std::size_t>>> rooms(classes.size());
      int total = 0;
      for (std::size_t i = 0; i < kept; ++i) {
        for (std::size_t k = 0; k < problem.slots[i].size(); ++k) {
          const Slot& slot = problem.slots[i][k];
          if (slot.layer != layer) continue;
          rooms[static_cast<std::size_t>(slot.drawn)].emplace_back(i, k);
          ++total;
        }
      }
      for (bool trimmed = true; trimmed;) {
        trimmed = false;
        const int each =
            std::max(1, static_cast<int>(std::floor(opt.max_species_share * total + 1e-9)));
        for (std::size_t c = 0; c < classes.size(); ++c) {
          if (classes[c].layer != layer) continue;
          const std::size_t allowed =
              static_cast<std::size_t>(each) * classes[c].members.size();
          while (rooms[c].size() > allowed) {
            const auto [i, k] = rooms[c].back();
            rooms[c].pop_back();
            drop[i][k] = 1;
            --total;
            trimmed = true;
          }
        }
      }
    }
    for (std::size_t i = 0; i < kept; ++i) {
      std::vector<Slot>& out = problem.slots[i];
      std::size_t w = 0;
      for (std::size_t k = 0; k < out.size(); ++k) {
        if (!drop[i][k]) out[w++] = out[k];
      }
      if (w == out.size()) continue;
      out.resize(w);
      Shape& shape = problem.shapes[i];
      const bool has_tree = std::any_of(out.begin(), out.end(),
                                        [](const Slot& sl) { return sl.layer == Layer::Tree; });
      if (shape.type == PolygonType::Tree && out.empty()) {
        std::mt19937_64 local(opt.seed ^ (0xc2b2ae3d27d4eb4fULL * (i + 1)));
        as_shrub_bed(shape, out, local);
      } else if (shape.type == PolygonType::Mixed && !has_tree) {
        shape.type = PolygonType::Shrub;
      }
    }
  }
  // The plant sequence: largest rooms first, so the broad crowns find rooms that fit them.
  for (std::size_t i = 0; i < kept; ++i) {
    for (std::size_t k = 0; k < problem.slots[i].size(); ++k) {
      problem.order.emplace_back(static_cast<int>(i), static_cast<int>(k));
    }
  }
  std::stable_sort(problem.order.begin(), problem.order.end(), [&](const auto& a, const auto& b) {
    return problem.slots[static_cast<std::size_t>(a.first)][static_cast<std::size_t>(a.second)]
               .radius >
           problem.slots[static_cast<std::size_t>(b.first)][static_cast<std::size_t>(b.second)]
               .radius;
  });
  // Targets: the plants drawn for each class shared among its species by their shares (largest
  // remainder), so the mix follows Q to within a plant per class.
  std::vector<int> per_class(classes.size(), 0);
  for (const auto& [poly, k] : problem.order) {
    ++per_class[static_cast<std::size_t>(
        problem.slots[static_cast<std::size_t>(poly)][static_cast<std::size_t>(k)].drawn)];
  }
  problem.target.assign(species.size(), 0);
  for (std::size_t k = 0; k < classes.size(); ++k) {
    std::vector<std::pair<double, int>> rest;
    int given = 0;
    if (per_class[k] <= static_cast<int>(classes[k].members.size())) {
      // Few plants: one each for the best-represented species, so a small site gets as many
      // species as it has plants rather than a rounding's pairs.
      std::vector<int> members = classes[k].members;
      std::stable_sort(members.begin(), members.end(), [&](int a, int b) {
        return species[static_cast<std::size_t>(a)].share >
               species[static_cast<std::size_t>(b)].share;
      });
      for (int r = 0; r < per_class[k]; ++r)
        problem.target[static_cast<std::size_t>(members[static_cast<std::size_t>(r)])] = 1;
      continue;
    }
    for (int sidx : classes[k].members) {
      const double exact =
          per_class[k] * species[static_cast<std::size_t>(sidx)].share / classes[k].share;
      problem.target[static_cast<std::size_t>(sidx)] = static_cast<int>(std::floor(exact));
      given += problem.target[static_cast<std::size_t>(sidx)];
      rest.emplace_back(-(exact - std::floor(exact)), sidx);
    }
    std::stable_sort(rest.begin(), rest.end());
    for (std::size_t r = 0; given < per_class[k] && r < rest.size(); ++r, ++given) {
      ++problem.target[static_cast<std::size_t>(rest[r].second)];
    }
  }
  // The species cap: a species past it hands plants to the smaller-crowned species furthest
  // below its share (a smaller crown fits every room a larger one had, so the rooms still
  // suffice).
  for (const Layer layer : {Layer::Tree, Layer::Shrub}) {
    int total = 0;
    std::vector<int> members;
    for (std::size_t s = 0; s < species.size(); ++s) {
      if (species[s].layer == layer) {
        total += problem.target[s];
        members.push_back(static_cast<int>(s));
      }
    }
    const int cap = std::max(1, static_cast<int>(std::floor(opt.max_species_share * total + 1e-9)));
    double share_sum = 0;
    for (int s : members) share_sum += species[static_cast<std::size_t>(s)].share;
    for (int s : members) {
      int& t = problem.target[static_cast<std::size_t>(s)];
      while (t > cap) {
        int best = -1;
        double best_gap = -kInf;
        for (int o : members) {
          if (o == s || problem.target[static_cast<std::size_t>(o)] >= cap ||
              species[static_cast<std::size_t>(o)].crown_radius_m >
                  species[static_cast<std::size_t>(s)].crown_radius_m)
            continue;
          const double gap = species[static_cast<std::size_t>(o)].share / share_sum * total -
                             problem.target[static_cast<std::size_t>(o)];
          if (gap > best_gap) {
            best_gap = gap;
            best = o;
          }
        }
        if (best < 0) break;
        --t;
        ++problem.target[static_cast<std::size_t>(best)];
      }
    }
  }
  problem.candidates.assign(classes.size() * static_cast<std::size_t>(opt.communities + 1), {});
  for (std::size_t d = 0; d < classes.size(); ++d) {
    const double room = classes[d].room;
    for (int c = -1; c < opt.communities; ++c) {
      auto& list = problem.candidates[d * static_cast<std::size_t>(opt.communities + 1) +
                                      static_cast<std::size_t>(c + 1)];
      for (std::size_t s = 0; s < species.size(); ++s) {
        if (species[s].layer != classes[d].layer || species[s].crown_radius_m > room + 1e-9)
          continue;
        const bool member =
            c < 0 || std::find(species[s].communities.begin(), species[s].communities.end(), c) !=
                         species[s].communities.end();
        const double fixed = (1.0 - species[s].score) + (member ? 0.0 : 0.5) +
                             kFitWeight * (room - species[s].crown_radius_m) / room;
        list.emplace_back(fixed, static_cast<int>(s));
      }
      std::stable_sort(list.begin(), list.end());
    }
  }
  problem.crown_rank.assign(species.size(), 0);
  for (std::size_t s = 0; s < species.size(); ++s) {
    problem.by_crown[static_cast<std::size_t>(species[s].layer)].push_back(static_cast<int>(s));
  }
  for (auto& list : problem.by_crown) {
    std::stable_sort(list.begin(), list.end(), [&](int a, int b) {
      return species[static_cast<std::size_t>(a)].crown_radius_m >
             species[static_cast<std::size_t>(b)].crown_radius_m;
    });
    for (std::size_t rank = 0; rank < list.size(); ++rank)
      problem.crown_rank[static_cast<std::size_t>(list[rank])] = static_cast<int>(rank);
  }
  // Each polygon starts with the community that lists most of the mix for its layers.
  if (opt.communities > 0) {
    std::vector<std::array<double, 2>> weight(static_cast<std::size_t>(opt.communities),
                                              {0.0, 0.0});
    for (const SpeciesSpec& s : species) {
      for (int c : s.communities)
        weight[static_cast<std::size_t>(c)][static_cast<std::size_t>(s.layer)] += s.share;
    }
    for (std::size_t i = 0; i < kept; ++i) {
      const PolygonType t = problem.shapes[i].type;
      double best = -1;
      for (int c = 0; c < opt.communities; ++c) {
        const auto& w = weight[static_cast<std::size_t>(c)];
        const double value = t == PolygonType::Tree    ? w[0]
                             : t == PolygonType::Shrub ? w[1]
                                                       : w[0] + w[1];
        if (value > best) {
          best = value;
          poses[i].community = c;
        }
      }
    }
  }
  problem.base = poses;
  result.plants_ms = ms_since(t_plants);

  // Outer PSO over (dx, dy, turn, community) per polygon, started from the heuristic.
  const auto t_pso = Clock::now();
  const int threads = std::max(1, omp_get_max_threads());
  std::vector<Workspace> spaces(static_cast<std::size_t>(threads));
  const std::vector<double> no_priority;
  result.heuristic = evaluate(problem, poses, no_priority, spaces[0]);
  result.final = result.heuristic;
  std::vector<Pose> best_poses = poses;
  std::vector<double> best_priority;
  const int dims_per = opt.communities > 0 ? 4 : 3;
  const std::size_t pose_dims = kept * static_cast<std::size_t>(dims_per);
  // After the poses, one priority per species (Eq. 12's sequence), when the PSO may move them.
  const std::size_t dims = pose_dims + (opt.priority_range > 0 ? species.size() : 0);
  std::vector<double> lo(dims, -opt.priority_range), hi(dims, opt.priority_range);
  for (std::size_t i = 0; i < kept; ++i) {
    const double shift = opt.max_shift_m > 0 ? opt.max_shift_m : problem.shapes[i].r_out / 3.0;
    const std::size_t b = i * static_cast<std::size_t>(dims_per);
    lo[b] = lo[b + 1] = -shift;
    hi[b] = hi[b + 1] = shift;
    lo[b + 2] = -kPi;
    hi[b + 2] = kPi;
    if (dims_per == 4) {
      lo[b + 3] = 0.0;
      hi[b + 3] = opt.communities - 1e-9;
    }
  }
  const auto decode = [&](const std::vector<double>& x) {
    std::vector<Pose> out = poses;
    for (std::size_t i = 0; i < kept; ++i) {
      const std::size_t b = i * static_cast<std::size_t>(dims_per);
      out[i].c =
          std::clamp(poses[i].c + static_cast<int>(std::lround(x[b] / grid.cell)), 0, grid.w - 1);
      out[i].r = std::clamp(poses[i].r + static_cast<int>(std::lround(x[b + 1] / grid.cell)), 0,
                            grid.h - 1);
      const int turn = static_cast<int>(std::lround(x[b + 2] / (2 * kPi / opt.rotations)));
      out[i].k = ((poses[i].k + turn) % opt.rotations + opt.rotations) % opt.rotations;
      if (dims_per == 4)
        out[i].community = std::clamp(static_cast<int>(x[b + 3]), 0, opt.communities - 1);
    }
    return out;
  };
  const auto priorities = [&](const std::vector<double>& x) {
    return std::vector<double>(x.begin() + static_cast<std::ptrdiff_t>(pose_dims), x.end());
  };
  if (opt.optimise && opt.max_iterations > 0 && !problem.order.empty()) {
    const int P = opt.particles;
    std::vector<std::vector<double>> x(static_cast<std::size_t>(P), std::vector<double>(dims, 0.0));
    std::vector<std::vector<double>> v = x, pbest = x;
    std::vector<double> pbest_j(static_cast<std::size_t>(P), kInf);
    // Particle 0 is the heuristic layout itself (no offsets, its own communities); the rest
    // start anywhere in the box.
    for (std::size_t i = 0; i < kept && dims_per == 4; ++i) {
      x[0][i * 4 + 3] = poses[i].community + 0.5;
    }
    // The others start around it: a swarm scattered over the whole box would spend its first
    // iterations on layouts that the repair sends straight back.
    for (int k = 1; k < P; ++k) {
      for (std::size_t d = 0; d < dims; ++d) {
        const bool anywhere = d >= pose_dims || (dims_per == 4 && d % 4 == 3);
        x[static_cast<std::size_t>(k)][d] =
            anywhere
                ? lo[d] + u(rng) * (hi[d] - lo[d])
                : std::clamp(x[0][d] + 0.3 * (2 * u(rng) - 1) * (hi[d] - lo[d]), lo[d], hi[d]);
      }
    }
    for (int k = 0; k < P; ++k) {
      for (std::size_t d = 0; d < dims; ++d) {
        v[static_cast<std::size_t>(k)][d] = 0.1 * (2 * u(rng) - 1) * (hi[d] - lo[d]);
      }
    }
    std::vector<double> gbest = x[0];
    double gbest_j = result.heuristic.objective;
    std::vector<double> j(static_cast<std::size_t>(P));
    result.stop_reason = "iteration cap reached before the objective settled";
    for (int it = 0; it < opt.max_iterations; ++it) {
#pragma omp parallel for schedule(dynamic, 1)
      for (int k = 0; k < P; ++k) {
        Workspace& ws = spaces[static_cast<std::size_t>(omp_get_thread_num())];
        j[static_cast<std::size_t>(k)] =
            evaluate(problem, decode(x[static_cast<std::size_t>(k)]),
                     priorities(x[static_cast<std::size_t>(k)]), ws)
                .objective;
      }
      result.evaluations += P;
      for (int k = 0; k < P; ++k) {
        if (j[static_cast<std::size_t>(k)] < pbest_j[static_cast<std::size_t>(k)]) {
          pbest_j[static_cast<std::size_t>(k)] = j[static_cast<std::size_t>(k)];
          pbest[static_cast<std::size_t>(k)] = x[static_cast<std::size_t>(k)];
        }
        if (j[static_cast<std::size_t>(k)] < gbest_j) {
          gbest_j = j[static_cast<std::size_t>(k)];
          gbest = x[static_cast<std::size_t>(k)];
        }
      }
      result.history.push_back(gbest_j);
      result.iterations = it + 1;
      progress.update(0.3 + 0.7 * static_cast<double>(it + 1) / opt.max_iterations);
      if (it + 1 >= opt.patience) {
        const double before = result.history[static_cast<std::size_t>(it + 1 - opt.patience)];
        if (before - gbest_j <= opt.tolerance * std::max(std::abs(before), 1e-12)) {
          result.converged = true;
          result.stop_reason = "best objective improved by less than " +
                               std::to_string(opt.tolerance) + " (relative) over " +
                               std::to_string(opt.patience) + " iterations";
          break;
        }
      }
      for (int k = 0; k < P; ++k) {
        auto& xk = x[static_cast<std::size_t>(k)];
        auto& vk = v[static_cast<std::size_t>(k)];
        for (std::size_t d = 0; d < dims; ++d) {
          const double span = hi[d] - lo[d];
          vk[d] = opt.inertia * vk[d] +
                  opt.cognitive * u(rng) * (pbest[static_cast<std::size_t>(k)][d] - xk[d]) +
                  opt.social * u(rng) * (gbest[d] - xk[d]);
          vk[d] = std::clamp(vk[d], -0.5 * span, 0.5 * span);
          xk[d] = std::clamp(xk[d] + vk[d], lo[d], hi[d]);
        }
      }
    }
    if (gbest_j < result.heuristic.objective) {
      best_poses = decode(gbest);
      best_priority = priorities(gbest);
    }
  } else {
    result.stop_reason = opt.optimise ? "nothing to optimise" : "optimisation off";
    result.converged = !opt.optimise ? false : true;
  }
  result.pso_ms = ms_since(t_pso);

  // The chosen layout, in site coordinates.
  Workspace& ws = spaces[0];
  result.final = evaluate(problem, best_poses, best_priority, ws, &result.over_quota);
  for (std::size_t i = 0; i < kept; ++i) {
    const Pose& pose = ws.poses[i];
    PlacedPolygon out;
    out.id = static_cast<int>(i);
    out.type = problem.shapes[i].type;
    out.community = pose.community;
    out.centre = grid.centre(pose.c, pose.r);
    out.angle_rad = 2 * kPi * pose.k / opt.rotations;
    out.area_m2 = problem.shapes[i].area;
    for (const Vec2& v : problem.shapes[i].local) {
      out.vertices.push_back(place(pose, v, grid, opt.rotations));
    }
    out.score = ws.f[i];
    result.polygons.push_back(std::move(out));
  }
  for (std::size_t j = 0; j < problem.order.size(); ++j) {
    const auto [poly, k] = problem.order[j];
    const Slot& slot = problem.slots[static_cast<std::size_t>(poly)][static_cast<std::size_t>(k)];
    PlacedPlant plant;
    plant.species = ws.assigned[j];
    plant.polygon = poly;
    plant.position = ws.world[j];
    plant.crown_radius_m = species[static_cast<std::size_t>(plant.species)].crown_radius_m;
    plant.slot_radius_m = slot.radius;
    plant.rotation_rad =
        std::fmod(slot.turn + result.polygons[static_cast<std::size_t>(poly)].angle_rad, 2 * kPi);
    plant.q = ws.q[j];
    result.plants.push_back(plant);
  }
  // Stable output order: by polygon, then position.
  std::stable_sort(result.plants.begin(), result.plants.end(),
                   [](const PlacedPlant& a, const PlacedPlant& b) {
                     if (a.polygon != b.polygon) return a.polygon < b.polygon;
                     if (a.position.x != b.position.x) return a.position.x < b.position.x;
                     return a.position.y < b.position.y;
                   });
  result.violations = check_layout(zones, result.polygons, result.plants, species);
  progress.finish();
  result.total_ms = ms_since(t0);
  return result;
}

Violations check_layout(const ZoneRaster& zones, const std::vector<PlacedPolygon>& polygons,
                        const std::vector<PlacedPlant>& plants,
                        const std::vector<SpeciesSpec>& species) {
  Violations v;
  std::vector<Vec2> points;
  for (const PlacedPlant& p : plants) points.push_back(p.position);
  double max_r = 0;
  for (const PlacedPlant& p : plants) max_r = std::max(max_r, p.crown_radius_m);
  Buckets buckets;
  buckets.build(points, std::max(2 * max_r, 0.25));
  for (std::size_t i = 0; i < plants.size(); ++i) {
    const PlacedPlant& a = plants[i];
    const Layer la = species[static_cast<std::size_t>(a.species)].layer;
    buckets.near(a.position, a.crown_radius_m + max_r, [&](int j) {
      if (static_cast<std::size_t>(j) <= i) return;
      const PlacedPlant& b = plants[static_cast<std::size_t>(j)];
      if (dist(a.position, b.position) >= a.crown_radius_m + b.crown_radius_m - 1e-6) return;
      const Layer lb = species[static_cast<std::size_t>(b.species)].layer;
      if (la == Layer::Tree && lb == Layer::Tree)
        ++v.tree_overlap;
      else if (la == Layer::Shrub && lb == Layer::Shrub)
        ++v.shrub_overlap;
      else
        ++v.shrub_under_tree;
    });
  }
  // Polygons against the zone cells whose centres they hold.
  std::vector<int> owner(zones.cells.size(), -1);
  for (std::size_t p = 0; p < polygons.size(); ++p) {
    const Ring& ring = polygons[p].vertices;
    double x0 = kInf, y0 = kInf, x1 = -kInf, y1 = -kInf;
    for (const Vec2& q : ring) {
      x0 = std::min(x0, q.x);
      y0 = std::min(y0, q.y);
      x1 = std::max(x1, q.x);
      y1 = std::max(y1, q.y);
    }
    const double cs = zones.cell_size_m;
    bool on_b = false, overlap = false;
    const int c0 = static_cast<int>(std::floor((x0 - zones.origin_x) / cs)),
              c1 = static_cast<int>(std::floor((x1 - zones.origin_x) / cs));
    const int r0 = static_cast<int>(std::floor((y0 - zones.origin_y) / cs)),
              r1 = static_cast<int>(std::floor((y1 - zones.origin_y) / cs));
    for (int r = r0; r <= r1; ++r) {
      for (int c = c0; c <= c1; ++c) {
        const Vec2 centre{zones.origin_x + (c + 0.5) * cs, zones.origin_y + (r + 0.5) * cs};
        if (!point_in(ring, centre)) continue;
        if (c < 0 || r < 0 || c >= zones.width || r >= zones.height ||
            zones.at(c, r) != static_cast<std::uint8_t>(Zone::Lawn)) {
          on_b = true;
          continue;
        }
        int& o = owner[static_cast<std::size_t>(r) * zones.width + c];
        if (o >= 0 && o != static_cast<int>(p)) overlap = true;
        o = static_cast<int>(p);
      }
    }
    v.polygon_on_non_layout += on_b;
    v.polygon_overlap += overlap;
  }
  return v;
}

}  // namespace verdant::layout
