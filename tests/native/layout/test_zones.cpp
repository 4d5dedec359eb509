// SPDX-License-Identifier: GPL-3.0-or-later
// The scene matrix: validation, CGAL's simplicity test, rasterised site plans.
#include <gtest/gtest.h>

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

}  // namespace
}  // namespace verdant::layout
