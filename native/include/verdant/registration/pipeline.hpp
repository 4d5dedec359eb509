// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Core>
#include <memory>
#include <string>

#include "verdant/common/point_cloud.hpp"
#include "verdant/common/progress.hpp"
#include "verdant/registration/icp.hpp"
#include "verdant/registration/ndt.hpp"
#include "verdant/registration/target.hpp"
#include "verdant/registration/types.hpp"

namespace verdant::registration {

enum class Method {
  kNdtTrimmedIcp,  // the paper's Fig. 1: voxel grid, NDT (M1), Trimmed ICP (M2)
  kNdtIcp,         // the paper's comparison: NDT, then ICP without trimming
  kIcp,            // ICP alone from the initial guess
  kNdt,            // NDT alone (the paper's "NDT" row): no fine stage
  kSaciaFpfhIcp,   // SAC-IA on FPFH features (Rusu et al. 2009), then ICP
  kSaciaShotIcp,   // SAC-IA on SHOT features (Tombari et al. 2010), then ICP
  kSacia3dscIcp,   // SAC-IA on 3D shape contexts (Frome et al. 2004), then ICP
};

std::string to_string(Method method);
Method method_from_string(const std::string& name);  // throws std::invalid_argument

struct SacIaOptions {
  // SAC-IA works on a grid this many times the pipeline's voxel; the radii below count its voxels.
  double voxel_in_voxels = 2.0;
  double feature_radius_in_voxels = 5.0;  // descriptor support radius
  double normal_radius_in_voxels = 2.5;
  int samples = 3;
  int iterations = 500;
  double min_sample_distance_in_voxels = 2.0;
  unsigned seed = 0;  // SAC-IA draws random samples
};

struct PipelineOptions {
  Method method = Method::kNdtTrimmedIcp;
  // Voxel-grid size for the coarse stages (the paper's downsampling); 0 chooses 3x the target's
  // point spacing.
  double voxel_size_m = 0.0;
  // The fine stage's source. The paper's Fig. 1 applies M1 to the full source; a voxel grid at
  // half the coarse size keeps its precision (0.08 degrees on the bunny either way) for half the
  // correspondences. 0 chooses voxel_size / 2.
  double fine_voxel_size_m = 0.0;
  bool fine_on_full_source = false;
  // The fine stage's voxel grid thinned uniformly (every n-th point: the grid is in cell order)
  // to at most this many points, when it has more. Beyond ten thousand the pose gains nothing
  // measurable while the cost grows with every point, most of it the target normals of the
  // first iteration's matches (about a microsecond each): a Kinect frame's 5 mm grid has 68,000
  // points. Measured from 20,000 to 10,000: TUM fr1_rpy ATE 0.719 -> 0.704 cm from consecutive
  // pairs and 0.654 -> 0.667 with loops, for a third less of its fine stage's time; bun045 onto
  // bun000 0.080 degrees either way, the bunny sequence's worst poses 0.375 and 0.220 -> 0.384
  // and 0.249; the grabber pairs' inlier RMSE (1 cm grids) 4.321 and 4.726 -> 4.321 and 4.741
  // mm; the demo's Kinect walk unchanged (its frames have fewer points). At 5,000 the bunny
  // sequence and the walk lost more (270 at 0.29 degrees, walk ATE 4.3 -> 4.6 cm). 0: no cap.
  // The full source (fine_on_full_source) is never thinned.
  std::size_t fine_max_points = 10000;
  // Index the target on the fine stage's voxel grid rather than at full resolution (unless the
  // fine stage runs on the full source).
  bool reduce_target = true;
  Eigen::Matrix4d initial = Eigen::Matrix4d::Identity();  // absolute T_target_source guess
  NdtOptions ndt;
  IcpOptions icp;  // the fine stage; overlap = 1 for kNdtIcp and kIcp
  SacIaOptions sacia;
  // Pairs closer than this count as inliers in the reported fitness and RMSE; 0: 3 voxels.
  double inlier_distance_m = 0.0;
  // Below this fitness the clouds are taken not to overlap and the result is not converged.
  double min_fitness = 0.1;
  // Ignore the initial guess and search every orientation (for NDT's and ICP's methods): the
  // coarse NDT from the 24 cube rotations about the centroids, then the whole pipeline from the
  // best `global_candidates`, keeping the highest fitness. For scans with no pose at all.
  bool global_search = false;
  int global_candidates = 3;
  // The fine stage stops once a step moves the source less than this many voxels (and turns it
  // less than that length over the target's radius), so the tolerance follows the scale of the
  // data: microns on a 2 mm bunny grid, a tenth of a millimetre on 2 cm RGB-D. 0 uses the
  // absolute icp.convergence tolerances instead.
  double tolerance_voxels = 5e-3;
  // The same for NDT where a fine stage follows (ndt-trimmed-icp, ndt-icp): it only has to hand
  // ICP a pose inside ICP's basin, and converging further to ndt.convergence's microns took 10 of
  // NDT's 12 finest-level iterations on a Kinect pair (more than the whole fine stage). 0 keeps
  // ndt.convergence; NDT alone (ndt) always does.
  double coarse_tolerance_voxels = 0.05;
};

// A target made ready once for several registrations onto it, as a sequence's frames are each
// the target of their successor and of loop closures: reduced to the fine stage's grid and
// indexed, as register_clouds would, and keeping the normals the registrations estimate (on a
// Kinect frame those cost more than the rest of a registration). It refers to `cloud`, which
// must outlive it, unless it keeps a reduced copy. Registrations onto one PreparedTarget must
// not run at the same time (the normals are filled in as they are needed).
class PreparedTarget {
 public:
  // Resolves the voxel sizes of `options` (an automatic voxel from this cloud's spacing) and
  // throws std::invalid_argument for an empty, non-finite or degenerate cloud or bad sizes.
  PreparedTarget(const PointCloud& cloud, const PipelineOptions& options);
  const PointCloud& cloud() const { return reduced_.empty() ? *cloud_ : reduced_; }  // as indexed
  const Target& index() const { return *index_; }
  double voxel_m() const { return voxel_; }
  double fine_voxel_m() const { return fine_voxel_; }
  double radius_m() const { return radius_; }  // half the full cloud's bounding-box diagonal
  bool reduced() const { return !reduced_.empty(); }

