// SPDX-License-Identifier: GPL-3.0-or-later
// Verdant's registration pipeline from C++, and the stock PCL pipeline as a PCL user would build
// it (issue 4's peer):
// pcl::VoxelGrid on both clouds, pcl::NormalDistributionsTransform (resolution 10 voxels, 50
// iterations) on the downsampled clouds, then pcl::IterativeClosestPoint with a
// CorrespondenceRejectorTrimmed (overlap 0.95, 20 iterations, correspondences within 5 voxels)
// from the NDT result.
//   verdant_bench_registration pcl|verdant SOURCE TARGET VOXEL REPEAT [INITIAL_4x4_ROW_MAJOR...]
// Clouds are read by Verdant's reader and converted outside the timed region; the clouds are
// moved to the target's origin so float32 keeps millimetres on survey coordinates.
// Prints one JSON object: {"T": [16 row-major], "ndt_converged", "icp_converged",
// "fitness_score", "samples_ms", "stages_ms"}.
#include <pcl/filters/voxel_grid.h>
#include <pcl/point_types.h>
#include <pcl/registration/correspondence_rejection_trimmed.h>
#include <pcl/registration/icp.h>
#include <pcl/registration/ndt.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "verdant/io/cloud_io.hpp"
#include "verdant/registration/pipeline.hpp"

namespace {

using Cloud = pcl::PointCloud<pcl::PointXYZ>;

Cloud::Ptr to_pcl(const verdant::PointCloud& cloud, const Eigen::Vector3d& origin) {
  Cloud::Ptr out(new Cloud);
  out->resize(cloud.size());
  const Eigen::Vector3f shift = (cloud.origin - origin).cast<float>();
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    const Eigen::Vector3f p = cloud.points[i] + shift;
    (*out)[i] = pcl::PointXYZ(p.x(), p.y(), p.z());
  }
  return out;
}

