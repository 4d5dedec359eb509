// SPDX-License-Identifier: GPL-3.0-or-later
#include "verdant/io/rgbd.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "support/test_support.hpp"
#include "verdant/common/errors.hpp"
#include "verdant/io/cloud_io.hpp"

namespace verdant::io {
namespace {

Image depth_image(int w, int h, std::uint16_t value) {
  Image image;
  image.width = w;
  image.height = h;
  image.channels = 1;
  image.bits = 16;
  image.data16.assign(static_cast<std::size_t>(w) * static_cast<std::size_t>(h), value);
  return image;
}

RgbdCalibration pinhole(int w, int h) {
  RgbdCalibration c;
  c.depth.width = w;
  c.depth.height = h;
  c.depth.fx = c.depth.fy = 100.0;
  c.depth.cx = (w - 1) / 2.0;
  c.depth.cy = (h - 1) / 2.0;
  c.depth_unit_m = 0.001;
  return c;
}

TEST(Rgbd, PlaneKnownAnswer) {
  const Image depth = depth_image(40, 30, 2000);  // 2 m everywhere
  const auto r = depth_to_cloud(depth, nullptr, pinhole(40, 30));
  ASSERT_EQ(r.valid, 1200u);
  for (std::size_t i = 0; i < r.cloud.size(); ++i) {
    const int u = static_cast<int>(i % 40), v = static_cast<int>(i / 40);
    EXPECT_FLOAT_EQ(r.cloud.points[i].z(), 2.0f);
    EXPECT_NEAR(r.cloud.points[i].x(), (u - 19.5) * 2.0 / 100.0, 1e-6);
    EXPECT_NEAR(r.cloud.points[i].y(), (v - 14.5) * 2.0 / 100.0, 1e-6);
  }
  ASSERT_TRUE(r.cloud.sensor_pose.has_value());
  EXPECT_TRUE(r.cloud.sensor_pose->isIdentity());
}

TEST(Rgbd, RangeAndFlyingPixels) {
  Image depth = depth_image(20, 10, 1000);
  for (int v = 0; v < 10; ++v)
    for (int u = 10; u < 20; ++u) depth.data16[static_cast<std::size_t>(v * 20 + u)] = 3000;  // a step
  depth.data16[0] = 0;      // no reading
  depth.data16[1] = 50;     // 5 cm: nearer than the range
  const auto r = depth_to_cloud(depth, nullptr, pinhole(20, 10));
  EXPECT_EQ(r.no_depth, 1u);
  EXPECT_EQ(r.out_of_range, 1u);
  // Both columns beside the step jump by 2 m; the pixels next to the near pixel jump too.
  EXPECT_EQ(r.edge_rejected, 20u + 2u);
  RgbdOptions keep;
  keep.edge_jump_ratio = 0.0;
  EXPECT_EQ(depth_to_cloud(depth, nullptr, pinhole(20, 10), keep).valid, 198u);
}

TEST(Rgbd, DistortedLensInvertsTheForwardModel) {
  RgbdCalibration c = pinhole(64, 48);
  c.depth.distortion = {0.12, -0.2, 0.001, -0.0005, 0.05, 0.0, 0.0, 0.0};
  const auto r = depth_to_cloud(depth_image(64, 48, 1500), nullptr, c);
  ASSERT_EQ(r.valid, 64u * 48u);
  for (std::size_t i = 0; i < r.cloud.size(); i += 97) {
    // Re-project with the forward model: it must land on the pixel that made the point.
    const Eigen::Vector3f& p = r.cloud.points[i];
    const double x = p.x() / p.z(), y = p.y() / p.z();
    const auto& d = c.depth.distortion;
    const double r2 = x * x + y * y;
    const double radial = 1 + d[0] * r2 + d[1] * r2 * r2 + d[4] * r2 * r2 * r2;
    const double xd = x * radial + 2 * d[2] * x * y + d[3] * (r2 + 2 * x * x);
    const double yd = y * radial + d[2] * (r2 + 2 * y * y) + 2 * d[3] * x * y;
    EXPECT_NEAR(c.depth.fx * xd + c.depth.cx, static_cast<double>(i % 64), 1e-4);
    EXPECT_NEAR(c.depth.fy * yd + c.depth.cy, static_cast<double>(i / 64), 1e-4);
  }
}

TEST(Rgbd, ColourFromASeparateCamera) {
  RgbdCalibration c = pinhole(40, 30);
  CameraIntrinsics colour = c.depth;
  c.color = colour;
  c.T_color_depth(0, 3) = -0.2;  // the colour camera sits 20 cm to the right
  Image rgb;
  rgb.width = 40;
  rgb.height = 30;
  rgb.channels = 3;
  for (int v = 0; v < 30; ++v)
    for (int u = 0; u < 40; ++u)
      for (std::uint8_t ch : {static_cast<std::uint8_t>(u < 20 ? 255 : 0), std::uint8_t{0},
                              static_cast<std::uint8_t>(u < 20 ? 0 : 255)}) {
        rgb.data8.push_back(ch);
      }
  const auto r = depth_to_cloud(depth_image(40, 30, 2000), &rgb, c);
  // x_colour = x - 0.2 at 2 m: a shift of 10 pixels to the left in the colour image, so depth
  // columns >= 30 see the colour image's right half, and columns < 10 fall outside it.
  EXPECT_EQ(r.uncoloured, 10u * 30u);
  ASSERT_EQ(r.cloud.size(), 30u * 30u);
  EXPECT_EQ(r.cloud.colors[0], (Rgb8{255, 0, 0}));    // depth column 10 -> colour column 0
  EXPECT_EQ(r.cloud.colors[29], (Rgb8{0, 0, 255}));   // depth column 39 -> colour column 29
}

TEST(Rgbd, AzureKinectModeSpecificIntrinsics) {
  const std::string json = R"({"CalibrationInformation": {"Cameras": [
    {"Intrinsics": {"ModelParameterCount": 14, "ModelParameters": [0.5, 0.5, 0.49, 0.49,
      0.5, 0.1, 0.01, 0.9, 0.2, 0.02, 0, 0, 0.0001, -0.0002]},
     "Location": "CALIBRATION_CameraLocationD0", "Rt": {"Rotation": [1,0,0,0,1,0,0,0,1],
     "Translation": [0,0,0]}, "SensorHeight": 1024, "SensorWidth": 1024},
    {"Intrinsics": {"ModelParameterCount": 14, "ModelParameters": [0.5, 0.5, 0.47, 0.63,
      0, 0, 0, 0, 0, 0, 0, 0, 0, 0]},
     "Location": "CALIBRATION_CameraLocationPV0", "Rt": {"Rotation": [1,0,0,0,1,0,0,0,1],
     "Translation": [-0.032, -0.002, 0.004]}, "SensorHeight": 3072, "SensorWidth": 4096}]}})";
  const RgbdCalibration raw = parse_calibration(json, "calibration.json");
  EXPECT_EQ(raw.source, "Azure Kinect calibration JSON");
  const RgbdCalibration nfov = resolve_for_frames(raw, 640, 576, 1280, 720);
  // The Sensor SDK's rule: normalised x binned size, less the crop, less half a pixel.
  EXPECT_DOUBLE_EQ(nfov.depth.cx, 0.5 * 1024 - 192 - 0.5);
  EXPECT_DOUBLE_EQ(nfov.depth.cy, 0.5 * 1024 - 180 - 0.5);
  EXPECT_DOUBLE_EQ(nfov.depth.fx, 0.49 * 1024);
  EXPECT_DOUBLE_EQ(nfov.depth.distortion[2], -0.0002);  // p1 comes last in the file
  EXPECT_DOUBLE_EQ(nfov.depth.distortion[3], 0.0001);
  ASSERT_TRUE(nfov.color.has_value());
  EXPECT_DOUBLE_EQ(nfov.color->cy, 0.5 * 960 - 120 - 0.5);  // 720p crops the 4:3 sensor
  EXPECT_DOUBLE_EQ(nfov.T_color_depth(0, 3), -0.032);
  EXPECT_THROW(resolve_for_frames(raw, 600, 400, 0, 0), FormatError);
  const RgbdCalibration binned = resolve_for_frames(raw, 320, 288, 0, 0);
  EXPECT_DOUBLE_EQ(binned.depth.cx, 0.5 * 512 - 96 - 0.5);
  EXPECT_FALSE(binned.color.has_value());
}

