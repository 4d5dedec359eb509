// SPDX-License-Identifier: GPL-3.0-or-later
// Site zones from a scan: ground by the file's class or SMRF, objects split into buildings and
// trees, ground split by colour, slope and width.
#include "verdant/site/classify.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <deque>
#include <limits>
#include <stdexcept>

#include "verdant/common/parallel.hpp"

namespace verdant::site {

namespace {

using layout::Zone;

struct Cell {
  int ground = 0;
  double ground_z = 0.0;
  double r = 0, g = 0, b = 0;
  int objects = 0;
  double top = -std::numeric_limits<double>::infinity();
  int water_class = 0, building_class = 0;
  int points = 0;
};

// Connected components (8-neighbours) of the cells where `in` holds.
std::vector<std::vector<std::size_t>> components(int w, int h,
                                                 const std::vector<std::uint8_t>& in) {
  std::vector<std::vector<std::size_t>> out;
  std::vector<std::uint8_t> seen(in.size(), 0);
  std::deque<std::size_t> queue;
  for (std::size_t start = 0; start < in.size(); ++start) {
    if (!in[start] || seen[start]) continue;
    out.emplace_back();
    seen[start] = 1;
    queue.push_back(start);
    while (!queue.empty()) {
      const std::size_t i = queue.front();
      queue.pop_front();
      out.back().push_back(i);
      const int c = static_cast<int>(i % static_cast<std::size_t>(w));
      const int r = static_cast<int>(i / static_cast<std::size_t>(w));
      for (int dr = -1; dr <= 1; ++dr) {
        for (int dc = -1; dc <= 1; ++dc) {
          const int cc = c + dc, rr = r + dr;
          if (cc < 0 || rr < 0 || cc >= w || rr >= h) continue;
          const std::size_t j = static_cast<std::size_t>(rr) * w + cc;
          if (in[j] && !seen[j]) {
            seen[j] = 1;
            queue.push_back(j);
          }
        }
      }
    }
  }
  return out;
}

// Chamfer distance (in cells) from each cell to the nearest cell where `in` is false.
std::vector<float> inside_distance(int w, int h, const std::vector<std::uint8_t>& in) {
  const float big = 1e9f, a = 1.0f, d = 1.41421f;
  std::vector<float> dist(in.size());
  for (std::size_t i = 0; i < in.size(); ++i) dist[i] = in[i] ? big : 0.0f;
  const auto at = [&](int c, int r) -> float {
    return (c < 0 || r < 0 || c >= w || r >= h) ? 0.0f : dist[static_cast<std::size_t>(r) * w + c];
  };
  for (int r = 0; r < h; ++r) {
    for (int c = 0; c < w; ++c) {
      float& v = dist[static_cast<std::size_t>(r) * w + c];
      if (v == 0.0f) continue;
      v = std::min(
          {v, at(c - 1, r) + a, at(c, r - 1) + a, at(c - 1, r - 1) + d, at(c + 1, r - 1) + d});
    }
  }
  for (int r = h - 1; r >= 0; --r) {
    for (int c = w - 1; c >= 0; --c) {
      float& v = dist[static_cast<std::size_t>(r) * w + c];
      if (v == 0.0f) continue;
      v = std::min(
          {v, at(c + 1, r) + a, at(c, r + 1) + a, at(c + 1, r + 1) + d, at(c - 1, r + 1) + d});
    }
  }
  return dist;
}

}  // namespace

ClassifyResult classify_site(const PointCloud& cloud, const ClassifyOptions& opt,
                             const ProgressCallback& progress) {
  const auto t0 = std::chrono::steady_clock::now();
  if (cloud.size() == 0) throw std::invalid_argument("the cloud has no points; nothing to zone");
  ProgressReporter report(progress);
  ClassifyResult out;
  double x0 = std::numeric_limits<double>::infinity(), y0 = x0, x1 = -x0, y1 = -x0;
  for (const auto& p : cloud.points) {
    x0 = std::min(x0, static_cast<double>(p.x()));
    y0 = std::min(y0, static_cast<double>(p.y()));
    x1 = std::max(x1, static_cast<double>(p.x()));
    y1 = std::max(y1, static_cast<double>(p.y()));
  }
  const double area = std::max((x1 - x0) * (y1 - y0), 1e-6);
  const double cell =
      opt.cell_m > 0 ? opt.cell_m
                     : std::max(0.25, 2.0 * std::sqrt(area / static_cast<double>(cloud.size())));
  const int w = static_cast<int>((x1 - x0) / cell) + 1, h = static_cast<int>((y1 - y0) / cell) + 1;
  if (static_cast<double>(w) * h > 2e8) {
    throw std::invalid_argument("the cloud spans too many zone cells at " + std::to_string(cell) +
                                " m; give a coarser cell size (or check the units)");
  }
  const std::size_t n = static_cast<std::size_t>(w) * static_cast<std::size_t>(h);

  // Ground: the file's class 2 when it has one, else the ground filter.
  std::vector<std::uint8_t> ground(cloud.size(), 0);
  if (cloud.has_classification() &&
      std::any_of(cloud.classification.begin(), cloud.classification.end(),
                  [](std::uint8_t c) { return c == asprs::kGround; })) {
    for (std::size_t i = 0; i < cloud.size(); ++i)
      ground[i] = cloud.classification[i] == asprs::kGround;
    out.ground_from_file = true;
  } else {
    ground = preprocess::ground_filter(cloud, opt.ground).ground;
  }
  report.update(0.3);
  std::vector<Cell> cells(n);
  const auto index = [&](double x, double y) {
    const int c = std::clamp(static_cast<int>((x - x0) / cell), 0, w - 1);
    const int r = std::clamp(static_cast<int>((y - y0) / cell), 0, h - 1);
    return static_cast<std::size_t>(r) * w + c;
  };
  out.colour_used = cloud.has_colors();
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    const auto& p = cloud.points[i];
    Cell& k = cells[index(p.x(), p.y())];
    ++k.points;
    if (cloud.has_classification()) {
      k.water_class += cloud.classification[i] == asprs::kWater;
      k.building_class += cloud.classification[i] == asprs::kBuilding;
    }
    if (ground[i]) {
      ++k.ground;
      k.ground_z += p.z();
      if (out.colour_used) {
        k.r += cloud.colors[i].r;
        k.g += cloud.colors[i].g;
        k.b += cloud.colors[i].b;
      }
    } else {
      ++k.objects;
      k.top = std::max(k.top, static_cast<double>(p.z()));
    }
  }
  // The terrain: mean ground height per cell, gaps filled from the nearest ground cell.
  std::vector<double> dtm(n, std::numeric_limits<double>::quiet_NaN());
  std::deque<std::size_t> queue;
  for (std::size_t i = 0; i < n; ++i) {
    if (cells[i].ground) {
      dtm[i] = cells[i].ground_z / cells[i].ground;
      queue.push_back(i);
    }
  }
  if (queue.empty())
    throw std::invalid_argument("no ground points in the cloud; the site cannot be zoned");
  while (!queue.empty()) {
    const std::size_t i = queue.front();
    queue.pop_front();
    const int c = static_cast<int>(i % static_cast<std::size_t>(w)),
              r = static_cast<int>(i / static_cast<std::size_t>(w));
    for (const auto& [dc, dr] :
         {std::pair{1, 0}, std::pair{-1, 0}, std::pair{0, 1}, std::pair{0, -1}}) {
      const int cc = c + dc, rr = r + dr;
      if (cc < 0 || rr < 0 || cc >= w || rr >= h) continue;
      const std::size_t j = static_cast<std::size_t>(rr) * w + cc;
      if (std::isnan(dtm[j])) {
        dtm[j] = dtm[i];
        queue.push_back(j);
      }
    }
  }
  report.update(0.5);

