// SPDX-License-Identifier: GPL-3.0-or-later
// The scene matrix: validation, CGAL's simplicity test, rasterised site plans and their
// outlines traced back.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <stdexcept>

#include "verdant/layout/layout.hpp"

namespace verdant::layout {
namespace {

Ring square(double x0, double y0, double side) {
  return {{x0, y0}, {x0 + side, y0}, {x0 + side, y0 + side}, {x0, y0 + side}};
}

TEST(Zones, RasterisedSquareHasTheKnownCellCounts) {
  // A 10 m lawn with a 4 m building at one corner, on 0.5 m cells: 400 cells, 64 building.
  const ZoneRaster z =
      rasterize_zones({{square(0, 0, 10), {}, Zone::Lawn}, {square(0, 0, 4), {}, Zone::Building}},
                      0.5, Zone::Outside);
  EXPECT_EQ(z.width, 20);
  EXPECT_EQ(z.height, 20);
  EXPECT_EQ(z.count(Zone::Building), 64u);
  EXPECT_EQ(z.count(Zone::Lawn), 400u - 64u);
  EXPECT_EQ(z.at(0, 0), static_cast<std::uint8_t>(Zone::Building));  // later polygons win
}

TEST(Zones, HolesAreCutOut) {
  const ZoneRaster z =
      rasterize_zones({{square(0, 0, 10), {square(2, 2, 2)}, Zone::Lawn}}, 1.0, Zone::Water);
  EXPECT_EQ(z.count(Zone::Water), 4u);
  EXPECT_EQ(z.count(Zone::Lawn), 96u);
}

TEST(Zones, SelfIntersectingRingIsRefused) {
  const Ring bowtie{{0, 0}, {10, 10}, {10, 0}, {0, 10}};
  EXPECT_FALSE(is_simple(bowtie));
  EXPECT_TRUE(is_simple(square(0, 0, 1)));
  EXPECT_THROW(rasterize_zones({{bowtie, {}, Zone::Lawn}}, 1.0, Zone::Outside),
               std::invalid_argument);
}

TEST(Zones, DegenerateInputIsRefused) {
  EXPECT_THROW(rasterize_zones({}, 1.0, Zone::Outside), std::invalid_argument);
  EXPECT_THROW(rasterize_zones({{{{0, 0}, {1, 1}}, {}, Zone::Lawn}}, 1.0, Zone::Outside),
               std::invalid_argument);
  EXPECT_THROW(rasterize_zones({{square(0, 0, 1), {}, Zone::Lawn}}, 0.0, Zone::Outside),
               std::invalid_argument);
  ZoneRaster bad;
  bad.width = 2;
  bad.height = 2;
  bad.cells = {0, 1, 2, 99};
  EXPECT_THROW(bad.validate(), std::invalid_argument);
  bad.cells = {0, 1};
  EXPECT_THROW(bad.validate(), std::invalid_argument);
}

double ring_area(const Ring& r) {
  double a = 0;
  for (std::size_t i = 0, j = r.size() - 1; i < r.size(); j = i++)
    a += (r[j].x * r[i].y - r[i].x * r[j].y);
  return std::abs(a) / 2;
}

double polygon_area(const LabelledPolygon& p) {
  double a = ring_area(p.outer);
  for (const Ring& h : p.holes) a -= ring_area(h);
  return a;
}

TEST(ZoneOutlines, KnownRasterGivesItsRegions) {
  // The 10 m lawn with a building block in its middle: one building square of 16 m2 and one
  // lawn polygon of 84 m2 with the building as its hole.
  const ZoneRaster z = rasterize_zones(
      {{square(100, 200, 10), {}, Zone::Lawn}, {square(103, 203, 4), {}, Zone::Building}}, 0.5,
      Zone::Outside);
  const std::vector<LabelledPolygon> outlines = vectorize_zones(z, 0.0);
  ASSERT_EQ(outlines.size(), 2u);
  for (const LabelledPolygon& p : outlines) {
    if (p.label == Zone::Building) {
      EXPECT_NEAR(polygon_area(p), 16.0, 1e-9);
      EXPECT_TRUE(p.holes.empty());
      for (const Vec2& v : p.outer) {
        EXPECT_TRUE(v.x == 103.0 || v.x == 107.0) << v.x;
        EXPECT_TRUE(v.y == 203.0 || v.y == 207.0) << v.y;
      }
    } else {
      EXPECT_EQ(p.label, Zone::Lawn);
      EXPECT_NEAR(polygon_area(p), 84.0, 1e-9);
      ASSERT_EQ(p.holes.size(), 1u);
      EXPECT_NEAR(ring_area(p.holes[0]), 16.0, 1e-9);
    }
  }
  // Labels can be left out (the plan draws neither the cells outside the site nor lawn).
  EXPECT_EQ(vectorize_zones(z, 0.0, {Zone::Lawn}).size(), 1u);
}

TEST(ZoneOutlines, RasterisingTheOutlinesGivesTheRasterBack) {
  // Random blobs of every label: the exact outlines rasterise to the same cells.
  std::mt19937 rng(7);
  ZoneRaster z;
  z.origin_x = 500000.5;
  z.origin_y = 4100001.5;  // on the cell grid, where rasterize_zones puts its origin
  z.cell_size_m = 0.5;
  z.width = 37;
  z.height = 23;
  z.cells.assign(static_cast<std::size_t>(z.width * z.height), 0);
  std::uniform_int_distribution<int> col(0, z.width - 1), row(0, z.height - 1), lab(0, 8),
      rad(1, 4);
  for (int blob = 0; blob < 25; ++blob) {
    const int c0 = col(rng), r0 = row(rng), r = rad(rng), l = lab(rng);
    for (int y = 0; y < z.height; ++y)
      for (int x = 0; x < z.width; ++x)
        if ((x - c0) * (x - c0) + (y - r0) * (y - r0) <= r * r)
          z.cells[static_cast<std::size_t>(y * z.width + x)] = static_cast<std::uint8_t>(l);
  }
  const std::vector<LabelledPolygon> outlines = vectorize_zones(z, 0.0);
  double area = 0;
  for (const LabelledPolygon& p : outlines) area += polygon_area(p);
  EXPECT_NEAR(area, z.width * z.height * 0.25, 1e-6);
  const ZoneRaster back = rasterize_zones(outlines, z.cell_size_m, Zone::Outside);
  ASSERT_EQ(back.width, z.width);
  ASSERT_EQ(back.height, z.height);
  EXPECT_NEAR(back.origin_x, z.origin_x, 1e-9);
  EXPECT_NEAR(back.origin_y, z.origin_y, 1e-9);
  EXPECT_EQ(back.cells, z.cells);
}

TEST(ZoneOutlines, SimplifiedOutlinesStayWithinTheTolerance) {
  // A disc of 8 m radius on 0.25 m cells traces as a staircase of many vertices; simplified
  // within one cell it keeps its area to a few per cent with far fewer vertices.
  ZoneRaster z;
  z.cell_size_m = 0.25;
  z.width = z.height = 80;
  z.cells.assign(80 * 80, static_cast<std::uint8_t>(Zone::Lawn));
  for (int y = 0; y < 80; ++y)
    for (int x = 0; x < 80; ++x)
      if (std::hypot((x + 0.5) * 0.25 - 10, (y + 0.5) * 0.25 - 10) < 8)
        z.cells[static_cast<std::size_t>(y * 80 + x)] = static_cast<std::uint8_t>(Zone::Water);
  const auto exact = vectorize_zones(z, 0.0, {Zone::Lawn});
  const auto simple = vectorize_zones(z, 0.25, {Zone::Lawn});
  ASSERT_EQ(exact.size(), 1u);
  ASSERT_EQ(simple.size(), 1u);
  EXPECT_LT(simple[0].outer.size() * 3, exact[0].outer.size());
  EXPECT_NEAR(polygon_area(simple[0]), M_PI * 64, 0.03 * M_PI * 64);
  for (const Vec2& v : simple[0].outer) EXPECT_NEAR(std::hypot(v.x - 10, v.y - 10), 8, 0.5);
}

TEST(ZoneOutlines, DegenerateInputIsRefusedOrTrivial) {
  ZoneRaster one;
  one.width = one.height = 1;
  one.cells = {static_cast<std::uint8_t>(Zone::Water)};
  const auto outlines = vectorize_zones(one, 0.0);
  ASSERT_EQ(outlines.size(), 1u);
  EXPECT_EQ(outlines[0].label, Zone::Water);
  EXPECT_NEAR(polygon_area(outlines[0]), 1.0, 1e-12);
  EXPECT_TRUE(vectorize_zones(one, 0.0, {Zone::Water}).empty());
  EXPECT_THROW(vectorize_zones(one, -1.0), std::invalid_argument);
  ZoneRaster empty;
  EXPECT_THROW(vectorize_zones(empty, 0.0), std::invalid_argument);
}

}  // namespace
}  // namespace verdant::layout
