// SPDX-License-Identifier: GPL-3.0-or-later
#include "verdant/registration/pipeline.hpp"

#include <chrono>
#include <cmath>
#include <stdexcept>

#include "registration/sacia.hpp"
#include "verdant/preprocess/voxel_grid.hpp"
#include "verdant/registration/target.hpp"

namespace verdant::registration {

std::string to_string(Method method) {
  switch (method) {
    case Method::kNdtTrimmedIcp:
      return "ndt-trimmed-icp";
    case Method::kNdtIcp:
      return "ndt-icp";
    case Method::kIcp:
      return "icp";
    case Method::kSaciaFpfhIcp:
      return "sacia-fpfh-icp";
    case Method::kSaciaShotIcp:
      return "sacia-shot-icp";
    case Method::kSacia3dscIcp:
      return "sacia-3dsc-icp";
  }
  return "unknown";
}

Method method_from_string(const std::string& name) {
  for (Method m : {Method::kNdtTrimmedIcp, Method::kNdtIcp, Method::kIcp, Method::kSaciaFpfhIcp,
                   Method::kSaciaShotIcp, Method::kSacia3dscIcp}) {
    if (to_string(m) == name) return m;
  }
  throw std::invalid_argument("unknown registration method '" + name +
                              "'; use ndt-trimmed-icp, ndt-icp, icp, sacia-fpfh-icp, "
                              "sacia-shot-icp or sacia-3dsc-icp");
}

namespace {

double ms_since(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t).count();
}

void require_points(const PointCloud& cloud, const char* which, std::size_t minimum) {
  cloud.check_consistent();
  std::size_t finite = 0;
  for (const auto& p : cloud.points) finite += p.allFinite() ? 1 : 0;
  if (finite != cloud.size()) {
    throw std::invalid_argument(std::string("the ") + which +
                                " cloud has non-finite points; ingest drops them (drop_non_finite)");
  }
  if (cloud.size() < minimum) {
    throw std::invalid_argument(std::string("the ") + which + " cloud has " + std::to_string(cloud.size()) +
                                " points; registration needs at least " + std::to_string(minimum));
  }
}

}  // namespace

