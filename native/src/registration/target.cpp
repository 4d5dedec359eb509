// SPDX-License-Identifier: GPL-3.0-or-later
#include "verdant/registration/target.hpp"

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "common/morton_tree.hpp"
#include "verdant/common/kdtree.hpp"
#include "verdant/common/parallel.hpp"
#include "preprocess/pca.hpp"
#include "verdant/common/spatial_order.hpp"

namespace verdant::registration {

Target::Target(const PointCloud& cloud, std::size_t normal_neighbours, std::size_t spacing_samples)
    : origin_(cloud.origin), normal_neighbours_(std::max<std::size_t>(3, normal_neighbours)) {
  cloud.check_consistent();
  if (cloud.empty()) throw std::invalid_argument("the target cloud is empty");
  for (const auto& p : cloud.points) {
    if (!p.allFinite()) throw std::invalid_argument("the target cloud has non-finite points; remove them first");
  }
  std::vector<std::uint64_t> keys;
  const std::vector<std::uint32_t> order = morton_order(cloud.points.data(), cloud.size(), &keys);
  const std::size_t n = cloud.size();
  points_.resize(n);
  for (std::size_t s = 0; s < n; ++s) points_[s] = cloud.points[order[s]];
  known_.assign(n, 0);
  normals_.assign(n, Eigen::Vector3f::Zero());
  if (cloud.has_normals()) {
    // The cloud's own normals, where they are unit vectors; the rest are estimated on demand.
    for (std::size_t s = 0; s < n; ++s) {
      const Eigen::Vector3f& normal = cloud.normals[order[s]];
      if (normal.allFinite() && std::abs(normal.squaredNorm() - 1.0f) < 1e-3f) {
        normals_[s] = normal;
        known_[s] = 1;
      }
    }
  }
  tree_ = std::make_unique<MortonTree>(points_.data(), keys.data(), n);
  // Spacing from a sample: enough for a median, cheap on millions of points.
  const std::size_t step = std::max<std::size_t>(1, n / std::max<std::size_t>(1, spacing_samples));
  std::vector<float> nearest;
  for (std::size_t i = 0; i < n; i += step) {
    std::uint32_t idx[2];
    float d[2];
    const auto self = static_cast<std::uint32_t>(i);
    if (tree_->knn(points_[i], 2, idx, d, std::numeric_limits<float>::infinity(), self) == 2) {
      nearest.push_back(std::sqrt(d[1]));
    }
  }
  if (!nearest.empty()) {
    std::nth_element(nearest.begin(), nearest.begin() + static_cast<std::ptrdiff_t>(nearest.size() / 2), nearest.end());
    spacing_ = nearest[nearest.size() / 2];
  }
}

Target::~Target() = default;

void Target::require_normals(const std::vector<std::uint32_t>& indices) const {
  std::vector<std::uint32_t> missing;
  for (const std::uint32_t i : indices) {
    if (known_[i] == 0) {
      known_[i] = 1;  // claimed here, so each point is estimated once
      missing.push_back(i);
    }
  }
  if (missing.empty()) return;
  const std::size_t k = std::min(normal_neighbours_, points_.size());
  // Lists only for the points estimated, in the order they were asked for. One for every point
  // of the cloud took 64 bytes a point: 4.4 MB zeroed for a Kinect frame's 5 mm grid of 68,700
  // points when a registration asked for 10,000 of its normals (about a millisecond of the
  // pair's 30), and 640 MB for a survey of ten million points.
  if (slot_.empty()) slot_.assign(points_.size(), kNone);
  const std::size_t first = kth_.size();
  kth_.resize(first + missing.size(), 0.0f);
  boundary_.resize(first + missing.size(), 0);
  lists_.resize((first + missing.size()) * k);
  for (std::size_t m = 0; m < missing.size(); ++m)
    slot_[missing[m]] = static_cast<std::uint32_t>(first + m);
  parallel_for(missing.size(), 512, [&](std::size_t begin, std::size_t end) {
    std::vector<std::uint32_t> idx(k);
    std::vector<float> dist(k);
    const auto point_at = [&](std::uint32_t j) -> const Eigen::Vector3f& { return points_[j]; };
    // The points come in the order of the queries that matched them, so neighbours follow one
    // another: the last k-th distance, widened by a fifth, bounds the next search.
    float bound = std::numeric_limits<float>::infinity();
    for (std::size_t m = begin; m < end; ++m) {
      const std::uint32_t i = missing[m];
      const std::size_t s = first + m;
      const std::size_t found = tree_->knn(points_[i], k, idx.data(), dist.data(), bound, i);
      if (found == k) {
        bound = 1.44f * dist[k - 1];
        std::copy(idx.begin(), idx.end(), lists_.begin() + static_cast<std::ptrdiff_t>(s * k));
        kth_[s] = dist[k - 1];
      }
      Eigen::Vector3f normal;
      Eigen::Vector3d offset;
      const bool planar =
          preprocess::pca_normal(point_at, idx.data(), found, points_[i],
                                 preprocess::PcaCentre::kCentroid, normal, nullptr, &offset);
      normals_[i] = planar ? normal : Eigen::Vector3f::Zero();
      if (planar && found == k) {
        const Eigen::Vector3d along =
            offset - offset.dot(normal.cast<double>()) * normal.cast<double>();
        const double limit = static_cast<double>(kBoundaryOffset) * kBoundaryOffset * dist[k - 1];
        boundary_[s] = along.squaredNorm() > limit ? 1 : 0;
      }
    }
  });
}

bool Target::on_boundary(std::uint32_t i) const {
  if (slot_.empty() || slot_[i] == kNone) return false;
  return boundary_[slot_[i]] != 0;
}

std::pair<std::uint32_t, float> Target::nearest(const Eigen::Vector3f& query, std::uint32_t hint,
                                                float bound) const {
  // The listed slot of a point, or kNone where it has no list of k neighbours.
  const auto listed_slot = [&](std::uint32_t i) {
    const std::uint32_t s = slot_[i];
    return s != kNone && kth_[s] > 0.0f ? s : kNone;
  };
  if (hint >= points_.size() || slot_.empty() || listed_slot(hint) == kNone)
    return tree_->nearest(query, hint, bound);
  // The tree's own sum, so that either path gives the same distance to the bit.
  const auto squared = [&](std::uint32_t j) { return tree_squared_distance(query, points_[j]); };
  const std::size_t k = std::min(normal_neighbours_, points_.size());  // as require_normals lists
  std::uint32_t best = hint;
  std::uint32_t slot = listed_slot(hint);
  float distance = squared(hint);
  // A few steps suffice between ICP iterations; a query that needs more has moved far, and the
  // tree is the quicker way there.
  for (int step = 0; step < 8; ++step) {
    const std::uint32_t* listed = lists_.data() + static_cast<std::size_t>(slot) * k;
    const float from = distance;  // the query's squared distance to `best`, whose list this is
    std::uint32_t next = best;
    for (std::size_t j = 0; j < k; ++j) {
      const float d = squared(listed[j]);
      if (d < distance) {
        distance = d;
        next = listed[j];
      }
    }
    // A point nearer to the query than `next` lies within sqrt(distance) + sqrt(from) of
    // `best`; inside best's k-th-neighbour distance it is listed, and none listed is nearer.
    // (Two per cent of margin for the rounding of the distances.)
    const float reach = std::sqrt(distance) + std::sqrt(from);
    if (reach * reach < 0.98f * kth_[slot]) {
      // Beyond the bound, as the tree would say: which queries come back capped then does not
      // depend on which points have lists yet (a sequence's targets are made afresh or kept).
      return distance < bound ? std::pair{next, distance} : std::pair{kNone, bound};
    }
    if (next == best) break;  // the nearest of the list, but not certainly the nearest of all
    best = next;
    slot = listed_slot(best);
    if (slot == kNone) break;  // not listed: no certificate from here
  }
  return tree_->nearest(query, best, bound);
}

Buffer<Eigen::Vector3f> to_target_frame(const PointCloud& source, const Eigen::Vector3d& target_origin,
                                        const Eigen::Matrix4d& moved) {
  // x_local = R (o_s + p) + t - o_t = R p + (R o_s + t - o_t): the constant part in float64.
  const Eigen::Matrix3d R = moved.block<3, 3>(0, 0);
  const Eigen::Vector3d offset = R * source.origin + moved.block<3, 1>(0, 3) - target_origin;
  Buffer<Eigen::Vector3f> out(source.size());
  parallel_for(source.size(), 1 << 16, [&](std::size_t begin, std::size_t end) {
    for (std::size_t i = begin; i < end; ++i) out[i] = (offset + R * source.points[i].cast<double>()).cast<float>();
  });
  return out;
}

Eigen::Matrix4d absolute_transform(const Eigen::Matrix4d& local, const Eigen::Vector3d& target_origin) {
  // x_target = o + T_local (x_source - o)  ==>  T = Tr(o) T_local Tr(-o).
  Eigen::Matrix4d T = local;
  T.block<3, 1>(0, 3) = local.block<3, 1>(0, 3) + target_origin - local.block<3, 3>(0, 0) * target_origin;
  return T;
}

Eigen::Matrix4d local_transform(const Eigen::Matrix4d& absolute, const Eigen::Vector3d& target_origin) {
  Eigen::Matrix4d T = absolute;
  T.block<3, 1>(0, 3) = absolute.block<3, 1>(0, 3) - target_origin + absolute.block<3, 3>(0, 0) * target_origin;
  return T;
}

void check_rigid(const Eigen::Matrix4d& T, const char* what) {
  if (!T.allFinite()) throw std::invalid_argument(std::string(what) + " is not finite");
  const Eigen::Matrix3d R = T.block<3, 3>(0, 0);
  const double orthogonality = (R * R.transpose() - Eigen::Matrix3d::Identity()).norm();
  if (orthogonality > 1e-4 || R.determinant() < 0.0 ||
      (T.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).norm() > 1e-9) {
    throw std::invalid_argument(std::string(what) +
                                " is not a rigid transform (its rotation is not orthonormal with "
                                "determinant +1, or its last row is not 0 0 0 1)");
  }
}

}  // namespace verdant::registration
