// SPDX-License-Identifier: GPL-3.0-or-later
#include "verdant/registration/pipeline.hpp"

#include <Eigen/LU>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <exception>
#include <memory>
#include <stdexcept>
#include <unordered_map>

#include "registration/sacia.hpp"
#include "verdant/common/parallel.hpp"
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
    case Method::kNdt:
      return "ndt";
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
  for (Method m : {Method::kNdtTrimmedIcp, Method::kNdtIcp, Method::kIcp, Method::kNdt, Method::kSaciaFpfhIcp,
                   Method::kSaciaShotIcp, Method::kSacia3dscIcp}) {
    if (to_string(m) == name) return m;
  }
  throw std::invalid_argument("unknown registration method '" + name +
                              "'; use ndt-trimmed-icp, ndt-icp, icp, ndt, sacia-fpfh-icp, "
                              "sacia-shot-icp or sacia-3dsc-icp");
}

namespace {

// At most `count` of the points, every n-th: an even spread, not a prefix (a scan's order follows
// its sweep, and a voxel grid's its cells, so a prefix is one corner).
Buffer<Eigen::Vector3f> evenly(const Buffer<Eigen::Vector3f>& points, std::size_t count) {
  const std::size_t n = std::min(count, points.size());
  Buffer<Eigen::Vector3f> out(n);
  for (std::size_t k = 0; k < n; ++k) out[k] = points[k * points.size() / n];
  return out;
}

double ms_since(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t).count();
}

// Checks the cloud and returns its bounds, from one pass over its points (point_box): on a
// Kinect frame each pass is a quarter of a millisecond, and the target's lies on the longer side
// of a pair's preparation.
Bounds require_points(const PointCloud& cloud, const char* which, std::size_t minimum) {
  cloud.check_consistent();
  const PointBox box = point_box(cloud.points.data(), cloud.size());
  if (!box.finite) {
    throw std::invalid_argument(std::string("the ") + which +
                                " cloud has non-finite points; ingest drops them (drop_non_finite)");
  }
  if (cloud.size() < minimum) {
    throw std::invalid_argument(std::string("the ") + which + " cloud has " + std::to_string(cloud.size()) +
                                " points; registration needs at least " + std::to_string(minimum));
  }
  // As PointCloud::bounds: the float box, then the origin in float64.
  return {cloud.origin + box.lo.cast<double>(), cloud.origin + box.hi.cast<double>()};
}

}  // namespace