RegistrationResult register_clouds(const PointCloud& source, const PointCloud& target,
                                   const PipelineOptions& options, const ProgressCallback& progress) {
  const auto start = std::chrono::steady_clock::now();
  require_points(source, "source", 10);
  require_points(target, "target", 10);
  check_rigid(options.initial, "the initial guess");
  if (!(std::isfinite(options.voxel_size_m) && options.voxel_size_m >= 0)) {
    throw std::invalid_argument("voxel_size_m must be 0 (automatic) or positive");
  }
  if (!(std::isfinite(options.fine_voxel_size_m) && options.fine_voxel_size_m >= 0)) {
    throw std::invalid_argument("fine_voxel_size_m must be 0 (half the coarse voxel) or positive");
  }
  const Target index(target);
  const double voxel = options.voxel_size_m > 0 ? options.voxel_size_m : 3.0 * index.spacing();
  if (!(voxel > 0)) throw std::invalid_argument("the target's points all coincide: nothing to align to");
  {
    // A voxel larger than the whole source leaves one point: nothing to register.
    const Bounds b = source.bounds();
    if ((b.max - b.min).maxCoeff() < voxel) {
      throw std::invalid_argument("voxel size " + std::to_string(voxel) + " m is larger than the source cloud (" +
                                  std::to_string((b.max - b.min).maxCoeff()) + " m across); use a smaller voxel");
    }
  }
  RegistrationResult result;
  Eigen::Matrix4d T = local_transform(options.initial, index.origin());
  const Buffer<Eigen::Vector3f> source_local = to_target_frame(source, index.origin());
  result.timings_ms["prepare"] = ms_since(start);

  // The paper's downsampling: a voxel grid of the source for the coarse stage.
  auto stage = std::chrono::steady_clock::now();
  preprocess::VoxelGridOptions grid;
  grid.voxel_size_m = voxel;
  PointCloud local_source;
  local_source.points = source_local;
  const PointCloud reduced = preprocess::voxel_grid(local_source, grid).cloud;
  result.timings_ms["voxel_grid"] = ms_since(stage);
  result.stages.push_back("voxel grid " + std::to_string(voxel) + " m: " + std::to_string(source.size()) +
                          " -> " + std::to_string(reduced.size()) + " points");

  const bool feature_based = options.method == Method::kSaciaFpfhIcp || options.method == Method::kSaciaShotIcp ||
                             options.method == Method::kSacia3dscIcp;
  if (options.method == Method::kNdtTrimmedIcp || options.method == Method::kNdtIcp) {
    stage = std::chrono::steady_clock::now();
    NdtOptions ndt_options = options.ndt;
    if (ndt_options.resolutions_m.empty()) ndt_options.resolutions_m = default_resolutions(index, 4.0 * voxel);
    const RegistrationResult coarse = ndt(reduced.points, index, T, ndt_options, progress);
    T = coarse.T_target_source;
    result.iterations += coarse.iterations;
    result.timings_ms["ndt"] = ms_since(stage);
    for (const auto& s : coarse.stages) result.stages.push_back(s);
    if (coarse.no_overlap) {
      // Running ICP from here would drag the source onto whatever is nearest: report instead.
      result.converged = false;
      result.no_overlap = true;
      result.stop_reason = coarse.stop_reason;
      result.T_target_source = options.initial;
      result.timings_ms["total"] = ms_since(start);
      return result;
    }
  } else if (feature_based) {
    stage = std::chrono::steady_clock::now();
    const auto coarse = sac_ia(reduced, target, index.origin(), options.method, voxel, options.sacia, T);
    T = coarse.T_target_source;
    result.timings_ms["sacia"] = ms_since(stage);
    result.stages.push_back(coarse.stop_reason);
  }

  stage = std::chrono::steady_clock::now();
  IcpOptions icp_options = options.icp;
  if (options.method != Method::kNdtTrimmedIcp) icp_options.overlap = 1.0;  // plain ICP
  if (icp_options.max_correspondence_m <= 0 && options.method != Method::kNdtTrimmedIcp) {
    icp_options.max_correspondence_m = 5.0 * voxel;  // plain ICP needs a distance limit
  }
  // The paper's Fig. 1 applies M1 to the full source for the fine stage; a finer voxel grid than
  // the coarse one keeps most of the precision for a fraction of the correspondences.
  PointCloud fine_source_cloud;
  const Buffer<Eigen::Vector3f>* fine_source = &source_local;
  if (!options.fine_on_full_source) {
    grid.voxel_size_m = options.fine_voxel_size_m > 0 ? options.fine_voxel_size_m : 0.5 * voxel;
    fine_source_cloud = preprocess::voxel_grid(local_source, grid).cloud;
    fine_source = &fine_source_cloud.points;
  }
  const RegistrationResult fine = icp(*fine_source, index, T, icp_options, progress);
  result.T_target_source = fine.T_target_source;
  result.iterations += fine.iterations;
  result.converged = fine.converged;
  result.stop_reason = fine.stop_reason;
  result.timings_ms["icp"] = ms_since(stage);
  result.stages.push_back(std::string(options.method == Method::kNdtTrimmedIcp ? "trimmed ICP" : "ICP") + " on " +
                          std::to_string(fine_source->size()) + " points: " +
                          std::to_string(fine.iterations) + " iterations, " + fine.stop_reason);

  stage = std::chrono::steady_clock::now();
  const double inlier = options.inlier_distance_m > 0 ? options.inlier_distance_m : 3.0 * voxel;
  evaluate(*fine_source, index, inlier, result);
  result.timings_ms["evaluate"] = ms_since(stage);
  if (result.fitness < options.min_fitness) {
    result.converged = false;
    result.no_overlap = true;
    result.stop_reason = "no overlap: only " + std::to_string(100.0 * result.fitness) +
                         " % of the source lies within " + std::to_string(inlier) + " m of the target";
  }
  result.T_target_source = absolute_transform(result.T_target_source, index.origin());
  result.timings_ms["total"] = ms_since(start);
  return result;
}

}  // namespace verdant::registration
