// SPDX-License-Identifier: GPL-3.0-or-later
// SAC-IA (Rusu et al. 2009, "Fast point feature histograms (FPFH) for 3D registration") scores
// its hypotheses with the Huber penalty of the paper's Eq. 1 (PCL's HuberPenalty, threshold the
// correspondence distance; PCL applies it to squared nearest-neighbour distances, as it does its
// default truncated error). Descriptors: FPFH, SHOT (Tombari et al. 2010) and 3D shape contexts
// (Frome et al. 2004), all from PCL.
#include "registration/sacia.hpp"

#include <pcl/console/print.h>
#include <pcl/features/3dsc.h>
#include <pcl/features/fpfh_omp.h>
#include <pcl/features/normal_3d_omp.h>
#include <pcl/features/shot_omp.h>
#include <pcl/filters/voxel_grid.h>
#include <pcl/point_types.h>
#include <pcl/registration/ia_ransac.h>

#include <cstdlib>
#include <memory>
#include <mutex>
#include <stdexcept>

namespace verdant::registration {
namespace {

using Cloud = pcl::PointCloud<pcl::PointXYZ>;

Cloud::Ptr to_pcl(const Buffer<Eigen::Vector3f>& points, const Eigen::Vector3f& offset = Eigen::Vector3f::Zero()) {
  Cloud::Ptr cloud(new Cloud);
  cloud->reserve(points.size());
  for (const auto& p : points) cloud->push_back({p.x() + offset.x(), p.y() + offset.y(), p.z() + offset.z()});
  return cloud;
}

pcl::PointCloud<pcl::Normal>::Ptr normals_of(const Cloud::Ptr& cloud, double radius) {
  pcl::NormalEstimationOMP<pcl::PointXYZ, pcl::Normal> estimation;
  estimation.setInputCloud(cloud);
  estimation.setRadiusSearch(radius);
  pcl::PointCloud<pcl::Normal>::Ptr normals(new pcl::PointCloud<pcl::Normal>);
  estimation.compute(*normals);
  return normals;
}

template <typename Feature, typename Estimator>
Eigen::Matrix4f align(const Cloud::Ptr& source, const Cloud::Ptr& target, Estimator& estimator, double voxel,
                      const SacIaOptions& options, const Eigen::Matrix4f& guess, std::string& report) {
  const double normal_radius = options.normal_radius_in_voxels * voxel;
  const double feature_radius = options.feature_radius_in_voxels * voxel;
  auto describe = [&](const Cloud::Ptr& cloud) {
    typename pcl::PointCloud<Feature>::Ptr features(new pcl::PointCloud<Feature>);
    estimator.setInputCloud(cloud);
    estimator.setInputNormals(normals_of(cloud, normal_radius));
    estimator.setRadiusSearch(feature_radius);
    estimator.compute(*features);
    return features;
  };
  const auto source_features = describe(source);
  const auto target_features = describe(target);
  pcl::SampleConsensusInitialAlignment<pcl::PointXYZ, pcl::PointXYZ, Feature> sacia;
  sacia.setInputSource(source);
  sacia.setSourceFeatures(source_features);
  sacia.setInputTarget(target);
  sacia.setTargetFeatures(target_features);
  sacia.setMinSampleDistance(static_cast<float>(options.min_sample_distance_in_voxels * voxel));
  sacia.setMaxCorrespondenceDistance(static_cast<float>(3.0 * voxel));
  sacia.setMaximumIterations(options.iterations);
  sacia.setNumberOfSamples(options.samples);
  sacia.setCorrespondenceRandomness(3);
  using Huber = typename pcl::SampleConsensusInitialAlignment<pcl::PointXYZ, pcl::PointXYZ, Feature>::HuberPenalty;
  sacia.setErrorFunction(std::make_shared<Huber>(static_cast<float>(3.0 * voxel)));
  Cloud aligned;
  sacia.align(aligned, guess);
  report = "SAC-IA: " + std::to_string(options.iterations) + " hypotheses, Huber score " +
           std::to_string(sacia.getFitnessScore(3.0 * voxel)) + (sacia.hasConverged() ? "" : " (no hypothesis)");
  return sacia.getFinalTransformation();
}

// PCL's SAC-IA draws with rand(): one registration at a time, seeded, stays reproducible.
std::mutex g_rand_mutex;

}  // namespace

SacIaResult sac_ia(const PointCloud& source, const PointCloud& target, const Eigen::Vector3d& target_origin,
                   Method method, double voxel_m, const SacIaOptions& options, const Eigen::Matrix4d& initial) {
  if (options.samples < 3 || options.iterations < 1) {
    throw std::invalid_argument("SAC-IA needs at least 3 samples and 1 iteration");
  }
  if (!(options.voxel_in_voxels >= 1.0) || !(options.feature_radius_in_voxels > 0) ||
      !(options.normal_radius_in_voxels > 0) || !(options.min_sample_distance_in_voxels >= 0)) {
    throw std::invalid_argument("SAC-IA radii must be positive and its grid at least the pipeline's voxel");
  }
  pcl::console::setVerbosityLevel(pcl::console::L_ERROR);
  (void)target_origin;  // the target's points are already in its own frame
  // Descriptors and hypotheses on a coarser grid than the pipeline's: every hypothesis is scored
  // against every source point, and the descriptors' support grows with the grid.
  voxel_m *= options.voxel_in_voxels;
  const auto leaf = static_cast<float>(voxel_m);
  pcl::VoxelGrid<pcl::PointXYZ> grid;
  grid.setLeafSize(leaf, leaf, leaf);
  Cloud::Ptr src(new Cloud), tgt(new Cloud);
  grid.setInputCloud(to_pcl(source.points));
  grid.filter(*src);
  grid.setInputCloud(to_pcl(target.points));
  grid.filter(*tgt);
  SacIaResult result;
  const Eigen::Matrix4f guess = initial.cast<float>();
  const std::lock_guard<std::mutex> lock(g_rand_mutex);
  std::srand(options.seed);
  Eigen::Matrix4f T = guess;
  if (method == Method::kSaciaFpfhIcp) {
    pcl::FPFHEstimationOMP<pcl::PointXYZ, pcl::Normal, pcl::FPFHSignature33> estimator;
    T = align<pcl::FPFHSignature33>(src, tgt, estimator, voxel_m, options, guess, result.stop_reason);
  } else if (method == Method::kSaciaShotIcp) {
    pcl::SHOTEstimationOMP<pcl::PointXYZ, pcl::Normal, pcl::SHOT352> estimator;
    T = align<pcl::SHOT352>(src, tgt, estimator, voxel_m, options, guess, result.stop_reason);
  } else if (method == Method::kSacia3dscIcp) {
    pcl::ShapeContext3DEstimation<pcl::PointXYZ, pcl::Normal, pcl::ShapeContext1980> estimator;
    estimator.setMinimalRadius(options.feature_radius_in_voxels * voxel_m / 10.0);
    estimator.setPointDensityRadius(options.feature_radius_in_voxels * voxel_m / 5.0);
    T = align<pcl::ShapeContext1980>(src, tgt, estimator, voxel_m, options, guess, result.stop_reason);
  } else {
    throw std::invalid_argument("sac_ia: not a feature-based method");
  }
  result.T_target_source = T.cast<double>();
  if (!result.T_target_source.allFinite()) result.T_target_source = initial;
  return result;
}

}  // namespace verdant::registration
