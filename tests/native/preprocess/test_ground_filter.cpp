// SPDX-License-Identifier: GPL-3.0-or-later
#include "verdant/preprocess/ground_filter.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "support/test_support.hpp"
#include "verdant/io/cloud_io.hpp"

namespace verdant::preprocess {
namespace {

// Rolling terrain with a 12 x 8 m building (6 m tall) and two trees: every point's truth known.
struct Scene {
  PointCloud cloud;
  std::vector<std::uint8_t> truth;
};

Scene synthetic_site(unsigned seed) {
  Scene s;
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0.0f, 80.0f);
  std::normal_distribution<float> noise(0.0f, 0.03f);
  auto terrain = [](float x, float y) { return 0.05f * x + 1.5f * std::sin(y / 12.0f); };
  for (int i = 0; i < 60000; ++i) {
    const float x = u(rng), y = u(rng);
    float z = terrain(x, y) + noise(rng);
    bool ground = true;
    if (x > 30 && x < 42 && y > 30 && y < 38) {
      z = terrain(36, 34) + 6.0f + noise(rng);  // flat roof
      ground = false;
    }
    for (const auto& [cx, cy, r] :
         {std::tuple{15.0f, 60.0f, 4.0f}, std::tuple{60.0f, 15.0f, 3.0f}}) {
      const float d2 = (x - cx) * (x - cx) + (y - cy) * (y - cy);
      if (d2 < r * r && i % 5 != 0) {  // one beam in five reaches the ground through the crown
        z = terrain(cx, cy) + 4.0f + 3.0f * std::sqrt(1.0f - d2 / (r * r)) + noise(rng);
        ground = false;
      }
    }
    s.cloud.points.emplace_back(x, y, z);
    s.truth.push_back(ground ? 1 : 0);
  }
  return s;
}

TEST(GroundFilter, SyntheticSiteKnownAnswer) {
  const Scene s = synthetic_site(1);
  const auto r = ground_filter(s.cloud);
  std::size_t tp = 0, tn = 0, ground = 0;
  for (std::size_t i = 0; i < s.truth.size(); ++i) {
    ground += s.truth[i];
    tp += s.truth[i] && r.ground[i];
    tn += !s.truth[i] && !r.ground[i];
  }
  const double ground_recall = static_cast<double>(tp) / static_cast<double>(ground);
  const double object_recall =
      static_cast<double>(tn) / static_cast<double>(s.truth.size() - ground);
  EXPECT_GT(ground_recall, 0.98);
  EXPECT_GT(object_recall, 0.98);
  EXPECT_EQ(r.ground_points + r.non_ground_points, s.cloud.size());
  EXPECT_EQ(r.dem.size(), r.width * r.height);
}

TEST(GroundFilter, ShiftedCloudGivesTheSameLabels) {
  Scene s = synthetic_site(2);
  const auto a = ground_filter(s.cloud);
  s.cloud.origin = {612000.0, 5012000.0, 300.0};  // survey coordinates: the labels must not move
  const auto b = ground_filter(s.cloud);
  EXPECT_EQ(a.ground, b.ground);
  EXPECT_DOUBLE_EQ(b.grid_origin.x() - a.grid_origin.x(), 612000.0);
}

TEST(GroundFilter, DegenerateInputs) {
  EXPECT_TRUE(ground_filter(PointCloud{}).ground.empty());
  PointCloud flat;
  for (int i = 0; i < 20; ++i)
    for (int j = 0; j < 20; ++j)
      flat.points.emplace_back(0.5f * static_cast<float>(i), 0.5f * static_cast<float>(j), 0.0f);
  const auto r = ground_filter(flat);
  EXPECT_EQ(r.ground_points, flat.size());  // a bare plane is all ground
  PointCloud one;
  one.points = {{1, 2, 3}};
  EXPECT_EQ(ground_filter(one).ground_points, 1u);
  GroundFilterOptions bad;
  bad.cell_m = 0;
  EXPECT_THROW(ground_filter(flat, bad), std::invalid_argument);
  GroundFilterOptions tiny;
  tiny.cell_m = 1e-4;  // 10^10 cells for a 10 m site
  EXPECT_THROW(ground_filter(flat, tiny), std::invalid_argument);
}

// Real LiDAR. The file's ground class (2) is the reference for ground points; for the rest the
// reference is "more than 0.5 m above the file's own ground", because class 1 in these files also
// holds ground points that their producers left unclassified (see BENCHMARK.md).
void expect_real_site(const std::string& path, double to_metres, double min_object_recall) {
  PointCloud cloud = io::read_las(path).cloud;
  scale_coordinates(cloud, Eigen::Vector3d::Constant(to_metres));
  const auto r = ground_filter(cloud);
  std::size_t ground = 0, ground_hit = 0;
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    if (cloud.classification[i] == asprs::kGround) {
      ++ground;
      ground_hit += r.ground[i];
    }
  }
  EXPECT_GT(static_cast<double>(ground_hit) / static_cast<double>(ground), 0.99) << path;
  // Objects: points above the file's ground surface, judged on the DEM of the file's own ground
  // points (their highest neighbour within a 2 m cell).
  std::size_t objects = 0, objects_hit = 0;
  const double cell = 2.0;
  const Bounds b = cloud.bounds();
  const auto w = static_cast<std::size_t>((b.max.x() - b.min.x()) / cell) + 1;
  const auto h = static_cast<std::size_t>((b.max.y() - b.min.y()) / cell) + 1;
  std::vector<float> top(w * h, -1e30f);
  auto index = [&](const Eigen::Vector3f& p) {
    return static_cast<std::size_t>((p.y() + cloud.origin.y() - b.min.y()) / cell) * w +
           static_cast<std::size_t>((p.x() + cloud.origin.x() - b.min.x()) / cell);
  };
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    if (cloud.classification[i] == asprs::kGround) {
      top[index(cloud.points[i])] = std::max(top[index(cloud.points[i])], cloud.points[i].z());
    }
  }
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    const float ground_top = top[index(cloud.points[i])];
    if (cloud.classification[i] != asprs::kGround && ground_top > -1e29f &&
        cloud.points[i].z() > ground_top + 0.5f) {
      ++objects;
      objects_hit += !r.ground[i];
    }
  }
  ASSERT_GT(objects, 1000u);
  EXPECT_GT(static_cast<double>(objects_hit) / static_cast<double>(objects), min_object_recall)
      << path;
}

TEST(GroundFilterRealData, AutzenPark) {
  VERDANT_SHARED_FILE(path, "pdal-autzen/autzen_trim.las");
  expect_real_site(path, 0.3048, 0.85);
}

TEST(GroundFilterRealData, TopographyWithRelief) {
  VERDANT_SHARED_FILE(path, "lidr-extdata/Topography.las");
  expect_real_site(path, 1.0, 0.85);
}

}  // namespace
}  // namespace verdant::preprocess