  std::vector<std::uint8_t> label(n, static_cast<std::uint8_t>(Zone::Lawn));
  // Objects: cells with returns well above the terrain, joined into objects.
  std::vector<std::uint8_t> object(n, 0);
  for (std::size_t i = 0; i < n; ++i)
    object[i] = cells[i].objects > 0 && cells[i].top - dtm[i] > opt.object_height_m;
  for (const auto& comp : components(w, h, object)) {
    // A roof: its top is a plane and no beam reaches the ground beneath it.
    Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
    Eigen::Vector3d bvec = Eigen::Vector3d::Zero();
    int with_ground = 0, building_class = 0, points = 0;
    for (std::size_t i : comp) {
      const double x = (static_cast<double>(i % w) + 0.5) * cell,
                   y = (static_cast<double>(i / w) + 0.5) * cell;
      const Eigen::Vector3d row(x, y, 1.0);
      A += row * row.transpose();
      bvec += row * cells[i].top;
      with_ground += cells[i].ground > 0;
      building_class += cells[i].building_class;
      points += cells[i].points;
    }
    double rms = std::numeric_limits<double>::infinity();
    if (comp.size() >= 3) {
      const Eigen::Vector3d plane = A.ldlt().solve(bvec);
      double sum = 0;
      for (std::size_t i : comp) {
        const double x = (static_cast<double>(i % w) + 0.5) * cell,
                     y = (static_cast<double>(i / w) + 0.5) * cell;
        const double e = cells[i].top - (plane[0] * x + plane[1] * y + plane[2]);
        sum += e * e;
      }
      rms = std::sqrt(sum / static_cast<double>(comp.size()));
    }
    const double m2 = static_cast<double>(comp.size()) * cell * cell;
    const bool by_class = building_class * 2 > points;
    const bool building =
        by_class ||
        (m2 >= opt.min_building_m2 && rms <= opt.building_roughness_m &&
         with_ground <= opt.building_max_ground_share * static_cast<double>(comp.size()));
    if (building) {
      for (std::size_t i : comp) label[i] = static_cast<std::uint8_t>(Zone::Building);
    }
    out.buildings += building;
    if (building) continue;
    // Trees: crown-height maxima within a window that widens with height; each cell of the
    // object goes to its nearest maximum, and the cells a tree gathers are its crown.
    std::vector<std::size_t> tops;
    for (std::size_t i : comp) {
      const double height = cells[i].top - dtm[i];
      const int reach = std::max(1, static_cast<int>(std::ceil((1.0 + 0.12 * height) / cell)));
      const int c = static_cast<int>(i % w), r = static_cast<int>(i / w);
      bool highest = true;
      for (int dr = -reach; dr <= reach && highest; ++dr) {
        for (int dc = -reach; dc <= reach && highest; ++dc) {
          const int cc = c + dc, rr = r + dr;
          if ((dc == 0 && dr == 0) || cc < 0 || rr < 0 || cc >= w || rr >= h ||
              dc * dc + dr * dr > reach * reach)
            continue;
          const std::size_t j = static_cast<std::size_t>(rr) * w + cc;
          if (!object[j]) continue;
          const double other = cells[j].top - dtm[j];
          if (other > height || (other == height && j < i)) highest = false;
        }
      }
      if (highest) tops.push_back(i);
    }
    std::vector<double> gathered(tops.size(), 0.0);
    for (std::size_t i : comp) {
      const double x = static_cast<double>(i % w), y = static_cast<double>(i / w);
      std::size_t best = 0;
      double best_d = std::numeric_limits<double>::infinity();
      for (std::size_t t = 0; t < tops.size(); ++t) {
        const double d =
            std::hypot(x - static_cast<double>(tops[t] % w), y - static_cast<double>(tops[t] / w));
        if (d < best_d) {
          best_d = d;
          best = t;
        }
      }
      if (!tops.empty()) gathered[best] += cell * cell;
    }
    for (std::size_t t = 0; t < tops.size(); ++t) {
      const std::size_t i = tops[t];
      DetectedTree tree;
      tree.x = cloud.origin.x() + x0 + (static_cast<double>(i % w) + 0.5) * cell;
      tree.y = cloud.origin.y() + y0 + (static_cast<double>(i / w) + 0.5) * cell;
      tree.height_m = cells[i].top - dtm[i];
      tree.crown_diameter_m = 2.0 * std::sqrt(gathered[t] / 3.14159265358979);
      out.trees.push_back(tree);
    }
  }
  report.update(0.7);

