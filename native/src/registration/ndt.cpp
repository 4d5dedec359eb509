// SPDX-License-Identifier: GPL-3.0-or-later
#include "verdant/registration/ndt.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "common/voxel_hash.hpp"
#include "verdant/common/parallel.hpp"
#include "verdant/preprocess/voxel_grid.hpp"

namespace verdant::registration {
namespace {

struct Cell {
  Eigen::Vector3d mean;
  Eigen::Matrix3d inverse_covariance;
  bool usable = false;  // enough points for a covariance
};

class VoxelGaussians {
 public:
  // The index grows as cells come: sized for a quarter of the points up front, a coarse level of
  // a few dozen cells zeroed half a megabyte, page by page.
  VoxelGaussians(const Target& target, double resolution, std::size_t min_points)
      : inverse_resolution_(1.0 / resolution), index_(std::min<std::size_t>(target.size() / 4, 1024)) {
    struct Sum {
      std::size_t n = 0;
      Eigen::Vector3d s = Eigen::Vector3d::Zero();
      Eigen::Matrix3d ss = Eigen::Matrix3d::Zero();
    };
    std::vector<Sum> sums;
    for (const auto& p : target.points()) {
      const Eigen::Vector3d q = p.cast<double>();
      const Eigen::Vector3i k = key(q);
      if (!VoxelHash::in_range(k)) {
        throw std::invalid_argument("NDT resolution " + std::to_string(resolution) +
                                    " m is too fine for a target this large; use a coarser one");
      }
      const std::uint32_t cell = index_.insert(VoxelHash::pack(k), static_cast<std::uint32_t>(sums.size()));
      if (cell == sums.size()) sums.emplace_back();
      Sum& sum = sums[cell];
      ++sum.n;
      sum.s += q;
      sum.ss.noalias() += q * q.transpose();
    }
    cells_.resize(sums.size());
    for (std::size_t c = 0; c < sums.size(); ++c) {
      const Sum& sum = sums[c];
      if (sum.n < std::max<std::size_t>(min_points, 3)) continue;
      const Eigen::Vector3d mean = sum.s / static_cast<double>(sum.n);
      Eigen::Matrix3d cov = (sum.ss - static_cast<double>(sum.n) * mean * mean.transpose()) /
                            static_cast<double>(sum.n - 1);
      // Flat patches give singular covariances: lift the small eigenvalues to 1 % of the largest
      // (Magnusson 2009, sec. 6.2), so every cell has a proper inverse.
      Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> solver;
      solver.computeDirect(cov);
      Eigen::Vector3d lambda = solver.eigenvalues();
      if (!(lambda[2] > 0)) continue;
      for (int i = 0; i < 3; ++i) lambda[i] = std::max(lambda[i], 0.01 * lambda[2]);
      const Eigen::Matrix3d V = solver.eigenvectors();
      cells_[c] = Cell{mean, V * lambda.cwiseInverse().asDiagonal() * V.transpose(), true};
      ++usable_;
    }
  }

  Eigen::Vector3i key(const Eigen::Vector3d& p) const {
    return (p * inverse_resolution_).array().floor().cast<int>();
  }
  const Cell* find(const Eigen::Vector3i& k) const {
    const std::uint32_t c = index_.find(k);
    return c == VoxelHash::kMissing || !cells_[c].usable ? nullptr : &cells_[c];
  }
  std::size_t size() const { return usable_; }

