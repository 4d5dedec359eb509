// SPDX-License-Identifier: GPL-3.0-or-later
// Drawings written by ezdxf are read in tests/python/core/test_site_dxf.py; here, minimal
// hand-written DXF (group code, value lines) for the reader's own rules.
#include "verdant/site/dxf_plan.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "support/test_support.hpp"
#include "verdant/common/errors.hpp"

namespace verdant::site {
namespace {

// dxflib sizes an LWPOLYLINE by its vertex count (group 90), as the DXF reference has it.
std::string lwpolyline(const std::string& layer, bool closed, const std::string& vertices) {
  std::size_t count = 0;
  for (std::size_t at = vertices.find("10\n"); at != std::string::npos;
       at = vertices.find("\n10\n", at + 1))
    ++count;
  return "0\nLWPOLYLINE\n8\n" + layer + "\n90\n" + std::to_string(count) + "\n70\n" +
         (closed ? "1" : "0") + "\n" + vertices;
}

std::string vertex(double x, double y, double bulge = 0.0) {
  std::string v = "10\n" + std::to_string(x) + "\n20\n" + std::to_string(y) + "\n";
  if (bulge != 0.0) v += "42\n" + std::to_string(bulge) + "\n";
  return v;
}

std::string dxf(const std::string& entities, const std::string& blocks = "") {
  return "0\nSECTION\n2\nHEADER\n9\n$INSUNITS\n70\n4\n0\nENDSEC\n" +
         (blocks.empty() ? "" : "0\nSECTION\n2\nBLOCKS\n" + blocks + "0\nENDSEC\n") +
         "0\nSECTION\n2\nENTITIES\n" + entities + "0\nENDSEC\n0\nEOF\n";
}

TEST(DxfPlan, ClosedPolylinesCirclesAndUnits) {
  test::TempDir dir;
  const std::string square = vertex(0, 0) + vertex(10, 0) + vertex(10, 5) + vertex(0, 5);
  const std::string path = dir.write(
      "plan.dxf", dxf(lwpolyline("LAWN", true, square) + lwpolyline("EDGE", false, square) +
                      "0\nCIRCLE\n8\nTREES\n10\n3\n20\n4\n40\n1.5\n"));
  const DxfPlan plan = read_dxf_plan(path);
  ASSERT_EQ(plan.rings.size(), 1u);
  EXPECT_EQ(plan.rings[0].layer, "LAWN");
  EXPECT_EQ(plan.rings[0].points.size(), 4u);
  EXPECT_EQ(plan.open_polylines, 1u);
  ASSERT_EQ(plan.circles.size(), 1u);
  EXPECT_DOUBLE_EQ(plan.circles[0].radius, 1.5);
  EXPECT_EQ(plan.insunits, 4);  // millimetres
}

TEST(DxfPlan, BulgesBecomeArcs) {
  test::TempDir dir;
  // A unit half disc: from (1, 0) to (-1, 0) with bulge 1 (180 degrees anticlockwise), back
  // along the diameter.
  const std::string path =
      dir.write("arc.dxf", dxf(lwpolyline("POND", true, vertex(1, 0, 1.0) + vertex(-1, 0))));
  const DxfPlan plan = read_dxf_plan(path);
  ASSERT_EQ(plan.rings.size(), 1u);
  const auto& ring = plan.rings[0].points;
  EXPECT_GE(ring.size(), 18u);  // 180 degrees in chords of at most 10
  double area = 0.0;
  for (std::size_t i = 0; i < ring.size(); ++i) {
    const auto& a = ring[i];
    const auto& b = ring[(i + 1) % ring.size()];
    area += a[0] * b[1] - b[0] * a[1];
    EXPECT_LE(std::hypot(a[0], a[1]), 1.0 + 1e-9);
  }
  EXPECT_GT(area / 2.0, 0.0);  // anticlockwise: the upper half disc
  EXPECT_NEAR(area / 2.0, M_PI / 2.0, 0.01);
}

TEST(DxfPlan, BlockDefinitionsAreNotThePlan) {
  test::TempDir dir;
  const std::string square = vertex(0, 0) + vertex(1, 0) + vertex(1, 1);
  const std::string block = "0\nBLOCK\n8\n0\n2\nSYMBOL\n70\n0\n10\n0\n20\n0\n" +
                            lwpolyline("LAWN", true, square) + "0\nENDBLK\n8\n0\n";
  const DxfPlan plan = read_dxf_plan(dir.write("b.dxf", dxf("", block)));
  EXPECT_TRUE(plan.rings.empty());
}

TEST(DxfPlan, WhatIsNotADrawingIsRefused) {
  test::TempDir dir;
  EXPECT_THROW(read_dxf_plan(dir.file("missing.dxf")), IoError);
  EXPECT_THROW(read_dxf_plan(dir.write("t.dxf", "just text\n")), FormatError);
  EXPECT_THROW(read_dxf_plan(dir.write("b.dxf", std::string("AutoCAD Binary DXF\r\n\x1a\0", 22))),
               FormatError);
}

}  // namespace
}  // namespace verdant::site
