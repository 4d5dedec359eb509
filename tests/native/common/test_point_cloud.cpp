// SPDX-License-Identifier: GPL-3.0-or-later
#include "verdant/common/point_cloud.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <vector>

namespace verdant {
namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
constexpr float kInf = std::numeric_limits<float>::infinity();

TEST(PointCloud, BoundsAddTheFloat64Origin) {
  PointCloud cloud;
  cloud.origin = {500000.0, 3500000.0, 12.5};
  cloud.points = {{0.25f, -1.0f, 0.0f}, {2.0f, 3.0f, -0.5f}};
  const Bounds b = cloud.bounds();
  EXPECT_DOUBLE_EQ(b.min.x(), 500000.25);
  EXPECT_DOUBLE_EQ(b.min.y(), 3499999.0);
  EXPECT_DOUBLE_EQ(b.min.z(), 12.0);
  EXPECT_DOUBLE_EQ(b.max.x(), 500002.0);
  EXPECT_DOUBLE_EQ(b.max.y(), 3500003.0);
  EXPECT_DOUBLE_EQ(b.max.z(), 12.5);
}

TEST(PointCloud, EmptyCloudHasNoBounds) {
  PointCloud cloud;
  EXPECT_THROW(cloud.bounds(), std::invalid_argument);
}

TEST(PointBox, MatchesASerialPassAndFlagsNonFinitePoints) {
  // Known answer, then many points over the parts of the pass: the box of PointCloud::bounds.
  const std::vector<Eigen::Vector3f> few = {{1, -2, 3}, {-4, 5, 0.5f}, {2, 2, -6}};
  const PointBox small = point_box(few.data(), few.size());
  EXPECT_TRUE(small.finite);
  EXPECT_EQ(small.lo, Eigen::Vector3f(-4, -2, -6));
  EXPECT_EQ(small.hi, Eigen::Vector3f(2, 5, 3));
  PointCloud cloud;
  for (int i = 0; i < 100003; ++i) {
    cloud.points.emplace_back(std::sin(0.37f * static_cast<float>(i)) * static_cast<float>(i % 97),
                              std::cos(0.11f * static_cast<float>(i)),
                              1e-3f * static_cast<float>(i));
  }
  const PointBox box = point_box(cloud.points.data(), cloud.size());
  const Bounds b = cloud.bounds();
  EXPECT_TRUE(box.finite);
  EXPECT_EQ(box.lo.cast<double>(), b.min);
  EXPECT_EQ(box.hi.cast<double>(), b.max);
  // One bad coordinate anywhere, or an infinite one, clears `finite`.
  for (const float bad : {kNaN, kInf, -kInf}) {
    std::vector<Eigen::Vector3f> points(cloud.points.begin(), cloud.points.end());
    points[77777].y() = bad;
    EXPECT_FALSE(point_box(points.data(), points.size()).finite) << bad;
  }
  // No points: a zero box, nothing non-finite.
  const PointBox none = point_box(nullptr, 0);
  EXPECT_TRUE(none.finite);
  EXPECT_EQ(none.lo, Eigen::Vector3f::Zero());
}

TEST(PointCloud, MismatchedAttributesAreRejected) {
  PointCloud cloud;
  cloud.points = {{0, 0, 0}, {1, 1, 1}};
  cloud.colors = {{1, 2, 3}};
  EXPECT_THROW(cloud.check_consistent(), std::invalid_argument);
  cloud.colors.clear();
  cloud.normals = {{0, 0, 1}};
  EXPECT_THROW(cloud.check_consistent(), std::invalid_argument);
  cloud.normals.clear();
  cloud.origin.x() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(cloud.check_consistent(), std::invalid_argument);
}

TEST(RemoveNonFinite, DropsPointsAndKeepsAttributesAligned) {
  PointCloud cloud;
  cloud.points = {{0, 0, 0}, {kNaN, 0, 0}, {1, 1, 1}, {0, kInf, 0}, {2, 2, 2}};
  cloud.colors = {{1, 1, 1}, {2, 2, 2}, {3, 3, 3}, {4, 4, 4}, {5, 5, 5}};
  cloud.normals = {{0, 0, 1}, {0, 0, 1}, {kNaN, 0, 0}, {0, 0, 1}, {1, 0, 0}};
  const auto report = remove_non_finite(cloud);
  EXPECT_EQ(report.removed_points, 2u);
  EXPECT_EQ(report.cleared_normals, 1u);
  ASSERT_EQ(cloud.size(), 3u);
  EXPECT_EQ(cloud.colors[0], (Rgb8{1, 1, 1}));
  EXPECT_EQ(cloud.colors[1], (Rgb8{3, 3, 3}));
  EXPECT_EQ(cloud.colors[2], (Rgb8{5, 5, 5}));
  EXPECT_EQ(cloud.points[2], Eigen::Vector3f(2, 2, 2));
  EXPECT_EQ(cloud.normals[1], Eigen::Vector3f::Zero());  // unknown, not NaN
  EXPECT_EQ(cloud.normals[2], Eigen::Vector3f(1, 0, 0));
}

TEST(PointCloud, SelectKeepsEveryAttributeAligned) {
  PointCloud cloud;
  cloud.points = {{0, 0, 0}, {1, 1, 1}, {2, 2, 2}, {3, 3, 3}};
  cloud.intensity = {10, 11, 12, 13};
  cloud.classification = {1, 2, 1, 2};
  cloud.add_scalar_field("t").values = {0.5, 1.5, 2.5, 3.5};
  cloud.select({1, 3});
  EXPECT_EQ(cloud.points, (Buffer<Eigen::Vector3f>{{1, 1, 1}, {3, 3, 3}}));
  EXPECT_EQ(cloud.intensity, (Buffer<std::uint16_t>{11, 13}));
  EXPECT_EQ(cloud.classification, (Buffer<std::uint8_t>{2, 2}));
  EXPECT_EQ(cloud.scalar_field("t")->values, (Buffer<double>{1.5, 3.5}));
  EXPECT_THROW(cloud.select({1, 0}), std::invalid_argument);
  EXPECT_THROW(cloud.select({5}), std::invalid_argument);
  EXPECT_THROW(cloud.add_scalar_field("t"), std::invalid_argument);
}

TEST(PointCloud, ScalarFieldsMustMatchThePointCount) {
  PointCloud cloud;
  cloud.points = {{0, 0, 0}, {1, 1, 1}};
  cloud.add_scalar_field("empty");
  EXPECT_THROW(cloud.check_consistent(), std::invalid_argument);
  cloud.scalar_fields[0].values = {1.0, 2.0};
  EXPECT_NO_THROW(cloud.check_consistent());
  cloud.intensity = {1};
  EXPECT_THROW(cloud.check_consistent(), std::invalid_argument);
}

TEST(RemoveNonFinite, AllNaNLeavesAnEmptyCloud) {
  PointCloud cloud;
  cloud.points.assign(100, Eigen::Vector3f(kNaN, kNaN, kNaN));
  EXPECT_EQ(remove_non_finite(cloud).removed_points, 100u);
  EXPECT_TRUE(cloud.empty());
}

TEST(RemoveNonFinite, CleanCloudIsUnchanged) {
  PointCloud cloud;
  cloud.points = {{0, 0, 0}, {1, 2, 3}, {-4, 5, 6}};
  const PointCloud before = cloud;
  EXPECT_EQ(remove_non_finite(cloud).removed_points, 0u);
  EXPECT_EQ(cloud.points, before.points);
}

}  // namespace
}  // namespace verdant

