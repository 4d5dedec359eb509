// SPDX-License-Identifier: GPL-3.0-or-later
#include "verdant/site/dxf_plan.hpp"

#include <dxflib/dl_creationadapter.h>
#include <dxflib/dl_dxf.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>

#include "verdant/common/errors.hpp"

namespace verdant::site {
namespace {

constexpr double kPi = 3.14159265358979323846;

class Collector : public DL_CreationAdapter {
 public:
  explicit Collector(DxfPlan& plan) : plan_(plan) {}

  void addLayer(const DL_LayerData& data) override { plan_.layers.push_back(data.name); }
  void addBlock(const DL_BlockData&) override {
    finish();
    ++in_block_;
  }
  void endBlock() override {
    finish();
    in_block_ = std::max(0, in_block_ - 1);
  }
  void addPolyline(const DL_PolylineData& data) override {
    finish();
    if (in_block_) return;
    open_ = true;
    closed_ = (data.flags & 1) != 0;
    ring_ = {layer(), {}};
    bulges_.clear();
  }
  void addVertex(const DL_VertexData& data) override {
    if (!open_) return;
    ring_.points.push_back({data.x, data.y});
    bulges_.push_back(data.bulge);
  }
  void endSequence() override { finish(); }
  void endEntity() override { finish(); }
  void addCircle(const DL_CircleData& data) override {
    finish();
    if (!in_block_) plan_.circles.push_back({layer(), data.cx, data.cy, data.radius});
  }
  void addPoint(const DL_PointData& data) override {
    finish();
    if (!in_block_) plan_.points.push_back({layer(), data.x, data.y});
  }
  void setVariableInt(const std::string& key, int value, int) override {
    if (key == "$INSUNITS") plan_.insunits = value;
  }
  void done() { finish(); }

 private:
  std::string layer() { return getAttributes().getLayer(); }

  // A bulge b on the segment from p to q is an arc of 4 atan(b) radians (positive:
  // anticlockwise); it is followed in chords of at most 10 degrees.
  void arc(const std::array<double, 2>& p, const std::array<double, 2>& q, double bulge,
           std::vector<std::array<double, 2>>& out) const {
    const double theta = 4.0 * std::atan(bulge);
    const double dx = q[0] - p[0], dy = q[1] - p[1];
    const double chord = std::hypot(dx, dy);
    if (chord == 0.0 || std::abs(theta) < 1e-9) return;
    const double radius = chord / (2.0 * std::sin(std::abs(theta) / 2.0));
    // The centre lies on the chord's perpendicular bisector, on the bulge's left for b > 0.
    const double mid_x = (p[0] + q[0]) / 2.0, mid_y = (p[1] + q[1]) / 2.0;
    const double h = radius * std::cos(theta / 2.0) * (theta > 0 ? 1.0 : -1.0);
    const double cx = mid_x - h * dy / chord, cy = mid_y + h * dx / chord;
    const double start = std::atan2(p[1] - cy, p[0] - cx);
    const int steps = std::max(1, static_cast<int>(std::ceil(std::abs(theta) / (kPi / 18.0))));
    for (int s = 1; s < steps; ++s) {
      const double a = start + theta * s / steps;
      out.push_back({cx + radius * std::cos(a), cy + radius * std::sin(a)});
    }
  }

  void finish() {
    if (!open_) return;
    open_ = false;
    if (!closed_ && ring_.points.size() > 2) {
      const auto& a = ring_.points.front();
      const auto& b = ring_.points.back();
      closed_ = a[0] == b[0] && a[1] == b[1];  // drawn closed by repeating the first vertex
    }
    if (!closed_) {
      ++plan_.open_polylines;
      return;
    }
    std::vector<std::array<double, 2>> points;
    const std::size_t n = ring_.points.size();
    for (std::size_t i = 0; i < n; ++i) {
      points.push_back(ring_.points[i]);
      if (bulges_[i] != 0.0) arc(ring_.points[i], ring_.points[(i + 1) % n], bulges_[i], points);
    }
    if (points.size() > 1 && points.front() == points.back()) points.pop_back();
    if (points.size() >= 3) plan_.rings.push_back({ring_.layer, std::move(points)});
  }

  DxfPlan& plan_;
  int in_block_ = 0;
  bool open_ = false, closed_ = false;
  DxfRing ring_;
  std::vector<double> bulges_;
};

}  // namespace

DxfPlan read_dxf_plan(const std::string& path) {
  std::error_code error;
  if (!std::filesystem::is_regular_file(path, error))
    throw IoError(path + ": no such file (or not a file)");
  {
    std::ifstream probe(path, std::ios::binary);
    if (!probe) throw IoError(path + ": cannot be opened");
    std::string head(4096, '\0');
    probe.read(head.data(), static_cast<std::streamsize>(head.size()));
    head.resize(static_cast<std::size_t>(probe.gcount()));
    if (head.rfind("AutoCAD Binary DXF", 0) == 0)
      throw FormatError(path + ": a binary DXF; save the plan as ASCII DXF");
    if (head.find("SECTION") == std::string::npos)
      throw FormatError(path + ": not a DXF drawing (no SECTION); export the site plan as DXF");
  }
  DxfPlan plan;
  Collector collector(plan);
  DL_Dxf dxf;
  if (!dxf.in(path, &collector)) throw IoError(path + ": dxflib could not read it");
  collector.done();
  return plan;
}

}  // namespace verdant::site
