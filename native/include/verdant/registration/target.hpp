// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <limits>
#include <memory>
#include <utility>
#include <vector>

#include "verdant/common/point_cloud.hpp"

namespace verdant {
class MortonTree;
}

namespace verdant::registration {

// A registration target prepared once and shared by every stage that aligns to it: its points
// in its own frame (relative to its origin) in Morton order, so that the queries of nearby
// source points touch nearby memory, one tree over that order (common/morton_tree.hpp), and
// normals for the point-to-plane error and the degeneracy test. Normals come from the cloud
// when it has them; otherwise they are estimated by PCA where a stage first asks for them,
// which on a dense target is a small share of its points.
class Target {
 public:
  // Throws std::invalid_argument for an empty cloud or one with non-finite points. The spacing is
  // the median over `spacing_samples` points spread over the cloud.
  explicit Target(const PointCloud& cloud, std::size_t normal_neighbours = 16, std::size_t spacing_samples = 2000);
  ~Target();
  Target(const Target&) = delete;
  Target& operator=(const Target&) = delete;

  const Eigen::Vector3d& origin() const { return origin_; }
  const Buffer<Eigen::Vector3f>& points() const { return points_; }
  std::size_t size() const { return points_.size(); }
  // Median distance from a point to its nearest neighbour: the cloud's sampling, in metres.
  double spacing() const { return spacing_; }

  // Makes normals()[i] valid for every i in `indices` (a zero vector where the neighbourhood
  // has no plane), estimating those not yet known on every core. Must not run concurrently
  // with itself or with readers of normals().
  void require_normals(const std::vector<std::uint32_t>& indices) const;
  // Zero vectors where unknown or degenerate.
  const Buffer<Eigen::Vector3f>& normals() const { return normals_; }
  // Whether point i lies on the cloud's boundary (an edge of the scanned surface), as judged
  // when its normal was estimated (require_normals): its k nearest lie to one side of it, their
  // centroid more than kBoundaryOffset of the k-th neighbour distance away along the surface.
  // A point with no estimate (a normal of the cloud's own, or none yet) is not on it.
  bool on_boundary(std::uint32_t i) const;
  // An even sampling puts the centroid of a point's neighbours on it, give or take a tenth of
  // their radius; a half-disc's centroid lies 4/(3 pi) = 0.42 of it from its centre, on the
  // edge. A quarter takes the edge and the row within it.
  static constexpr float kBoundaryOffset = 0.25f;

  // The nearest point to `query` (index, squared distance), faster when `hint` is near the
  // answer (the last match of a query that moved a little). From a point p whose k nearest
  // the normals' estimation listed, it steps to the nearest of them, n; n is the answer when
  // sqrt(|q - n|^2) + sqrt(|q - p|^2) is inside p's k-th-neighbour distance (anything nearer
  // to the query than n would then be among p's neighbours, none of which is). Otherwise it
  // walks on from n while n is listed, and the tree answers where the walk cannot be sure,
  // bounded by its best so far and starting from the leaf of the walk's last point. With a
  // finite `bound` (squared) only points nearer than it are looked for, and a query with none
  // gets the index kNone and the bound, whichever way the answer was found.
  static constexpr std::uint32_t kNone = std::numeric_limits<std::uint32_t>::max();
  std::pair<std::uint32_t, float> nearest(
      const Eigen::Vector3f& query, std::uint32_t hint,
      float bound = std::numeric_limits<float>::infinity()) const;

 private:
  Eigen::Vector3d origin_;
  Buffer<Eigen::Vector3f> points_;
  std::unique_ptr<MortonTree> tree_;
  double spacing_ = 0.0;
  std::size_t normal_neighbours_;
  mutable Buffer<Eigen::Vector3f> normals_;
  mutable std::vector<std::uint8_t> known_;  // 1 once normals_[i] holds its estimate
  // Each estimated point's slot in the three arrays below (kNone for the rest): its k nearest
  // (itself first), its squared k-th distance (0 where fewer than k were found) and whether it
  // lies on the boundary (see on_boundary).
  // In huge pages: zeroing them in small pages took a page fault per 4 KiB (TUM fr1_rpy: 320
  // faults a frame fewer, 35.0 -> 32.7 ms a frame, when every point had its list).
  mutable Buffer<std::uint32_t> slot_;
  mutable Buffer<std::uint32_t> lists_;
  mutable Buffer<float> kth_;
  mutable std::vector<std::uint8_t> boundary_;
};

// The source's points moved by `moved` (absolute, e.g. the initial guess) into the target's
// frame, in float64 before they are rounded to float32. Two scans of a survey in UTM
// coordinates thus align without losing millimetres, and so does a cloud in its sensor's frame
// (origin 0) placed by its guess onto one: moved first, its points land near the target's, where
// float32 still resolves them (rounded in the target's frame first, a point 3,500 km from the
// target's origin would keep only a quarter of a metre).
Buffer<Eigen::Vector3f> to_target_frame(const PointCloud& source, const Eigen::Vector3d& target_origin,
                                        const Eigen::Matrix4d& moved = Eigen::Matrix4d::Identity());

// Absolute T (maps absolute source coordinates to absolute target coordinates) from the
// transform estimated in the target's local frame, and back.
Eigen::Matrix4d absolute_transform(const Eigen::Matrix4d& local, const Eigen::Vector3d& target_origin);
Eigen::Matrix4d local_transform(const Eigen::Matrix4d& absolute, const Eigen::Vector3d& target_origin);

// Throws std::invalid_argument when `T` is not a rigid transform (orthonormal rotation with
// determinant +1, bottom row 0 0 0 1, finite): a guess with scale or shear would be silently
// wrong otherwise.
void check_rigid(const Eigen::Matrix4d& T, const char* what);

}  // namespace verdant::registration
