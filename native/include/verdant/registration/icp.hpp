// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "verdant/common/point_cloud.hpp"
#include "verdant/common/progress.hpp"
#include "verdant/registration/target.hpp"
#include "verdant/registration/types.hpp"

namespace verdant::registration {

enum class IcpMetric { kPointToPoint, kPointToPlane };

// Trimmed ICP (Chetverikov et al. 2002, "The Trimmed Iterative Closest Point algorithm"; paper
// Eqs. 2-3): each iteration keeps the N = k * Np closest pairs (a partial selection, not a sort)
// and solves for (R, T) on them. overlap = 1 with no distance limit is plain ICP.
struct IcpOptions {
  // Eq. 3 is point-to-point. Point-to-plane (the default) converges in a few iterations where
  // point-to-point crawls along smooth surfaces, and stops 10x closer to the truth on the bunny.
  IcpMetric metric = IcpMetric::kPointToPlane;
  double overlap = 0.95;                         // k of Eq. 2, in (0, 1]
  // Chetverikov's FICP: choose k in [min_overlap, 1] minimising e(k) / k^3 (lambda = 2) at each
  // iteration, for pairs whose overlap is not known.
  bool auto_overlap = false;
  double min_overlap = 0.4;
  double max_correspondence_m = 0.0;  // > 0: pairs farther apart never count
  // After the first iteration, search each correspondence only within this many times the
  // farthest kept pair's distance (widened by the last step), and skip the points whose distance
  // stays beyond that: the points outside the overlap, trimmed away anyway, cost a few box tests
  // instead of a search across the tree (TUM fr1_rpy's loop closures: ICP a sixth faster; at 1.5
  // a quarter of them searched capped points again, 3 gained less). Where the overlap grows past
  // the pairs found, those beyond are searched in full, so the answer does not depend on it. 0
  // searches every point in full.
  double search_reach = 2.0;
  Convergence convergence;
};

// Aligns `source` (already in the target's frame, see to_target_frame) to the target, starting
// from `initial` (local frame). The result's transform is in the target's local frame and the
// quality metrics are not filled in (see evaluate). `matches`, when given, receives each source
// point's last match: hints for evaluate over the same source, whose searches then start there.
// A step that would move the source farther than twice its farthest point lies from the target's
// origin stops the run, not converged ("diverged: ..."), with the pose before that step.
RegistrationResult icp(const Buffer<Eigen::Vector3f>& source, const Target& target,
                       const Eigen::Matrix4d& initial, const IcpOptions& options,
                       const ProgressCallback& progress = {},
                       std::vector<std::uint32_t>* matches = nullptr);

// Fills fitness, RMSE per axis, PCL-style mean squared distance and the degeneracy test of a
// result, for pairs within `inlier_distance_m`; with `score_tau_m` > 0 also its
// alignment_score (below) from the same correspondences: exact below 8,192 inliers and
// estimated from an even sample of them beyond (the degeneracy test's), when `score_tau_m`
// lies within `inlier_distance_m`. `hints` (ICP's matches, or empty) only speed the
// nearest-neighbour searches, and are updated.
void evaluate(const Buffer<Eigen::Vector3f>& source, const Target& target, double inlier_distance_m,
              RegistrationResult& result, double score_tau_m = 0.0,
              std::vector<std::uint32_t>* hints = nullptr);

// The share of the source within `distance_m` of the target at `T` (local frame). Reads the
// target only (no normals are estimated), so it may run on several cores at once.
double fitness_at(const Buffer<Eigen::Vector3f>& source, const Target& target, const Eigen::Matrix4d& T,
                  double distance_m);

// How well `T` (local frame) lays the source on the target: the truncated-quadratic (MSAC,
// Torr & Zisserman 2000) score, the mean over the source of max(0, 1 - (r / tau)^2) with r the
// point-to-plane residual of pairs closer than tau. 1 is a perfect fit of the whole source.
// Unlike the fitness it tells a pose that lays part of the source exactly on the target from one
// that lays more of it loosely near it (self-similar terrain under partial overlap).
double alignment_score(const Buffer<Eigen::Vector3f>& source, const Target& target, const Eigen::Matrix4d& T,
                       double tau_m);

}  // namespace verdant::registration
