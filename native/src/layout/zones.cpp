// SPDX-License-Identifier: GPL-3.0-or-later
// The scene matrix M: zone labels, and site-plan polygons rasterised onto it.
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Polygon_2.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "verdant/layout/layout.hpp"

namespace verdant::layout {

const char* zone_name(Zone zone) {
  switch (zone) {
    case Zone::Lawn:
      return "lawn";
    case Zone::Building:
      return "building";
    case Zone::Water:
      return "water";
    case Zone::Road:
      return "road";
    case Zone::Path:
      return "path";
    case Zone::Paving:
      return "paving";
    case Zone::Tree:
      return "tree";
    case Zone::Steep:
      return "steep";
    case Zone::Outside:
      return "outside";
  }
  return "?";
}

const char* polygon_type_name(PolygonType type) {
  switch (type) {
    case PolygonType::Tree:
      return "tree";
    case PolygonType::Shrub:
      return "shrub";
    case PolygonType::Mixed:
      return "mixed";
    case PolygonType::Blank:
      return "blank";
  }
  return "?";
}

void ZoneRaster::validate() const {
  if (!(cell_size_m > 0.0) || !std::isfinite(cell_size_m)) {
    throw std::invalid_argument("zone raster cell size must be a positive number of metres");
  }
  if (!std::isfinite(origin_x) || !std::isfinite(origin_y)) {
    throw std::invalid_argument("zone raster origin must be finite");
  }
  if (width <= 0 || height <= 0) {
    throw std::invalid_argument("zone raster is empty (width and height must be positive)");
  }
  if (cells.size() != static_cast<std::size_t>(width) * static_cast<std::size_t>(height)) {
    throw std::invalid_argument(
        "zone raster has " + std::to_string(cells.size()) +
        " cells, not width x height = " + std::to_string(static_cast<long long>(width) * height));
  }
  for (std::size_t i = 0; i < cells.size(); ++i) {
    if (cells[i] >= kZoneCount) {
      throw std::invalid_argument("zone raster cell " + std::to_string(i) + " has label " +
                                  std::to_string(cells[i]) + ", not one of the " +
                                  std::to_string(kZoneCount) + " zone labels");
    }
  }
}

std::size_t ZoneRaster::count(Zone zone) const {
  return static_cast<std::size_t>(
      std::count(cells.begin(), cells.end(), static_cast<std::uint8_t>(zone)));
}

namespace {

using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;

// Even-odd test of a point against a ring (the ring need not be closed explicitly).
bool inside(const Ring& ring, double x, double y) {
  bool in = false;
  const std::size_t n = ring.size();
  for (std::size_t i = 0, j = n - 1; i < n; j = i++) {
    const Vec2& a = ring[i];
    const Vec2& b = ring[j];
    if ((a.y > y) != (b.y > y) && x < (b.x - a.x) * (y - a.y) / (b.y - a.y) + a.x) in = !in;
  }
  return in;
}

}  // namespace

bool is_simple(const Ring& ring) {
  if (ring.size() < 3) return false;
  CGAL::Polygon_2<Kernel> polygon;
  for (const Vec2& v : ring) polygon.push_back(Kernel::Point_2(v.x, v.y));
  return polygon.is_simple();
}

ZoneRaster rasterize_zones(const std::vector<LabelledPolygon>& polygons, double cell_size_m,
                           Zone background) {
  if (!(cell_size_m > 0.0) || !std::isfinite(cell_size_m)) {
    throw std::invalid_argument("cell size must be a positive number of metres");
  }
  if (polygons.empty()) throw std::invalid_argument("no polygons to rasterise");
  double x0 = std::numeric_limits<double>::infinity(), y0 = x0, x1 = -x0, y1 = -x0;
  for (std::size_t p = 0; p < polygons.size(); ++p) {
    const auto check = [&](const Ring& ring, const char* what) {
      if (ring.size() < 3) {
        throw std::invalid_argument("polygon " + std::to_string(p) + ": its " + what +
                                    " has fewer than 3 vertices");
      }
      for (const Vec2& v : ring) {
        if (!std::isfinite(v.x) || !std::isfinite(v.y)) {
          throw std::invalid_argument("polygon " + std::to_string(p) + " has a non-finite vertex");
        }
      }
      if (!is_simple(ring)) {
        throw std::invalid_argument("polygon " + std::to_string(p) + " (" +
                                    zone_name(polygons[p].label) + "): its " + what +
                                    " crosses itself; fix the site plan (a self-intersecting "
                                    "ring has no inside)");
      }
    };
    check(polygons[p].outer, "outer ring");
    for (const Ring& hole : polygons[p].holes) check(hole, "hole");
    for (const Vec2& v : polygons[p].outer) {
      x0 = std::min(x0, v.x);
      y0 = std::min(y0, v.y);
      x1 = std::max(x1, v.x);
      y1 = std::max(y1, v.y);
    }
  }
  ZoneRaster out;
  out.cell_size_m = cell_size_m;
  out.origin_x = std::floor(x0 / cell_size_m) * cell_size_m;
  out.origin_y = std::floor(y0 / cell_size_m) * cell_size_m;
  const double w = std::ceil((x1 - out.origin_x) / cell_size_m);
  const double h = std::ceil((y1 - out.origin_y) / cell_size_m);
  if (w * h > 4e8) {
    throw std::invalid_argument("the site plan at " + std::to_string(cell_size_m) +
                                " m cells would need " + std::to_string(w * h) +
                                " cells; use a coarser cell size");
  }
  out.width = std::max(1, static_cast<int>(w));
  out.height = std::max(1, static_cast<int>(h));
  out.cells.assign(static_cast<std::size_t>(out.width) * static_cast<std::size_t>(out.height),
                   static_cast<std::uint8_t>(background));
  for (const LabelledPolygon& polygon : polygons) {
    double px0 = polygon.outer[0].x, px1 = px0, py0 = polygon.outer[0].y, py1 = py0;
    for (const Vec2& v : polygon.outer) {
      px0 = std::min(px0, v.x);
      px1 = std::max(px1, v.x);
      py0 = std::min(py0, v.y);
      py1 = std::max(py1, v.y);
    }
    const int c0 = std::max(0, static_cast<int>((px0 - out.origin_x) / cell_size_m) - 1);
    const int c1 =
        std::min(out.width - 1, static_cast<int>((px1 - out.origin_x) / cell_size_m) + 1);
    const int r0 = std::max(0, static_cast<int>((py0 - out.origin_y) / cell_size_m) - 1);
    const int r1 =
        std::min(out.height - 1, static_cast<int>((py1 - out.origin_y) / cell_size_m) + 1);
    for (int r = r0; r <= r1; ++r) {
      const double y = out.origin_y + (r + 0.5) * cell_size_m;
      for (int c = c0; c <= c1; ++c) {
        const double x = out.origin_x + (c + 0.5) * cell_size_m;
        if (!inside(polygon.outer, x, y)) continue;
        bool in_hole = false;
        for (const Ring& hole : polygon.holes) in_hole = in_hole || inside(hole, x, y);
        if (!in_hole) {
          out.cells[static_cast<std::size_t>(r) * out.width + c] =
              static_cast<std::uint8_t>(polygon.label);
        }
      }
    }
  }
  return out;
}

}  // namespace verdant::layout