namespace {

// What every start of the pipeline shares: the target index and the source at its three
// resolutions, all in the target's frame.
struct Prepared {
  const Target& index;
  const PointCloud& target;
  double voxel;
  double radius;                         // half the target's bounding-box diagonal
  Buffer<Eigen::Vector3f> source_local;  // every source point
  PointCloud reduced;                    // the coarse stage's voxel grid
  PointCloud fine;                       // the fine stage's (empty: use source_local)
  const Buffer<Eigen::Vector3f>& fine_points() const { return fine.empty() ? source_local : fine.points; }
};

bool feature_based(Method method) {
  return method == Method::kSaciaFpfhIcp || method == Method::kSaciaShotIcp || method == Method::kSacia3dscIcp;
}

// Coarse stage, fine stage and evaluation from `T` (local frame). The result stays local.
RegistrationResult run_stages(const Prepared& p, const PipelineOptions& options, Eigen::Matrix4d T,
                              const ProgressCallback& progress) {
  RegistrationResult result;
  auto stage = std::chrono::steady_clock::now();
  const bool uses_ndt = options.method == Method::kNdtTrimmedIcp || options.method == Method::kNdtIcp ||
                        options.method == Method::kNdt;
  if (uses_ndt) {
    NdtOptions ndt_options = options.ndt;
    if (ndt_options.resolutions_m.empty()) ndt_options.resolutions_m = default_resolutions(p.index, 4.0 * p.voxel, &p.reduced.points);
    if (options.coarse_tolerance_voxels > 0 && options.method != Method::kNdt) {
      ndt_options.convergence.translation_eps_m = options.coarse_tolerance_voxels * p.voxel;
      ndt_options.convergence.rotation_eps_rad = ndt_options.convergence.translation_eps_m / p.radius;
    }
    const RegistrationResult coarse = ndt(p.reduced.points, p.index, T, ndt_options, progress);
    T = coarse.T_target_source;
    result.converged = coarse.converged;
    result.stop_reason = coarse.stop_reason;
    result.iterations += coarse.iterations;
    result.timings_ms["ndt"] = ms_since(stage);
    for (const auto& s : coarse.stages) result.stages.push_back(s);
    if (coarse.no_overlap) {
      // Running ICP from here would drag the source onto whatever is nearest: report instead.
      result.converged = false;
      result.no_overlap = true;
      result.stop_reason = coarse.stop_reason;
      result.T_target_source = Eigen::Matrix4d::Identity();  // the guess (the source starts there)
      return result;
    }
  } else if (feature_based(options.method)) {
    const auto coarse = sac_ia(p.reduced, p.target, p.index.origin(), options.method, p.voxel, options.sacia, T);
    T = coarse.T_target_source;
    result.timings_ms["sacia"] = ms_since(stage);
    result.stages.push_back(coarse.stop_reason);
  }

  const Buffer<Eigen::Vector3f>& fine_source = p.fine_points();
  std::vector<std::uint32_t> matches;  // ICP's last ones: where the evaluation's searches start
  if (options.method == Method::kNdt) {
    result.T_target_source = T;
  } else {
    stage = std::chrono::steady_clock::now();
    IcpOptions icp_options = options.icp;
    if (options.tolerance_voxels > 0) {
      icp_options.convergence.translation_eps_m = options.tolerance_voxels * p.voxel;
      icp_options.convergence.rotation_eps_rad = icp_options.convergence.translation_eps_m / p.radius;
    }
    if (options.method != Method::kNdtTrimmedIcp) icp_options.overlap = 1.0;  // plain ICP
    if (icp_options.max_correspondence_m <= 0 && options.method != Method::kNdtTrimmedIcp) {
      icp_options.max_correspondence_m = 5.0 * p.voxel;  // plain ICP needs a distance limit
    }
    const RegistrationResult fine = icp(fine_source, p.index, T, icp_options, progress, &matches);
    result.T_target_source = fine.T_target_source;
    result.iterations += fine.iterations;
    result.converged = fine.converged;
    result.stop_reason = fine.stop_reason;
    result.overlap = fine.overlap;
    result.timings_ms["icp"] = ms_since(stage);
    std::string kept;
    if (options.method == Method::kNdtTrimmedIcp) {
      char share[64];
      std::snprintf(share, sizeof(share), " at %s overlap %.2f",
                    icp_options.auto_overlap ? "an estimated" : "the given", fine.overlap);
      kept = share;
    }
    result.stages.push_back(
        std::string(options.method == Method::kNdtTrimmedIcp ? "trimmed ICP" : "ICP") + " on " +
        std::to_string(fine_source.size()) + " points" + kept + ": " +
        std::to_string(fine.iterations) + " iterations, " + fine.stop_reason);
  }

  stage = std::chrono::steady_clock::now();
  const double inlier = options.inlier_distance_m > 0 ? options.inlier_distance_m : 3.0 * p.voxel;
  evaluate(fine_source, p.index, inlier, result, p.voxel, &matches);
  result.timings_ms["evaluate"] = ms_since(stage);
  if (result.fitness < options.min_fitness) {
    result.converged = false;
    result.no_overlap = true;
    result.stop_reason = "no overlap: only " + std::to_string(100.0 * result.fitness) + " % of the source lies within " +
                         std::to_string(inlier) + " m of the target";
  }
  return result;
}

// The 24 rotations of the cube: every axis-aligned orientation, 90 degrees apart, so that any
// orientation lies within 63 degrees of one of them (inside the coarse NDT's basin).
std::vector<Eigen::Matrix3d> cube_rotations() {
  std::vector<Eigen::Matrix3d> out;
  int perm[3] = {0, 1, 2};
  do {
    for (int signs = 0; signs < 8; ++signs) {
      Eigen::Matrix3d M = Eigen::Matrix3d::Zero();
      for (int r = 0; r < 3; ++r) M(r, perm[r]) = (signs >> r) & 1 ? -1.0 : 1.0;
      if (M.determinant() > 0) out.push_back(M);
    }
  } while (std::next_permutation(perm, perm + 3));
  return out;
}

Eigen::Vector3d centroid(const Buffer<Eigen::Vector3f>& points) {
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (const auto& q : points) c += q.cast<double>();
  return c / static_cast<double>(points.size());
}

// A global search ranks its starts by the fitness of this many of the source's points.
constexpr std::size_t kRankingSample = 2000;

// Global search: the coarsest NDT level from every cube rotation about the centroids, ranked by
// the share of the source (a sample) it brings within two voxels of the target; the best few
// distinct poses then run the whole pipeline, and the converged one with the best MSAC score
// wins.
RegistrationResult global_search(const Prepared& p, const PipelineOptions& options, const ProgressCallback& progress,
                                 std::vector<std::string>& log) {
  const auto start = std::chrono::steady_clock::now();
  const std::vector<Eigen::Matrix3d> rotations = cube_rotations();
  const Eigen::Vector3d cs = centroid(p.reduced.points), ct = centroid(p.index.points());
  NdtOptions coarse_options = options.ndt;
  const std::vector<double> levels =
      coarse_options.resolutions_m.empty() ? default_resolutions(p.index, 4.0 * p.voxel, &p.reduced.points)
                                          : coarse_options.resolutions_m;
  coarse_options.resolutions_m = {levels.front()};
  // The starts are ranked on an even sample of the source: on a bunny scan's 6,000 points the
  // fitness of every point took a quarter of the starts' time (5 ms of 20 each). (Their NDT on
  // the source thinned as the pipeline's coarse levels see it took a fifth of the time, but put
  // the right basin out of the three best on two of the bunny sequence's three searches.)
  const Buffer<Eigen::Vector3f> ranked = evenly(p.reduced.points, kRankingSample);
  std::vector<std::pair<double, Eigen::Matrix4d>> scored(rotations.size());
  parallel_for(rotations.size(), 1, [&](std::size_t begin, std::size_t end) {
    for (std::size_t k = begin; k < end; ++k) {
      Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
      T.block<3, 3>(0, 0) = rotations[k];
      T.block<3, 1>(0, 3) = ct - rotations[k] * cs;
      RegistrationResult r = ndt(p.reduced.points, p.index, T, coarse_options);
      // Fitness alone: the full evaluation estimates normals, which must not run on two cores.
      scored[k] = {
          r.no_overlap ? -1.0 : fitness_at(ranked, p.index, r.T_target_source, 2.0 * p.voxel),
          r.T_target_source};
    }
  });
  std::sort(scored.begin(), scored.end(), [](const auto& a, const auto& b) { return a.first > b.first; });
  // Many starts fall into the same basin: refine only poses that differ (non-maximum
  // suppression: 10 degrees or two coarse voxels apart), or the few refinements would all
  // repeat the strongest, possibly wrong, one.
  std::vector<std::pair<double, Eigen::Matrix4d>> distinct;
  const std::size_t wanted = static_cast<std::size_t>(std::max(1, options.global_candidates));
  for (const auto& candidate : scored) {
    if (candidate.first < 0 || distinct.size() == wanted) break;
    const bool repeat = std::any_of(distinct.begin(), distinct.end(), [&](const auto& kept) {
      const Eigen::Matrix4d d = kept.second.inverse() * candidate.second;
      const double angle = std::acos(std::clamp((d.block<3, 3>(0, 0).trace() - 1.0) / 2.0, -1.0, 1.0));
      return angle < 10.0 * 3.14159265358979 / 180.0 &&
             d.block<3, 1>(0, 3).norm() < 2.0 * levels.front();
    });
    if (!repeat) distinct.push_back(candidate);
  }
  if (distinct.empty()) distinct.push_back(scored.front());
  log.push_back("global search: " + std::to_string(rotations.size()) + " starts at " + std::to_string(levels.front()) +
                " m in " + std::to_string(static_cast<int>(ms_since(start))) + " ms, " +
                std::to_string(distinct.size()) + " distinct poses refined");
  RegistrationResult best;
  double best_score = -1.0;
  for (std::size_t k = 0; k < distinct.size(); ++k) {
    RegistrationResult r = run_stages(p, options, distinct[k].second, progress);
    // Ranked by the MSAC score, not by the loose fitness: with partial overlap a wrong pose can
    // bring more of the source near the target than the right one, but not as close to its
    // surface.
    const double score = r.alignment_score;
    char line[200];
    std::snprintf(line, sizeof(line),
                  "  candidate %zu (coarse fitness %.3f): fitness %.3f, inlier RMSE %.6f m, score %.3f, %s", k + 1,
                  distinct[k].first, r.fitness, r.inlier_rmse_m, score, r.converged ? "converged" : "not converged");
    log.push_back(line);
    // Converged results first, then the best score.
    if ((r.converged && !best.converged) || (r.converged == best.converged && score > best_score)) {
      best = std::move(r);
      best_score = score;
    }
  }
  best.timings_ms["global_search"] = ms_since(start);
  return best;
}

}  // namespace