TEST(Rgbd, CalibrationFilesInTheirForms) {
  const auto tum = parse_calibration("517.3 516.5 318.6 255.3 5000\n", "camera.txt");
  EXPECT_DOUBLE_EQ(tum.depth.fx, 517.3);
  EXPECT_DOUBLE_EQ(tum.depth_unit_m, 1.0 / 5000.0);
  const auto keyed = parse_calibration("# my camera\nfx: 500\nfy = 501\ncx 320\ncy 240\n"
                                       "depth_unit_m 0.00025\nk1 0.1\n", "camera.yaml");
  EXPECT_DOUBLE_EQ(keyed.depth.fy, 501);
  EXPECT_DOUBLE_EQ(keyed.depth.distortion[0], 0.1);
  EXPECT_DOUBLE_EQ(keyed.depth_unit_m, 0.00025);
  const auto open3d = parse_calibration(
      R"({"width": 640, "height": 480, "intrinsic_matrix": [525, 0, 0, 0, 526, 0, 319.5, 239.5, 1]})",
      "camera.json");
  EXPECT_DOUBLE_EQ(open3d.depth.fy, 526);
  EXPECT_DOUBLE_EQ(open3d.depth.cx, 319.5);
  EXPECT_EQ(open3d.depth.width, 640);
  EXPECT_THROW(parse_calibration("", "x"), FormatError);
  EXPECT_THROW(parse_calibration("1 2 3\n", "x"), FormatError);
  EXPECT_THROW(parse_calibration("fx 500\nfy 500\ncx 1\n", "x"), FormatError);
  EXPECT_THROW(parse_calibration("0 500 320 240\n", "x"), FormatError);  // fx = 0
  EXPECT_THROW(parse_calibration("{\"width\": 640", "x"), FormatError);
  EXPECT_THROW(parse_calibration("<depth><focal_length_x>5", "x"), FormatError);
  EXPECT_THROW(preset_calibration("tum-fr9"), std::invalid_argument);
  EXPECT_DOUBLE_EQ(preset_calibration("tum-fr1").depth_unit_m, 1.0 / 5000.0);
}

