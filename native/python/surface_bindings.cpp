// SPDX-License-Identifier: GPL-3.0-or-later
// verdant._native surface: the triangle mesh, the terrain mesher, colour mapping, quality, writing.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/stl.h>

#include <cstring>
#include <stdexcept>

#include "bindings.hpp"
#include "verdant/surface/comparisons.hpp"
#include "verdant/surface/mesh.hpp"
#include "verdant/surface/screened_poisson.hpp"
#include "verdant/surface/terrain.hpp"

namespace py = pybind11;

namespace verdant::bindings {

namespace {

using surface::TriangleMesh;

template <typename T>
py::array_t<T> rows_copy(const T* data, std::size_t n, std::size_t columns) {
  py::array_t<T> out({static_cast<py::ssize_t>(n), static_cast<py::ssize_t>(columns)});
  if (n) std::memcpy(out.mutable_data(), data, n * columns * sizeof(T));
  return out;
}

template <typename T>
py::array_t<T, py::array::c_style | py::array::forcecast> rows_in(py::handle h, std::size_t columns,
                                                                  const char* what) {
  auto a = py::array_t<T, py::array::c_style | py::array::forcecast>::ensure(h);
  if (!a || a.ndim() != 2 || static_cast<std::size_t>(a.shape(1)) != columns) {
    throw std::invalid_argument(std::string(what) + " must be an array of shape (N, " + std::to_string(columns) + ")");
  }
  return a;
}

void set_vertices(TriangleMesh& m, py::handle h) {
  const auto a = rows_in<float>(h, 3, "vertices");
  m.vertices.resize(static_cast<std::size_t>(a.shape(0)));
  if (!m.vertices.empty()) std::memcpy(m.vertices.data()->data(), a.data(), m.vertices.size() * 12);
  for (const auto& v : m.vertices) {
    if (!v.allFinite()) throw std::invalid_argument("mesh vertices must be finite");
  }
}

void set_triangles(TriangleMesh& m, py::handle h) {
  const auto a = rows_in<std::int64_t>(h, 3, "triangles");
  m.triangles.resize(static_cast<std::size_t>(a.shape(0)));
  const std::int64_t* p = a.data();
  for (std::size_t f = 0; f < m.triangles.size(); ++f) {
    for (int k = 0; k < 3; ++k) {
      const std::int64_t v = p[3 * f + static_cast<std::size_t>(k)];
      if (v < 0 || v > 0xfffffffe) throw std::invalid_argument("triangle indices must be vertex numbers from 0");
      m.triangles[f][static_cast<std::size_t>(k)] = static_cast<std::uint32_t>(v);
    }
  }
}

void set_colors(TriangleMesh& m, py::handle h) {
  if (h.is_none()) {
    m.colors.clear();
    return;
  }
  const auto a = rows_in<std::uint8_t>(h, 3, "colors");
  m.colors.resize(static_cast<std::size_t>(a.shape(0)));
  if (!m.colors.empty()) std::memcpy(&m.colors.data()->r, a.data(), m.colors.size() * 3);
}

py::dict quality_dict(const surface::MeshQuality& q) {
  py::dict d;
  d["vertices"] = q.vertices;
  d["triangles"] = q.triangles;
  d["area_m2"] = q.area_m2;
  d["mean_distance_m"] = q.mean_distance_m;
  d["max_distance_m"] = q.max_distance_m;
  d["surface_mean_distance_m"] = q.surface_mean_distance_m;
  d["surface_max_distance_m"] = q.surface_max_distance_m;
  d["area_outside_support_m2"] = q.area_outside_support_m2;
  d["fraction_outside_support"] = q.fraction_outside_support;
  d["boundary_length_m"] = q.boundary_length_m;
  d["boundary_edges"] = q.boundary_edges;
  d["non_manifold_edges"] = q.non_manifold_edges;
  d["non_manifold_vertices"] = q.non_manifold_vertices;
  d["manifold"] = q.manifold;
  d["watertight"] = q.watertight;
  d["point_spacing_m"] = q.point_spacing_m;
  return d;
}

}  // namespace

void bind_surface(py::module_& m) {

  m.def(
      "sample_heights",
      [](const TriangleMesh& mesh, py::handle xy) {
        const auto a = rows_in<double>(xy, 2, "xy");
        std::vector<std::array<double, 2>> points(static_cast<std::size_t>(a.shape(0)));
        if (!points.empty()) std::memcpy(points.data(), a.data(), points.size() * 16);
        std::vector<double> z;
        {
          py::gil_scoped_release release;
          z = surface::sample_heights(mesh, points);
        }
        return py::array_t<double>(static_cast<py::ssize_t>(z.size()), z.data());
      },
      py::arg("mesh"), py::arg("xy"),
      "Heights of the mesh under (N, 2) absolute x, y (NaN where no triangle is below).");
  py::class_<TriangleMesh>(m, "TriangleMesh",
                           "Triangles over float32 vertices relative to a float64 origin, with optional "
                           "8-bit vertex colours and a per-vertex confidence.")
      .def(py::init<>())
      .def(py::init([](py::handle vertices, py::handle triangles, py::handle colors, const Eigen::Vector3d& origin) {
             TriangleMesh mesh;
             if (!origin.allFinite()) throw std::invalid_argument("origin must be finite");
             mesh.origin = origin;
             set_vertices(mesh, vertices);
             set_triangles(mesh, triangles);
             set_colors(mesh, colors);
             mesh.check_consistent();
             return mesh;
           }),
           py::arg("vertices"), py::arg("triangles"), py::arg("colors") = py::none(),
           py::arg("origin") = Eigen::Vector3d::Zero())
      .def_property_readonly("vertex_count", [](const TriangleMesh& t) { return t.vertices.size(); })
      .def_property_readonly("triangle_count", [](const TriangleMesh& t) { return t.triangles.size(); })
      .def_readonly("origin", &TriangleMesh::origin)
      .def_property_readonly(
          "vertices", [](const TriangleMesh& t) { return rows_copy(t.vertices.empty() ? nullptr : t.vertices.data()->data(), t.vertices.size(), 3); },
          "(N, 3) float32 copy of the vertices relative to origin")
      .def_property_readonly(
          "triangles",
          [](const TriangleMesh& t) {
            return rows_copy(t.triangles.empty() ? nullptr : t.triangles.data()->data(), t.triangles.size(), 3);
          },
          "(M, 3) uint32 copy of the vertex indices")
      .def_property_readonly(
          "colors",
          [](const TriangleMesh& t) -> py::object {
            if (t.colors.empty()) return py::none();
            return rows_copy(&t.colors.data()->r, t.colors.size(), 3);
          },
          "(N, 3) uint8 copy of the vertex colours, or None")
      .def_property_readonly(
          "confidence",
          [](const TriangleMesh& t) -> py::object {
            if (t.confidence.empty()) return py::none();
            py::array_t<float> out(static_cast<py::ssize_t>(t.confidence.size()));
            std::memcpy(out.mutable_data(), t.confidence.data(), t.confidence.size() * 4);
            return std::move(out);
          },
          "(N,) float32 copy of the per-vertex confidence, or None")
      .def("__repr__", [](const TriangleMesh& t) {
        return "<TriangleMesh " + std::to_string(t.vertices.size()) + " vertices, " + std::to_string(t.triangles.size()) +
               " triangles>";
      });

  py::enum_<surface::TerrainGround>(m, "TerrainGround")
      .value("auto", surface::TerrainGround::kAuto)
      .value("classified", surface::TerrainGround::kClassified)
      .value("filter", surface::TerrainGround::kFilter)
      .value("all", surface::TerrainGround::kAll);

  py::class_<surface::TerrainOptions>(m, "TerrainOptions", "The 2.5-D terrain mesher's options.")
      .def(py::init<>())
      .def_readwrite("resolution_m", &surface::TerrainOptions::resolution_m)
      .def_readwrite("ground", &surface::TerrainOptions::ground)
      .def_readwrite("ground_filter", &surface::TerrainOptions::ground_filter)
      .def_readwrite("max_gap_m", &surface::TerrainOptions::max_gap_m)
      .def_readwrite("smoothing", &surface::TerrainOptions::smoothing)
      .def_readwrite("colour_neighbours", &surface::TerrainOptions::colour_neighbours);

  m.def(
      "terrain_mesh",
      [](const PointCloud& cloud, const surface::TerrainOptions& options, const py::object& progress) {
        const ProgressCallback callback = wrap_progress(progress);
        surface::TerrainReport report;
        TriangleMesh mesh;
        PointCloud ground;
        {
          py::gil_scoped_release release;
          mesh = surface::terrain_mesh(cloud, options, report, callback, &ground);
        }
        py::dict d;
        d["ground_points"] = report.ground_points;
        d["ground_source"] = report.ground_source;
        d["resolution_m"] = report.resolution_m;
        d["width"] = report.width;
        d["height"] = report.height;
        d["data_cells"] = report.data_cells;
        d["filled_cells"] = report.filled_cells;
        d["empty_cells"] = report.empty_cells;
        d["split_vertices"] = report.split_vertices;
        d["solver_iterations"] = report.solver_iterations;
        d["solver_converged"] = report.solver_converged;
        d["elapsed_ms"] = report.elapsed_ms;
        return py::make_tuple(std::move(mesh), d, std::move(ground));
      },
      py::arg("cloud"), py::arg("options") = surface::TerrainOptions(), py::arg("progress") = py::none(),
      "A 2.5-D terrain mesh from the cloud's ground points; returns (mesh, report, ground "
      "points).");

  py::enum_<surface::PoissonBoundary>(m, "PoissonBoundary")
      .value("neumann", surface::PoissonBoundary::kNeumann)
      .value("dirichlet", surface::PoissonBoundary::kDirichlet);
  py::enum_<surface::PoissonTrim>(m, "PoissonTrim")
      .value("auto", surface::PoissonTrim::kAuto)
      .value("none", surface::PoissonTrim::kNone);
  py::class_<surface::ScreenedPoissonOptions>(m, "ScreenedPoissonOptions", "Screened Poisson reconstruction's options.")
      .def(py::init<>())
      .def_readwrite("depth", &surface::ScreenedPoissonOptions::depth)
      .def_readwrite("samples_per_node", &surface::ScreenedPoissonOptions::samples_per_node)
      .def_readwrite("screening", &surface::ScreenedPoissonOptions::screening)
      .def_readwrite("scale", &surface::ScreenedPoissonOptions::scale)
      .def_readwrite("boundary", &surface::ScreenedPoissonOptions::boundary)
      .def_readwrite("trim", &surface::ScreenedPoissonOptions::trim)
      .def_readwrite("colour_neighbours", &surface::ScreenedPoissonOptions::colour_neighbours)
      .def_readwrite("max_iterations", &surface::ScreenedPoissonOptions::max_iterations)
      .def_readwrite("tolerance", &surface::ScreenedPoissonOptions::tolerance)
      .def_readwrite("max_memory_bytes", &surface::ScreenedPoissonOptions::max_memory_bytes);
  m.def(
      "screened_poisson",
      [](const PointCloud& cloud, const surface::ScreenedPoissonOptions& options, const py::object& progress) {
        const ProgressCallback callback = wrap_progress(progress);
        surface::ScreenedPoissonReport report;
        TriangleMesh mesh;
        {
          py::gil_scoped_release release;
          mesh = surface::screened_poisson(cloud, options, report, callback);
        }
        py::list depths;
        for (const auto& d : report.depths) {
          py::dict e;
          e["depth"] = d.depth;
          e["unknowns"] = d.unknowns;
          e["iterations"] = d.iterations;
          e["relative_residual"] = d.relative_residual;
          e["converged"] = d.converged;
          depths.append(e);
        }
        py::dict d;
        d["method"] = "screened poisson (Verdant)";
        d["normals_estimated"] = report.normals_estimated;
        d["normals_reoriented"] = report.normals_reoriented;
        d["inward_normals_flipped"] = report.inward_normals_flipped;
        d["points_used"] = report.points_used;
        d["iso_value"] = report.iso_value;
        d["cell_size_m"] = report.cell_size_m;
        d["estimated_memory_bytes"] = report.estimated_memory_bytes;
        d["depths"] = depths;
        d["solver_converged"] = report.converged;
        d["triangles_before_trim"] = report.triangles_before_trim;
        d["triangles_trimmed"] = report.triangles_trimmed;
        py::dict phases;
        for (const auto& [name, ms] : report.phase_ms) phases[py::str(name)] = ms;
        d["phase_ms"] = phases;
        d["elapsed_ms"] = report.elapsed_ms;
        return py::make_tuple(std::move(mesh), d);
      },
      py::arg("cloud"), py::arg("options") = surface::ScreenedPoissonOptions(), py::arg("progress") = py::none(),
      "Screened Poisson reconstruction (Kazhdan & Hoppe 2013), Verdant's own; returns (mesh, report).");
  m.def(
      "screened_poisson_memory",
      [](const PointCloud& cloud, int depth, double samples_per_node, double scale) {
        py::gil_scoped_release release;
        return surface::screened_poisson_memory(cloud, depth, samples_per_node, scale);
      },
      py::arg("cloud"), py::arg("depth"), py::arg("samples_per_node") = 1.5, py::arg("scale") = 1.1,
      "The memory screened Poisson at this depth is estimated to need, in bytes.");

  // Each comparison runs with the GIL released and returns (mesh, report).
  auto comparison = [](auto&& reconstruct) {
    surface::ComparisonReport report;
    TriangleMesh mesh;
    {
      py::gil_scoped_release release;
      mesh = reconstruct(report);
    }
    py::dict d;
    d["method"] = report.method;
    d["normals_estimated"] = report.normals_estimated;
    d["elapsed_ms"] = report.elapsed_ms;
    return py::make_tuple(std::move(mesh), d);
  };
  m.def(
      "poisson_cgal",
      [comparison](const PointCloud& cloud) {
        return comparison([&](surface::ComparisonReport& r) { return surface::poisson_cgal(cloud, r); });
      },
      py::arg("cloud"), "Plain Poisson reconstruction by CGAL; returns (mesh, report).");
  m.def(
      "greedy_projection_pcl",
      [comparison](const PointCloud& cloud, double search_radius_m) {
        return comparison(
            [&](surface::ComparisonReport& r) { return surface::greedy_projection_pcl(cloud, search_radius_m, r); });
      },
      py::arg("cloud"), py::arg("search_radius_m") = 0.0,
      "Greedy projection triangulation by PCL; returns (mesh, report).");
  m.def(
      "advancing_front_cgal",
      [comparison](const PointCloud& cloud) {
        return comparison([&](surface::ComparisonReport& r) { return surface::advancing_front_cgal(cloud, r); });
      },
      py::arg("cloud"), "CGAL's advancing front reconstruction (ball pivoting's family); returns (mesh, report).");

  py::class_<surface::MeshQualityOptions>(m, "MeshQualityOptions")
      .def(py::init<>())
      .def_readwrite("samples", &surface::MeshQualityOptions::samples)
      .def_readwrite("seed", &surface::MeshQualityOptions::seed)
      .def_readwrite("support_spacings", &surface::MeshQualityOptions::support_spacings);

  m.def(
      "mesh_quality",
      [](const TriangleMesh& mesh, const PointCloud& cloud, const surface::MeshQualityOptions& options) {
        surface::MeshQuality q;
        {
          py::gil_scoped_release release;
          q = surface::mesh_quality(mesh, cloud, options);
        }
        return quality_dict(q);
      },
      py::arg("mesh"), py::arg("cloud"), py::arg("options") = surface::MeshQualityOptions(),
      "Distances between the mesh and the cloud, area outside the data's support, boundary and "
      "manifold tests.");

  m.def(
      "split_nonmanifold_vertices", [](TriangleMesh& mesh) { return surface::split_nonmanifold_vertices(mesh); },
      py::arg("mesh"), "Gives each fan of triangles round a vertex its own copy; returns the copies made.");

  m.def(
      "colour_from_cloud",
      [](TriangleMesh& mesh, const PointCloud& cloud, int k, bool colours) {
        py::gil_scoped_release release;
        surface::colour_from_cloud(mesh, cloud, k, colours);
      },
      py::arg("mesh"), py::arg("cloud"), py::arg("k") = 8, py::arg("colours") = true,
      "Vertex colours as the mean of the k nearest cloud points, and the per-vertex confidence.");

  m.def(
      "write_mesh",
      [](const TriangleMesh& mesh, const std::string& path, const std::string& format, const std::string& comment) {
        surface::MeshFormat f = surface::MeshFormat::kAuto;
        if (format == "ply") {
          f = surface::MeshFormat::kPly;
        } else if (format == "obj") {
          f = surface::MeshFormat::kObj;
        } else if (format != "auto") {
          throw std::invalid_argument("mesh format '" + format + "' is not auto, ply or obj");
        }
        py::gil_scoped_release release;
        surface::write_mesh(mesh, path, f, comment);
      },
      py::arg("mesh"), py::arg("path"), py::arg("format") = "auto", py::arg("comment") = "",
      "Writes a PLY or OBJ mesh (atomically: a temporary file renamed into place).");
}

}  // namespace verdant::bindings