namespace {

void check_options(const PipelineOptions& options) {
  if (!(std::isfinite(options.voxel_size_m) && options.voxel_size_m >= 0)) {
    throw std::invalid_argument("voxel_size_m must be 0 (automatic) or positive");
  }
  if (!(std::isfinite(options.coarse_tolerance_voxels) && options.coarse_tolerance_voxels >= 0)) {
    throw std::invalid_argument("coarse_tolerance_voxels must be 0 (NDT's own tolerances) or positive");
  }
  if (!(std::isfinite(options.fine_voxel_size_m) && options.fine_voxel_size_m >= 0)) {
    throw std::invalid_argument("fine_voxel_size_m must be 0 (half the coarse voxel) or positive");
  }
  if (options.global_search && feature_based(options.method)) {
    throw std::invalid_argument("global_search is for the NDT and ICP methods; SAC-IA is already global");
  }
}

// The source in the target's frame at the pipeline's resolutions: every point, the coarse
// stage's voxel grid and the fine stage's.
struct SourceLevels {
  Buffer<Eigen::Vector3f> local;
  PointCloud reduced, fine;
  double grid_ms = 0.0;
};

// The source starts where the guess puts it (a global search ignores the guess): the stages
// run from the identity and their result is composed with the guess at the end.
Eigen::Matrix4d start_pose(const PipelineOptions& options) {
  return options.global_search ? Eigen::Matrix4d::Identity() : options.initial;
}

// `bounds`: the source's, as require_points returned them.
SourceLevels source_levels(const PointCloud& source, const Bounds& bounds,
                           const Eigen::Vector3d& target_origin, double voxel, double fine_voxel,
                           const PipelineOptions& options);

SourceLevels source_levels(const PointCloud& source, const Bounds& bounds,
                           const PreparedTarget& target, const PipelineOptions& options) {
  return source_levels(source, bounds, target.index().origin(), target.voxel_m(),
                       target.fine_voxel_m(), options);
}

// `side_by_side`: the source's levels were made beside the target's preparation, in one span of
// wall time from `start`.
RegistrationResult register_prepared(const PointCloud& source, const PreparedTarget& target,
                                     const PipelineOptions& options, const ProgressCallback& progress,
                                     std::chrono::steady_clock::time_point start, SourceLevels levels,
                                     bool side_by_side);

}  // namespace

