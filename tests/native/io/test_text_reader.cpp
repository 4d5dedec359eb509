// SPDX-License-Identifier: GPL-3.0-or-later
#include <gtest/gtest.h>

#include "support/test_support.hpp"
#include "verdant/common/errors.hpp"
#include "verdant/io/cloud_io.hpp"

namespace verdant::io {
namespace {

ReadResult parse(const std::string& text, const std::string& columns = "") {
  ReadOptions options;
  options.columns = columns;
  return read_text_buffer(text.data(), text.size(), options);
}

std::string error_of(const std::string& text, const std::string& columns = "") {
  try {
    parse(text, columns);
  } catch (const std::exception& e) {
    return e.what();
  }
  return "no error";
}

TEST(TextReader, CsvHeaderNamesTheColumns) {
  const auto r = parse(
      "//X,Y,Z,Intensity,Red,Green,Blue,height\n"
      "512345.125,4512345.5,10.25,300,255,128,0,1.5\n"
      "512346.125,4512346.5,11.25,400,0,0,255,2.5\n");
  const PointCloud& c = r.cloud;
  ASSERT_EQ(c.size(), 2u);
  EXPECT_EQ(r.report.encoding, "csv");
  EXPECT_EQ(c.origin, Eigen::Vector3d(512345, 4512346, 10));  // survey coordinates stay exact
  EXPECT_DOUBLE_EQ(c.origin.x() + c.points[1].x(), 512346.125);
  EXPECT_EQ(c.intensity, (Buffer<std::uint16_t>{300, 400}));
  EXPECT_EQ(c.colors[0], (Rgb8{255, 128, 0}));
  ASSERT_NE(c.scalar_field("height"), nullptr);
  EXPECT_EQ(c.scalar_field("height")->values, (Buffer<double>{1.5, 2.5}));
  EXPECT_TRUE(r.report.warnings.empty());
}

TEST(TextReader, SpecOverridesAndSkipsColumns) {
  const auto r = parse("1 2 3 9 0.5 0.25 1\n4 5 6 9 1 0 0\n", "x y z _ r g b");
  EXPECT_EQ(r.cloud.origin + r.cloud.points[1].cast<double>(), Eigen::Vector3d(4, 5, 6));
  EXPECT_EQ(r.cloud.colors[0], (Rgb8{128, 64, 255}));  // 0..1 floats scaled to bytes
  EXPECT_TRUE(r.cloud.scalar_fields.empty());
}

TEST(TextReader, UsualLayoutsAreAssumedAndReported) {
  const auto r = parse("# a comment\n\n1;2;3;10;20;30\n4;5;6;40;50;60\n");
  EXPECT_EQ(r.report.encoding, "semicolon");
  EXPECT_EQ(r.cloud.colors[1], (Rgb8{40, 50, 60}));
  ASSERT_EQ(r.report.warnings.size(), 1u);
  EXPECT_NE(r.report.warnings[0].find("x,y,z,r,g,b"), std::string::npos);
  const auto pts = parse("2\n1 2 3 100\n4 5 6 200\n");  // Leica PTS: a point count first
  EXPECT_EQ(pts.cloud.size(), 2u);
  EXPECT_EQ(pts.cloud.intensity, (Buffer<std::uint16_t>{100, 200}));
}

TEST(TextReader, ManyLinesAcrossParallelChunks) {
  std::string text;
  const int n = 300000;  // several 1 MiB chunks
  for (int i = 0; i < n; ++i) text += std::to_string(i) + " " + std::to_string(2 * i) + " 0.5\n";
  const auto c = parse(text).cloud;
  ASSERT_EQ(c.size(), static_cast<std::size_t>(n));
  for (int i = 0; i < n; i += 997) {
    EXPECT_EQ(c.origin.x() + c.points[static_cast<std::size_t>(i)].x(), i);  // order is kept
  }
}

TEST(TextReader, DegenerateAndBadInput) {
  EXPECT_NE(error_of("").find("empty"), std::string::npos);
  EXPECT_NE(error_of("# only\n# comments\n").find("no data lines"), std::string::npos);
  EXPECT_NE(error_of("1 2 3 4 5\n").find("say which columns"), std::string::npos);
  EXPECT_NE(error_of("1 2 3\n4 five 6\n").find("line 2: 'five' is not a number"),
            std::string::npos);
  EXPECT_NE(error_of("1 2 3\n4 5\n").find("line 2 has 2 values"), std::string::npos);
  EXPECT_NE(error_of("a,b,c\n1,2,3\n").find("header line does not name"), std::string::npos);
  EXPECT_NE(error_of("1 2 3\n", "x,x,z").find("named twice"), std::string::npos);
  EXPECT_NE(error_of("1 2 3\n", "x,y").find("do not name x, y and z"), std::string::npos);
  EXPECT_TRUE(parse("nan nan nan\n").cloud.empty());
  EXPECT_EQ(parse("0 0 0\n1 0 0\n0 1 0\n").cloud.size(), 3u);
}

TEST(TextReader, FilesAreFoundByExtension) {
  test::TempDir dir;
  EXPECT_EQ(read_cloud(dir.write("scan.xyz", "1 2 3\n")).report.format, "text");
  EXPECT_EQ(read_cloud(dir.write("scan.csv", "x,y,z\n1,2,3\n")).cloud.size(), 1u);
}

}  // namespace
}  // namespace verdant::io
