// SPDX-License-Identifier: GPL-3.0-or-later
#include "verdant/preprocess/normals.hpp"

#include <gtest/gtest.h>
#include <pcl/features/normal_3d.h>
#include <pcl/point_types.h>

#include <cmath>
#include <random>

#include "support/test_support.hpp"
#include "verdant/io/cloud_io.hpp"

namespace verdant::preprocess {
namespace {

NormalOptions oriented(NormalOrientation orientation, std::size_t k = 16) {
  NormalOptions options;
  options.orientation = orientation;
  options.k_neighbours = k;
  return options;
}

PointCloud noisy_plane(std::size_t n, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  std::normal_distribution<float> noise(0.0f, 0.001f);
  PointCloud cloud;
  for (std::size_t i = 0; i < n; ++i) cloud.points.emplace_back(u(rng), u(rng), noise(rng));
  return cloud;
}

PointCloud sphere(std::size_t n, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> g(0.0f, 1.0f);
  PointCloud cloud;
  for (std::size_t i = 0; i < n; ++i) {
    cloud.points.push_back(Eigen::Vector3f(g(rng), g(rng), g(rng)).normalized() * 2.0f);
  }
  return cloud;
}

TEST(Normals, PlaneFacesUp) {
  PointCloud cloud = noisy_plane(5000, 1);
  const auto r = estimate_normals(cloud, oriented(NormalOrientation::kUp));
  EXPECT_EQ(r.estimated, 5000u);
  EXPECT_EQ(r.orientation, "up");
  for (const auto& n : cloud.normals) EXPECT_GT(n.z(), 0.99f);
}

TEST(Normals, TowardTheSensor) {
  PointCloud cloud = noisy_plane(2000, 2);
  cloud.origin = {500000.0, 4000000.0, 10.0};
  Eigen::Matrix4d pose = Eigen::Matrix4d::Identity();
  pose.block<3, 1>(0, 3) = cloud.origin + Eigen::Vector3d(0, 0, -5);  // below the plane
  cloud.sensor_pose = pose;
  const auto r = estimate_normals(cloud, oriented(NormalOrientation::kAuto));
  EXPECT_EQ(r.orientation, "sensor");
  for (const auto& n : cloud.normals) EXPECT_LT(n.z(), -0.99f);
}

TEST(Normals, PropagationOrientsASphereOutward) {
  PointCloud cloud = sphere(20000, 3);
  // Random signs first, so propagation has to do the work.
  estimate_normals(cloud, oriented(NormalOrientation::kNone));
  const auto r = estimate_normals(cloud, oriented(NormalOrientation::kPropagate));
  EXPECT_EQ(r.orientation, "propagate");
  EXPECT_EQ(r.components, 1u);
  std::size_t outward = 0;
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    outward += cloud.normals[i].dot(cloud.points[i]) > 0.0f ? 1 : 0;
    EXPECT_GT(std::abs(cloud.normals[i].dot(cloud.points[i].normalized())), 0.95f);
  }
  EXPECT_EQ(outward, cloud.size());
}

TEST(Normals, PapersQueryPointCentreAgreesOnAPlane) {
  PointCloud a = noisy_plane(3000, 4), b = a;
  estimate_normals(a, oriented(NormalOrientation::kUp));
  NormalOptions paper = oriented(NormalOrientation::kUp);
  paper.centre = PcaCentre::kQueryPoint;  // Eq. 7 as printed: centred on p0
  paper.store_curvature = true;
  estimate_normals(b, paper);
  for (std::size_t i = 0; i < a.size(); ++i) EXPECT_GT(a.normals[i].dot(b.normals[i]), 0.99f);
  ASSERT_NE(b.scalar_field("curvature"), nullptr);
  EXPECT_LT(b.scalar_field("curvature")->values[0], 0.01);  // flat
}

TEST(Normals, DegenerateInputs) {
  PointCloud empty;
  EXPECT_EQ(estimate_normals(empty, oriented(NormalOrientation::kUp)).estimated, 0u);
  PointCloud two;
  two.points = {{0, 0, 0}, {1, 0, 0}};
  const auto r2 = estimate_normals(two, oriented(NormalOrientation::kUp));
  EXPECT_EQ(r2.degenerate, 2u);
  EXPECT_EQ(two.normals[0], Eigen::Vector3f::Zero());
  PointCloud line;
  for (int i = 0; i < 50; ++i) line.points.emplace_back(0.1f * static_cast<float>(i), 0.0f, 0.0f);
  EXPECT_EQ(estimate_normals(line, oriented(NormalOrientation::kUp)).degenerate, 50u);
  PointCloud plane = noisy_plane(100, 5);
  EXPECT_THROW(estimate_normals(plane, oriented(NormalOrientation::kUp, 2)), std::invalid_argument);
  EXPECT_THROW(estimate_normals(plane, oriented(NormalOrientation::kTowardSensor)),
               std::invalid_argument);
  NormalOptions sideways = oriented(NormalOrientation::kUp);
  sideways.up = Eigen::Vector3d::Zero();
  EXPECT_THROW(estimate_normals(plane, sideways), std::invalid_argument);
}

TEST(NormalsRealData, BunnyAgreesWithPcl) {
  VERDANT_SHARED_FILE(path, "stanford-bunny-scans/bun000.ply");
  PointCloud cloud = io::read_ply(path).cloud;
  estimate_normals(cloud, oriented(NormalOrientation::kNone, 16));
  pcl::PointCloud<pcl::PointXYZ>::Ptr reference(new pcl::PointCloud<pcl::PointXYZ>);
  for (const auto& p : cloud.points) reference->push_back({p.x(), p.y(), p.z()});
  pcl::NormalEstimation<pcl::PointXYZ, pcl::Normal> estimation;
  estimation.setInputCloud(reference);
  estimation.setKSearch(16);
  pcl::PointCloud<pcl::Normal> normals;
  estimation.compute(normals);
  std::size_t agree = 0;
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    const Eigen::Vector3f theirs(normals[i].normal_x, normals[i].normal_y, normals[i].normal_z);
    agree += std::abs(theirs.dot(cloud.normals[i])) > 0.99f ? 1 : 0;
  }
  // Ties among equidistant neighbours may differ; all but a sliver must agree.
  EXPECT_GT(static_cast<double>(agree) / static_cast<double>(cloud.size()), 0.99);
}

}  // namespace
}  // namespace verdant::preprocess