PreparedTarget::PreparedTarget(const PointCloud& cloud, const PipelineOptions& options) : cloud_(&cloud) {
  const Bounds tb = require_points(cloud, "target", 10);
  check_options(options);
  // The target at the fine stage's resolution: finer detail than the fine source has is never
  // used, and a Kinect frame of 300,000 points shrinks to a few tens of thousands. With an
  // automatic voxel the full target is indexed first, for its spacing.
  voxel_ = options.voxel_size_m;
  if (!(voxel_ > 0)) {
    index_ = std::make_unique<Target>(cloud);
    voxel_ = 3.0 * index_->spacing();
    if (!(voxel_ > 0)) throw std::invalid_argument("the target's points all coincide: nothing to align to");
  }
  fine_voxel_ = options.fine_voxel_size_m > 0 ? options.fine_voxel_size_m : 0.5 * voxel_;
  if (options.reduce_target && !options.fine_on_full_source) {
    preprocess::VoxelGridOptions grid;
    grid.voxel_size_m = fine_voxel_;
    // Registration reads the points and normals only (the colours' means took 0.3 of a Kinect
    // frame's 4.5 ms).
    grid.geometry_only = true;
    PointCloud reduced = preprocess::voxel_grid(cloud, grid).cloud;
    if (reduced.size() >= 10 && reduced.size() < cloud.size() * 9 / 10) {
      reduced_ = std::move(reduced);
      index_.reset();
    }
  }
  // A reduced target's spacing only sets where correspondences start their searches (its
  // voxels cannot coincide), so a quarter of the usual sample does: 0.6 ms less of a Kinect
  // frame's preparation, on the longer of its two sides.
  if (!index_) index_ = std::make_unique<Target>(this->cloud(), 16, reduced() ? 500 : 2000);
  if (!(index_->spacing() > 0) && index_->size() > 1) {
    throw std::invalid_argument("the target's points all coincide: nothing to align to");
  }
  radius_ = std::max(0.5 * (tb.max - tb.min).norm(), voxel_);
}

