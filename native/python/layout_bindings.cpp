// SPDX-License-Identifier: GPL-3.0-or-later
// verdant._native layout: the zone raster, site-plan rasterisation and the planting layout.
#include <pybind11/numpy.h>
#include <pybind11/stl.h>

#include <cstring>
#include <stdexcept>

#include "bindings.hpp"
#include "verdant/common/point_cloud.hpp"
#include "verdant/layout/layout.hpp"
#include "verdant/site/classify.hpp"
#include "verdant/site/dxf_plan.hpp"

namespace py = pybind11;

namespace verdant::bindings {

namespace {

using namespace verdant::layout;

Ring ring_in(py::handle h, const char* what) {
  auto a = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(h);
  if (!a || a.ndim() != 2 || a.shape(1) != 2) {
    throw std::invalid_argument(std::string(what) + " must be an array of shape (N, 2)");
  }
  Ring r(static_cast<std::size_t>(a.shape(0)));
  for (std::size_t i = 0; i < r.size(); ++i) r[i] = {a.at(i, 0), a.at(i, 1)};
  return r;
}

py::array_t<double> ring_out(const Ring& r) {
  py::array_t<double> a({static_cast<py::ssize_t>(r.size()), py::ssize_t{2}});
  auto m = a.mutable_unchecked<2>();
  for (std::size_t i = 0; i < r.size(); ++i) {
    m(static_cast<py::ssize_t>(i), 0) = r[i].x;
    m(static_cast<py::ssize_t>(i), 1) = r[i].y;
  }
  return a;
}

py::dict parts_dict(const ObjectiveParts& p) {
  py::dict d;
  d["objective"] = p.objective;
  d["S"] = p.s;
  d["mean_polygon_score"] = p.mean_polygon_score;
  d["mean_plant_score"] = p.mean_plant_q;
  d["SEQ"] = p.seq;
  d["violations"] = p.violations;
  return d;
}

py::dict violations_dict(const Violations& v) {
  py::dict d;
  d["tree_overlap"] = v.tree_overlap;
  d["shrub_overlap"] = v.shrub_overlap;
  d["shrub_under_tree"] = v.shrub_under_tree;
  d["polygon_overlap"] = v.polygon_overlap;
  d["polygon_on_non_layout"] = v.polygon_on_non_layout;
  d["total"] = v.total();
  return d;
}

}  // namespace

void bind_layout(py::module_& m) {
  py::class_<ZoneRaster>(m, "ZoneRaster", "The scene matrix M: zone labels on a grid.")
      .def(py::init([](py::handle cells, double origin_x, double origin_y, double cell_size_m) {
             auto a = py::array_t<std::uint8_t, py::array::c_style | py::array::forcecast>::ensure(
                 cells);
             if (!a || a.ndim() != 2) {
               throw std::invalid_argument(
                   "zone cells must be a 2-D array (rows, columns) of labels");
             }
             ZoneRaster z;
             z.origin_x = origin_x;
             z.origin_y = origin_y;
             z.cell_size_m = cell_size_m;
             z.height = static_cast<int>(a.shape(0));
             z.width = static_cast<int>(a.shape(1));
             z.cells.assign(a.data(), a.data() + a.size());
             z.validate();
             return z;
           }),
           py::arg("cells"), py::arg("origin_x"), py::arg("origin_y"), py::arg("cell_size_m"))
      .def_readonly("origin_x", &ZoneRaster::origin_x)
      .def_readonly("origin_y", &ZoneRaster::origin_y)
      .def_readonly("cell_size_m", &ZoneRaster::cell_size_m)
      .def_readonly("width", &ZoneRaster::width)
      .def_readonly("height", &ZoneRaster::height)
      .def_property_readonly("cells", [](const ZoneRaster& z) {
        py::array_t<std::uint8_t> a(
            {static_cast<py::ssize_t>(z.height), static_cast<py::ssize_t>(z.width)});
        std::memcpy(a.mutable_data(), z.cells.data(), z.cells.size());
        return a;
      });
  m.attr("ZONE_LABELS") = [] {
    py::list names;
    for (int i = 0; i < kZoneCount; ++i) names.append(zone_name(static_cast<Zone>(i)));
    return names;
  }();
  m.attr("POLYGON_TYPES") = py::make_tuple("tree", "shrub", "mixed", "blank");

  m.def(
      "is_simple_polygon", [](py::handle ring) { return is_simple(ring_in(ring, "ring")); },
      py::arg("ring"), "True when the ring (N, 2) does not cross itself (CGAL).");
  m.def(
      "read_dxf_plan",
      [](const std::string& path) {
        site::DxfPlan plan;
        {
          py::gil_scoped_release release;
          plan = site::read_dxf_plan(path);
        }
        py::list rings, circles, points;
        for (const auto& r : plan.rings) {
          py::array_t<double> xy({static_cast<py::ssize_t>(r.points.size()), py::ssize_t{2}});
          auto a = xy.mutable_unchecked<2>();
          for (std::size_t i = 0; i < r.points.size(); ++i) {
            a(i, 0) = r.points[i][0];
            a(i, 1) = r.points[i][1];
          }
          rings.append(py::make_tuple(r.layer, xy));
        }
        for (const auto& c : plan.circles) circles.append(py::make_tuple(c.layer, c.x, c.y, c.radius));
        for (const auto& p : plan.points) points.append(py::make_tuple(p.layer, p.x, p.y));
        py::dict d;
        d["rings"] = rings;
        d["circles"] = circles;
        d["points"] = points;
        d["layers"] = plan.layers;
        d["insunits"] = plan.insunits;
        d["open_polylines"] = plan.open_polylines;
        return d;
      },
      py::arg("path"),
      "The closed polylines (layer, (N, 2)), circles (layer, x, y, r) and points of a DXF plan.");
  m.def(
      "rasterize_zones",
      [](py::list polygons, double cell_size_m, int background) {
        std::vector<LabelledPolygon> in;
        for (py::handle item : polygons) {
          auto t = item.cast<py::tuple>();
          if (t.size() != 3) throw std::invalid_argument("each polygon is (outer, holes, label)");
          LabelledPolygon p;
          p.outer = ring_in(t[0], "outer ring");
          for (py::handle hole : t[1].cast<py::list>()) p.holes.push_back(ring_in(hole, "hole"));
          const int label = t[2].cast<int>();
          if (label < 0 || label >= kZoneCount)
            throw std::invalid_argument("unknown zone label " + std::to_string(label));
          p.label = static_cast<Zone>(label);
          in.push_back(std::move(p));
        }
        if (background < 0 || background >= kZoneCount)
          throw std::invalid_argument("unknown background label");
        py::gil_scoped_release release;
        return rasterize_zones(in, cell_size_m, static_cast<Zone>(background));
      },
      py::arg("polygons"), py::arg("cell_size_m"), py::arg("background"),
      "Rasterise [(outer (N, 2), [holes], label)] onto a grid over their bounds.");

  m.def(
      "vectorize_zones",
      [](const ZoneRaster& zones, double tolerance_m, std::vector<int> skip) {
        std::vector<Zone> left_out;
        for (int label : skip) {
          if (label < 0 || label >= kZoneCount)
            throw std::invalid_argument("unknown zone label " + std::to_string(label));
          left_out.push_back(static_cast<Zone>(label));
        }
        std::vector<LabelledPolygon> outlines;
        {
          py::gil_scoped_release release;
          outlines = vectorize_zones(zones, tolerance_m, left_out);
        }
        py::list out;
        for (const LabelledPolygon& p : outlines) {
          py::list holes;
          for (const Ring& h : p.holes) holes.append(ring_out(h));
          out.append(py::make_tuple(ring_out(p.outer), holes, static_cast<int>(p.label)));
        }
        return out;
      },
      py::arg("zones"), py::arg("tolerance_m") = 0.0, py::arg("skip") = std::vector<int>{},
      "Outlines [(outer (N, 2), [holes], label)] of every region of the zone raster, simplified "
      "within tolerance_m; labels in skip are left out.");

  py::class_<SpeciesSpec>(m, "LayoutSpecies", "One species as the layout sees it.")
      .def(py::init<>())
      .def(py::init([](std::string name, int layer, double crown_radius_m, double score,
                       double share, std::vector<int> communities) {
             if (layer != 0 && layer != 1)
               throw std::invalid_argument("layer is 0 (tree) or 1 (shrub)");
             SpeciesSpec s;
             s.name = std::move(name);
             s.layer = static_cast<Layer>(layer);
             s.crown_radius_m = crown_radius_m;
             s.score = score;
             s.share = share;
             s.communities = std::move(communities);
             return s;
           }),
           py::arg("name"), py::arg("layer"), py::arg("crown_radius_m"), py::arg("score"),
           py::arg("share"), py::arg("communities") = std::vector<int>{})
      .def_readwrite("name", &SpeciesSpec::name)
      .def_readwrite("crown_radius_m", &SpeciesSpec::crown_radius_m)
      .def_readwrite("score", &SpeciesSpec::score)
      .def_readwrite("share", &SpeciesSpec::share)
      .def_readwrite("communities", &SpeciesSpec::communities);

  py::class_<LayoutOptions>(m, "LayoutOptions", "Options of the planting layout (Eqs. 8-13).")
      .def(py::init<>())
      .def_readwrite("seed", &LayoutOptions::seed)
      .def_readwrite("fill_fraction", &LayoutOptions::fill_fraction)
      .def_readwrite("mean_polygon_area_m2", &LayoutOptions::mean_polygon_area_m2)
      .def_readwrite("type_probability", &LayoutOptions::type_probability)
      .def_readwrite("rotations", &LayoutOptions::rotations)
      .def_readwrite("weights", &LayoutOptions::weights)
      .def_readwrite("gap_m", &LayoutOptions::gap_m)
      .def_readwrite("score_cell_m", &LayoutOptions::score_cell_m)
      .def_readwrite("tree_spacing", &LayoutOptions::tree_spacing)
      .def_readwrite("shrub_spacing", &LayoutOptions::shrub_spacing)
      .def_readwrite("communities", &LayoutOptions::communities)
      .def_readwrite("max_species_share", &LayoutOptions::max_species_share)
      .def_readwrite("optimise", &LayoutOptions::optimise)
      .def_readwrite("particles", &LayoutOptions::particles)
      .def_readwrite("max_iterations", &LayoutOptions::max_iterations)
      .def_readwrite("patience", &LayoutOptions::patience)
      .def_readwrite("tolerance", &LayoutOptions::tolerance)
      .def_readwrite("inertia", &LayoutOptions::inertia)
      .def_readwrite("cognitive", &LayoutOptions::cognitive)
      .def_readwrite("social", &LayoutOptions::social)
      .def_readwrite("lambda1", &LayoutOptions::lambda1)
      .def_readwrite("lambda2", &LayoutOptions::lambda2)
      .def_readwrite("max_shift_m", &LayoutOptions::max_shift_m)
      .def_readwrite("priority_range", &LayoutOptions::priority_range);

  py::class_<site::ClassifyOptions>(m, "ClassifyOptions", "Options of the site classifier.")
      .def(py::init<>())
      .def_readwrite("cell_m", &site::ClassifyOptions::cell_m)
      .def_readwrite("object_height_m", &site::ClassifyOptions::object_height_m)
      .def_readwrite("building_roughness_m", &site::ClassifyOptions::building_roughness_m)
      .def_readwrite("building_max_ground_share", &site::ClassifyOptions::building_max_ground_share)
      .def_readwrite("min_building_m2", &site::ClassifyOptions::min_building_m2)
      .def_readwrite("steep_slope", &site::ClassifyOptions::steep_slope)
      .def_readwrite("path_half_width_m", &site::ClassifyOptions::path_half_width_m)
      .def_readwrite("min_water_m2", &site::ClassifyOptions::min_water_m2)
      .def_readwrite("water_rms_m", &site::ClassifyOptions::water_rms_m)
      .def_readwrite("water_window_m", &site::ClassifyOptions::water_window_m)
      .def_readwrite("water_slope", &site::ClassifyOptions::water_slope)
      .def_readwrite("min_open_water_m2", &site::ClassifyOptions::min_open_water_m2)
      .def_readwrite("water_band_m", &site::ClassifyOptions::water_band_m)
      .def_readwrite("green_index", &site::ClassifyOptions::green_index)
      .def_readwrite("grey_saturation", &site::ClassifyOptions::grey_saturation);
  m.def(
      "classify_site",
      [](const PointCloud& cloud, const site::ClassifyOptions& options, py::object progress) {
        const ProgressCallback callback = wrap_progress(progress);
        site::ClassifyResult r;
        {
          py::gil_scoped_release release;
          r = site::classify_site(cloud, options, callback);
        }
        py::list trees;
        for (const auto& t : r.trees) {
          py::dict d;
          d["x"] = t.x;
          d["y"] = t.y;
          d["height_m"] = t.height_m;
          d["crown_diameter_m"] = t.crown_diameter_m;
          trees.append(d);
        }
        py::dict out;
        out["zones"] = r.zones;
        out["trees"] = trees;
        out["ground_from_file"] = r.ground_from_file;
        out["colour_used"] = r.colour_used;
        out["buildings"] = r.buildings;
        out["elapsed_ms"] = r.elapsed_ms;
        return out;
      },
      py::arg("cloud"), py::arg("options") = site::ClassifyOptions{},
      py::arg("progress") = py::none(),
      "Site zones and existing trees from a cloud (absolute coordinates).");

  m.def(
      "plan_layout",
      [](const ZoneRaster& zones, const std::vector<SpeciesSpec>& species, LayoutOptions options,
         py::object progress) {
        options.progress = wrap_progress(progress);
        LayoutResult r;
        {
          py::gil_scoped_release release;
          r = plan_layout(zones, species, options);
        }
        py::list polygons;
        for (const PlacedPolygon& p : r.polygons) {
          py::dict d;
          d["id"] = p.id;
          d["type"] = polygon_type_name(p.type);
          d["community"] = p.community;
          d["centre"] = py::make_tuple(p.centre.x, p.centre.y);
          d["angle_rad"] = p.angle_rad;
          d["area_m2"] = p.area_m2;
          d["vertices"] = ring_out(p.vertices);
          d["score"] = p.score;
          polygons.append(d);
        }
        const std::size_t n = r.plants.size();
        py::array_t<double> xy({static_cast<py::ssize_t>(n), py::ssize_t{2}});
        py::array_t<int> sp(static_cast<py::ssize_t>(n)), poly(static_cast<py::ssize_t>(n));
        py::array_t<double> crown(static_cast<py::ssize_t>(n)), slot(static_cast<py::ssize_t>(n)),
            turn(static_cast<py::ssize_t>(n)), q(static_cast<py::ssize_t>(n));
        auto mxy = xy.mutable_unchecked<2>();
        for (std::size_t i = 0; i < n; ++i) {
          const PlacedPlant& p = r.plants[i];
          const auto k = static_cast<py::ssize_t>(i);
          mxy(k, 0) = p.position.x;
          mxy(k, 1) = p.position.y;
          sp.mutable_at(k) = p.species;
          poly.mutable_at(k) = p.polygon;
          crown.mutable_at(k) = p.crown_radius_m;
          slot.mutable_at(k) = p.slot_radius_m;
          turn.mutable_at(k) = p.rotation_rad;
          q.mutable_at(k) = p.q;
        }
        py::dict plants;
        plants["xy"] = xy;
        plants["species"] = sp;
        plants["polygon"] = poly;
        plants["crown_radius_m"] = crown;
        plants["slot_radius_m"] = slot;
        plants["rotation_rad"] = turn;
        plants["q"] = q;
        py::dict out;
        out["polygons"] = polygons;
        out["plants"] = plants;
        out["polygons_requested"] = r.polygons_requested;
        out["polygons_dropped"] = r.polygons_dropped;
        out["polygons_shrunk"] = r.polygons_shrunk;
        out["polygons_added"] = r.polygons_added;
        out["polygons_added"] = r.polygons_added;
        out["heuristic"] = parts_dict(r.heuristic);
        out["final"] = parts_dict(r.final);
        out["history"] = r.history;
        out["iterations"] = r.iterations;
        out["evaluations"] = r.evaluations;
        out["converged"] = r.converged;
        out["stop_reason"] = r.stop_reason;
        out["violations"] = violations_dict(r.violations);
        out["over_quota"] = r.over_quota;
        py::dict t;
        t["heuristic"] = r.heuristic_ms;
        t["plants"] = r.plants_ms;
        t["pso"] = r.pso_ms;
        t["total"] = r.total_ms;
        out["timings_ms"] = t;
        return out;
      },
      py::arg("zones"), py::arg("species"), py::arg("options") = LayoutOptions{},
      py::arg("progress") = py::none(),
      "Plan the planting layout; returns polygons, plants (arrays), objectives, PSO history.");
}

}  // namespace verdant::bindings
