// SPDX-License-Identifier: GPL-3.0-or-later
// The planting layout of the paper (Section II.B, Eqs. 8-13): planting polygons placed on the
// scene matrix M by a heuristic, plants placed in them under the canopy rules of Fig. 4, species
// assigned by the plant-sequence score, and the whole refined by particle-swarm optimisation.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "verdant/common/progress.hpp"

namespace verdant::layout {

// Labels of the scene matrix M = (X, Y). Lawn is the layout area A; every other label is a
// non-layout area B (the paper names building, water and road; paths, paving, the root
// protection zones of existing trees, slopes too steep to plant and cells outside the site
// are kept out of planting the same way).
enum class Zone : std::uint8_t {
  Lawn = 0,
  Building = 1,
  Water = 2,
  Road = 3,
  Path = 4,
  Paving = 5,
  Tree = 6,
  Steep = 7,
  Outside = 8,
};
inline constexpr int kZoneCount = 9;
const char* zone_name(Zone zone);

struct Vec2 {
  double x = 0.0;
  double y = 0.0;
};
using Ring = std::vector<Vec2>;

// Row-major labels; row r, column c covers x0 + c*cell .. x0 + (c+1)*cell and
// y0 + r*cell .. y0 + (r+1)*cell (the zones.json convention of DESIGN.md).
struct ZoneRaster {
  double origin_x = 0.0;
  double origin_y = 0.0;
  double cell_size_m = 1.0;
  int width = 0;
  int height = 0;
  std::vector<std::uint8_t> cells;