RegistrationResult register_clouds(const PointCloud& source, const PointCloud& target,
                                   const PipelineOptions& options, const ProgressCallback& progress) {
  const auto start = std::chrono::steady_clock::now();
  const Bounds source_bounds = require_points(source, "source", 10);
  check_rigid(options.initial, "the initial guess");
  if (!(options.voxel_size_m > 0) || work_stays_here() || worker_count() < 2) {
    const PreparedTarget prepared(target, options);
    return register_prepared(source, prepared, options, progress, start,
                             source_levels(source, source_bounds, prepared, options), false);
  }
  // With the voxel given, the source's voxel grids do not wait for the target: the two are made
  // side by side, one on each core. Each is mostly serial (its radix sort, the target's tree),
  // and on a Kinect pair they were a third of the registration.
  check_options(options);
  const double fine_voxel = options.fine_voxel_size_m > 0 ? options.fine_voxel_size_m : 0.5 * options.voxel_size_m;
  std::unique_ptr<PreparedTarget> prepared;
  SourceLevels levels;
  std::exception_ptr target_failure, source_failure;
#pragma omp parallel sections num_threads(2)
  {
#pragma omp section
    {
      try {
        prepared = std::make_unique<PreparedTarget>(target, options);
      } catch (...) {
        target_failure = std::current_exception();
      }
    }
#pragma omp section
    {
      try {
        levels = source_levels(source, source_bounds, target.origin, options.voxel_size_m,
                               fine_voxel, options);
      } catch (...) {
        source_failure = std::current_exception();
      }
    }
  }
  // The target's complaint first, as when the two run one after the other.
  if (target_failure) std::rethrow_exception(target_failure);
  if (source_failure) std::rethrow_exception(source_failure);
  return register_prepared(source, *prepared, options, progress, start, std::move(levels), true);
}

