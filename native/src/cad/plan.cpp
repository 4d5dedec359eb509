// SPDX-License-Identifier: GPL-3.0-or-later
// The planting plan as DXF R2000, written with dxflib. What dxflib does not write is written
// here by hand through its writer: attribute definitions (ATTDEF), inserts carrying attributes
// (INSERT with 66 = 1, ATTRIB, SEQEND), and the owner handles of the OBJECTS section, which
// dxflib leaves out and the DXF reference requires.
#include "verdant/cad/plan.hpp"

#include <dxflib/dl_attributes.h>
#include <dxflib/dl_codes.h>
#include <dxflib/dl_dxf.h>
#include <dxflib/dl_writer_ascii.h>

#include <algorithm>
#include <charconv>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <system_error>

#include "verdant/common/errors.hpp"

namespace verdant::cad {

namespace {

constexpr double kPi = 3.14159265358979323846;

// dxflib's own writer ends every line with std::endl, a system call per group code; this one
// keeps the drawing in memory and the file is written once. Reals are written in their
// shortest round-trip form, so survey coordinates keep every digit.
class BufferedWriter : public DL_WriterA {
 public:
  explicit BufferedWriter(DL_Codes::version dxf_version) : DL_WriterA("/dev/null", dxf_version) {}
  void dxfReal(int gc, double value) const override {
    code(gc);
    char buffer[64];
    const auto [end, ec] = std::to_chars(buffer, buffer + sizeof(buffer), value);
    std::string text(buffer, ec == std::errc() ? end : buffer);
    if (text.find_first_of(".eEn") == std::string::npos) text += ".0";
    text_ += text;
    text_ += '\n';
  }
  void dxfInt(int gc, int value) const override {
    code(gc);
    text_ += std::to_string(value);
    text_ += '\n';
  }
  void dxfHex(int gc, int value) const override {
    code(gc);
    char buffer[16];
    std::snprintf(buffer, sizeof(buffer), "%X", static_cast<unsigned>(value));
    text_ += buffer;
    text_ += '\n';
  }
  void dxfString(int gc, const char* value) const override { dxfString(gc, std::string(value)); }
  void dxfString(int gc, const std::string& value) const override {
    code(gc);
    text_ += value;
    text_ += '\n';
  }
  std::string& text() { return text_; }

