// SPDX-License-Identifier: GPL-3.0-or-later
// Times one reader on a set of files: `verdant_bench_io verdant|pcl REPEAT FILE...`. One sample is
// the time to read every file once. Prints one JSON object: {"reader", "points", "samples_ms"}.
// One untimed pass first warms the page cache, so every reader is measured on files in memory.
#include <pcl/console/print.h>
#include <pcl/io/pcd_io.h>
#include <pcl/io/ply_io.h>
#include <pcl/point_types.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "verdant/io/cloud_io.hpp"

namespace {

bool ends_with(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() &&
         s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

// What a PCL user writes: load into a typed cloud (with colour when the file has it).
std::size_t read_pcl(const std::string& path) {
  pcl::PCLPointCloud2 header_only;
  bool has_color = false;
  if (ends_with(path, ".pcd")) {
    pcl::PCDReader reader;
    reader.readHeader(path, header_only);
  } else {
    pcl::PLYReader reader;
    Eigen::Vector4f origin;
    Eigen::Quaternionf orientation;
    int version = 0, type = 0;
    unsigned int offset = 0;
    reader.readHeader(path, header_only, origin, orientation, version, type, offset);
  }
  for (const auto& f : header_only.fields)
    has_color |= f.name == "rgb" || f.name == "rgba" || f.name == "red";
  int status = 0;
  std::size_t n = 0;
  if (has_color) {
    pcl::PointCloud<pcl::PointXYZRGB> cloud;
    status = ends_with(path, ".pcd") ? pcl::io::loadPCDFile(path, cloud)
                                     : pcl::io::loadPLYFile(path, cloud);
    n = cloud.size();
  } else {
    pcl::PointCloud<pcl::PointXYZ> cloud;
    status = ends_with(path, ".pcd") ? pcl::io::loadPCDFile(path, cloud)
                                     : pcl::io::loadPLYFile(path, cloud);
    n = cloud.size();
  }
  if (status < 0) {
    std::fprintf(stderr, "PCL could not read %s\n", path.c_str());
    std::exit(1);
  }
  return n;
}

std::size_t read_verdant(const std::string& path) {
  return verdant::io::read_cloud(path).cloud.size();
}

}  // namespace

int main(int argc, char** argv) {
  const std::string usage = std::string("usage: ") + argv[0] + " verdant|pcl REPEAT FILE...\n";
  if (argc < 4) {
    std::fputs(usage.c_str(), stderr);
    return 2;
  }
  const std::string reader = argv[1];
  const int repeat = std::atoi(argv[2]);
  const std::vector<std::string> paths(argv + 3, argv + argc);
  if ((reader != "verdant" && reader != "pcl") || repeat < 1) {
    std::fputs(usage.c_str(), stderr);
    return 2;
  }
  pcl::console::setVerbosityLevel(pcl::console::L_ERROR);
  auto read = reader == "pcl" ? read_pcl : read_verdant;
  auto read_all = [&] {
    std::size_t points = 0;
    for (const auto& path : paths) points += read(path);
    return points;
  };
  std::size_t points = 0;
  try {
    points = read_all();  // warm-up
    std::vector<double> samples;
    for (int i = 0; i < repeat; ++i) {
      const auto start = std::chrono::steady_clock::now();
      points = read_all();
      samples.push_back(
          std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
              .count());
    }
    std::printf("{\"reader\": \"%s\", \"points\": %zu, \"samples_ms\": [", reader.c_str(), points);
    for (std::size_t i = 0; i < samples.size(); ++i)
      std::printf("%s%.4f", i ? ", " : "", samples[i]);
    std::printf("]}\n");
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s: %s\n", reader.c_str(), e.what());
    return 1;
  }
  return 0;
}