RegistrationResult register_clouds(const PointCloud& source, const PreparedTarget& target,
                                   const PipelineOptions& options, const ProgressCallback& progress) {
  const auto start = std::chrono::steady_clock::now();
  const Bounds source_bounds = require_points(source, "source", 10);
  check_rigid(options.initial, "the initial guess");
  check_options(options);
  const auto differs = [](double asked, double prepared) {
    return asked > 0 && std::abs(asked - prepared) > 1e-9 * prepared;
  };
  if (differs(options.voxel_size_m, target.voxel_m()) || differs(options.fine_voxel_size_m, target.fine_voxel_m()) ||
      (target.reduced() && (options.fine_on_full_source || !options.reduce_target))) {
    throw std::invalid_argument("the target was prepared for a voxel of " + std::to_string(target.voxel_m()) +
                                " m and a fine stage at " + std::to_string(target.fine_voxel_m()) +
                                " m; prepare it again with these options (or leave the voxel sizes 0)");
  }
  return register_prepared(source, target, options, progress, start,
                           source_levels(source, source_bounds, target, options), false);
}

std::vector<RegistrationResult> register_batch(const std::vector<BatchPair>& pairs) {
  std::vector<std::vector<std::size_t>> groups;  // pair indices by target, in the pairs' order
  std::unordered_map<const PreparedTarget*, std::size_t> group_of;
  for (std::size_t k = 0; k < pairs.size(); ++k) {
    if (pairs[k].source == nullptr || pairs[k].target == nullptr) {
      throw std::invalid_argument("pair " + std::to_string(k) + " of the batch has no source or no target");
    }
    const auto [at, added] = group_of.try_emplace(pairs[k].target, groups.size());
    if (added) groups.emplace_back();
    groups[at->second].push_back(k);
  }
  // The largest groups first, so that the last to start are short (a stable order: the same
  // schedule for the same batch).
  std::stable_sort(groups.begin(), groups.end(), [](const auto& a, const auto& b) { return a.size() > b.size(); });
  std::vector<RegistrationResult> results(pairs.size());
  std::vector<std::exception_ptr> failures(pairs.size());
  // One target's group runs outside a team, so that its registrations share out their own work
  // on every core instead of keeping to one while the other waits (a sequence's last frame's
  // loop closure, after the chain: TUM fr1_rpy's took 26 ms).
#pragma omp parallel for schedule(dynamic, 1) if (groups.size() > 1 && !work_stays_here())
  for (std::size_t g = 0; g < groups.size(); ++g) {
    for (const std::size_t k : groups[g]) {
      try {
        results[k] = register_clouds(*pairs[k].source, *pairs[k].target, pairs[k].options);
      } catch (...) {
        failures[k] = std::current_exception();
      }
    }
  }
  for (const auto& failure : failures) {
    if (failure) std::rethrow_exception(failure);
  }
  return results;
}

double overlap_at(const PointCloud& source, const PreparedTarget& target, const Eigen::Matrix4d& T_target_source,
                  double distance_m, std::size_t max_points) {
  check_rigid(T_target_source, "the pose");
  if (!(std::isfinite(distance_m) && distance_m > 0)) {
    throw std::invalid_argument("the overlap distance must be positive, got " + std::to_string(distance_m));
  }
  if (max_points == 0) throw std::invalid_argument("max_points must be at least 1");
  source.check_consistent();
  if (source.empty()) return 0.0;
  PointCloud sample;
  sample.origin = source.origin;
  sample.points = evenly(source.points, max_points);
  for (const auto& p : sample.points) {
    if (!p.allFinite()) throw std::invalid_argument("the source cloud has non-finite points; ingest drops them");
  }
  const Buffer<Eigen::Vector3f> local = to_target_frame(sample, target.index().origin(), T_target_source);
  return fitness_at(local, target.index(), Eigen::Matrix4d::Identity(), distance_m);
}

