// SPDX-License-Identifier: GPL-3.0-or-later
#include "verdant/preprocess/filters.hpp"

#include <gtest/gtest.h>
#include <pcl/filters/statistical_outlier_removal.h>
#include <pcl/point_types.h>

#include <random>

#include "support/test_support.hpp"
#include "verdant/io/cloud_io.hpp"

namespace verdant::preprocess {
namespace {

PointCloud grid_with_outliers() {
  PointCloud cloud;
  for (int i = 0; i < 50; ++i)
    for (int j = 0; j < 50; ++j)
      cloud.points.emplace_back(0.1f * static_cast<float>(i), 0.1f * static_cast<float>(j), 0.0f);
  cloud.points.emplace_back(2.5f, 2.5f, 3.0f);   // far above the grid
  cloud.points.emplace_back(-4.0f, 1.0f, 0.0f);  // far beside it
  return cloud;
}

TEST(StatisticalOutliers, RemovesTheIsolatedPoints) {
  const PointCloud cloud = grid_with_outliers();
  const auto r = statistical_outliers(cloud);
  EXPECT_EQ(r.removed, 2u);
  EXPECT_FALSE(r.keep[2500]);
  EXPECT_FALSE(r.keep[2501]);
  PointCloud filtered = cloud;
  apply_mask(filtered, r.keep);
  EXPECT_EQ(filtered.size(), 2500u);
}

TEST(StatisticalOutliers, DegenerateInputs) {
  PointCloud few;
  few.points = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  EXPECT_EQ(statistical_outliers(few).kept, 3u);  // too few points to judge: all kept
  StatisticalOutlierOptions bad;
  bad.std_ratio = -1;
  EXPECT_THROW(statistical_outliers(few, bad), std::invalid_argument);
  EXPECT_THROW(apply_mask(few, {1, 0}), std::invalid_argument);
}

TEST(RadiusOutliers, KeepsDenseAndDropsSparse) {
  const PointCloud cloud = grid_with_outliers();
  RadiusOutlierOptions options;
  options.radius_m = 0.15;
  options.min_neighbours = 3;
  const auto r = radius_outliers(cloud, options);
  EXPECT_EQ(r.removed, 2u);
  options.radius_m = 0;
  EXPECT_THROW(radius_outliers(cloud, options), std::invalid_argument);
}

TEST(Crop, BoxAndPolygonInAbsoluteCoordinates) {
  PointCloud cloud;
  cloud.origin = {600000.0, 5000000.0, 100.0};
  for (int i = 0; i < 10; ++i) {
    cloud.points.emplace_back(static_cast<float>(i), 0.0f, static_cast<float>(i));
  }
  const auto box = crop_box(cloud, {{600002.0, -1e9, 100.0}, {600005.0, 1e9, 104.0}});
  EXPECT_EQ(box.kept, 3u);  // x = 2, 3, 4 (z 102..104 limits x <= 4)
  const double x0 = 600000.0, y0 = 5000000.0;
  CropPolygon area;
  area.rings = {{{x0 + 0.5, y0 - 1}, {x0 + 6.5, y0 - 1}, {x0 + 6.5, y0 + 1}, {x0 + 0.5, y0 + 1}}};
  EXPECT_EQ(crop_polygon(cloud, area).kept, 6u);  // x = 1..6
  area.rings.push_back(
      {{x0 + 2.5, y0 - 0.5}, {x0 + 4.5, y0 - 0.5}, {x0 + 4.5, y0 + 0.5}, {x0 + 2.5, y0 + 0.5}});
  EXPECT_EQ(crop_polygon(cloud, area).kept, 4u);  // the hole takes x = 3 and 4
  area.z_max = 103.5;
  EXPECT_EQ(crop_polygon(cloud, area).kept, 2u);  // x = 1 and 2
  EXPECT_THROW(crop_polygon(cloud, CropPolygon{}), std::invalid_argument);
  EXPECT_THROW(crop_box(cloud, {{1, 1, 1}, {0, 0, 0}}), std::invalid_argument);
}

TEST(StatisticalOutliersRealData, AgreesWithPclOnAKinectFrame) {
  VERDANT_SHARED_FILE(path, "pcl-test/table_scene_mug_stereo_textured.pcd");
  const PointCloud cloud = io::read_pcd(path).cloud;
  const auto ours = statistical_outliers(cloud, {20, 1.0});
  pcl::PointCloud<pcl::PointXYZ>::Ptr input(new pcl::PointCloud<pcl::PointXYZ>);
  for (const auto& p : cloud.points) input->push_back({p.x(), p.y(), p.z()});
  pcl::StatisticalOutlierRemoval<pcl::PointXYZ> sor;
  sor.setInputCloud(input);
  sor.setMeanK(20);
  sor.setStddevMulThresh(1.0);
  pcl::PointCloud<pcl::PointXYZ> kept;
  sor.filter(kept);
  // Both keep the same points, up to neighbours tied at equal distance.
  EXPECT_NEAR(static_cast<double>(ours.kept), static_cast<double>(kept.size()),
              0.001 * static_cast<double>(cloud.size()));
}

}  // namespace
}  // namespace verdant::preprocess