namespace verdant {
namespace {

Eigen::Matrix4d turn_and_shift(double degrees, const Eigen::Vector3d& t) {
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T.block<3, 3>(0, 0) = Eigen::AngleAxisd(degrees * M_PI / 180.0, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  T.block<3, 1>(0, 3) = t;
  return T;
}

TEST(TransformCloud, KnownAnswerInSurveyCoordinates) {
  PointCloud cloud;
  cloud.origin = Eigen::Vector3d(500000.0, 4000000.0, 100.0);
  cloud.points = {{1.0f, 2.0f, 3.0f}, {-4.0f, 0.5f, 0.25f}};
  cloud.normals = {{0.0f, 0.0f, 1.0f}, {1.0f, 0.0f, 0.0f}};
  const Eigen::Matrix4d T = turn_and_shift(30.0, {10.0, -20.0, 5.0});
  PointCloud moved = cloud;
  transform_cloud(moved, T);
  EXPECT_LT((moved.origin - (T.block<3, 3>(0, 0) * cloud.origin + T.block<3, 1>(0, 3))).norm(), 1e-6);
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    const Eigen::Vector3d a = cloud.origin + cloud.points[i].cast<double>();
    const Eigen::Vector3d expected = T.block<3, 3>(0, 0) * a + T.block<3, 1>(0, 3);
    EXPECT_LT((moved.origin + moved.points[i].cast<double>() - expected).norm(), 1e-5);
    EXPECT_LT((moved.normals[i].cast<double>() - T.block<3, 3>(0, 0) * cloud.normals[i].cast<double>()).norm(), 1e-6);
  }
}

TEST(TransformCloud, InverseRestoresTheCloud) {
  PointCloud cloud;
  for (int i = 0; i < 100; ++i) cloud.points.emplace_back(0.1f * i, std::sin(0.1f * i), 0.01f * i * i);
  cloud.sensor_pose = Eigen::Matrix4d::Identity();
  const Eigen::Matrix4d T = turn_and_shift(45.0, {1.0, 2.0, 3.0});
  PointCloud moved = cloud;
  transform_cloud(moved, T);
  transform_cloud(moved, T.inverse());
  for (std::size_t i = 0; i < cloud.size(); ++i) EXPECT_LT((moved.points[i] - cloud.points[i]).norm(), 1e-5f);
  EXPECT_LT((*moved.sensor_pose - Eigen::Matrix4d::Identity()).norm(), 1e-12);
}

TEST(TransformCloud, RejectsAScaleOrShear) {
  PointCloud cloud;
  cloud.points = {{1.0f, 0.0f, 0.0f}};
  Eigen::Matrix4d scale = Eigen::Matrix4d::Identity();
  scale(0, 0) = 2.0;
  EXPECT_THROW(transform_cloud(cloud, scale), std::invalid_argument);
  Eigen::Matrix4d nan = Eigen::Matrix4d::Identity();
  nan(0, 3) = std::nan("");
  EXPECT_THROW(transform_cloud(cloud, nan), std::invalid_argument);
}

TEST(MergeClouds, KeepsSharedAttributesAndOrigins) {
  PointCloud a, b, empty;
  a.origin = Eigen::Vector3d(1000.0, 0.0, 0.0);
  a.points = {{1.0f, 0.0f, 0.0f}};
  a.colors = {{255, 0, 0}};
  a.intensity = {7};
  b.origin = Eigen::Vector3d(1010.0, 0.0, 0.0);
  b.points = {{0.0f, 1.0f, 0.0f}, {0.0f, 2.0f, 0.0f}};
  b.colors = {{0, 255, 0}, {0, 0, 255}};
  std::vector<std::string> dropped;
  const PointCloud m = merge_clouds({&a, &empty, &b}, &dropped);
  ASSERT_EQ(m.size(), 3u);
  EXPECT_EQ(m.origin, a.origin);
  EXPECT_EQ(m.points[1], Eigen::Vector3f(10.0f, 1.0f, 0.0f));
  ASSERT_EQ(m.colors.size(), 3u);
  EXPECT_EQ(m.colors[2].b, 255);
  EXPECT_TRUE(m.intensity.empty());
  EXPECT_EQ(dropped, std::vector<std::string>{"intensity"});
  EXPECT_TRUE(merge_clouds({}).empty());
}

}  // namespace
}  // namespace verdant