namespace {

SourceLevels source_levels(const PointCloud& source, const Bounds& bounds,
                           const Eigen::Vector3d& target_origin, double voxel, double fine_voxel,
                           const PipelineOptions& options) {
  // A voxel larger than the whole source leaves one point: nothing to register.
  if ((bounds.max - bounds.min).maxCoeff() < voxel) {
    throw std::invalid_argument(
        "voxel size " + std::to_string(voxel) + " m is larger than the source cloud (" +
        std::to_string((bounds.max - bounds.min).maxCoeff()) + " m across); use a smaller voxel");
  }
  SourceLevels levels;

  // The paper's downsampling: a voxel grid of the source for the coarse stage, and a finer one
  // for the fine stage (the paper applies M1 to the full source; half the voxel keeps its
  // precision for a fraction of the correspondences).
  PointCloud local_source;  // lent the points for the grids, then handed back
  local_source.points = to_target_frame(source, target_origin, start_pose(options));
  const auto stage = std::chrono::steady_clock::now();
  // The coarse grid from the points (or from the fine voxels' sums, which is the same), not from
  // the fine grid's centroids: that saved 60 M of a Kinect pair's 777 M instructions, but on TUM
  // frame 4 onto 0 it moved NDT into the wrong basin (37 degrees off, converged, against 1.5
  // from the points' grid).
  if (!options.fine_on_full_source && voxel == 2.0 * fine_voxel) {
    // The usual halves: both grids from one sort (a Kinect frame's 8.0 -> 5.1 ms on one core).
    preprocess::NestedGrids grids = preprocess::nested_voxel_grids(local_source.points, fine_voxel);
    levels.reduced.points = std::move(grids.coarse);
    levels.fine.points = std::move(grids.fine);
  } else {
    preprocess::VoxelGridOptions grid;
    grid.voxel_size_m = voxel;
    levels.reduced = preprocess::voxel_grid(local_source, grid).cloud;
    if (!options.fine_on_full_source && fine_voxel == voxel) {
      levels.fine.points = levels.reduced.points;  // one grid for both stages, as stock PCL's
    } else if (!options.fine_on_full_source) {
      grid.voxel_size_m = fine_voxel;
      levels.fine = preprocess::voxel_grid(local_source, grid).cloud;
    }
  }
  const std::size_t cap = options.fine_max_points;
  if (!options.fine_on_full_source && cap > 0 && levels.fine.size() > cap) {
    levels.fine.points = evenly(levels.fine.points, cap);
  }
  levels.local = std::move(local_source.points);
  levels.grid_ms = ms_since(stage);
  return levels;
}

RegistrationResult register_prepared(const PointCloud& source, const PreparedTarget& target,
                                     const PipelineOptions& options, const ProgressCallback& progress,
                                     std::chrono::steady_clock::time_point start, SourceLevels levels,
                                     bool side_by_side) {
  const Target& index = target.index();
  const double voxel = target.voxel_m();
  const double prepare_ms = side_by_side ? ms_since(start) : ms_since(start) - levels.grid_ms;
  const Eigen::Matrix4d guess = start_pose(options);
  Prepared p{index, target.cloud(), voxel, target.radius_m(), std::move(levels.local), std::move(levels.reduced),
             std::move(levels.fine)};
  std::vector<std::string> log;
  if (side_by_side) {
    char line[160];
    std::snprintf(line, sizeof(line), "target and source grids side by side: %.1f ms (the source's grids %.1f ms)",
                  prepare_ms, levels.grid_ms);
    log.push_back(line);
  }
  log.push_back("voxel grid " + std::to_string(voxel) + " m: " + std::to_string(source.size()) + " -> " +
                std::to_string(p.reduced.size()) + " points");

  RegistrationResult result = options.global_search
                                  ? global_search(p, options, progress, log)
                                  : run_stages(p, options, Eigen::Matrix4d::Identity(), progress);
  result.stages.insert(result.stages.begin(), log.begin(), log.end());
  result.timings_ms["prepare"] = prepare_ms;
  // Side by side, "prepare" holds the source's grids too (the stages' log gives their share).
  if (!side_by_side) result.timings_ms["voxel_grid"] = levels.grid_ms;
  // The information matrix is of perturbations on the target's side, which the guess, composed on
  // the source's side, leaves as they are.
  result.T_target_source = absolute_transform(result.T_target_source, index.origin()) * guess;
  result.information_pivot += index.origin();
  result.timings_ms["total"] = ms_since(start);
  return result;
}

}  // namespace

}  // namespace verdant::registration
