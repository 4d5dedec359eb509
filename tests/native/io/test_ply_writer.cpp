// SPDX-License-Identifier: GPL-3.0-or-later
#include <gtest/gtest.h>

#include <filesystem>
#include <random>

#include "support/test_support.hpp"
#include "verdant/common/errors.hpp"
#include "verdant/io/cloud_io.hpp"

namespace verdant::io {
namespace {

using test::TempDir;

PointCloud random_cloud(std::size_t n, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> coord(-50.0f, 50.0f);
  std::uniform_int_distribution<int> byte(0, 255);
  PointCloud cloud;
  // A UTM-like origin that float32 could not hold to the millimetre.
  cloud.origin = {612345.6789012345, 4512345.123456789, 87.125};
  for (std::size_t i = 0; i < n; ++i) {
    cloud.points.emplace_back(coord(rng), coord(rng), coord(rng));
    cloud.normals.push_back(Eigen::Vector3f(coord(rng), coord(rng), coord(rng)).normalized());
    cloud.colors.push_back({static_cast<std::uint8_t>(byte(rng)),
                            static_cast<std::uint8_t>(byte(rng)),
                            static_cast<std::uint8_t>(byte(rng))});
    cloud.intensity.push_back(static_cast<std::uint16_t>(byte(rng) * 257));
    cloud.classification.push_back(static_cast<std::uint8_t>(byte(rng) % 19));
    cloud.return_number.push_back(1);
    cloud.number_of_returns.push_back(static_cast<std::uint8_t>(1 + byte(rng) % 3));
  }
  ScalarField& gps = cloud.add_scalar_field("gps_time");
  for (std::size_t i = 0; i < n; ++i)
    gps.values.push_back(1.0e9 + 0.123456789 * static_cast<double>(i));
  Eigen::Matrix4d pose = Eigen::Matrix4d::Identity();
  pose.block<3, 1>(0, 3) = Eigen::Vector3d(612340.125, 4512350.0625, 95.5);
  pose(0, 1) = 0.25;
  cloud.sensor_pose = pose;
  return cloud;
}

TEST(PlyWriter, RoundTripsExactlyInEveryEncoding) {
  TempDir dir;
  const PointCloud cloud = random_cloud(1000, 7);
  for (const auto encoding :
       {PlyEncoding::kBinaryLittleEndian, PlyEncoding::kBinaryBigEndian, PlyEncoding::kAscii}) {
    PlyWriteOptions options;
    options.encoding = encoding;
    const auto path = dir.file("cloud_" + to_string(encoding) + ".ply");
    write_ply(cloud, path, options);
    const auto back = read_ply(path);
    EXPECT_EQ(back.report.encoding, to_string(encoding));
    EXPECT_EQ(back.cloud.origin, cloud.origin);  // all 17 digits survive
    EXPECT_EQ(back.cloud.points, cloud.points);
    EXPECT_EQ(back.cloud.normals, cloud.normals);
    EXPECT_EQ(back.cloud.colors, cloud.colors);
    EXPECT_EQ(back.cloud.intensity, cloud.intensity);
    EXPECT_EQ(back.cloud.classification, cloud.classification);
    EXPECT_EQ(back.cloud.return_number, cloud.return_number);
    EXPECT_EQ(back.cloud.number_of_returns, cloud.number_of_returns);
    ASSERT_EQ(back.cloud.scalar_fields.size(), 1u);
    EXPECT_EQ(back.cloud.scalar_fields[0].name, "gps_time");
    EXPECT_EQ(back.cloud.scalar_fields[0].values, cloud.scalar_fields[0].values);
    EXPECT_EQ(back.cloud.sensor_pose, cloud.sensor_pose);
    EXPECT_TRUE(back.report.ignored.empty());
  }
}

TEST(PlyWriter, OptionsLeaveAttributesOut) {
  TempDir dir;
  const PointCloud cloud = random_cloud(10, 3);
  PlyWriteOptions options;
  options.write_normals = false;
  options.write_colors = false;
  options.comment = "from a test";
  const auto path = dir.file("xyz.ply");
  write_ply(cloud, path, options);
  const auto text = test::read_file(path);
  EXPECT_NE(text.find("comment from a test\n"), std::string::npos);
  const auto back = read_ply(path).cloud;
  EXPECT_FALSE(back.has_normals());
  EXPECT_FALSE(back.has_colors());
  EXPECT_EQ(back.points, cloud.points);
  options.comment = "two\nlines";
  EXPECT_THROW(write_ply(cloud, dir.file("bad.ply"), options), std::invalid_argument);
}

TEST(PlyWriter, EmptyCloudWritesAValidFile) {
  TempDir dir;
  const auto path = dir.file("empty.ply");
  write_ply(PointCloud{}, path);
  EXPECT_TRUE(read_ply(path).cloud.empty());
}

TEST(PlyWriter, FailuresLeaveNothingHalfWritten) {
  TempDir dir;
  const auto path = dir.write("keep.ply", "previous content");
  PointCloud inconsistent = random_cloud(5, 1);
  inconsistent.colors.pop_back();
  EXPECT_THROW(write_ply(inconsistent, path), std::invalid_argument);
  EXPECT_EQ(test::read_file(path), "previous content");
  EXPECT_THROW(write_ply(random_cloud(5, 1), dir.file("missing/dir/out.ply")), IoError);
  EXPECT_THROW(write_ply(random_cloud(5, 1), dir.path().string()), IoError);
  std::size_t files = 0;
  for ([[maybe_unused]] const auto& entry : std::filesystem::directory_iterator(dir.path()))
    ++files;
  EXPECT_EQ(files, 1u);  // no temporary file left behind
}

TEST(PlyWriter, EncodingNames) {
  EXPECT_EQ(ply_encoding_from_string("binary"), PlyEncoding::kBinaryLittleEndian);
  EXPECT_EQ(ply_encoding_from_string("ascii"), PlyEncoding::kAscii);
  EXPECT_THROW(ply_encoding_from_string("binary_middle_endian"), std::invalid_argument);
}

}  // namespace
}  // namespace verdant::io
