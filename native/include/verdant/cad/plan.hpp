// SPDX-License-Identifier: GPL-3.0-or-later
// The planting plan as a DXF drawing (R2000): layers after the US National CAD Standard, one
// block per species, an INSERT with attributes per plant, planting beds, existing trees with
// their root protection zones, and the sheet a contractor expects (schedule, north arrow, scale
// bar, title block).
#pragma once

#include <array>
#include <cstddef>
#include <string>
#include <vector>

namespace verdant::cad {

struct PlanSpecies {
  std::string symbol;  // the block's name and the schedule's key
  std::string botanical_name;
  std::string common_name;
  std::string form;  // tree, palm, shrub, ... (picks the layer)
  std::string planting_size;
  double crown_diameter_m = 0.0;
  double height_m = 0.0;
  double spacing_m = 0.0;  // 0: not a mass planting
  int quantity = 0;
  std::string remarks;
};

struct PlanPlant {
  int species = -1;
  double x = 0.0, y = 0.0;  // absolute site coordinates (metres)
  double rotation_deg = 0.0;
};

struct PlanBed {
  std::vector<std::array<double, 2>> ring;  // absolute, not closed
  std::string label;
};

// A zone of the site (lawn, building, water, road, path, paving, steep) as drawn on its
// L-SITE-* layer; the first ring is the outline, the others its holes.
struct PlanZone {
  std::string zone;
  std::vector<std::vector<std::array<double, 2>>> rings;  // absolute, not closed
};

struct ExistingTree {
  double x = 0.0, y = 0.0;
  double crown_diameter_m = 0.0;
  double protection_radius_m = 0.0;
};

struct PlanSheet {
  std::string project = "Planting plan";
  std::string date;
  double scale = 500.0;  // 1:scale at the printed sheet
};

struct Plan {
  std::vector<PlanSpecies> species;
  std::vector<PlanPlant> plants;
  std::vector<PlanBed> beds;
  std::vector<PlanZone> zones;
  std::vector<ExistingTree> existing;
  PlanSheet sheet;
};

struct PlanReport {
  std::size_t inserts = 0;
  std::size_t blocks = 0;
  std::size_t layers = 0;
  std::size_t bytes = 0;
  double elapsed_ms = 0.0;
};

// Writes the plan to `path` through a temporary file renamed into place, so a failure leaves
// no half-written drawing. Throws std::invalid_argument for an empty plan, a plant naming a
// missing species, a species without a crown size or a zone of an unknown kind, and verdant::IoError when the file cannot
// be written.
PlanReport write_plan_dxf(const Plan& plan, const std::string& path);

}  // namespace verdant::cad
