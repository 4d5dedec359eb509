// SPDX-License-Identifier: GPL-3.0-or-later
// Times voxel-grid downsampling and normal estimation, Verdant's and PCL's, on one cloud:
//   verdant_bench_preprocess voxel|normals verdant|pcl FILE PARAM REPEAT
// PARAM is the voxel size (voxel) or k (normals). The cloud is read (by Verdant's reader) and
// converted outside the timed region; PCL runs with the same number of threads (OpenMP).
// Prints one JSON object: {"task", "impl", "input", "output", "samples_ms"}.
#include <omp.h>
#include <pcl/features/normal_3d_omp.h>
#include <pcl/filters/voxel_grid.h>
#include <pcl/point_types.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "verdant/io/cloud_io.hpp"
#include "verdant/preprocess/normals.hpp"
#include "verdant/preprocess/voxel_grid.hpp"

int main(int argc, char** argv) {
  if (argc != 6) {
    std::fprintf(stderr, "usage: %s voxel|normals verdant|pcl FILE PARAM REPEAT\n", argv[0]);
    return 2;
  }
  const std::string task = argv[1], impl = argv[2], path = argv[3];
  const double param = std::atof(argv[4]);
  const int repeat = std::atoi(argv[5]);
  if ((task != "voxel" && task != "normals") || (impl != "verdant" && impl != "pcl") ||
      param <= 0 || repeat < 1) {
    std::fprintf(stderr, "bad arguments\n");
    return 2;
  }
  const verdant::PointCloud cloud = verdant::io::read_cloud(path).cloud;
  pcl::PointCloud<pcl::PointXYZRGB>::Ptr pcl_cloud(new pcl::PointCloud<pcl::PointXYZRGB>);
  if (impl == "pcl") {
    pcl_cloud->resize(cloud.size());
    for (std::size_t i = 0; i < cloud.size(); ++i) {
      auto& p = (*pcl_cloud)[i];
      p.x = cloud.points[i].x();
      p.y = cloud.points[i].y();
      p.z = cloud.points[i].z();
      if (cloud.has_colors()) {
        p.r = cloud.colors[i].r;
        p.g = cloud.colors[i].g;
        p.b = cloud.colors[i].b;
      }
    }
  }
  std::size_t output = 0;
  auto run = [&] {
    if (task == "voxel" && impl == "verdant") {
      verdant::preprocess::VoxelGridOptions options;
      options.voxel_size_m = param;
      output = verdant::preprocess::voxel_grid(cloud, options).cloud.size();
    } else if (task == "voxel") {
      pcl::VoxelGrid<pcl::PointXYZRGB> grid;
      grid.setInputCloud(pcl_cloud);
      grid.setLeafSize(static_cast<float>(param), static_cast<float>(param),
                       static_cast<float>(param));
      pcl::PointCloud<pcl::PointXYZRGB> out;
      grid.filter(out);
      output = out.size();
    } else if (impl == "verdant") {
      verdant::PointCloud copy = cloud;
      verdant::preprocess::NormalOptions options;
      options.k_neighbours = static_cast<std::size_t>(param);
      options.orientation = verdant::preprocess::NormalOrientation::kNone;
      output = verdant::preprocess::estimate_normals(copy, options).estimated;
    } else {
      pcl::NormalEstimationOMP<pcl::PointXYZRGB, pcl::Normal> estimation(omp_get_max_threads());
      estimation.setInputCloud(pcl_cloud);
      estimation.setKSearch(static_cast<int>(param));
      pcl::PointCloud<pcl::Normal> normals;
      estimation.compute(normals);
      output = normals.size();
    }
  };
  run();  // warm-up
  std::vector<double> samples;
  for (int i = 0; i < repeat; ++i) {
    const auto start = std::chrono::steady_clock::now();
    run();
    samples.push_back(
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
            .count());
  }
  std::printf(
      "{\"task\": \"%s\", \"impl\": \"%s\", \"input\": %zu, \"output\": %zu, \"samples_ms\": [",
      task.c_str(), impl.c_str(), cloud.size(), output);
  for (std::size_t i = 0; i < samples.size(); ++i) std::printf("%s%.4f", i ? ", " : "", samples[i]);
  std::printf("]}\n");
  return 0;
}
