// SPDX-License-Identifier: GPL-3.0-or-later
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <fstream>
#include <sstream>

#include "support/test_support.hpp"
#include "verdant/common/errors.hpp"
#include "verdant/io/cloud_io.hpp"

namespace verdant::io {
namespace {

ReadResult parse(const std::string& text, const ReadOptions& options = {}) {
  return read_ply_buffer(text.data(), text.size(), options);
}

std::string error_of(const std::string& text) {
  try {
    parse(text);
  } catch (const FormatError& e) {
    return e.what();
  }
  return "no error";
}

template <typename T>
void put(std::string& out, T value, bool big_endian = false) {
  char bytes[sizeof(T)];
  std::memcpy(bytes, &value, sizeof(T));
  if (big_endian) std::reverse(bytes, bytes + sizeof(T));
  out.append(bytes, sizeof(T));
}

TEST(PlyReader, AsciiWithColourNormalsAndExtraElements) {
  const std::string text =
      "ply\n"
      "format ascii 1.0\n"
      "comment made by hand\n"
      "obj_info is_cyberware_data 1\n"
      "element vertex 3\n"
      "property float x\nproperty float y\nproperty float z\n"
      "property float nx\nproperty float ny\nproperty float nz\n"
      "property uchar red\nproperty uchar green\nproperty uchar blue\n"
      "property float confidence\n"
      "element range_grid 4\n"
      "property list uchar int vertex_indices\n"
      "end_header\n"
      "0.5 1.5 -2 0 0 1 255 128 0 0.9\n"
      "1e-3 +2 3.25 1 0 0 1 2 3 0.1\n"
      "-7 8 9 0 1 0 10 20 30 1\n"
      "0\n1 0\n1 2\n0\n";
  const auto result = parse(text);
  const PointCloud& c = result.cloud;
  ASSERT_EQ(c.size(), 3u);
  EXPECT_EQ(c.points[0], Eigen::Vector3f(0.5f, 1.5f, -2.0f));
  EXPECT_EQ(c.points[1], Eigen::Vector3f(1e-3f, 2.0f, 3.25f));
  EXPECT_EQ(c.points[2], Eigen::Vector3f(-7.0f, 8.0f, 9.0f));
  ASSERT_TRUE(c.has_normals());
  EXPECT_EQ(c.normals[2], Eigen::Vector3f(0, 1, 0));
  ASSERT_TRUE(c.has_colors());
  EXPECT_EQ(c.colors[0], (Rgb8{255, 128, 0}));
  EXPECT_EQ(c.colors[1], (Rgb8{1, 2, 3}));
  EXPECT_EQ(c.origin, Eigen::Vector3d::Zero());
  EXPECT_EQ(result.report.encoding, "ascii");
  EXPECT_EQ(result.report.points_in_file, 3u);
  EXPECT_EQ(result.report.ignored, (std::vector<std::string>{"range_grid"}));
  const ScalarField* confidence = c.scalar_field("confidence");
  ASSERT_NE(confidence, nullptr);  // unknown scalar properties are kept, not dropped
  EXPECT_EQ(confidence->values, (Buffer<double>{0.9, 0.1, 1.0}));  // as the text says
}

TEST(PlyReader, LasLikeAttributesAndSensorPose) {
  const std::string text =
      "ply\nformat ascii 1.0\n"
      "obj_info verdant_sensor_pose 1 0 0 10 0 1 0 20 0 0 1 1.5\n"
      "element vertex 2\n"
      "property float x\nproperty float y\nproperty float z\n"
      "property ushort intensity\nproperty uchar classification\n"
      "property uchar return_number\nproperty uchar number_of_returns\n"
      "property float reflectance\n"
      "end_header\n"
      "0 0 0 1200 2 1 2 0.5\n"
      "1 1 1 70000 9 2 2 0.25\n";
  const auto c = parse(text).cloud;
  EXPECT_EQ(c.intensity, (Buffer<std::uint16_t>{1200, 65535}));  // clamped to the type
  EXPECT_EQ(c.classification, (Buffer<std::uint8_t>{asprs::kGround, asprs::kWater}));
  EXPECT_EQ(c.return_number, (Buffer<std::uint8_t>{1, 2}));
  EXPECT_EQ(c.number_of_returns, (Buffer<std::uint8_t>{2, 2}));
  ASSERT_NE(c.scalar_field("reflectance"), nullptr);
  EXPECT_EQ(c.scalar_field("reflectance")->values, (Buffer<double>{0.5, 0.25}));
  ASSERT_TRUE(c.sensor_pose.has_value());
  EXPECT_EQ(c.sensor_pose->col(3), Eigen::Vector4d(10, 20, 1.5, 1));
}

TEST(PlyReader, BinaryBigAndLittleEndianGiveTheSameCloud) {
  for (const bool big : {false, true}) {
    std::string data = std::string("ply\nformat ") +
                       (big ? "binary_big_endian" : "binary_little_endian") +
                       " 1.0\n"
                       "element face 1\nproperty list uchar int vertex_indices\n"
                       "element vertex 2\n"
                       "property double x\nproperty double y\nproperty double z\n"
                       "property list uchar float extra\n"
                       "property ushort red\nproperty ushort green\nproperty ushort blue\n"
                       "end_header\n";
    // One face before the vertices (skipped), then vertices in survey coordinates.
    data += static_cast<char>(3);
    for (int i : {0, 1, 0}) put<std::int32_t>(data, i, big);
    const double xyz[2][3] = {{512345.678, 3456789.012, 45.5}, {512346.678, 3456790.512, 44.25}};
    for (int v = 0; v < 2; ++v) {
      for (double value : xyz[v]) put<double>(data, value, big);
      data += static_cast<char>(2);
      put<float>(data, 1.0f, big);
      put<float>(data, 2.0f, big);
      for (std::uint16_t channel : {std::uint16_t{65535}, std::uint16_t{32896}, std::uint16_t{0}})
        put<std::uint16_t>(data, channel, big);
    }
    const auto result = parse(data);
    const PointCloud& c = result.cloud;
    ASSERT_EQ(c.size(), 2u) << big;
    // The first point moves to a whole-number origin; float32 offsets keep the millimetres.
    EXPECT_EQ(c.origin, Eigen::Vector3d(512346.0, 3456789.0, 46.0));
    for (int v = 0; v < 2; ++v) {
      for (int k = 0; k < 3; ++k) {
        EXPECT_NEAR(c.origin[k] + c.points[v][k], xyz[v][k], 1e-5) << v << k;
      }
    }
    EXPECT_EQ(c.colors[0], (Rgb8{255, 128, 0}));
    EXPECT_EQ(result.report.ignored, (std::vector<std::string>{"vertex.extra", "face"}));
  }
}

TEST(PlyReader, VerdantOriginIsApplied) {
  const std::string text =
      "ply\nformat ascii 1.0\nobj_info verdant_origin 500000.25 4000000.5 -3\n"
      "element vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n"
      "1 2 3\n";
  const auto c = parse(text).cloud;
  EXPECT_EQ(c.origin, Eigen::Vector3d(500000.25, 4000000.5, -3.0));
  EXPECT_EQ(c.points[0], Eigen::Vector3f(1, 2, 3));
}

TEST(PlyReader, FloatColoursInZeroToOneAndZeroTo255) {
  const std::string head =
      "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n"
      "property float z\nproperty float red\nproperty float green\nproperty float blue\n"
      "end_header\n";
  const auto unit = parse(head + "0 0 0 1 0.5 0\n1 1 1 0 0 0.25\n").cloud;
  EXPECT_EQ(unit.colors[0], (Rgb8{255, 128, 0}));
  EXPECT_EQ(unit.colors[1], (Rgb8{0, 0, 64}));
  const auto bytes = parse(head + "0 0 0 255 128 0\n1 1 1 0 0 64\n").cloud;
  EXPECT_EQ(bytes.colors[0], (Rgb8{255, 128, 0}));
  EXPECT_EQ(bytes.colors[1], (Rgb8{0, 0, 64}));
}

TEST(PlyReader, NonFinitePointsAreDroppedUnlessKept) {
  const std::string text =
      "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
      "property float z\nend_header\n1 2 3\nnan 0 0\n0 inf 0\n4 5 6\n";
  const auto dropped = parse(text);
  EXPECT_EQ(dropped.cloud.size(), 2u);
  EXPECT_EQ(dropped.report.dropped_non_finite, 2u);
  EXPECT_EQ(dropped.report.points_in_file, 4u);
  EXPECT_EQ(dropped.cloud.points[1], Eigen::Vector3f(4, 5, 6));
  ReadOptions keep;
  keep.drop_non_finite = false;
  EXPECT_EQ(parse(text, keep).cloud.size(), 4u);
}

TEST(PlyReader, DegenerateInputs) {
  const std::string head =
      "ply\nformat binary_little_endian 1.0\nelement vertex 0\nproperty float x\n"
      "property float y\nproperty float z\nend_header\n";
  EXPECT_TRUE(parse(head).cloud.empty());
  const std::string all_nan =
      "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n"
      "property float z\nend_header\nnan nan nan\nNaN 1 2\n";
  EXPECT_TRUE(parse(all_nan).cloud.empty());
  const std::string three =
      "ply\r\nformat ascii 1.0\r\nelement vertex 3\r\nproperty float x\r\nproperty float y\r\n"
      "property float z\r\nend_header\r\n0 0 0\r\n1 0 0\r\n0 1 0\r\n";
  EXPECT_EQ(parse(three).cloud.size(), 3u);
}

TEST(PlyReader, MalformedFilesGiveClearErrors) {
  EXPECT_NE(error_of("").find("empty"), std::string::npos);
  EXPECT_NE(error_of("plx\nformat ascii 1.0\n").find("not a PLY file"), std::string::npos);
  EXPECT_NE(error_of("ply\nformat ascii 1.0\nelement vertex 1\n").find("end_header"),
            std::string::npos);
  EXPECT_NE(error_of("ply\nformat ascii 2.0\nend_header\n").find("not 1.0"), std::string::npos);
  EXPECT_NE(error_of("ply\nformat ascii 1.0\nelement vertex 1\nproperty quad x\nend_header\n")
                .find("unknown property type 'quad'"),
            std::string::npos);
  EXPECT_NE(error_of("ply\nformat ascii 1.0\nfoo bar\nend_header\n").find("unknown keyword"),
            std::string::npos);
  EXPECT_NE(error_of("ply\nformat ascii 1.0\nelement vertex -1\nend_header\n")
                .find("not a non-negative integer"),
            std::string::npos);
  EXPECT_NE(error_of("ply\nformat ascii 1.0\nelement face 1\nend_header\n3 0 1 2\n")
                .find("no 'vertex' element"),
            std::string::npos);
  EXPECT_NE(error_of("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n"
                     "property float y\nend_header\n1 2\n")
                .find("no 'z' property"),
            std::string::npos);
  const std::string xyz =
      "element vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n";
  const std::string junk = error_of("ply\nformat ascii 1.0\n" + xyz + "1 2 3\n4 five 6\n");
  EXPECT_NE(junk.find("'five' is not a number"), std::string::npos) << junk;
  EXPECT_NE(junk.find("line 9"), std::string::npos) << junk;
  EXPECT_NE(error_of("ply\nformat ascii 1.0\n" + xyz + "1 2 3\n4 5\n").find("truncated"),
            std::string::npos);
  // Binary: 2 vertices declared, 1.5 present.
  std::string binary = "ply\nformat binary_little_endian 1.0\n" + xyz;
  for (int i = 0; i < 4; ++i) put<float>(binary, 1.0f);
  const std::string truncated = error_of(binary);
  EXPECT_NE(truncated.find("truncated"), std::string::npos) << truncated;
  EXPECT_NE(truncated.find("ends in item 1"), std::string::npos) << truncated;
}

TEST(PlyReader, AbsurdCountsAreRefusedBeforeAllocating) {
  // 10^15 vertices in a file of a hundred bytes: must fail at once, not try to reserve memory.
  const std::string props = "property float x\nproperty float y\nproperty float z\nend_header\n";
  const std::string ascii =
      error_of("ply\nformat ascii 1.0\nelement vertex 1000000000000000\n" + props + "1 2 3\n");
  EXPECT_NE(ascii.find("truncated or its count is wrong"), std::string::npos) << ascii;
  const std::string binary = error_of(
      "ply\nformat binary_little_endian 1.0\nelement vertex "
      "18446744073709551615\n" +
      props + "abcdefghijkl");
  EXPECT_NE(binary.find("truncated"), std::string::npos) << binary;
  const std::string list = error_of(
      "ply\nformat binary_little_endian 1.0\nelement face 1\nproperty list uint int idx\n"
      "element vertex 1\n" +
      props + std::string("\xff\xff\xff\xff", 4));
  EXPECT_NE(list.find("truncated"), std::string::npos) << list;
}

TEST(PlyReader, ProgressIsReportedAndCanCancel) {
  std::string text =
      "ply\nformat ascii 1.0\nelement vertex 200000\nproperty float x\n"
      "property float y\nproperty float z\nend_header\n";
  for (int i = 0; i < 200000; ++i) text += "1 2 3\n";
  double last = -1.0;
  ReadOptions options;
  options.progress = [&](double f) {
    last = f;
    return true;
  };
  EXPECT_EQ(parse(text, options).cloud.size(), 200000u);
  EXPECT_EQ(last, 1.0);
  options.progress = [](double) { return false; };
  EXPECT_THROW(parse(text, options), Cancelled);
}

// Reads an ASCII Stanford scan with plain iostreams, independently of the reader under test.
std::vector<Eigen::Vector3d> reference_vertices(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  std::size_t count = 0;
  while (std::getline(in, line) && line != "end_header") {
    std::istringstream words(line);
    std::string keyword, element;
    words >> keyword >> element;
    if (keyword == "element" && element == "vertex") words >> count;
  }
  std::vector<Eigen::Vector3d> vertices(count);
  for (auto& v : vertices) in >> v.x() >> v.y() >> v.z();
  return vertices;
}

TEST(PlyReaderRealData, StanfordBunnyScansMatchAnIndependentParse) {
  const std::pair<const char*, std::size_t> scans[] = {
      {"bun000.ply", 40256}, {"bun045.ply", 40097}, {"bun090.ply", 30379},
      {"bun180.ply", 40251}, {"bun270.ply", 31701}, {"bun315.ply", 35336}};
  for (const auto& [name, count] : scans) {
    VERDANT_SHARED_FILE(path, std::string("stanford-bunny-scans/") + name);
    const auto result = read_ply(path);
    ASSERT_EQ(result.cloud.size(), count) << name;  // the counts of SOURCE.md
    EXPECT_FALSE(result.cloud.has_colors());
    EXPECT_EQ(result.report.ignored, (std::vector<std::string>{"range_grid"}));
    const auto reference = reference_vertices(path);
    ASSERT_EQ(reference.size(), count);
    for (std::size_t i = 0; i < count; ++i) {
      ASSERT_EQ(result.cloud.points[i], reference[i].cast<float>()) << name << " vertex " << i;
    }
  }
}

TEST(PlyReaderRealData, ReferenceMeshVertices) {
  VERDANT_SHARED_FILE(path, "stanford-bunny-scans/bun_zipper.ply");
  const auto result = read_ply(path);
  EXPECT_EQ(result.cloud.size(), 35947u);  // SOURCE.md: 35947 vertices, 69451 faces
  EXPECT_EQ(result.report.ignored, (std::vector<std::string>{"face"}));
  // Float "intensity" is a reflectance, kept as a scalar field rather than rounded to integers.
  EXPECT_FALSE(result.cloud.has_intensity());
  ASSERT_NE(result.cloud.scalar_field("intensity"), nullptr);
  ASSERT_NE(result.cloud.scalar_field("confidence"), nullptr);
  EXPECT_FLOAT_EQ(static_cast<float>(result.cloud.scalar_field("confidence")->values[0]),
                  0.850855f);
}

}  // namespace
}  // namespace verdant::io