double ms(std::chrono::steady_clock::time_point a, std::chrono::steady_clock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 6 && argc != 22) {
    std::fprintf(stderr, "usage: %s pcl|verdant SOURCE TARGET VOXEL REPEAT [16 numbers: initial T, row-major]\n",
                 argv[0]);
    return 2;
  }
  const std::string impl = argv[1];
  if (impl != "pcl" && impl != "verdant") {
    std::fprintf(stderr, "the first argument must be pcl or verdant\n");
    return 2;
  }
  ++argv;
  --argc;
  const double voxel = std::atof(argv[3]);
  const int repeat = std::atoi(argv[4]);
  if (!(voxel > 0) || repeat < 1) {
    std::fprintf(stderr, "bad arguments\n");
    return 2;
  }
  Eigen::Matrix4d initial = Eigen::Matrix4d::Identity();
  if (argc == 21) {
    for (int k = 0; k < 16; ++k) initial(k / 4, k % 4) = std::atof(argv[5 + k]);
  }
  const verdant::PointCloud source_cloud = verdant::io::read_cloud(argv[1]).cloud;
  const verdant::PointCloud target_cloud = verdant::io::read_cloud(argv[2]).cloud;
  const Eigen::Vector3d origin = target_cloud.origin;
  if (impl == "verdant") {
    verdant::registration::PipelineOptions options;
    options.voxel_size_m = voxel;
    options.initial = initial;
    verdant::registration::RegistrationResult r;
    std::vector<double> samples;
    for (int i = 0; i <= repeat; ++i) {  // the first run is the warm-up
      const auto start = std::chrono::steady_clock::now();
      r = verdant::registration::register_clouds(source_cloud, target_cloud, options);
      if (i > 0) samples.push_back(ms(start, std::chrono::steady_clock::now()));
    }
    std::printf("{\"T\": [");
    for (int k = 0; k < 16; ++k) std::printf("%s%.12g", k ? ", " : "", r.T_target_source(k / 4, k % 4));
    std::printf("], \"converged\": %s, \"fitness\": %.6f, \"points\": %zu, \"samples_ms\": [",
                r.converged ? "true" : "false", r.fitness, source_cloud.size());
    for (std::size_t i = 0; i < samples.size(); ++i) std::printf("%s%.4f", i ? ", " : "", samples[i]);
    std::printf("]}\n");
    return 0;
  }
  const Cloud::Ptr source = to_pcl(source_cloud, origin);
  const Cloud::Ptr target = to_pcl(target_cloud, origin);
  // The absolute guess in the target's local frame: T_local = S(-o) T S(+o).
  Eigen::Matrix4d shift = Eigen::Matrix4d::Identity();
  shift.block<3, 1>(0, 3) = -origin;
  const Eigen::Matrix4f guess = (shift * initial * shift.inverse()).cast<float>();

  Eigen::Matrix4f T = Eigen::Matrix4f::Identity();
  bool ndt_converged = false, icp_converged = false;
  double fitness = 0.0;
  std::vector<double> grid_ms, ndt_ms, icp_ms;
  auto run = [&] {
    const auto t0 = std::chrono::steady_clock::now();
    pcl::VoxelGrid<pcl::PointXYZ> grid;
    const float leaf = static_cast<float>(voxel);
    grid.setLeafSize(leaf, leaf, leaf);
    Cloud::Ptr source_small(new Cloud), target_small(new Cloud);
    grid.setInputCloud(source);
    grid.filter(*source_small);
    grid.setInputCloud(target);
    grid.filter(*target_small);
    const auto t1 = std::chrono::steady_clock::now();

    pcl::NormalDistributionsTransform<pcl::PointXYZ, pcl::PointXYZ> ndt;
    ndt.setResolution(static_cast<float>(10.0 * voxel));
    ndt.setMaximumIterations(50);
    ndt.setStepSize(0.1);
    ndt.setTransformationEpsilon(1e-6);
    ndt.setInputSource(source_small);
    ndt.setInputTarget(target_small);
    Cloud coarse;
    ndt.align(coarse, guess);
    ndt_converged = ndt.hasConverged();
    const auto t2 = std::chrono::steady_clock::now();

    pcl::IterativeClosestPoint<pcl::PointXYZ, pcl::PointXYZ> icp;
    pcl::registration::CorrespondenceRejectorTrimmed::Ptr trimmed(
        new pcl::registration::CorrespondenceRejectorTrimmed);
    trimmed->setOverlapRatio(0.95f);
    icp.addCorrespondenceRejector(trimmed);
    icp.setMaximumIterations(20);
    icp.setMaxCorrespondenceDistance(5.0 * voxel);
    icp.setTransformationEpsilon(1e-10);
    icp.setEuclideanFitnessEpsilon(1e-12);
    icp.setInputSource(source_small);
    icp.setInputTarget(target_small);
    Cloud fine;
    icp.align(fine, ndt.getFinalTransformation());
    icp_converged = icp.hasConverged();
    T = icp.getFinalTransformation();
    fitness = icp.getFitnessScore();
    const auto t3 = std::chrono::steady_clock::now();
    grid_ms.push_back(ms(t0, t1));
    ndt_ms.push_back(ms(t1, t2));
    icp_ms.push_back(ms(t2, t3));
  };
  run();  // warm-up
  grid_ms.clear();
  ndt_ms.clear();
  icp_ms.clear();
  std::vector<double> samples;
  for (int i = 0; i < repeat; ++i) {
    const auto start = std::chrono::steady_clock::now();
    run();
    samples.push_back(ms(start, std::chrono::steady_clock::now()));
  }
  const Eigen::Matrix4d absolute = shift.inverse() * T.cast<double>() * shift;
  std::printf("{\"T\": [");
  for (int k = 0; k < 16; ++k) std::printf("%s%.12g", k ? ", " : "", absolute(k / 4, k % 4));
  std::printf("], \"ndt_converged\": %s, \"icp_converged\": %s, \"fitness_score\": %.9g, \"points\": %zu",
              ndt_converged ? "true" : "false", icp_converged ? "true" : "false", fitness, source->size());
  auto list = [](const char* name, const std::vector<double>& v) {
    std::printf(", \"%s\": [", name);
    for (std::size_t i = 0; i < v.size(); ++i) std::printf("%s%.4f", i ? ", " : "", v[i]);
    std::printf("]");
  };
  list("samples_ms", samples);
  list("voxel_grid_ms", grid_ms);
  list("ndt_ms", ndt_ms);
  list("icp_ms", icp_ms);
  std::printf("}\n");
  return 0;
}
