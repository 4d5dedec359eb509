// SPDX-License-Identifier: GPL-3.0-or-later
// verdant._native cad: the planting plan as DXF.
#include <pybind11/stl.h>

#include <stdexcept>

#include "bindings.hpp"
#include "verdant/cad/plan.hpp"

namespace py = pybind11;

namespace verdant::bindings {

namespace {

template <typename T>
T get(const py::dict& d, const char* key, T fallback) {
  return d.contains(key) && !d[key].is_none() ? d[key].cast<T>() : fallback;
}

}  // namespace

void bind_cad(py::module_& m) {
  m.def(
      "write_plan_dxf",
      [](py::dict plan_in, const std::string& path) {
        cad::Plan plan;
        for (py::handle h : plan_in["species"].cast<py::list>()) {
          const py::dict d = h.cast<py::dict>();
          cad::PlanSpecies s;
          s.symbol = get<std::string>(d, "symbol", "");
          s.botanical_name = get<std::string>(d, "botanical_name", "");
          s.common_name = get<std::string>(d, "common_name", "");
          s.form = get<std::string>(d, "form", "");
          s.planting_size = get<std::string>(d, "planting_size", "");
          s.crown_diameter_m = get<double>(d, "crown_diameter_m", 0.0);
          s.height_m = get<double>(d, "height_m", 0.0);
          s.spacing_m = get<double>(d, "spacing_m", 0.0);
          s.quantity = get<int>(d, "quantity", 0);
          s.remarks = get<std::string>(d, "remarks", "");
          plan.species.push_back(std::move(s));
        }
        for (py::handle h : plan_in["plants"].cast<py::list>()) {
          const auto t = h.cast<py::tuple>();
          plan.plants.push_back(
              {t[0].cast<int>(), t[1].cast<double>(), t[2].cast<double>(), t[3].cast<double>()});
        }
        for (py::handle h : get<py::list>(plan_in, "beds", py::list())) {
          cad::PlanBed b;
          b.ring = h.cast<std::vector<std::array<double, 2>>>();
          plan.beds.push_back(std::move(b));
        }
        for (py::handle h : get<py::list>(plan_in, "zones", py::list())) {
          const auto t = h.cast<py::tuple>();
          cad::PlanZone z;
          z.zone = t[0].cast<std::string>();
          z.rings = t[1].cast<std::vector<std::vector<std::array<double, 2>>>>();
          plan.zones.push_back(std::move(z));
        }
        for (py::handle h : get<py::list>(plan_in, "existing", py::list())) {
          const auto t = h.cast<py::tuple>();
          plan.existing.push_back(
              {t[0].cast<double>(), t[1].cast<double>(), t[2].cast<double>(), t[3].cast<double>()});
        }
        plan.sheet.project = get<std::string>(plan_in, "project", plan.sheet.project);
        plan.sheet.date = get<std::string>(plan_in, "date", "");
        plan.sheet.scale = get<double>(plan_in, "scale", 500.0);
        cad::PlanReport r;
        {
          py::gil_scoped_release release;
          r = cad::write_plan_dxf(plan, path);
        }
        py::dict out;
        out["inserts"] = r.inserts;
        out["blocks"] = r.blocks;
        out["layers"] = r.layers;
        out["bytes"] = r.bytes;
        out["elapsed_ms"] = r.elapsed_ms;
        return out;
      },
      py::arg("plan"), py::arg("path"),
      "Write a planting plan (species, plants (species, x, y, rotation), beds, zones (kind, "
      "[outline, *holes]), existing trees) as "
      "DXF R2000 through a temporary file.");
}

}  // namespace verdant::bindings