TEST(Rgbd, BadImagesForTheCalibration) {
  const RgbdCalibration c = pinhole(40, 30);
  EXPECT_THROW(depth_to_cloud(depth_image(41, 30, 1000), nullptr, c), std::invalid_argument);
  Image eight = depth_image(40, 30, 0);
  eight.bits = 8;
  EXPECT_THROW(depth_to_cloud(eight, nullptr, c), std::invalid_argument);
  Image small_colour;
  small_colour.width = 20;
  small_colour.height = 15;
  small_colour.channels = 3;
  small_colour.data8.assign(20 * 15 * 3, 0);
  EXPECT_THROW(depth_to_cloud(depth_image(40, 30, 1000), &small_colour, c), std::invalid_argument);
  EXPECT_TRUE(depth_to_cloud(depth_image(40, 30, 0), nullptr, c).cloud.empty());  // all invalid
}

TEST(RgbdRealData, GrabberFrameEqualsPclsOwnConversion) {
  VERDANT_SHARED_FILE(depth, "pcl-test/grabber_sequences/tiff/frame_20121214T142255.814212_depth.tiff");
  VERDANT_SHARED_FILE(rgb, "pcl-test/grabber_sequences/tiff/frame_20121214T142255.814212_rgb.tiff");
  VERDANT_SHARED_FILE(xml, "pcl-test/grabber_sequences/tiff/intrinsics.xml");
  VERDANT_SHARED_FILE(pcd, "pcl-test/grabber_sequences/pcd/frame_20121214T142255.814212.pcd");
  const Image d = read_image(depth), c = read_image(rgb);
  RgbdOptions all;
  all.edge_jump_ratio = 0.0;  // PCL's grabber keeps flying pixels
  all.max_depth_m = 100.0;
  all.min_depth_m = 0.0;
  const auto ours = depth_to_cloud(d, &c, read_calibration(xml), all);
  const PointCloud theirs = read_pcd(pcd).cloud;
  ASSERT_EQ(ours.cloud.size(), theirs.size());
  for (std::size_t i = 0; i < theirs.size(); ++i) {
    ASSERT_LT((ours.cloud.points[i] - theirs.points[i]).norm(), 1e-5f) << i;
    ASSERT_EQ(ours.cloud.colors[i], theirs.colors[i]) << i;
  }
}

}  // namespace
}  // namespace verdant::io