 private:
  void code(int gc) const {
    if (gc < 10)
      text_ += "  ";
    else if (gc < 100)
      text_ += ' ';
    text_ += std::to_string(gc);
    text_ += '\n';
  }
  mutable std::string text_;
};

struct LayerSpec {
  const char* name;
  int colour;
};
// US National CAD Standard: discipline L (landscape), major group PLNT (planting), SITE,
// ANNO (annotation).
constexpr LayerSpec kLayers[] = {
    {"0", 7},
    {"L-PLNT-TREE", 3},
    {"L-PLNT-SHRB", 82},
    {"L-PLNT-GRND", 52},
    {"L-PLNT-BEDS", 34},
    {"L-SITE-LAWN", 94},
    {"L-SITE-BLDG", 8},
    {"L-SITE-WATR", 151},
    {"L-SITE-ROAD", 9},
    {"L-SITE-WALK", 42},
    {"L-SITE-PAVE", 253},
    {"L-SITE-SLOP", 22},
    {"L-SITE-TREE", 96},
    {"L-SITE-RPZN", 30},
    {"L-ANNO-SCHD", 7},
    {"L-ANNO-NARW", 7},
    {"L-ANNO-SCAL", 7},
    {"L-ANNO-TTLB", 7},
    {"L-ANNO-LGND", 7},
};

struct ZoneStyle {
  const char* zone;
  const char* layer;
  const char* hatch;  // "" for none, "SOLID" for a fill
};
// The zones of the scene matrix on their layers. Existing trees are drawn as circles with their
// root protection zones instead of as the cells those cover; cells outside the site are not
// drawn.
constexpr ZoneStyle kZoneStyles[] = {
    {"lawn", "L-SITE-LAWN", ""},       {"building", "L-SITE-BLDG", "ANSI31"},
    {"water", "L-SITE-WATR", "SOLID"}, {"road", "L-SITE-ROAD", ""},
    {"path", "L-SITE-WALK", ""},       {"paving", "L-SITE-PAVE", "ANSI37"},
    {"steep", "L-SITE-SLOP", ""},
};

const ZoneStyle* zone_style(const std::string& zone) {
  for (const ZoneStyle& z : kZoneStyles)
    if (zone == z.zone) return &z;
  return nullptr;
}

const char* layer_for(const std::string& form) {
  if (form == "tree" || form == "palm") return "L-PLNT-TREE";
  if (form == "shrub" || form == "climber") return "L-PLNT-SHRB";
  return "L-PLNT-GRND";
}

DL_Attributes on(const std::string& layer) { return DL_Attributes(layer, 256, -1, "BYLAYER", 1.0); }

std::string block_name(const PlanSpecies& s) { return "PLNT-" + s.symbol; }

std::string format(double v, int digits = 3) {
  std::ostringstream out;
  out.setf(std::ios::fixed);
  out.precision(digits);
  out << v;
  return out.str();
}

// AcDbText with one attribute subclass: ATTDEF in a block, ATTRIB after an INSERT.
void attribute(DL_WriterA& dw, bool definition, const std::string& layer, double x, double y,
               double height, const std::string& tag, const std::string& value, bool visible) {
  dw.entity(definition ? "ATTDEF" : "ATTRIB");
  dw.dxfString(100, "AcDbEntity");
  dw.dxfString(8, layer);
  dw.dxfString(100, "AcDbText");
  dw.dxfReal(10, x);
  dw.dxfReal(20, y);
  dw.dxfReal(30, 0.0);
  dw.dxfReal(40, height);
  dw.dxfString(1, value);
  dw.dxfString(7, "Standard");
  dw.dxfString(100, definition ? "AcDbAttributeDefinition" : "AcDbAttribute");
  if (definition) dw.dxfString(3, tag);  // the prompt
  dw.dxfString(2, tag);
  dw.dxfInt(70, visible ? 0 : 1);
}

void text(DL_Dxf& dxf, DL_WriterA& dw, const std::string& layer, double x, double y, double height,
          const std::string& value) {
  dxf.writeText(dw, DL_TextData(x, y, 0, x, y, 0, height, 1, 0, 0, 0, value, "Standard", 0),
                on(layer));
}

void line(DL_Dxf& dxf, DL_WriterA& dw, const std::string& layer, double x0, double y0, double x1,
          double y1) {
  dxf.writeLine(dw, DL_LineData(x0, y0, 0, x1, y1, 0), on(layer));
}

void polyline(DL_Dxf& dxf, DL_WriterA& dw, const std::string& layer,
              const std::vector<std::array<double, 2>>& ring, bool closed) {
  dxf.writePolyline(dw, DL_PolylineData(static_cast<int>(ring.size()), 0, 0, closed ? 1 : 0),
                    on(layer));
  for (const auto& v : ring) dxf.writeVertex(dw, DL_VertexData(v[0], v[1], 0, 0));
  dxf.writePolylineEnd(dw);
}

// A hatch over the rings (the first the outline, the others its holes), one loop of line edges
// per ring; hatch styles fill between odd and even loops, so holes stay open.
void hatch(DL_Dxf& dxf, DL_WriterA& dw, const std::string& layer,
           const std::vector<std::vector<std::array<double, 2>>>& rings, const std::string& pattern,
           double pattern_scale) {
  const bool solid = pattern == "SOLID";
  DL_HatchData data(static_cast<int>(rings.size()), solid, pattern_scale, 45.0, pattern);
  dxf.writeHatch1(dw, data, on(layer));
  for (const auto& ring : rings) {
    DL_HatchLoopData loop(static_cast<int>(ring.size()));
    dxf.writeHatchLoop1(dw, loop);
    for (std::size_t i = 0; i < ring.size(); ++i) {
      const auto& a = ring[i];
      const auto& c = ring[(i + 1) % ring.size()];
      dxf.writeHatchEdge(dw, DL_HatchEdgeData(a[0], a[1], c[0], c[1]));
    }
    dxf.writeHatchLoop2(dw, loop);
  }
  dxf.writeHatch2(dw, data, on(layer));
}

// dxflib writes the OBJECTS section's dictionaries and layouts without their owners (group code
// 330 after the handle). Each object is owned by the dictionary that names it; the root
// dictionary by nothing (0).
std::string with_owners(const std::string& objects) {
  std::vector<std::string> lines;
  {
    std::istringstream in(objects);
    std::string l;
    while (std::getline(in, l)) {
      if (!l.empty() && l.back() == '\r') l.pop_back();
      lines.push_back(l);
    }
  }
  const auto trim = [](const std::string& s) {
    const auto b = s.find_first_not_of(' ');
    return b == std::string::npos ? std::string() : s.substr(b);
  };
  std::map<std::string, std::string> owner;
  std::string current, root;
  for (std::size_t i = 0; i + 1 < lines.size(); i += 2) {
    const std::string code = trim(lines[i]), value = trim(lines[i + 1]);
    if (code == "0") current.clear();
    if (code == "5" && current.empty()) {
      current = value;
      if (root.empty()) root = value;
    }
    if ((code == "350" || code == "360") && !current.empty() && !owner.count(value))
      owner[value] = current;
  }
  std::string out;
  out.reserve(objects.size() + 64 * owner.size());
  bool in_object = false;
  for (std::size_t i = 0; i + 1 < lines.size(); i += 2) {
    const std::string code = trim(lines[i]), value = trim(lines[i + 1]);
    out += lines[i] + "\n" + lines[i + 1] + "\n";
    if (code == "0") in_object = value != "SECTION" && value != "ENDSEC" && value != "EOF";
    if (code == "5" && in_object) {
      const auto it = owner.find(value);
      out += "330\n" +
             (it != owner.end() ? it->second : (value == root ? std::string("0") : root)) + "\n";
      in_object = false;  // only the handle that opens the object
    }
  }
  return out;
}

double nice_length(double span) {
  const double raw = std::max(span / 4.0, 1e-3);
  const double p = std::pow(10.0, std::floor(std::log10(raw)));
  for (const double m : {1.0, 2.0, 5.0, 10.0}) {
    if (m * p >= raw) return m * p;
  }
  return 10.0 * p;
}

}  // namespace

PlanReport write_plan_dxf(const Plan& plan, const std::string& path) {
  const auto t0 = std::chrono::steady_clock::now();
  if (plan.species.empty() || (plan.plants.empty() && plan.beds.empty())) {
    throw std::invalid_argument(
        "the plan is empty: no species, or neither plants nor planting beds");
  }
  for (const PlanSpecies& s : plan.species) {
    if (!(s.crown_diameter_m > 0.0) || !std::isfinite(s.crown_diameter_m)) {
      throw std::invalid_argument("species " + s.botanical_name +
                                  " has no crown size; the plan "
                                  "draws every plant at its mature crown");
    }
    if (s.symbol.empty() || s.symbol.find_first_of(" <>/\\\":;?*|=`") != std::string::npos) {
      throw std::invalid_argument("species " + s.botanical_name +
                                  " needs a plan symbol of letters "
                                  "and digits (got '" +
                                  s.symbol + "')");
    }
  }
  for (const PlanZone& z : plan.zones) {
    if (zone_style(z.zone) == nullptr) {
      throw std::invalid_argument("the plan has a zone of unknown kind '" + z.zone +
                                  "'; zones are lawn, building, water, road, path, paving or "
                                  "steep");
    }
    for (const auto& ring : z.rings)
      for (const auto& v : ring)
        if (!std::isfinite(v[0]) || !std::isfinite(v[1]))
          throw std::invalid_argument("a " + z.zone + " zone has a non-finite vertex");
  }
  for (const PlanPlant& p : plan.plants) {
    if (p.species < 0 || static_cast<std::size_t>(p.species) >= plan.species.size()) {
      throw std::invalid_argument("a plant names species " + std::to_string(p.species) + " of " +
                                  std::to_string(plan.species.size()));
    }
    if (!std::isfinite(p.x) || !std::isfinite(p.y))
      throw std::invalid_argument("a plant has a non-finite position");
  }
  namespace fs = std::filesystem;
  const fs::path target(path);
  if (fs::is_directory(target)) throw IoError("cannot write '" + path + "': it is a directory");
  const fs::path parent = target.has_parent_path() ? target.parent_path() : fs::path(".");
  if (!fs::is_directory(parent))
    throw IoError("cannot write '" + path + "': its folder does not exist");
  const fs::path temp = parent / ("." + target.filename().string() + ".partial");

  // Where the drawing is: the site, then the sheet to its right.
  double x0 = std::numeric_limits<double>::infinity(), y0 = x0, x1 = -x0, y1 = -x0;
  const auto grow = [&](double x, double y, double r) {
    x0 = std::min(x0, x - r);
    y0 = std::min(y0, y - r);
    x1 = std::max(x1, x + r);
    y1 = std::max(y1, y + r);
  };
  for (const PlanPlant& p : plan.plants)
    grow(p.x, p.y, plan.species[static_cast<std::size_t>(p.species)].crown_diameter_m / 2);
  for (const PlanBed& b : plan.beds)
    for (const auto& v : b.ring) grow(v[0], v[1], 0);
  for (const PlanZone& z : plan.zones)
    if (!z.rings.empty())
      for (const auto& v : z.rings.front()) grow(v[0], v[1], 0);
  for (const ExistingTree& t : plan.existing)
    grow(t.x, t.y, std::max(t.protection_radius_m, t.crown_diameter_m / 2));
  const double h = 2.5e-3 * plan.sheet.scale;  // 2.5 mm lettering at the sheet's scale

  PlanReport report;
  {
    DL_Dxf dxf;
    auto dw = std::make_unique<BufferedWriter>(DL_Codes::AC1015);
    dxf.writeHeader(*dw);
    dw->dxfString(9, "$INSUNITS");  // metres
    dw->dxfInt(70, 6);
    dw->dxfString(9, "$EXTMIN");
    dw->dxfReal(10, x0);
    dw->dxfReal(20, y0);
    dw->dxfReal(30, 0.0);
    dw->dxfString(9, "$EXTMAX");
    dw->dxfReal(10, x1);
    dw->dxfReal(20, y1);
    dw->dxfReal(30, 0.0);
    dw->sectionEnd();

    dw->sectionTables();
    dxf.writeVPort(*dw);
    dw->tableLinetypes(3);
    dxf.writeLinetype(*dw, DL_LinetypeData("BYBLOCK", "", 0, 0, 0.0));
    dxf.writeLinetype(*dw, DL_LinetypeData("BYLAYER", "", 0, 0, 0.0));
    dxf.writeLinetype(*dw, DL_LinetypeData("CONTINUOUS", "Solid line", 0, 0, 0.0));
    dw->tableEnd();
    dw->tableLayers(static_cast<int>(std::size(kLayers)));
    for (const LayerSpec& l : kLayers) {
      dxf.writeLayer(*dw, DL_LayerData(l.name, 0),
                     DL_Attributes(std::string(""), l.colour, 100, "CONTINUOUS", 1.0));
    }
    report.layers = std::size(kLayers);
    dw->tableEnd();
    dw->tableStyle(1);
    dxf.writeStyle(*dw, DL_StyleData("Standard", 0, 0.0, 1.0, 0.0, 0, h, "txt", ""));
    dw->tableEnd();
    dxf.writeView(*dw);
    dxf.writeUcs(*dw);
    dw->tableAppid(1);
    dxf.writeAppid(*dw, "ACAD");
    dw->tableEnd();
    dxf.writeDimStyle(*dw, h, h, h, h, h);
    dxf.writeBlockRecord(*dw);
    for (const PlanSpecies& s : plan.species) dxf.writeBlockRecord(*dw, block_name(s));
    dw->tableEnd();
    dw->sectionEnd();

    // One block per species: the canopy at its mature crown, a centre mark, and attributes.
    dw->sectionBlocks();
    for (const char* special : {"*Model_Space", "*Paper_Space", "*Paper_Space0"}) {
      dxf.writeBlock(*dw, DL_BlockData(special, 0, 0.0, 0.0, 0.0));
      dxf.writeEndBlock(*dw, special);
    }
    for (const PlanSpecies& s : plan.species) {
      const double r = s.crown_diameter_m / 2;
      const double mark = std::min(0.25 * r, 0.5);
      dxf.writeBlock(*dw, DL_BlockData(block_name(s), 2, 0.0, 0.0, 0.0));  // 2: has attributes
      dxf.writeCircle(*dw, DL_CircleData(0, 0, 0, r), DL_Attributes("0", 0, -1, "BYBLOCK", 1.0));
      dxf.writeLine(*dw, DL_LineData(-mark, 0, 0, mark, 0, 0),
                    DL_Attributes("0", 0, -1, "BYBLOCK", 1.0));
      dxf.writeLine(*dw, DL_LineData(0, -mark, 0, 0, mark, 0),
                    DL_Attributes("0", 0, -1, "BYBLOCK", 1.0));
      const double th = std::min(h, 0.4 * r);
      attribute(*dw, true, "0", 0.15 * r, 0.15 * r, th, "SYMBOL", s.symbol, true);
      attribute(*dw, true, "0", 0, -th, th, "SPECIES", s.botanical_name, false);
      attribute(*dw, true, "0", 0, -2 * th, th, "SIZE", s.planting_size, false);
      attribute(*dw, true, "0", 0, -3 * th, th, "HEIGHT", format(s.height_m, 1), false);
      dxf.writeEndBlock(*dw, block_name(s));
    }
    report.blocks = plan.species.size();
    dw->sectionEnd();

    dw->sectionEntities();
    for (const ExistingTree& t : plan.existing) {
      dxf.writeCircle(*dw, DL_CircleData(t.x, t.y, 0, std::max(t.crown_diameter_m / 2, 0.1)),
                      on("L-SITE-TREE"));
      if (t.protection_radius_m > 0) {
        dxf.writeCircle(*dw, DL_CircleData(t.x, t.y, 0, t.protection_radius_m), on("L-SITE-RPZN"));
      }
    }
    // Zones first, so that beds and plants draw over them.
    for (const PlanZone& z : plan.zones) {
      std::vector<std::vector<std::array<double, 2>>> rings;
      for (const auto& ring : z.rings)
        if (ring.size() >= 3) rings.push_back(ring);
      if (rings.empty() || rings.front().size() != z.rings.front().size()) continue;
      const ZoneStyle& style = *zone_style(z.zone);
      for (const auto& ring : rings) polyline(dxf, *dw, style.layer, ring, true);
      if (*style.hatch != '\0')
        hatch(dxf, *dw, style.layer, rings, style.hatch, 0.05 * plan.sheet.scale / 100.0);
    }
    for (const PlanBed& b : plan.beds) {
      if (b.ring.size() < 3) continue;
      polyline(dxf, *dw, "L-PLNT-BEDS", b.ring, true);
      hatch(dxf, *dw, "L-PLNT-BEDS", {b.ring}, "ANSI31", 0.05 * plan.sheet.scale / 100.0);
    }
    for (const PlanPlant& p : plan.plants) {
      const PlanSpecies& s = plan.species[static_cast<std::size_t>(p.species)];
      const std::string layer = layer_for(s.form);
      dw->entity("INSERT");
      dw->dxfString(100, "AcDbEntity");
      dw->dxfString(8, layer);
      dw->dxfString(100, "AcDbBlockReference");
      dw->dxfInt(66, 1);  // attributes follow
      dw->dxfString(2, block_name(s));
      dw->dxfReal(10, p.x);
      dw->dxfReal(20, p.y);
      dw->dxfReal(30, 0.0);
      dw->dxfReal(50, p.rotation_deg);
      const double r = s.crown_diameter_m / 2, th = std::min(h, 0.4 * r);
      const double c = std::cos(p.rotation_deg * kPi / 180),
                   sn = std::sin(p.rotation_deg * kPi / 180);
      const auto at = [&](double lx, double ly) {
        return std::array<double, 2>{p.x + lx * c - ly * sn, p.y + lx * sn + ly * c};
      };
      const auto a0 = at(0.15 * r, 0.15 * r), a1 = at(0, -th), a2 = at(0, -2 * th),
                 a3 = at(0, -3 * th);
      attribute(*dw, false, layer, a0[0], a0[1], th, "SYMBOL", s.symbol, true);
      attribute(*dw, false, layer, a1[0], a1[1], th, "SPECIES", s.botanical_name, false);
      attribute(*dw, false, layer, a2[0], a2[1], th, "SIZE", s.planting_size, false);
      attribute(*dw, false, layer, a3[0], a3[1], th, "HEIGHT", format(s.height_m, 1), false);
      dw->entity("SEQEND");
      dw->dxfString(100, "AcDbEntity");
      dw->dxfString(8, layer);
      ++report.inserts;
    }

    // The sheet: schedule beside the site, north arrow, scale bar and title block.
    const double left = x1 + 6 * h, top = y1;
    const double widths[] = {6, 26, 22, 6, 10, 8, 22};
    const char* heads[] = {"SYMBOL", "BOTANICAL NAME", "COMMON NAME", "QTY",
                           "SIZE",   "SPACING",        "REMARKS"};
    double total_w = 0;
    for (double w : widths) total_w += w * h;
    const double row = 2.0 * h;
    const std::size_t rows = plan.species.size() + 1;
    const double rows_d = static_cast<double>(rows);
    text(dxf, *dw, "L-ANNO-SCHD", left, top + 0.8 * row, 1.4 * h, "PLANT SCHEDULE");
    for (std::size_t i = 0; i <= rows; ++i)
      line(dxf, *dw, "L-ANNO-SCHD", left, top - static_cast<double>(i) * row, left + total_w,
           top - static_cast<double>(i) * row);
    double cx = left;
    for (std::size_t c = 0; c <= std::size(widths); ++c) {
      line(dxf, *dw, "L-ANNO-SCHD", cx, top, cx, top - rows_d * row);
      if (c < std::size(widths)) {
        text(dxf, *dw, "L-ANNO-SCHD", cx + 0.4 * h, top - row + 0.5 * h, h, heads[c]);
        cx += widths[c] * h;
      }
    }
    for (std::size_t i = 0; i < plan.species.size(); ++i) {
      const PlanSpecies& s = plan.species[i];
      const double y = top - static_cast<double>(i + 2) * row + 0.5 * h;
      const std::string cells[] = {
          s.symbol,        s.botanical_name,
          s.common_name,   std::to_string(s.quantity),
          s.planting_size, s.spacing_m > 0 ? format(s.spacing_m, 2) + " m" : "-",
          s.remarks};
      double x = left;
      for (std::size_t c = 0; c < std::size(widths); ++c) {
        text(dxf, *dw, "L-ANNO-SCHD", x + 0.4 * h, y, h, cells[c]);
        x += widths[c] * h;
      }
    }
    // Legend below the title block: each species' symbol as drawn (its block, at a size that
    // fits the row) with its symbol code and name.
    const double legend_top = top - (rows_d + 8) * row;
    text(dxf, *dw, "L-ANNO-LGND", left, legend_top + 0.8 * row, 1.4 * h, "LEGEND");
    for (std::size_t i = 0; i < plan.species.size(); ++i) {
      const PlanSpecies& s = plan.species[i];
      const double y = legend_top - (static_cast<double>(i) + 0.5) * 2 * row;
      const double fit = 0.8 * row / s.crown_diameter_m;  // the canopy drawn 0.8 rows across
      dxf.writeInsert(*dw,
                      DL_InsertData(block_name(s), left + row, y, 0, fit, fit, fit, 0, 1, 1, 0, 0),
                      on("L-ANNO-LGND"));
      text(dxf, *dw, "L-ANNO-LGND", left + 2.5 * row, y - 0.5 * h, h,
           s.symbol + "  " + s.botanical_name + " (" + s.common_name + ")");
    }
    // North arrow above the schedule (north is +y: survey grids are).
    const double nx = left + total_w - 3 * h, ny = top + 4 * row;
    polyline(dxf, *dw, "L-ANNO-NARW",
             {{nx, ny + 3 * h}, {nx - h, ny - h}, {nx, ny}, {nx + h, ny - h}}, true);
    text(dxf, *dw, "L-ANNO-NARW", nx - 0.4 * h, ny + 3.6 * h, 1.4 * h, "N");
    // Scale bar under the site: four segments of a round length.
    const double seg = nice_length(x1 - x0) / 2;
    const double sy = y0 - 4 * h;
    for (int k = 0; k < 4; ++k) {
      const double a = x0 + k * seg;
      polyline(dxf, *dw, "L-ANNO-SCAL",
               {{a, sy}, {a + seg, sy}, {a + seg, sy - 0.6 * h}, {a, sy - 0.6 * h}}, true);
      text(dxf, *dw, "L-ANNO-SCAL", a, sy - 2 * h, h, format(k * seg, seg < 1 ? 1 : 0));
    }
    text(dxf, *dw, "L-ANNO-SCAL", x0 + 4 * seg, sy - 2 * h, h,
         format(4 * seg, seg < 1 ? 1 : 0) + " m");
    // Title block under the schedule.
    const double ty = top - (rows_d + 2) * row;
    polyline(
        dxf, *dw, "L-ANNO-TTLB",
        {{left, ty}, {left + total_w, ty}, {left + total_w, ty - 4 * row}, {left, ty - 4 * row}},
        true);
    text(dxf, *dw, "L-ANNO-TTLB", left + h, ty - row, 1.4 * h, plan.sheet.project);
    text(dxf, *dw, "L-ANNO-TTLB", left + h, ty - 2.2 * row, h, "Date " + plan.sheet.date);
    text(dxf, *dw, "L-ANNO-TTLB", left + h, ty - 3.2 * row, h,
         "Scale 1:" + format(plan.sheet.scale, 0) + " (metres) - Verdant planting plan");
    dw->sectionEnd();
    // The OBJECTS section, with the owners dxflib leaves out, then the end of the file.
    const std::size_t objects_start = dw->text().size();
    dxf.writeObjects(*dw);
    dxf.writeObjectsEnd(*dw);
    std::string& body = dw->text();
    const std::string objects = with_owners(body.substr(objects_start));
    body.resize(objects_start);
    body += objects;
    body += "  0\nEOF\n";
    try {
      {
        std::ofstream out(temp, std::ios::binary | std::ios::trunc);
        if (!out) throw IoError("cannot write '" + temp.string() + "'");
        out.write(body.data(), static_cast<std::streamsize>(body.size()));
        out.flush();
        if (!out) throw IoError("cannot write '" + temp.string() + "' (disk full?)");
      }
      report.bytes = body.size();
      std::error_code ec;
      fs::rename(temp, target, ec);
      if (ec) throw IoError("cannot write '" + path + "': " + ec.message());
    } catch (...) {
      std::error_code ignore;
      fs::remove(temp, ignore);
      throw;
    }
  }
  report.elapsed_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  return report;
}

}  // namespace verdant::cad