 private:
  const PointCloud* cloud_;
  PointCloud reduced_;
  std::unique_ptr<Target> index_;
  double voxel_ = 0.0, fine_voxel_ = 0.0, radius_ = 0.0;
};

// Registers `source` onto `target`. The transform is absolute (maps absolute source coordinates
// to absolute target coordinates). Throws std::invalid_argument for empty or non-finite clouds,
// too few points, bad options and initial guesses that are not rigid.
RegistrationResult register_clouds(const PointCloud& source, const PointCloud& target,
                                   const PipelineOptions& options = {},
                                   const ProgressCallback& progress = {});
// The same onto a prepared target. Its voxel sizes must be those `options` resolve to (voxel
// and fine voxel 0 take the target's); otherwise std::invalid_argument.
RegistrationResult register_clouds(const PointCloud& source, const PreparedTarget& target,
                                   const PipelineOptions& options = {},
                                   const ProgressCallback& progress = {});

// One registration of a batch: the clouds must outlive the call.
struct BatchPair {
  const PointCloud* source = nullptr;
  const PreparedTarget* target = nullptr;
  PipelineOptions options;
};

// Registers independent pairs on every core at once, a whole pair on each (its own work then
// stays on that core): for many small registrations, such as a sequence's loop closures, whose
// serial parts would leave the second core idle. Pairs onto one target run one after another in
// their order, since a target fills in normals as registrations need them. The results are in
// the pairs' order and are those register_clouds gives, to the bit. Throws what the first
// failing pair (in the pairs' order) threw, once every pair has run; std::invalid_argument for a
// pair without a source or target.
std::vector<RegistrationResult> register_batch(const std::vector<BatchPair>& pairs);

// The share of `source` within `distance_m` of the target when moved by `T_target_source`
// (absolute): the fitness a registration that ends near that pose reports, from one nearest
// neighbour search for each of at most `max_points` source points spread evenly over it (2,000
// give the share to about a percentage point). For deciding which pairs of a sequence are worth
// registering. Throws std::invalid_argument for a transform that is not rigid, a distance that
// is not positive or max_points 0; an empty source overlaps nothing (0).
double overlap_at(const PointCloud& source, const PreparedTarget& target, const Eigen::Matrix4d& T_target_source,
                  double distance_m, std::size_t max_points = 2000);

}  // namespace verdant::registration
