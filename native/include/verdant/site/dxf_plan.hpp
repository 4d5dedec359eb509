// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <array>
#include <string>
#include <vector>

namespace verdant::site {

// The shapes of a CAD site plan that can be zones: closed polylines (POLYLINE, LWPOLYLINE; arcs
// of bulged segments followed in steps of at most 10 degrees), circles and points, each with its
// layer. Entities inside block definitions are templates, not the plan, and are left out.
struct DxfRing {
  std::string layer;
  std::vector<std::array<double, 2>> points;  // drawing units, not closed (last != first)
};

struct DxfCircle {
  std::string layer;
  double x = 0.0, y = 0.0, radius = 0.0;
};

struct DxfPoint {
  std::string layer;
  double x = 0.0, y = 0.0;
};

struct DxfPlan {
  std::vector<DxfRing> rings;
  std::vector<DxfCircle> circles;
  std::vector<DxfPoint> points;
  std::vector<std::string> layers;  // every layer the drawing names
  int insunits = 0;                 // $INSUNITS: 0 unitless, 1 in, 2 ft, 4 mm, 5 cm, 6 m, ...
  std::size_t open_polylines = 0;   // polylines not closed: outlines cannot be zones
};

// Reads a DXF drawing (ASCII, any release dxflib reads) with dxflib. Throws IoError when the
// file cannot be read and FormatError when it holds no DXF entities section.
DxfPlan read_dxf_plan(const std::string& path);

}  // namespace verdant::site
