// SPDX-License-Identifier: GPL-3.0-or-later
// verdant._native registration: options classes and register_clouds.
#include <pybind11/eigen.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <memory>
#include <mutex>
#include <shared_mutex>
#include <vector>

#include "bindings.hpp"
#include "verdant/registration/pipeline.hpp"
#include "verdant/registration/pose_graph.hpp"
#include "verdant/registration/target.hpp"

namespace py = pybind11;

namespace verdant::bindings {

namespace {

// The normals a prepared target fills in are not to be written by two registrations at once:
// Python threads take turns on it.
struct SharedTarget {
  SharedTarget(const PointCloud& cloud, const registration::PipelineOptions& options) : target(cloud, options) {}
  registration::PreparedTarget target;
  // Registrations hold it alone (they fill in normals); overlap_at, which only reads the index,
  // shares it.
  std::shared_mutex busy;
};

}  // namespace

py::dict result_dict(const registration::RegistrationResult& r) {
  py::dict d;
  d["T_target_source"] = r.T_target_source;
  d["converged"] = r.converged;
  d["stop_reason"] = r.stop_reason;
  d["iterations"] = r.iterations;
  d["no_overlap"] = r.no_overlap;
  d["fitness"] = r.fitness;
  d["inlier_rmse_m"] = r.inlier_rmse_m;
  d["rmse_xyz_m"] = r.rmse_xyz_m;
  d["inlier_distance_m"] = r.inlier_distance_m;
  d["mean_squared_distance_m2"] = r.mean_squared_distance_m2;
  d["alignment_score"] = r.alignment_score;
  d["overlap"] = r.overlap;
  d["degenerate"] = r.degenerate;
  d["weak_directions"] = r.weak_directions;
  d["condition_number"] = r.condition_number;
  d["information"] = r.information;
  d["information_pivot"] = r.information_pivot;
  d["timings_ms"] = r.timings_ms;
  d["stages"] = r.stages;
  return d;
}

void bind_registration(py::module_& m) {
  using namespace registration;
  py::class_<Convergence>(m, "Convergence",
                          "When an iterative method stops; converged means one of these tests "
                          "passed, never that the iteration cap was reached.")
      .def(py::init<>())
      .def_readwrite("max_iterations", &Convergence::max_iterations)
      .def_readwrite("translation_eps_m", &Convergence::translation_eps_m)
      .def_readwrite("rotation_eps_rad", &Convergence::rotation_eps_rad)
      .def_readwrite("relative_error_eps", &Convergence::relative_error_eps);

  py::enum_<IcpMetric>(m, "IcpMetric")
      .value("point_to_point", IcpMetric::kPointToPoint)
      .value("point_to_plane", IcpMetric::kPointToPlane);

  py::class_<IcpOptions>(m, "IcpOptions", "Trimmed ICP (Chetverikov et al. 2002; paper Eqs. 2-3).")
      .def(py::init<>())
      .def_readwrite("metric", &IcpOptions::metric)
      .def_readwrite("overlap", &IcpOptions::overlap)
      .def_readwrite("auto_overlap", &IcpOptions::auto_overlap)
      .def_readwrite("min_overlap", &IcpOptions::min_overlap)
      .def_readwrite("max_correspondence_m", &IcpOptions::max_correspondence_m)
      .def_readwrite("convergence", &IcpOptions::convergence);

  py::class_<NdtOptions>(m, "NdtOptions", "Multi-resolution P2D NDT (Magnusson 2009).")
      .def(py::init<>())
      .def_readwrite("resolutions_m", &NdtOptions::resolutions_m)
      .def_readwrite("outlier_ratio", &NdtOptions::outlier_ratio)
      .def_readwrite("min_points_per_voxel", &NdtOptions::min_points_per_voxel)
      .def_readwrite("source_points_per_voxel", &NdtOptions::source_points_per_voxel)
      .def_readwrite("convergence", &NdtOptions::convergence);

  py::class_<SacIaOptions>(m, "SacIaOptions", "SAC-IA (Rusu et al. 2009) scored with Eq. 1's Huber loss.")
      .def(py::init<>())
      .def_readwrite("voxel_in_voxels", &SacIaOptions::voxel_in_voxels)
      .def_readwrite("feature_radius_in_voxels", &SacIaOptions::feature_radius_in_voxels)
      .def_readwrite("normal_radius_in_voxels", &SacIaOptions::normal_radius_in_voxels)
      .def_readwrite("samples", &SacIaOptions::samples)
      .def_readwrite("iterations", &SacIaOptions::iterations)
      .def_readwrite("min_sample_distance_in_voxels", &SacIaOptions::min_sample_distance_in_voxels)
      .def_readwrite("seed", &SacIaOptions::seed);

  py::class_<PipelineOptions>(m, "RegistrationOptions")
      .def(py::init<>())
      .def_property(
          "method", [](const PipelineOptions& o) { return to_string(o.method); },
          [](PipelineOptions& o, const std::string& name) { o.method = method_from_string(name); })
      .def_readwrite("voxel_size_m", &PipelineOptions::voxel_size_m)
      .def_readwrite("fine_voxel_size_m", &PipelineOptions::fine_voxel_size_m)
      .def_readwrite("fine_on_full_source", &PipelineOptions::fine_on_full_source)
      .def_readwrite("fine_max_points", &PipelineOptions::fine_max_points)
      .def_readwrite("reduce_target", &PipelineOptions::reduce_target)
      .def_readwrite("initial", &PipelineOptions::initial)
      .def_readwrite("ndt", &PipelineOptions::ndt)
      .def_readwrite("icp", &PipelineOptions::icp)
      .def_readwrite("sacia", &PipelineOptions::sacia)
      .def_readwrite("inlier_distance_m", &PipelineOptions::inlier_distance_m)
      .def_readwrite("min_fitness", &PipelineOptions::min_fitness)
      .def_readwrite("global_search", &PipelineOptions::global_search)
      .def_readwrite("global_candidates", &PipelineOptions::global_candidates)
      .def_readwrite("tolerance_voxels", &PipelineOptions::tolerance_voxels)
      .def_readwrite("coarse_tolerance_voxels", &PipelineOptions::coarse_tolerance_voxels);

  m.def(
      "point_spacing",
      [](const PointCloud& cloud) {
        py::gil_scoped_release release;
        return Target(cloud).spacing();
      },
      py::arg("cloud"), "Median distance from a point to its nearest neighbour, in metres.");

  m.attr("REGISTRATION_METHODS") =
      py::make_tuple("ndt-trimmed-icp", "ndt-icp", "icp", "ndt", "sacia-fpfh-icp", "sacia-shot-icp", "sacia-3dsc-icp");

  py::class_<SharedTarget>(m, "RegistrationTarget",
                           "A target reduced and indexed once for several registrations onto it; "
                           "keeps the normals they estimate. One registration onto it at a time.")
      .def(py::init([](const PointCloud& cloud, const PipelineOptions& options) {
             py::gil_scoped_release release;
             return std::make_unique<SharedTarget>(cloud, options);
           }),
           py::arg("cloud"), py::arg("options") = PipelineOptions(), py::keep_alive<1, 2>())
      .def_property_readonly("voxel_size_m", [](const SharedTarget& t) { return t.target.voxel_m(); })
      .def_property_readonly("fine_voxel_size_m", [](const SharedTarget& t) { return t.target.fine_voxel_m(); })
      .def("__len__", [](const SharedTarget& t) { return t.target.index().size(); });
  m.def(
      "register_clouds",
      [](const PointCloud& source, SharedTarget& target, const PipelineOptions& options,
         const py::object& progress) {
        const ProgressCallback callback = wrap_progress(progress);
        RegistrationResult r;
        {
          py::gil_scoped_release release;
          const std::unique_lock<std::shared_mutex> lock(target.busy);
          r = register_clouds(source, target.target, options, callback);
        }
        return result_dict(r);
      },
      py::arg("source"), py::arg("target"), py::arg("options") = PipelineOptions(),
      py::arg("progress") = py::none(), "Registers source onto a prepared RegistrationTarget.");
  m.def(
      "register_batch",
      [](const std::vector<const PointCloud*>& sources, const std::vector<SharedTarget*>& targets,
         const std::vector<PipelineOptions>& options) {
        if (sources.size() != targets.size() || sources.size() != options.size()) {
          throw std::invalid_argument("register_batch takes as many targets and options as sources");
        }
        std::vector<BatchPair> pairs(sources.size());
        for (std::size_t k = 0; k < pairs.size(); ++k) {
          if (sources[k] == nullptr || targets[k] == nullptr) throw std::invalid_argument("a source or target is None");
          pairs[k] = {sources[k], &targets[k]->target, options[k]};
        }
        std::vector<RegistrationResult> results;
        {
          py::gil_scoped_release release;
          // Every target is held for the whole batch, in address order so that two batches
          // sharing targets cannot each wait for the other.
          std::vector<SharedTarget*> held(targets.begin(), targets.end());
          std::sort(held.begin(), held.end());
          held.erase(std::unique(held.begin(), held.end()), held.end());
          std::vector<std::unique_lock<std::shared_mutex>> locks;
          for (SharedTarget* t : held) locks.emplace_back(t->busy);
          results = register_batch(pairs);
        }
        py::list out;
        for (const auto& r : results) out.append(result_dict(r));
        return out;
      },
      py::arg("sources"), py::arg("targets"), py::arg("options"),
      "Registers sources[k] onto the prepared targets[k] with options[k], pairs on every core at "
      "once; returns the result dicts in order, the same as register_clouds gives each.");
  m.def(
      "overlap_at",
      [](const PointCloud& source, SharedTarget& target, const Eigen::Matrix4d& T_target_source, double distance_m,
         std::size_t max_points) {
        py::gil_scoped_release release;
        const std::shared_lock<std::shared_mutex> lock(target.busy);
        return overlap_at(source, target.target, T_target_source, distance_m, max_points);
      },
      py::arg("source"), py::arg("target"), py::arg("T_target_source"), py::arg("distance_m"),
      py::arg("max_points") = 2000,
      "Share of the source (an even sample of at most max_points) within distance_m of the "
      "prepared target when moved by the absolute T_target_source: a registration's fitness "
      "there, for one nearest-neighbour search a point.");
  m.def(
      "register_clouds",
      [](const PointCloud& source, const PointCloud& target, const PipelineOptions& options,
         const py::object& progress) {
        const ProgressCallback callback = wrap_progress(progress);
        RegistrationResult r;
        {
          py::gil_scoped_release release;
          r = register_clouds(source, target, options, callback);
        }
        return result_dict(r);
      },
      py::arg("source"), py::arg("target"), py::arg("options") = PipelineOptions(),
      py::arg("progress") = py::none(),
      "Registers source onto target; returns a dict with the absolute 4x4 T_target_source, "
      "converged, stop_reason, fitness, RMSEs, degeneracy and per-stage timings.");

  py::class_<PoseGraphEdge>(m, "PoseGraphEdge")
      .def(py::init<>())
      .def(py::init([](std::size_t from, std::size_t to, const Eigen::Matrix4d& T, const Eigen::Matrix<double, 6, 6>& info,
                       const Eigen::Vector3d& pivot) { return PoseGraphEdge{from, to, T, info, pivot}; }),
           py::arg("from_node"), py::arg("to_node"), py::arg("T_from_to"), py::arg("information"), py::arg("pivot"))
      .def_readwrite("from_node", &PoseGraphEdge::from)
      .def_readwrite("to_node", &PoseGraphEdge::to)
      .def_readwrite("T_from_to", &PoseGraphEdge::T_from_to)
      .def_readwrite("information", &PoseGraphEdge::information)
      .def_readwrite("pivot", &PoseGraphEdge::pivot);
  py::class_<PoseGraphOptions>(m, "PoseGraphOptions")
      .def(py::init<>())
      .def_readwrite("max_iterations", &PoseGraphOptions::max_iterations)
      .def_readwrite("huber_sigma", &PoseGraphOptions::huber_sigma)
      .def_readwrite("fixed_node", &PoseGraphOptions::fixed_node);
  m.def(
      "optimize_pose_graph",
      [](const std::vector<Eigen::Matrix4d>& poses, const std::vector<PoseGraphEdge>& edges,
         const PoseGraphOptions& options) {
        PoseGraphResult r;
        {
          py::gil_scoped_release release;
          r = optimize_pose_graph(poses, edges, options);
        }
        py::dict d;
        d["poses"] = r.poses;
        d["converged"] = r.converged;
        d["stop_reason"] = r.stop_reason;
        d["iterations"] = r.iterations;
        d["initial_cost"] = r.initial_cost;
        d["final_cost"] = r.final_cost;
        d["edge_sigmas"] = r.edge_sigmas;
        return d;
      },
      py::arg("poses"), py::arg("edges"), py::arg("options") = PoseGraphOptions(),
      "Levenberg-Marquardt over T_world_node poses given relative measurements; returns a dict.");
}

}  // namespace verdant::bindings
