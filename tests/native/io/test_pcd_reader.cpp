// SPDX-License-Identifier: GPL-3.0-or-later
#include <gtest/gtest.h>
#include <pcl/io/lzf.h>
#include <pcl/io/pcd_io.h>
#include <pcl/point_types.h>

#include <cstring>
#include <limits>
#include <random>

#include "support/test_support.hpp"
#include "verdant/common/errors.hpp"
#include "verdant/io/cloud_io.hpp"

namespace verdant::io {
namespace {

using test::TempDir;

ReadResult parse(const std::string& text, const ReadOptions& options = {}) {
  return read_pcd_buffer(text.data(), text.size(), options);
}

std::string error_of(const std::string& text) {
  try {
    parse(text);
  } catch (const FormatError& e) {
    return e.what();
  }
  return "no error";
}

std::uint32_t packed(std::uint8_t r, std::uint8_t g, std::uint8_t b) {
  return (static_cast<std::uint32_t>(r) << 16) | (static_cast<std::uint32_t>(g) << 8) | b;
}

std::string header(const std::string& fields, const std::string& sizes, const std::string& types,
                   std::size_t width, std::size_t height, const std::string& data) {
  return "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS " + fields + "\nSIZE " +
         sizes + "\nTYPE " + types + "\nWIDTH " + std::to_string(width) + "\nHEIGHT " +
         std::to_string(height) + "\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS " +
         std::to_string(width * height) + "\nDATA " + data + "\n";
}

TEST(PcdReader, AsciiWithPackedFloatColourAndNormals) {
  float rgb_float;
  const std::uint32_t rgb = packed(200, 100, 50);
  std::memcpy(&rgb_float, &rgb, 4);
  char rgb_text[64];
  std::snprintf(rgb_text, sizeof(rgb_text), "%.9g", static_cast<double>(rgb_float));
  const std::string text = header("x y z rgb normal_x normal_y normal_z curvature",
                                  "4 4 4 4 4 4 4 4", "F F F F F F F F", 2, 1, "ascii") +
                           "1 2 3 " + rgb_text + " 0 0 1 0.5\n-1 -2 -3 " + rgb_text +
                           " 1 0 0 0.1\n";
  const auto result = parse(text);
  ASSERT_EQ(result.cloud.size(), 2u);
  EXPECT_EQ(result.cloud.points[1], Eigen::Vector3f(-1, -2, -3));
  EXPECT_EQ(result.cloud.colors[0], (Rgb8{200, 100, 50}));
  EXPECT_EQ(result.cloud.normals[0], Eigen::Vector3f(0, 0, 1));
  EXPECT_TRUE(result.report.ignored.empty());
  ASSERT_NE(result.cloud.scalar_field("curvature"), nullptr);
  EXPECT_EQ(result.cloud.scalar_field("curvature")->values, (Buffer<double>{0.5, 0.1}));
  EXPECT_FALSE(result.cloud.sensor_pose.has_value());  // the identity VIEWPOINT says nothing
}

TEST(PcdReader, ViewpointAndExtraFieldsOfAnyType) {
  std::string data =
      "FIELDS x y z intensity label hist\nSIZE 4 4 4 4 2 4\nTYPE F F F F U F\n"
      "COUNT 1 1 1 1 1 3\nWIDTH 1\nHEIGHT 1\nVIEWPOINT 1 2 3 0 1 0 0\nPOINTS 1\n"
      "DATA binary\n";
  const float xyz_i[4] = {1.0f, 2.0f, 3.0f, 0.75f};
  data.append(reinterpret_cast<const char*>(xyz_i), sizeof(xyz_i));
  const std::uint16_t label = 42;
  data.append(reinterpret_cast<const char*>(&label), 2);
  data.append(12, '\0');  // the three-valued histogram is read past
  const auto result = parse(data);
  const PointCloud& c = result.cloud;
  EXPECT_EQ(c.scalar_field("intensity")->values, (Buffer<double>{0.75}));
  EXPECT_EQ(c.scalar_field("label")->values, (Buffer<double>{42.0}));
  EXPECT_EQ(result.report.ignored, (std::vector<std::string>{"hist"}));
  ASSERT_TRUE(c.sensor_pose.has_value());
  EXPECT_EQ(c.sensor_pose->col(3), Eigen::Vector4d(1, 2, 3, 1));
  EXPECT_NEAR((*c.sensor_pose)(1, 1), -1.0, 1e-12);  // 180 degrees about x
}

TEST(PcdReader, BinaryWithPaddingAndDoubleCoordinates) {
  std::string data = header("x y z _ rgba", "8 8 8 1 4", "F F F U U", 2, 1, "binary");
  const double xyz[2][3] = {{700001.25, 5300002.5, 10.0}, {700003.75, 5300001.0, 12.5}};
  for (int i = 0; i < 2; ++i) {
    for (double v : xyz[i]) data.append(reinterpret_cast<const char*>(&v), 8);
    data += '\0';  // the padding byte
    const std::uint32_t rgba = 0xff000000u | packed(1, 2, 3 + static_cast<std::uint8_t>(i));
    data.append(reinterpret_cast<const char*>(&rgba), 4);
  }
  const auto c = parse(data).cloud;
  ASSERT_EQ(c.size(), 2u);
  EXPECT_EQ(c.origin, Eigen::Vector3d(700001.0, 5300003.0, 10.0));  // std::round: half away from 0
  for (int i = 0; i < 2; ++i) {
    for (int k = 0; k < 3; ++k) EXPECT_DOUBLE_EQ(c.origin[k] + c.points[i][k], xyz[i][k]);
  }
  EXPECT_EQ(c.colors[1], (Rgb8{1, 2, 4}));
}

// PCL writes the file; Verdant reads it. PCL is the independent oracle for all three encodings.
TEST(PcdReader, ReadsWhatPclWritesInEveryEncoding) {
  TempDir dir;
  pcl::PointCloud<pcl::PointXYZRGBNormal> source;
  source.width = 40;
  source.height = 30;  // organized, as a depth camera writes it
  source.resize(source.width * source.height);
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> coord(-3.0f, 3.0f);
  for (std::size_t i = 0; i < source.size(); ++i) {
    auto& p = source[i];
    p.x = coord(rng);
    p.y = coord(rng);
    p.z = i % 7 == 0 ? std::numeric_limits<float>::quiet_NaN() : coord(rng);
    p.r = static_cast<std::uint8_t>(i);
    p.g = static_cast<std::uint8_t>(i * 3);
    p.b = static_cast<std::uint8_t>(255 - i % 256);
    p.normal_x = 0.0f;
    p.normal_y = 1.0f;
    p.normal_z = 0.0f;
  }
  std::size_t finite = 0;
  for (const auto& p : source) finite += std::isfinite(p.z) ? 1 : 0;
  const std::string names[] = {"ascii", "binary", "binary_compressed"};
  for (const std::string& encoding : names) {
    const std::string path = dir.file(encoding + ".pcd");
    pcl::PCDWriter writer;
    if (encoding == "ascii") writer.writeASCII(path, source, 9);
    if (encoding == "binary") writer.writeBinary(path, source);
    if (encoding == "binary_compressed") writer.writeBinaryCompressed(path, source);
    const auto result = read_pcd(path);
    EXPECT_EQ(result.report.encoding, encoding);
    EXPECT_EQ(result.report.width, 40u);
    EXPECT_EQ(result.report.height, 30u);
    EXPECT_EQ(result.report.points_in_file, source.size());
    ASSERT_EQ(result.cloud.size(), finite) << encoding;
    std::size_t k = 0;
    for (const auto& p : source) {
      if (!std::isfinite(p.z)) continue;
      ASSERT_EQ(result.cloud.points[k], Eigen::Vector3f(p.x, p.y, p.z)) << encoding << " " << k;
      ASSERT_EQ(result.cloud.colors[k], (Rgb8{p.r, p.g, p.b})) << encoding << " " << k;
      ASSERT_EQ(result.cloud.normals[k], Eigen::Vector3f(0, 1, 0));
      ++k;
    }
  }
}

TEST(PcdReader, DegenerateInputs) {
  EXPECT_TRUE(parse(header("x y z", "4 4 4", "F F F", 0, 1, "ascii")).cloud.empty());
  const auto nan =
      parse(header("x y z", "4 4 4", "F F F", 2, 1, "ascii") + "nan nan nan\nnan 0 0\n");
  EXPECT_TRUE(nan.cloud.empty());
  EXPECT_EQ(nan.report.dropped_non_finite, 2u);
  // PCD 0.5: no COUNT, no HEIGHT.
  const auto old = parse(
      "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 3\nPOINTS 3\n"
      "DATA ascii\n0 0 0\n1 0 0\n0 1 0\n");
  EXPECT_EQ(old.cloud.size(), 3u);
}

TEST(PcdReader, MalformedFilesGiveClearErrors) {
  const std::string xyz = header("x y z", "4 4 4", "F F F", 2, 1, "ascii");
  EXPECT_NE(error_of("").find("empty"), std::string::npos);
  EXPECT_NE(error_of("hello world\n").find("not a PCD file"), std::string::npos);
  EXPECT_NE(error_of(xyz + "1 2 3\n4 x 6\n").find("'x' is not a number"), std::string::npos);
  EXPECT_NE(error_of(xyz + "1 2 3\n4 5\n").find("has 2 values"), std::string::npos);
  EXPECT_NE(error_of(xyz + "1 2 3\n").find("truncated"), std::string::npos);
  EXPECT_NE(error_of("FIELDS x y z\nSIZE 4 4\nTYPE F F F\nPOINTS 1\nDATA ascii\n1 2 3\n")
                .find("SIZE gives 2 values for 3 FIELDS"),
            std::string::npos);
  EXPECT_NE(error_of("FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 2\nHEIGHT 2\nPOINTS 3\n"
                     "DATA ascii\n")
                .find("is not POINTS"),
            std::string::npos);
  EXPECT_NE(
      error_of("FIELDS a b\nSIZE 4 4\nTYPE F F\nPOINTS 1\nDATA ascii\n1 2\n").find("no x, y and z"),
      std::string::npos);
  EXPECT_NE(error_of("FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nPOINTS 1\nDATA lzma\n")
                .find("unknown DATA encoding"),
            std::string::npos);
  EXPECT_NE(error_of("FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nPOINTS 1\n").find("DATA line"),
            std::string::npos);
  // Binary body shorter than POINTS x point size.
  const std::string short_binary =
      error_of(header("x y z", "4 4 4", "F F F", 2, 1, "binary") + std::string(20, '\0'));
  EXPECT_NE(short_binary.find("truncated"), std::string::npos) << short_binary;
}

TEST(PcdReader, CorruptCompressedBodiesAreRefused) {
  const std::string head = header("x y z", "4 4 4", "F F F", 4, 1, "binary_compressed");
  auto body = [](std::uint32_t compressed, std::uint32_t uncompressed, const std::string& bytes) {
    std::string out(reinterpret_cast<const char*>(&compressed), 4);
    out.append(reinterpret_cast<const char*>(&uncompressed), 4);
    return out + bytes;
  };
  EXPECT_NE(error_of(head + "abc").find("needs 8 bytes"), std::string::npos);
  EXPECT_NE(error_of(head + body(1000, 48, "xyz")).find("truncated"), std::string::npos);
  // Sizes that disagree with the header: PCL would copy past its buffer here.
  EXPECT_NE(error_of(head + body(3, 12, "xyz")).find("expands to 12 bytes"), std::string::npos);
  // Right sizes, garbage LZF stream.
  EXPECT_NE(error_of(head + body(4, 48, "\xff\xff\xff\xff")).find("LZF data"), std::string::npos);
}

TEST(PcdReader, AbsurdCountsAreRefusedBeforeAllocating) {
  const std::string binary =
      error_of("FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nPOINTS 100000000000000\nDATA binary\nabc");
  EXPECT_NE(binary.find("truncated"), std::string::npos) << binary;
  const std::string ascii =
      error_of("FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nPOINTS 100000000000000\nDATA ascii\n1 2 3\n");
  EXPECT_NE(ascii.find("POINTS is wrong"), std::string::npos) << ascii;
  const std::string overflow = error_of(
      "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 4294967296\nHEIGHT 4294967296\nDATA ascii\n");
  EXPECT_NE(overflow.find("overflows"), std::string::npos) << overflow;
}

// Real data: PCL's own loader reads the same file; both must agree point for point.
void expect_same_as_pcl(const std::string& path, bool colors) {
  pcl::PointCloud<pcl::PointXYZRGB> reference;
  ASSERT_EQ(pcl::io::loadPCDFile(path, reference), 0) << path;
  const auto result = read_pcd(path);
  EXPECT_EQ(result.report.points_in_file, reference.size());
  EXPECT_EQ(result.report.width, reference.width);
  EXPECT_EQ(result.report.height, reference.height);
  std::size_t k = 0;
  for (const auto& p : reference) {
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z)) continue;
    ASSERT_LT(k, result.cloud.size());
    ASSERT_EQ(result.cloud.points[k], Eigen::Vector3f(p.x, p.y, p.z)) << path << " " << k;
    if (colors) {
      ASSERT_EQ(result.cloud.colors[k], (Rgb8{p.r, p.g, p.b})) << path << " " << k;
    }
    ++k;
  }
  EXPECT_EQ(k, result.cloud.size());
}

TEST(PcdReaderRealData, AgreesWithPclOnItsOwnTestClouds) {
  VERDANT_SHARED_FILE(bun0, "pcl-test/bun0.pcd");
  expect_same_as_pcl(bun0, false);
  EXPECT_EQ(read_pcd(bun0).cloud.size(), 397u);
  EXPECT_TRUE(read_pcd(bun0).cloud.has_normals());
  VERDANT_SHARED_FILE(office, "pcl-test/office1.pcd");
  expect_same_as_pcl(office, true);
  VERDANT_SHARED_FILE(mug, "pcl-test/table_scene_mug_stereo_textured.pcd");
  expect_same_as_pcl(mug, true);
  VERDANT_SHARED_FILE(colored, "pcl-test/colored_cloud.pcd");
  expect_same_as_pcl(colored, true);
  VERDANT_SHARED_FILE(milk, "pcl-test/milk_color.pcd");
  expect_same_as_pcl(milk, true);
}

}  // namespace
}  // namespace verdant::io
