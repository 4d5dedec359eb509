// SPDX-License-Identifier: GPL-3.0-or-later
#include "verdant/registration/icp.hpp"

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <Eigen/SVD>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numeric>
#include <stdexcept>
#include <vector>

#include "verdant/common/errors.hpp"
#include "verdant/common/parallel.hpp"

namespace verdant::registration {
namespace {

struct Pair {
  std::uint32_t source;
  std::uint32_t target;
  float squared;
};

// A pair whose source point has no target point within the search's bound: its distance is
// only known to exceed the bound, and it is stored as the float just above (so above every
// distance that was found), with no target.
bool capped(const Pair& p) { return p.target == Target::kNone; }

// Lower bounds of distances are kept this much short of the distance (and the slack that lowers
// them this much long): rounding on the safe side, where a bound a millionth too low only costs
// a search.
constexpr float kShrink = 1.0f - 1e-6f;

// Nearest target point of every transformed source point, on every core.
// `hints` holds each source point's last match (or is empty): between ICP iterations points move
// little, so the last match bounds the search for the new one. With a finite `bound` (squared),
// points with nothing nearer come back capped, their hints kept. `lower` (or null) holds a lower
// bound of each point's distance to the target, kept up to date here; `slack` is how far any
// point may have moved since (the distance to the nearest point changes by no more than the
// query moves): a point whose bound stays at or beyond `bound` is capped without a search, as
// the points outside the overlap mostly are from one iteration to the next.
void correspond(const Buffer<Eigen::Vector3f>& source, const Target& target,
                const Eigen::Matrix4d& T, std::vector<Pair>& pairs,
                std::vector<std::uint32_t>* hints = nullptr,
                float bound = std::numeric_limits<float>::infinity(),
                std::vector<float>* lower = nullptr, float slack = 0.0f) {
  const float above = std::nextafter(bound, std::numeric_limits<float>::infinity());
  const float reach = std::sqrt(bound);
  slack *= 1.0f + 1e-6f;
  pairs.resize(source.size());
  if (hints != nullptr) hints->resize(source.size(), std::numeric_limits<std::uint32_t>::max());
  if (lower != nullptr) lower->resize(source.size(), 0.0f);
  const Eigen::Matrix3f R = T.block<3, 3>(0, 0).cast<float>();
  const Eigen::Vector3f t = T.block<3, 1>(0, 3).cast<float>();
  parallel_for(source.size(), 2048, [&](std::size_t begin, std::size_t end) {
    // Without a last match, the previous point's match stands in when that point lies within two
    // target spacings: the sources are voxel grids in cell order, so consecutive points mostly
    // lie close and so do their matches. A start a few centimetres off (a thinned grid keeps
    // every seventh cell) made the tree's search slower than no start at all (0.88 against 0.57
    // us a query on a Kinect frame). Either way the hint only speeds the search; the answer is
    // the nearest point.
    constexpr std::uint32_t kNone = Target::kNone;
    std::uint32_t previous = kNone;
    Eigen::Vector3f previous_x = Eigen::Vector3f::Constant(std::numeric_limits<float>::infinity());
    const auto near = static_cast<float>(4.0 * target.spacing() * target.spacing());
    for (std::size_t i = begin; i < end; ++i) {
      if (lower != nullptr) {
        (*lower)[i] -= slack;
        if ((*lower)[i] >= reach) {
          pairs[i] = {static_cast<std::uint32_t>(i), kNone, above};
          previous = kNone;
          continue;
        }
      }
      const Eigen::Vector3f x = R * source[i] + t;
      std::uint32_t hint = hints != nullptr ? (*hints)[i] : kNone;
      if (hint >= target.size()) hint = (x - previous_x).squaredNorm() < near ? previous : kNone;
      previous_x = x;
      const auto [j, d] = target.nearest(x, hint, bound);
      previous = j;
      if (lower != nullptr) (*lower)[i] = (j == kNone ? reach : std::sqrt(d)) * kShrink;
      if (j == kNone) {
        pairs[i] = {static_cast<std::uint32_t>(i), kNone, above};
        continue;
      }
      pairs[i] = {static_cast<std::uint32_t>(i), j, d};
      if (hints != nullptr) (*hints)[i] = j;
    }
  });
}

// Least-squares rigid motion of the pairs, point-to-point (Arun et al. 1987; Umeyama 1991).
Eigen::Matrix4d solve_point_to_point(const Buffer<Eigen::Vector3f>& source, const Target& target,
                                     const Eigen::Matrix4d& T, const Pair* pairs, std::size_t n) {
  Eigen::Vector3d ms = Eigen::Vector3d::Zero(), mt = Eigen::Vector3d::Zero();
  const Eigen::Matrix3d R = T.block<3, 3>(0, 0);
  const Eigen::Vector3d t = T.block<3, 1>(0, 3);
  for (std::size_t k = 0; k < n; ++k) {
    ms += R * source[pairs[k].source].cast<double>() + t;
    mt += target.points()[pairs[k].target].cast<double>();
  }
  ms /= static_cast<double>(n);
  mt /= static_cast<double>(n);
  Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
  for (std::size_t k = 0; k < n; ++k) {
    const Eigen::Vector3d s = R * source[pairs[k].source].cast<double>() + t - ms;
    const Eigen::Vector3d q = target.points()[pairs[k].target].cast<double>() - mt;
    H.noalias() += s * q.transpose();
  }
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
  if ((svd.matrixV() * svd.matrixU().transpose()).determinant() < 0) D(2, 2) = -1;  // no reflection
  const Eigen::Matrix3d dR = svd.matrixV() * D * svd.matrixU().transpose();
  Eigen::Matrix4d step = Eigen::Matrix4d::Identity();
  step.block<3, 3>(0, 0) = dR;
  step.block<3, 1>(0, 3) = mt - dR * ms;
  return step * T;
}

// Point-to-plane (Chen & Medioni 1992), linearised about the current pose: a 6x6 system in a
// small rotation w and translation v, with residual ((R s + t) - q) . n. Pairs onto the
// target's boundary are left out (Turk & Levoy 1994, "Zippered polygon meshes from range
// images"): a source point beyond the target's edge has its nearest point on the edge, and
// such pairs, kept while the overlap is below the trimmed share, pull the source back toward
// where the clouds' edges meet. On frames 5 to 10 of the demo's Kinect walk at 8 cm voxels,
// whose camera moves along ground that constrains the motion little, they held frame 8 onto 7
// 9.4 cm off at fitness 1.0; without them every pair of the stretch is within 0.25 cm. They
// stay in when fewer than a few pairs would be left (`leave_edge_out` false keeps them all).
Eigen::Matrix4d solve_point_to_plane(const Buffer<Eigen::Vector3f>& source, const Target& target,
                                     const Eigen::Matrix4d& T, const Pair* pairs, std::size_t n,
                                     bool leave_edge_out) {
  const Eigen::Matrix3d R = T.block<3, 3>(0, 0);
  const Eigen::Vector3d t = T.block<3, 1>(0, 3);
  // Sums per fixed chunk, added in chunk order: on both cores, and the same bits on one.
  constexpr std::size_t kChunk = 2048;
  const std::size_t chunks = (n + kChunk - 1) / kChunk;
  struct Sums {
    Eigen::Matrix<double, 6, 6> A = Eigen::Matrix<double, 6, 6>::Zero();
    Eigen::Matrix<double, 6, 1> b = Eigen::Matrix<double, 6, 1>::Zero();
    std::size_t count = 0;
  };
  std::vector<Sums> partial(chunks), edge(chunks);  // inside the target's boundary, and on it
  parallel_for(chunks, 1, [&](std::size_t first, std::size_t last) {
    for (std::size_t c = first; c < last; ++c) {
      // In locals, stored once: neighbouring chunks' sums share a cache line (see ndt.cpp).
      Sums sums, on_edge;
      for (std::size_t k = c * kChunk; k < std::min(n, (c + 1) * kChunk); ++k) {
        const Eigen::Vector3d nq = target.normals()[pairs[k].target].cast<double>();
        if (nq.squaredNorm() < 0.5) continue;  // unknown normal
        const Eigen::Vector3d s = R * source[pairs[k].source].cast<double>() + t;
        const Eigen::Vector3d q = target.points()[pairs[k].target].cast<double>();
        Eigen::Matrix<double, 6, 1> J;
        J << s.cross(nq), nq;
        const double r = (s - q).dot(nq);
        Sums& into = target.on_boundary(pairs[k].target) ? on_edge : sums;
        into.A.noalias() += J * J.transpose();
        into.b.noalias() -= J * r;
        ++into.count;
      }
      partial[c] = sums;
      edge[c] = on_edge;
    }
  });
  Eigen::Matrix<double, 6, 6> A = Eigen::Matrix<double, 6, 6>::Zero();
  Eigen::Matrix<double, 6, 1> b = Eigen::Matrix<double, 6, 1>::Zero();
  std::size_t inside = 0;
  for (const Sums& sums : partial) {
    A += sums.A;
    b += sums.b;
    inside += sums.count;
  }
  // Six unknowns: with fewer pairs inside the boundary than a dozen, the edge's are wanted too.
  if (!leave_edge_out || inside < 12) {
    for (const Sums& sums : edge) {
      A += sums.A;
      b += sums.b;
    }
  }
  const Eigen::Matrix<double, 6, 1> x = A.ldlt().solve(b);
  if (!x.allFinite()) return T;
  Eigen::Matrix4d step = Eigen::Matrix4d::Identity();
  const double angle = x.head<3>().norm();
  if (angle > 0) step.block<3, 3>(0, 0) = Eigen::AngleAxisd(angle, x.head<3>() / angle).toRotationMatrix();
  step.block<3, 1>(0, 3) = x.tail<3>();
  return step * T;
}

double rotation_angle(const Eigen::Matrix3d& R) {
  return std::acos(std::clamp((R.trace() - 1.0) / 2.0, -1.0, 1.0));
}

void require_normals(const Target& target, const std::vector<Pair>& pairs, std::size_t count,
                     float max_squared = std::numeric_limits<float>::infinity()) {
  std::vector<std::uint32_t> indices;
  indices.reserve(count);
  for (std::size_t k = 0; k < count; ++k) {
    if (pairs[k].squared <= max_squared) indices.push_back(pairs[k].target);
  }
  target.require_normals(indices);
}

// Keeps the `count` closest pairs at the front (std::nth_element: linear, not a sort) and
// returns their mean squared distance.
double trim(std::vector<Pair>& pairs, std::size_t count) {
  if (count < pairs.size()) {
    std::nth_element(pairs.begin(), pairs.begin() + static_cast<std::ptrdiff_t>(count - 1), pairs.end(),
                     [](const Pair& a, const Pair& b) { return a.squared < b.squared; });
  }
  double sum = 0.0;
  for (std::size_t k = 0; k < count; ++k) sum += pairs[k].squared;
  return sum / static_cast<double>(count);
}

// FICP's overlap (Chetverikov et al. 2005): the k of a grid from 1 down to `min_overlap` that
// minimises psi(k) = e(k) / k^(1 + lambda), lambda = 2, where e(k) is the mean of the k n
// smallest squared distances among the first `usable` pairs (those within the distance limit,
// which come first). Each e(k) is one partial selection over what the smaller k left, in
// ascending k, so the grid's selections together cost about five passes over the pairs instead
// of one each (on TUM fr1_rpy's loop closures they had taken a tenth of ICP's time). `count`
// gets the chosen k's number of pairs (0 when no k fits within `usable`).
double ficp_overlap(std::vector<Pair>& pairs, std::size_t usable, std::size_t n, double min_overlap,
                    std::size_t& count) {
  std::vector<double> grid;
  for (double k = 1.0; k >= min_overlap - 1e-9; k -= 0.05) grid.push_back(k);
  std::vector<std::size_t> counts(grid.size());
  std::vector<double> mean(grid.size(), std::numeric_limits<double>::infinity());
  std::size_t done = 0;
  double sum = 0.0;
  const auto by_distance = [](const Pair& a, const Pair& b) { return a.squared < b.squared; };
  for (std::size_t g = grid.size(); g-- > 0;) {
    counts[g] =
        std::max<std::size_t>(3, static_cast<std::size_t>(grid[g] * static_cast<double>(n)));
    if (counts[g] > usable) continue;
    if (counts[g] > done) {
      const auto first = pairs.begin() + static_cast<std::ptrdiff_t>(done);
      const auto last = pairs.begin() + static_cast<std::ptrdiff_t>(counts[g]);
      std::nth_element(first, last - 1, pairs.begin() + static_cast<std::ptrdiff_t>(usable),
                       by_distance);
      for (auto p = first; p != last; ++p) sum += p->squared;
      done = counts[g];
    }
    mean[g] = sum / static_cast<double>(counts[g]);
  }
  double overlap = 1.0;
  double best = std::numeric_limits<double>::infinity();
  count = 0;
  for (std::size_t g = 0; g < grid.size(); ++g) {  // descending k: a tie keeps the larger
    if (counts[g] > usable) continue;
    const double psi = mean[g] / std::pow(grid[g], 3.0);
    if (psi < best) {
      best = psi;
      overlap = grid[g];
      count = counts[g];
    }
  }
  return overlap;
}

}  // namespace

RegistrationResult icp(const Buffer<Eigen::Vector3f>& source, const Target& target,
                       const Eigen::Matrix4d& initial, const IcpOptions& options,
                       const ProgressCallback& progress_callback, std::vector<std::uint32_t>* matches) {
  const auto start = std::chrono::steady_clock::now();
  check_rigid(initial, "the initial guess");
  if (!(options.overlap > 0.0 && options.overlap <= 1.0)) {
    throw std::invalid_argument("overlap (k of Eq. 2) must be in (0, 1]");
  }
  if (!(options.min_overlap > 0.0 && options.min_overlap <= 1.0)) {
    throw std::invalid_argument("min_overlap must be in (0, 1]");
  }
  if (options.convergence.max_iterations < 1) throw std::invalid_argument("max_iterations must be at least 1");
  if (!(options.search_reach >= 0.0 && std::isfinite(options.search_reach))) {
    throw std::invalid_argument(
        "search_reach must be 0 (no bound) or a positive multiple of the kept pairs' distance");
  }
  if (source.size() < 3) {
    throw std::invalid_argument("ICP needs at least 3 source points, got " + std::to_string(source.size()));
  }
  RegistrationResult result;
  result.T_target_source = initial;
  const double max_sq = options.max_correspondence_m > 0 ? options.max_correspondence_m * options.max_correspondence_m
                                                         : std::numeric_limits<double>::infinity();
  ProgressReporter progress(progress_callback);
  std::vector<Pair> pairs;
  std::vector<std::uint32_t> own_hints;
  std::vector<std::uint32_t>& hints = matches != nullptr ? *matches : own_hints;
  hints.clear();
  std::vector<Eigen::Matrix4d> recent;  // the poses of the last iterations but one
  // With the overlap estimated (FICP) the pairs beyond it are trimmed away already; with a
  // fixed share above the true overlap some are kept, and those reach the target's edge. Left
  // out under FICP too, the edge pairs of a small overlap were much of what held it (the bunny's
  // 180 scan onto 090 at 1.8 mm voxels went 171 deg off); plain ICP is left as published.
  const bool leave_edge_out = !options.auto_overlap && options.overlap < 1.0;
  double previous_error = std::numeric_limits<double>::infinity();
  // The correspondences' search bound (squared): none at first, then from the last iteration.
  float bound = std::numeric_limits<float>::infinity();
  std::vector<float> lower;  // of each source point's distance to the target (see correspond)
  float slack = 0.0f;        // how far the last step moved any point
  double extent = 0.0;       // the farthest source point from the origin of the target's frame
  for (const auto& p : source) extent = std::max(extent, static_cast<double>(p.norm()));
  result.stop_reason = "iteration cap (" + std::to_string(options.convergence.max_iterations) + ") reached";
  for (int iteration = 0; iteration < options.convergence.max_iterations; ++iteration) {
    progress.update(static_cast<double>(iteration) / options.convergence.max_iterations);
    correspond(source, target, result.T_target_source, pairs, &hints, bound, &lower, slack);
    // Pairs beyond the distance limit never count, whatever the overlap (the bound is never
    // below it, so capped pairs all lie beyond).
    std::size_t usable = pairs.size();
    if (std::isfinite(max_sq)) {
      usable = static_cast<std::size_t>(std::partition(pairs.begin(), pairs.end(), [&](const Pair& p) {
                                          return p.squared <= max_sq;
                                        }) - pairs.begin());
    }
    double overlap = options.overlap;
    std::size_t keep = 0;
    // The overlap and the kept pairs from the distances; false when they rest on a capped pair,
    // whose distance is only a lower bound. The nearest `count` pairs are known exactly while no
    // more than `exact` are asked for: a capped pair's stored distance exceeds every one found.
    const auto choose = [&](std::size_t exact) {
      overlap = options.overlap;
      std::size_t decided_by = 0;  // the pairs of the chosen overlap's psi
      if (options.auto_overlap && usable >= 3) {
        // A psi that includes capped pairs is a lower bound of the true one, so a minimum at an
        // exact psi is the true minimum.
        const double k =
            ficp_overlap(pairs, usable, source.size(), options.min_overlap, decided_by);
        if (decided_by > 0) overlap = k;
      }
      keep = std::min(usable, static_cast<std::size_t>(
                                  std::ceil(overlap * static_cast<double>(source.size()))));
      return std::max(keep, decided_by) <= exact;
    };
    const auto exact_pairs = [&] {
      return static_cast<std::size_t>(
          std::count_if(pairs.begin(), pairs.begin() + static_cast<std::ptrdiff_t>(usable),
                        [](const Pair& p) { return !capped(p); }));
    };
    if (!choose(std::isfinite(bound) ? exact_pairs() : usable)) {
      // The bound was too tight for this step: search the capped points in full and choose again.
      const Eigen::Matrix3f R = result.T_target_source.block<3, 3>(0, 0).cast<float>();
      const Eigen::Vector3f t = result.T_target_source.block<3, 1>(0, 3).cast<float>();
      parallel_for(usable, 512, [&](std::size_t begin, std::size_t end) {
        for (std::size_t k = begin; k < end; ++k) {
          if (!capped(pairs[k])) continue;
          const std::uint32_t i = pairs[k].source;
          const auto [j, d] = target.nearest(R * source[i] + t, hints[i]);
          pairs[k] = {i, j, d};
          hints[i] = j;
          lower[i] = std::sqrt(d) * kShrink;
        }
      });
      choose(usable);
    }
    if (keep < 3) {
      result.iterations = iteration;
      result.stop_reason = "too few correspondences (" + std::to_string(keep) +
                           ") within the distance limit: the clouds do not overlap there";
      result.converged = false;
      result.timings_ms["icp"] = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
      return result;
    }
    result.overlap = overlap;
    const double error = trim(pairs, keep);  // S / N of the paper
    float kept_max = 0.0f;
    for (std::size_t k = 0; k < keep; ++k) kept_max = std::max(kept_max, pairs[k].squared);
    if (options.metric == IcpMetric::kPointToPlane) require_normals(target, pairs, keep);
    const Eigen::Matrix4d next =
        options.metric == IcpMetric::kPointToPoint
            ? solve_point_to_point(source, target, result.T_target_source, pairs.data(), keep)
            : solve_point_to_plane(source, target, result.T_target_source, pairs.data(), keep,
                                   leave_edge_out);
    const Eigen::Matrix4d step = next * result.T_target_source.inverse();
    // The step moved no point farther than this: x' - x = (dR - I) x + dt with
    // |(dR - I) x| <= angle |x|, and x = R s + t.
    const double lever = extent + result.T_target_source.block<3, 1>(0, 3).norm();
    const double moved = step.block<3, 1>(0, 3).norm();
    const double turned = rotation_angle(step.block<3, 3>(0, 0));
    // Every source point lies within `lever` of the target frame's origin: a step that moves the
    // source more than twice that far has not refined a pose but thrown it off the target, as the
    // linearised solve does with pairs far from their surfaces (a poor start: the bunny's 180
    // scan onto 090 from the identity turned 0.5-2.9 rad a step, then moved 35 m, and went on to
    // 20 km in 50 iterations). Stopped there, with the pose before the step.
    if (moved > 2.0 * lever) {
      result.iterations = iteration;
      result.converged = false;
      char reason[200];
      std::snprintf(reason, sizeof(reason),
                    "diverged: step %d would have moved the source %.3g m, beyond the %.3g m it "
                    "and the target reach: they do not overlap from where they started",
                    iteration + 1, moved, lever);
      result.stop_reason = reason;
      break;
    }
    result.T_target_source = next;
    result.iterations = iteration + 1;
    {
      // The next search looks only as far as search_reach times the farthest kept pair,
      // widened by how far this step moved any point: the pairs beyond are trimmed away unless
      // the overlap grows, and then choose() finds them out. Never below the distance limit, so
      // that a capped pair lies beyond it.
      const double displaced = moved + turned * lever;
      const double reach =
          options.search_reach * std::sqrt(static_cast<double>(kept_max)) + displaced;
      if (options.search_reach > 0) bound = static_cast<float>(reach * reach);
      slack = static_cast<float>(displaced);
      if (std::isfinite(max_sq)) {
        bound = std::max(bound, std::nextafter(static_cast<float>(max_sq),
                                               std::numeric_limits<float>::infinity()));
      }
    }
    if (moved < options.convergence.translation_eps_m && turned < options.convergence.rotation_eps_rad) {
      result.converged = true;
      result.stop_reason = "converged: the last step moved less than the tolerances";
      break;
    }
    // A correspondence set can flip back and forth, so the pose cycles among two to four
    // nearby poses forever: converged if the pose came back within the tolerances.
    bool cycled = false;
    for (const Eigen::Matrix4d& earlier : recent) {
      const Eigen::Matrix4d d = result.T_target_source * earlier.inverse();
      cycled = cycled || (d.block<3, 1>(0, 3).norm() < options.convergence.translation_eps_m &&
                          rotation_angle(d.block<3, 3>(0, 0)) < options.convergence.rotation_eps_rad);
    }
    if (cycled) {
      result.converged = true;
      result.stop_reason = "converged: the pose returned within the tolerances of an earlier one (the "
                           "correspondences alternate)";
      break;
    }
    recent.push_back(result.T_target_source);
    if (recent.size() > 4) recent.erase(recent.begin());
    if (std::isfinite(previous_error) &&
        std::abs(previous_error - error) <= options.convergence.relative_error_eps * std::max(previous_error, 1e-30)) {
      result.converged = true;
      result.stop_reason = "converged: the trimmed error stopped changing";
      break;
    }
    previous_error = error;
  }
  progress.finish();
  result.timings_ms["icp"] = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  return result;
}

namespace {

// The MSAC score of `pairs`, summed (the caller divides by the source's size).
double score_sum(const Buffer<Eigen::Vector3f>& source, const Target& target,
                 const Eigen::Matrix4d& T, double tau_m, const std::vector<Pair>& pairs) {
  const float limit = static_cast<float>(tau_m * tau_m);
  require_normals(target, pairs, pairs.size(), limit);
  const Eigen::Matrix3f R = T.block<3, 3>(0, 0).cast<float>();
  const Eigen::Vector3f t = T.block<3, 1>(0, 3).cast<float>();
  double sum = 0.0;
  for (const Pair& p : pairs) {
    if (p.squared > limit) continue;
    const Eigen::Vector3f n = target.normals()[p.target];
    const Eigen::Vector3f d = R * source[p.source] + t - target.points()[p.target];
    // Where the neighbourhood gave no normal, the point distance stands in.
    const double r2 = n.squaredNorm() > 0.5 ? static_cast<double>(n.dot(d)) * n.dot(d) : p.squared;
    sum += std::max(0.0, 1.0 - r2 / (tau_m * tau_m));
  }
  return sum;
}

}  // namespace

double fitness_at(const Buffer<Eigen::Vector3f>& source, const Target& target, const Eigen::Matrix4d& T,
                  double distance_m) {
  if (source.empty()) return 0.0;
  std::vector<Pair> pairs;
  correspond(source, target, T, pairs);
  const double limit = distance_m * distance_m;
  const auto inside = std::count_if(pairs.begin(), pairs.end(), [&](const Pair& p) { return p.squared <= limit; });
  return static_cast<double>(inside) / static_cast<double>(source.size());
}

double alignment_score(const Buffer<Eigen::Vector3f>& source, const Target& target, const Eigen::Matrix4d& T,
                       double tau_m) {
  if (source.empty() || !(tau_m > 0)) return 0.0;
  std::vector<Pair> pairs;
  correspond(source, target, T, pairs);
  return score_sum(source, target, T, tau_m, pairs) / static_cast<double>(source.size());
}

void evaluate(const Buffer<Eigen::Vector3f>& source, const Target& target, double inlier_distance_m,
              RegistrationResult& result, double score_tau_m, std::vector<std::uint32_t>* hints) {
  std::vector<Pair> pairs;
  const bool hinted = hints != nullptr && hints->size() == source.size();
  correspond(source, target, result.T_target_source, pairs, hinted ? hints : nullptr);
  const double limit = inlier_distance_m * inlier_distance_m;
  double all = 0.0;
  Eigen::Vector3d axes = Eigen::Vector3d::Zero();
  double inlier_sum = 0.0;
  std::size_t inliers = 0;
  const Eigen::Matrix3d R = result.T_target_source.block<3, 3>(0, 0);
  const Eigen::Vector3d t = result.T_target_source.block<3, 1>(0, 3);
  Eigen::Matrix<double, 6, 6> A = Eigen::Matrix<double, 6, 6>::Zero();
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  for (const Pair& p : pairs) {
    all += p.squared;
    if (p.squared > limit) continue;
    ++inliers;
    inlier_sum += p.squared;
    const Eigen::Vector3d s = R * source[p.source].cast<double>() + t;
    const Eigen::Vector3d d = s - target.points()[p.target].cast<double>();
    axes += d.cwiseProduct(d);
    centroid += s;
  }
  result.inlier_distance_m = inlier_distance_m;
  result.mean_squared_distance_m2 = pairs.empty() ? 0.0 : all / static_cast<double>(pairs.size());
  result.fitness = source.empty() ? 0.0 : static_cast<double>(inliers) / static_cast<double>(source.size());
  // A score reaching beyond the inliers needs every pair (below, it comes from the inliers').
  const bool score_all = score_tau_m > inlier_distance_m;
  if (score_all && !source.empty()) {
    result.alignment_score = score_sum(source, target, result.T_target_source, score_tau_m, pairs) /
                             static_cast<double>(source.size());
  }
  if (inliers == 0) return;
  result.inlier_rmse_m = std::sqrt(inlier_sum / static_cast<double>(inliers));
  result.rmse_xyz_m = (axes / static_cast<double>(inliers)).cwiseSqrt();
  // Degeneracy (Zhang, Kaess & Singh 2016): the point-to-plane information matrix about the
  // inliers' centroid; an eigenvalue far below the largest is a direction the data leave free.
  centroid /= static_cast<double>(inliers);
  // The eigenvalue ratios do not change under uniform subsampling: a few thousand pairs judge a
  // million-point scan as well as all of them, at a fraction of the normals.
  const std::size_t stride = std::max<std::size_t>(1, inliers / 4096);
  std::vector<Pair> sample;
  sample.reserve(inliers / stride + 1);
  for (std::size_t k = 0, seen = 0; k < pairs.size(); ++k) {
    if (pairs[k].squared > limit) continue;
    if (seen++ % stride == 0) sample.push_back(pairs[k]);
  }
  require_normals(target, sample, sample.size());
  // The score from the same sample: every pair within its tau (a voxel) is an inlier (within
  // three), so the sample's inliers estimate its sum over them. Scoring every pair needed the
  // normals of all the matches, which after a point-to-point ICP are not known yet: they had
  // taken a grabber frame's evaluation from 1 to 5 ms.
  if (score_tau_m > 0 && !score_all) {
    const double scale = static_cast<double>(inliers) / static_cast<double>(sample.size());
    result.alignment_score = std::min(
        1.0, scale * score_sum(source, target, result.T_target_source, score_tau_m, sample) /
                 static_cast<double>(source.size()));
  }
  for (const Pair& p : sample) {
    const Eigen::Vector3d n = target.normals()[p.target].cast<double>();
    if (n.squaredNorm() < 0.5) continue;
    const Eigen::Vector3d s = R * source[p.source].cast<double>() + t - centroid;
    Eigen::Matrix<double, 6, 1> J;
    J << s.cross(n), n;
    A.noalias() += J * J.transpose();
  }
  // Rotations and translations differ in units; judge each block on its own.
  auto judge = [&](const Eigen::Matrix3d& block, const char* kind) {
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> solver(block);
    const Eigen::Vector3d lambda = solver.eigenvalues();
    if (!(lambda[2] > 0)) return;
    result.condition_number = std::max(result.condition_number, lambda[2] / std::max(lambda[0], 1e-300));
    for (int k = 0; k < 3; ++k) {
      if (lambda[k] < 1e-3 * lambda[2]) {
        result.degenerate = true;
        const Eigen::Vector3d v = solver.eigenvectors().col(k);
        char text[128];
        std::snprintf(text, sizeof(text), "%s (%.2f, %.2f, %.2f)", kind, v.x(), v.y(), v.z());
        result.weak_directions.push_back(text);
      }
    }
  };
  judge(A.block<3, 3>(3, 3), "translation along");
  judge(A.block<3, 3>(0, 0), "rotation about");
  // The same matrix, for all inliers and per unit variance of the point-to-plane residual, is
  // the information of the estimate about the centroid (what a pose graph weighs edges by).
  const double sigma = std::max(result.inlier_rmse_m, 1e-4);
  result.information = A * (static_cast<double>(inliers) / static_cast<double>(sample.size())) / (sigma * sigma);
  result.information_pivot = centroid;  // in the target's local frame; the pipeline makes it absolute
}

}  // namespace verdant::registration