  // Ground cells: water by class or colour; paving by grey colour; steep by slope.
  std::vector<std::uint8_t> empty(n, 0), paved(n, 0);
  for (std::size_t i = 0; i < n; ++i) {
    if (label[i] == static_cast<std::uint8_t>(Zone::Building)) continue;
    const Cell& k = cells[i];
    if (k.points == 0) {
      empty[i] = 1;
      continue;
    }
    if (k.water_class * 2 > k.points) {
      label[i] = static_cast<std::uint8_t>(Zone::Water);
      continue;
    }
    if (out.colour_used && k.ground > 0) {
      const double r = k.r / k.ground, g = k.g / k.ground, b = k.b / k.ground;
      const double sum = r + g + b + 1e-9;
      const double excess_green = (2 * g - r - b) / sum;
      const double hi = std::max({r, g, b}), lo = std::min({r, g, b});
      const double saturation = hi > 0 ? (hi - lo) / hi : 0.0;
      if (b > 1.1 * r && b > 1.05 * g) {  // bluish: open water
        label[i] = static_cast<std::uint8_t>(Zone::Water);
      } else if (excess_green <= opt.green_index && saturation < opt.grey_saturation) {
        paved[i] = 1;
      }
    }
  }
  // No returns: water where the data surrounds the gap, outside where it reaches the edge.
  for (const auto& comp : components(w, h, empty)) {
    bool edge = false;
    for (std::size_t i : comp) {
      const int c = static_cast<int>(i % w), r = static_cast<int>(i / w);
      edge = edge || c == 0 || r == 0 || c == w - 1 || r == h - 1;
    }
    const bool pond = !edge && static_cast<double>(comp.size()) * cell * cell >= opt.min_water_m2;
    for (std::size_t i : comp) {
      label[i] = static_cast<std::uint8_t>(pond ? Zone::Water : edge ? Zone::Outside : Zone::Lawn);
    }
  }
  // Open water that returned the beam: a surface flat and level to a centimetre or two over
  // metres, which lawn (micro-relief) and most paving (graded to drain at 1-2 %) are not. Each
  // ground cell fits a plane to the ground heights round it; the level, smooth cells that join
  // into a sheet of at least min_open_water_m2 within a band of water_band_m are water. Colour,
  // where there is any, overrules it: grey cells are paving, green ones grass, however level (a
  // laser-graded sports field is as level as a pond; without colour it is zoned water).
  if (opt.water_rms_m > 0) {
    const int reach = std::max(2, static_cast<int>(std::ceil(opt.water_window_m / cell)));
    // Calls f(dc, dr, j) for the ground cells j within `reach` of (c, r).
    const auto window = [&](int c, int r, auto&& f) {
      for (int dr = -reach; dr <= reach; ++dr) {
        for (int dc = -reach; dc <= reach; ++dc) {
          const int cc = c + dc, rr = r + dr;
          if (cc < 0 || rr < 0 || cc >= w || rr >= h || dc * dc + dr * dr > reach * reach) continue;
          const std::size_t j = static_cast<std::size_t>(rr) * w + cc;
          if (cells[j].ground > 0) f(dc, dr, j);
        }
      }
    };
    std::vector<std::uint8_t> level(n, 0);
    parallel_for(static_cast<std::size_t>(h), 16, [&](std::size_t row_begin, std::size_t row_end) {
      for (int r = static_cast<int>(row_begin); r < static_cast<int>(row_end); ++r) {
        for (int c = 0; c < w; ++c) {
          const std::size_t i = static_cast<std::size_t>(r) * w + c;
          if (cells[i].ground == 0 || label[i] != static_cast<std::uint8_t>(Zone::Lawn) ||
              paved[i] || object[i])
            continue;
          if (out.colour_used) {
            const Cell& k = cells[i];
            const double red = k.r / k.ground, green = k.g / k.ground, blue = k.b / k.ground;
            if ((2 * green - red - blue) / (red + green + blue + 1e-9) > opt.green_index) continue;
          }
          Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
          Eigen::Vector3d bvec = Eigen::Vector3d::Zero();
          int used = 0;
          window(c, r, [&](int dc, int dr, std::size_t j) {
            const Eigen::Vector3d row(dc * cell, dr * cell, 1.0);
            A += row * row.transpose();
            bvec += row * dtm[j];
            ++used;
          });
          if (used < 8) continue;
          const Eigen::Vector3d plane = A.ldlt().solve(bvec);
          if (std::hypot(plane[0], plane[1]) > opt.water_slope) continue;
          double sum = 0;
          window(c, r, [&](int dc, int dr, std::size_t j) {
            const double e = dtm[j] - (plane[0] * dc * cell + plane[1] * dr * cell + plane[2]);
            sum += e * e;
          });
          level[i] = std::sqrt(sum / used) <= opt.water_rms_m;
        }
      }
    });
    for (const auto& comp : components(w, h, level)) {
      if (static_cast<double>(comp.size()) * cell * cell < opt.min_open_water_m2) continue;
      std::vector<double> z;
      for (std::size_t i : comp) z.push_back(dtm[i]);
      std::sort(z.begin(), z.end());
      const double band = z[z.size() * 95 / 100] - z[z.size() * 5 / 100];
      if (band > opt.water_band_m) continue;
      // The window of a cell near the shore reaches the bank, so the sheet stops short of it:
      // grow it over the ground cells at its level (within twice water_rms_m of its median).
      const double level_z = z[z.size() / 2];
      std::deque<std::size_t> grow(comp.begin(), comp.end());
      for (std::size_t i : comp) label[i] = static_cast<std::uint8_t>(Zone::Water);
      while (!grow.empty()) {
        const std::size_t i = grow.front();
        grow.pop_front();
        const int c = static_cast<int>(i % w), r = static_cast<int>(i / w);
        for (int dr = -1; dr <= 1; ++dr) {
          for (int dc = -1; dc <= 1; ++dc) {
            const int cc = c + dc, rr = r + dr;
            if (cc < 0 || rr < 0 || cc >= w || rr >= h) continue;
            const std::size_t j = static_cast<std::size_t>(rr) * w + cc;
            if (cells[j].ground == 0 || label[j] != static_cast<std::uint8_t>(Zone::Lawn) ||
                paved[j] || object[j] || std::abs(dtm[j] - level_z) > 2 * opt.water_rms_m)
              continue;
            label[j] = static_cast<std::uint8_t>(Zone::Water);
            grow.push_back(j);
          }
        }
      }
    }
  }
  // Paved areas: paths are narrow, roads long and wide, the rest paving.
  const std::vector<float> half_width = inside_distance(w, h, paved);
  for (const auto& comp : components(w, h, paved)) {
    float widest = 0;
    for (std::size_t i : comp) widest = std::max(widest, half_width[i]);
    const double hw = widest * cell;
    const double m2 = static_cast<double>(comp.size()) * cell * cell;
    const Zone zone = hw <= opt.path_half_width_m
                          ? Zone::Path
                          : (m2 / (4.0 * hw * hw) > 6.0 ? Zone::Road : Zone::Paving);
    for (std::size_t i : comp) label[i] = static_cast<std::uint8_t>(zone);
  }
  // Slopes too steep to plant, on what is still lawn.
  for (int r = 0; r < h; ++r) {
    for (int c = 0; c < w; ++c) {
      const std::size_t i = static_cast<std::size_t>(r) * w + c;
      if (label[i] != static_cast<std::uint8_t>(Zone::Lawn)) continue;
      const auto z = [&](int cc, int rr) {
        return dtm[static_cast<std::size_t>(std::clamp(rr, 0, h - 1)) * w +
                   std::clamp(cc, 0, w - 1)];
      };
      const double gx = (z(c + 1, r) - z(c - 1, r)) / (2 * cell),
                   gy = (z(c, r + 1) - z(c, r - 1)) / (2 * cell);
      if (std::hypot(gx, gy) > opt.steep_slope) label[i] = static_cast<std::uint8_t>(Zone::Steep);
    }
  }
  // Existing trees keep their drip lines free (root protection, BS 5837 when the stem is not
  // measured).
  for (const DetectedTree& t : out.trees) {
    const double cx = t.x - cloud.origin.x() - x0, cy = t.y - cloud.origin.y() - y0;
    const double radius = t.crown_diameter_m / 2.0;
    const int c0 = std::max(0, static_cast<int>((cx - radius) / cell)),
              c1 = std::min(w - 1, static_cast<int>((cx + radius) / cell));
    const int r0 = std::max(0, static_cast<int>((cy - radius) / cell)),
              r1 = std::min(h - 1, static_cast<int>((cy + radius) / cell));
    for (int r = r0; r <= r1; ++r) {
      for (int c = c0; c <= c1; ++c) {
        const std::size_t i = static_cast<std::size_t>(r) * w + c;
        if (std::hypot((c + 0.5) * cell - cx, (r + 0.5) * cell - cy) <= radius &&
            label[i] != static_cast<std::uint8_t>(Zone::Building) &&
            label[i] != static_cast<std::uint8_t>(Zone::Water)) {
          label[i] = static_cast<std::uint8_t>(Zone::Tree);
        }
      }
    }
  }
  out.zones.origin_x = cloud.origin.x() + x0;
  out.zones.origin_y = cloud.origin.y() + y0;
  out.zones.cell_size_m = cell;
  out.zones.width = w;
  out.zones.height = h;
  out.zones.cells = std::move(label);
  report.finish();
  out.elapsed_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

}  // namespace verdant::site