  // Throws std::invalid_argument naming what is wrong (sizes, unknown labels, cell size).
  void validate() const;
  std::uint8_t at(int col, int row) const {
    return cells[static_cast<std::size_t>(row) * static_cast<std::size_t>(width) +
                 static_cast<std::size_t>(col)];
  }
  std::size_t count(Zone zone) const;
};

// A polygon of a site plan with its zone label; holes are cut out of it.
struct LabelledPolygon {
  Ring outer;
  std::vector<Ring> holes;
  Zone label = Zone::Lawn;
};

// True when the ring does not cross or touch itself (CGAL's Polygon_2::is_simple).
bool is_simple(const Ring& ring);

// Rasterises site-plan polygons onto a grid covering their bounds (cell centres inside a polygon
// take its label; later polygons win). Cells no polygon covers take `background`. Throws
// std::invalid_argument for a self-intersecting ring, fewer than 3 vertices or too many cells.
ZoneRaster rasterize_zones(const std::vector<LabelledPolygon>& polygons, double cell_size_m,
                           Zone background);

// The inverse of rasterize_zones: the outline of every 4-connected region of one label, as a
// polygon with its holes in site coordinates (GDAL's GDALPolygonize traces the cell edges).
// With tolerance_m > 0 each outline is simplified by Douglas-Peucker within that distance,
// keeping it valid (GEOS, through OGR); neighbouring outlines may then part by up to the
// tolerance. Regions of the labels in `skip` are left out. Throws std::invalid_argument for an
// invalid raster or a negative tolerance, std::runtime_error when GDAL fails.
std::vector<LabelledPolygon> vectorize_zones(const ZoneRaster& zones, double tolerance_m,
                                             const std::vector<Zone>& skip = {});

// The four polygon types of Fig. 4.
enum class PolygonType : std::uint8_t { Tree = 0, Shrub = 1, Mixed = 2, Blank = 3 };
const char* polygon_type_name(PolygonType type);

enum class Layer : std::uint8_t { Tree = 0, Shrub = 1 };

// One species as the layout sees it (from the plant knowledge network).
struct SpeciesSpec {
  std::string name;
  Layer layer = Layer::Tree;
  double crown_radius_m = 1.0;
  double score = 1.0;            // knowledge-network score, 0..1 (higher is better)
  double share = 1.0;            // share of its layer's plants (the mix Q), > 0
  std::vector<int> communities;  // communities whose templates list it
};

struct LayoutOptions {
  std::uint64_t seed = 0;
  // Share of the lawn the planting polygons aim to cover.
  double fill_fraction = 0.55;
  // Mean planting-polygon area; 0 chooses one from the lawn area.
  double mean_polygon_area_m2 = 0.0;
  // Probabilities of tree, shrub, mixed and blank polygons (Fig. 4).
  std::array<double, 4> type_probability{0.35, 0.25, 0.30, 0.10};
  // |Omega|: rotations a polygon may take, evenly spaced over a full turn.
  int rotations = 12;
  // omega_1..omega_5 of Eq. 10, per cell: size, cells on lawn (A), cells on non-layout areas
  // (B), cells overlapping placed polygons, cells within gap_m of placed polygons.
  std::array<double, 5> weights{0.0, 1.0, -4.0, -4.0, -0.5};
  double gap_m = 2.0;         // d of Eq. 10: the clearance polygons keep (a path between beds)
  double score_cell_m = 1.0;  // raster the polygon scores are counted on (>= the zone cells)
  // Exclusion radius = crown radius x this: 1 lets crowns touch, more leaves light between them.
  double tree_spacing = 1.05;
  double shrub_spacing = 1.0;
  int communities = 0;  // number of community templates the species refer to
  // No species takes more than this share of its layer's plants (the 10 of 10-20-30) when a
  // species with a smaller crown can take the excess; at least one plant each.
  double max_species_share = 0.10;
  // Outer PSO (Kennedy & Eberhart 1995, constriction coefficients of Clerc & Kennedy 2002).
  bool optimise = true;
  int particles = 16;
  int max_iterations = 300;
  int patience = 20;        // stop when the best objective improved by less than
  double tolerance = 1e-4;  //   this relative amount over `patience` iterations
  double inertia = 0.7298;
  double cognitive = 1.49618;
  double social = 1.49618;
  double lambda1 = 1.0;      // Eq. 13 weight of the spread of the plant scores
  double lambda2 = 1.0;      // Eq. 13 weight of the spread of the polygon scores
  double max_shift_m = 0.0;  // PSO moves a polygon at most this far; 0: a third of its radius
  // PSO also moves a priority per species within +-this, added to the static part of T_score
  // when the plant sequence (Eq. 12) picks species greedily; 0 keeps the heuristic's order.
  double priority_range = 0.5;
  ProgressCallback progress;
};

struct PlacedPolygon {
  int id = 0;
  PolygonType type = PolygonType::Blank;
  int community = -1;
  Vec2 centre;
  double angle_rad = 0.0;
  double area_m2 = 0.0;
  Ring vertices;       // site coordinates
  double score = 0.0;  // F of Eq. 10 per cell
};

struct PlacedPlant {
  int species = -1;
  int polygon = -1;
  Vec2 position;
  double crown_radius_m = 0.0;  // the species' crown
  double slot_radius_m = 0.0;   // the room it was given (>= crown)
  double rotation_rad = 0.0;    // of the instanced asset, for a natural look
  double q = 0.0;               // T_score of Eq. 11 (lower is better)
};

struct Violations {
  int tree_overlap = 0;           // tree crowns overlapping each other
  int shrub_overlap = 0;          // shrub crowns overlapping each other
  int shrub_under_tree = 0;       // shrub crowns overlapping tree crowns
  int polygon_overlap = 0;        // planting polygons overlapping each other
  int polygon_on_non_layout = 0;  // polygons covering non-layout cells
  int total() const {
    return tree_overlap + shrub_overlap + shrub_under_tree + polygon_overlap +
           polygon_on_non_layout;
  }
};

struct ObjectiveParts {
  double objective = 0.0;  // J, minimised
  double s = 0.0;          // S of Eq. 13
  double mean_polygon_score = 0.0;
  double mean_plant_q = 0.0;
  double seq = 0.0;  // SEQ of Eq. 12: the sum of every plant's T_score
  int violations = 0;
};

struct LayoutResult {
  std::vector<PlacedPolygon> polygons;
  std::vector<PlacedPlant> plants;
  int polygons_requested = 0;
  int polygons_dropped = 0;     // found no room anywhere, even at the smallest size
  int polygons_shrunk = 0;      // placed smaller than drawn, to fit the room there was
  int polygons_added = 0;       // placed beyond those requested, to make up the fill target
  ObjectiveParts heuristic;     // the inner heuristic alone
  ObjectiveParts final;         // after PSO (equal to heuristic when optimise is false)
  std::vector<double> history;  // best J after each PSO iteration
  int iterations = 0;
  int evaluations = 0;
  bool converged = false;
  std::string stop_reason;
  Violations violations;
  int over_quota = 0;  // plants that had to take a species beyond its share
  double heuristic_ms = 0.0;
  double plants_ms = 0.0;
  double pso_ms = 0.0;
  double total_ms = 0.0;
};

// Plans the layout. Throws std::invalid_argument for bad options or species, and
// verdant::Error when the site has no lawn to plant.
LayoutResult plan_layout(const ZoneRaster& zones, const std::vector<SpeciesSpec>& species,
                         const LayoutOptions& options);

// Recounts canopy and polygon rule violations of a finished layout from its plants and
// polygons alone (what an independent check would do).
Violations check_layout(const ZoneRaster& zones, const std::vector<PlacedPolygon>& polygons,
                        const std::vector<PlacedPlant>& plants,
                        const std::vector<SpeciesSpec>& species);

}  // namespace verdant::layout