 private:
  double inverse_resolution_;
  VoxelHash index_;
  std::vector<Cell> cells_;
  std::size_t usable_ = 0;
};

// Score constants of Magnusson 2009, eq. 6.8: a Gaussian plus a uniform outlier floor.
struct Gauss {
  double d1, d2;
  Gauss(double resolution, double outlier) {
    const double c1 = 10.0 * (1.0 - outlier);
    const double c2 = outlier / (resolution * resolution * resolution);
    const double d3 = -std::log(c2);
    d1 = -std::log(c1 + c2) - d3;
    d2 = -2.0 * std::log((-std::log(c1 * std::exp(-0.5) + c2) - d3) / d1);
  }
};

using Vector6d = Eigen::Matrix<double, 6, 1>;
using Matrix6d = Eigen::Matrix<double, 6, 6>;

struct Derivatives {
  double score = 0.0;  // to minimise: sum of d1 exp(...), d1 < 0
  Vector6d gradient = Vector6d::Zero();
  Matrix6d hessian = Matrix6d::Zero();
  std::size_t matched = 0;
};

// Score, gradient and Hessian (Magnusson 2009, eqs. 6.12-6.13) over the source at pose T,
// perturbing on the left about `pivot`: a transformed point x moves to R(w) (x - c) + c + v.
// Turning about the source's centroid rather than the frame origin keeps rotation and
// translation decoupled, whatever the origin. With y = x - c, dx/dw = -[y]x and dx/dv = I.
//
// For one point and a cell with inverse covariance C, q = x - mean, weight f = -d1 d2 e:
//   gradient  f (y x Cq, Cq)
//   H_vv      f (C - d2 Cq Cq^T)                                  =: f A_c
//   H_wv      [y]x f A_c
//   H_ww      -[y]x f A_c [y]x + f (1/2 (Cq y^T + y Cq^T) - (y . Cq) I)
// Every term is linear in f A_c and f Cq, so they are summed over the point's cells first and
// the products with [y]x taken once per point: the same Hessian for a third of the arithmetic.
Derivatives derivatives(const Buffer<Eigen::Vector3f>& source, const VoxelGaussians& grid,
                        const Gauss& gauss, const Eigen::Matrix4d& T, const Eigen::Vector3d& pivot,
                        bool need_hessian) {
  // One partial sum per chunk, added in chunk order afterwards: the same sums in the same order
  // whichever core finished first, so a registration gives the same bits every time.
  constexpr std::size_t kGrain = 1024;
  std::vector<Derivatives> partial((source.size() + kGrain - 1) / kGrain);
  const Eigen::Matrix3d R = T.block<3, 3>(0, 0);
  const Eigen::Vector3d t = T.block<3, 1>(0, 3);
  static const Eigen::Vector3i kNeighbours[7] = {{0, 0, 0}, {1, 0, 0}, {-1, 0, 0}, {0, 1, 0},
                                                 {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
  parallel_for(source.size(), kGrain, [&](std::size_t begin, std::size_t end) {
    // Summed in locals and stored once: the chunks' partial sums lie side by side, and adding into
    // them point by point had the two cores writing one cache line (NDT's levels then ran no
    // faster on two cores than on one).
    double score = 0.0;
    std::size_t matched_total = 0;
    Vector6d gradient = Vector6d::Zero();
    Eigen::Matrix3d Hww = Eigen::Matrix3d::Zero(), Hwv = Eigen::Matrix3d::Zero(), Hvv = Eigen::Matrix3d::Zero();
    // The grids NDT sees are in cell order: consecutive points mostly share their cell, and so
    // its six neighbours' lookups.
    Eigen::Vector3i cached_key(std::numeric_limits<int>::min(), 0, 0);
    const Cell* cells[7];
    int found = 0;
    for (std::size_t i = begin; i < end; ++i) {
      const Eigen::Vector3d x = R * source[i].cast<double>() + t;
      const Eigen::Vector3d y = x - pivot;
      const Eigen::Vector3i k = grid.key(x);
      if (k != cached_key) {
        // The point's voxel and its six face neighbours (DIRECT7), as in ndt_omp.
        cached_key = k;
        found = 0;
        for (const auto& offset : kNeighbours) {
          if (const Cell* cell = grid.find(k + offset)) cells[found++] = cell;
        }
      }
      Eigen::Matrix3d A = Eigen::Matrix3d::Zero();  // sum of f A_c
      Eigen::Vector3d b = Eigen::Vector3d::Zero();  // sum of f Cq
      bool matched = false;
      for (int c = 0; c < found; ++c) {
        const Cell& cell = *cells[c];
        const Eigen::Matrix3d& C = cell.inverse_covariance;
        const Eigen::Vector3d q = x - cell.mean;
        const Eigen::Vector3d Cq = C * q;
        const double exponent = 0.5 * gauss.d2 * q.dot(Cq);
        if (!(exponent < 28.0)) continue;  // exp(-28) < 1e-12: no pull, skip the exp
        const double e = std::exp(-exponent);
        ++matched_total;
        matched = true;
        score += gauss.d1 * e;
        const double f = -gauss.d1 * gauss.d2 * e;  // > 0
        b.noalias() += f * Cq;
        if (need_hessian) {
          A.noalias() += f * C;
          A.noalias() -= (f * gauss.d2) * Cq * Cq.transpose();
        }
      }
      if (!matched) continue;
      gradient.head<3>() += y.cross(b);
      gradient.tail<3>() += b;
      if (need_hessian) {
        // [y]x A, column by column, and -[y]x A [y]x = -([y]x A) [y]x, row by row (u [y]x = -(y x u^T)^T).
        Eigen::Matrix3d yA;
        for (int j = 0; j < 3; ++j) yA.col(j) = y.cross(A.col(j));
        Eigen::Matrix3d ww;
        for (int r = 0; r < 3; ++r) ww.row(r) = y.cross(Eigen::Vector3d(yA.row(r).transpose())).transpose();
        ww.noalias() += 0.5 * (b * y.transpose() + y * b.transpose());
        ww.diagonal().array() -= y.dot(b);
        Hww += ww;
        Hwv += yA;
        Hvv += A;
      }
    }
    Derivatives& local = partial[begin / kGrain];
    local.score = score;
    local.matched = matched_total;
    local.gradient = gradient;
    if (need_hessian) {
      local.hessian.topLeftCorner<3, 3>() = Hww;
      local.hessian.topRightCorner<3, 3>() = Hwv;
      local.hessian.bottomLeftCorner<3, 3>() = Hwv.transpose();
      local.hessian.bottomRightCorner<3, 3>() = Hvv;
    }
  });
  Derivatives total;
  for (const Derivatives& local : partial) {
    total.score += local.score;
    total.gradient += local.gradient;
    total.hessian += local.hessian;
    total.matched += local.matched;
  }
  return total;
}

// exp of the step about `pivot`, applied on the left of T.
Eigen::Matrix4d apply_step(const Vector6d& delta, const Eigen::Vector3d& pivot, const Eigen::Matrix4d& T) {
  Eigen::Matrix4d step = Eigen::Matrix4d::Identity();
  const Eigen::Vector3d w = delta.head<3>();
  const double angle = w.norm();
  if (angle > 0) step.block<3, 3>(0, 0) = Eigen::AngleAxisd(angle, w / angle).toRotationMatrix();
  step.block<3, 1>(0, 3) = pivot + delta.tail<3>() - step.block<3, 3>(0, 0) * pivot;
  return step * T;
}

}  // namespace

namespace {

double extent_of(const Buffer<Eigen::Vector3f>& points) {
  if (points.empty()) return 0.0;
  Eigen::Vector3f lo = points.front(), hi = lo;
  for (const auto& p : points) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  return static_cast<double>((hi - lo).maxCoeff());
}

}  // namespace

std::vector<double> default_resolutions(const Target& target, double finest_m,
                                        const Buffer<Eigen::Vector3f>* source) {
  double extent = extent_of(target.points());
  if (source != nullptr && !source->empty()) extent = std::min(extent, extent_of(*source));
  std::vector<double> levels;
  // A level within 1.5x of the finest adds iterations but no basin.
  for (double r = extent / 4.0; r > finest_m * 1.5; r /= 2.0) levels.push_back(r);
  levels.push_back(finest_m);
  return levels;
}

RegistrationResult ndt(const Buffer<Eigen::Vector3f>& source, const Target& target,
                       const Eigen::Matrix4d& initial, const NdtOptions& options,
                       const ProgressCallback& progress_callback) {
  const auto start = std::chrono::steady_clock::now();
  check_rigid(initial, "the initial guess");
  if (source.size() < 3) throw std::invalid_argument("NDT needs at least 3 source points");
  if (!(options.outlier_ratio > 0 && options.outlier_ratio < 1)) {
    throw std::invalid_argument("outlier_ratio must be in (0, 1)");
  }
  std::vector<double> levels = options.resolutions_m;
  if (levels.empty()) levels = default_resolutions(target, std::max(4.0 * target.spacing(), 1e-6), &source);
  for (double r : levels) {
    if (!(std::isfinite(r) && r > 0)) throw std::invalid_argument("NDT resolutions must be positive");
  }
  RegistrationResult result;
  result.T_target_source = initial;
  ProgressReporter progress(progress_callback);
  const int cap = options.convergence.max_iterations;
  // Every level's Gaussians and thinned source at once, a level on each core: neither depends
  // on the pose, and each is one serial pass (on a Kinect pair the four builds took 3 ms, a
  // quarter of NDT, and the three thinnings of the source 1 ms more inside the levels).
  // Coarse levels see the source thinned to a few points per target voxel: the score's shape
  // at that scale is the same, for a fraction of the evaluations.
  std::vector<std::unique_ptr<VoxelGaussians>> grids(levels.size());
  std::vector<Buffer<Eigen::Vector3f>> thinned(levels.size());
  std::vector<double> build_ms(levels.size());
  parallel_for(levels.size(), 1, [&](std::size_t begin, std::size_t end) {
    for (std::size_t level = begin; level < end; ++level) {
      const auto build_start = std::chrono::steady_clock::now();
      grids[level] = std::make_unique<VoxelGaussians>(target, levels[level], options.min_points_per_voxel);
      if (options.source_points_per_voxel > 0 && level + 1 < levels.size()) {
        PointCloud cloud;
        cloud.points = source;
        preprocess::VoxelGridOptions grid_options;
        grid_options.voxel_size_m = levels[level] / options.source_points_per_voxel;
        thinned[level] = preprocess::voxel_grid(cloud, grid_options).cloud.points;
      }
      build_ms[level] =
          std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - build_start).count();
    }
  });
  for (std::size_t level = 0; level < levels.size(); ++level) {
    const auto level_start = std::chrono::steady_clock::now();
    const VoxelGaussians& grid = *grids[level];
    if (grid.size() == 0) {
      result.stages.push_back("NDT at " + std::to_string(levels[level]) + " m: no voxel with enough points");
      continue;
    }
    const Gauss gauss(levels[level], options.outlier_ratio);
    const Buffer<Eigen::Vector3f>* points = thinned[level].size() >= 3 ? &thinned[level] : &source;
    // The pivot: the source's centroid at the level's starting pose.
    Eigen::Vector3d pivot = Eigen::Vector3d::Zero();
    for (const auto& p : *points) pivot += p.cast<double>();
    pivot = result.T_target_source.block<3, 3>(0, 0) * (pivot / static_cast<double>(points->size())) +
            result.T_target_source.block<3, 1>(0, 3);
    bool level_converged = false;
    bool unmatched = false;
    int iteration = 0;
    Derivatives d = derivatives(*points, grid, gauss, result.T_target_source, pivot, true);
    for (; iteration < cap; ++iteration) {
      progress.update((static_cast<double>(level) + static_cast<double>(iteration) / cap) /
                      static_cast<double>(levels.size()));
      if (d.matched == 0) {
        unmatched = true;  // no source point near any target Gaussian
        break;
      }
      // Newton step. Far from the optimum the Hessian is indefinite; there its eigenvalues are
      // replaced by their absolute values (floored at 1e-6 of the largest), which keeps the
      // step's scale where plain damping would shrink it to a crawl ("saddle-free Newton",
      // Dauphin et al. 2014). The step is then capped at half a voxel and 0.2 rad, a trust
      // region the score's Gaussian approximation is good for.
      Eigen::SelfAdjointEigenSolver<Matrix6d> solver(d.hessian);
      Vector6d lambda = solver.eigenvalues().cwiseAbs();
      const double largest = lambda.maxCoeff();
      if (!(largest > 0) || !std::isfinite(largest)) break;
      lambda = lambda.cwiseMax(1e-6 * largest);
      const Matrix6d& V = solver.eigenvectors();
      Vector6d step = -V * (V.transpose() * d.gradient).cwiseQuotient(lambda);
      if (!step.allFinite()) break;
      const double shrink = std::max({1.0, step.tail<3>().norm() / (0.5 * levels[level]), step.head<3>().norm() / 0.2});
      step /= shrink;
      // Backtracking line search on the score: halve the step until it improves. The trial is
      // evaluated with its Hessian, since the full step is usually taken and its derivatives
      // are then the next iteration's; but not when the step is within the tolerances, as it
      // then ends the level (a Kinect pair's finest level converges in two steps, and the
      // second's Hessian was a sixth of the level).
      // Coarse levels only need to hand the next one a pose inside its basin: their tolerances
      // grow with the voxel size relative to the finest level's.
      const double scale = levels[level] / levels.back();
      const auto within_tolerance = [&](const Vector6d& taken) {
        return taken.tail<3>().norm() < scale * options.convergence.translation_eps_m &&
               taken.head<3>().norm() < scale * options.convergence.rotation_eps_rad;
      };
      double alpha = 1.0;
      Eigen::Matrix4d next = apply_step(step, pivot, result.T_target_source);
      bool trial_has_hessian = !within_tolerance(step);
      Derivatives trial = derivatives(*points, grid, gauss, next, pivot, trial_has_hessian);
      for (int k = 0; k < 12 && !(trial.score < d.score); ++k) {
        alpha = k == 11 ? 0.0 : alpha * 0.5;
        next = apply_step(alpha * step, pivot, result.T_target_source);
        trial = derivatives(*points, grid, gauss, next, pivot, false);
        trial_has_hessian = false;
      }
      if (alpha == 0.0) {
        level_converged = true;  // no step improves the score: at a (local) optimum
        break;
      }
      const Vector6d taken = alpha * step;
      result.T_target_source = next;
      if (within_tolerance(taken)) {
        level_converged = true;
        ++iteration;
        break;
      }
      if (!trial_has_hessian) trial = derivatives(*points, grid, gauss, next, pivot, true);
      d = std::move(trial);
    }
    result.iterations += iteration;
    if (unmatched) {
      result.stages.push_back("NDT at " + std::to_string(levels[level]) +
                              " m: no source point lies near the target");
      result.converged = false;
      result.stop_reason = "no overlap: at the initial guess no source point lies within a voxel of the target; "
                           "give a closer initial guess or use a feature-based method (sacia-fpfh-icp)";
      result.no_overlap = true;
      break;
    }
    result.converged = level_converged;
    char timing[128];
    std::snprintf(timing, sizeof(timing), " (%zu points, %zu voxels: %.1f ms, and %.1f building beforehand)",
                  points->size(), grid.size(),
                  std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - level_start).count(),
                  build_ms[level]);
    result.stages.push_back("NDT at " + std::to_string(levels[level]) + " m: " + std::to_string(iteration) +
                            " iterations, " + (level_converged ? "converged" : "iteration cap") + timing);
  }
  if (!result.no_overlap) {
    result.stop_reason = result.converged ? "converged at the finest resolution"
                                          : "iteration cap reached at the finest resolution";
  }
  progress.finish();
  result.timings_ms["ndt"] = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  return result;
}

}  // namespace verdant::registration
