// SPDX-License-Identifier: GPL-3.0-or-later
// Site zones from a scan: a synthetic site with known lawn, paving, a building and a tree.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <stdexcept>

#include "verdant/site/classify.hpp"

namespace verdant::site {
namespace {

using layout::Zone;

// 40 m x 30 m, 25 points per m2: green lawn, a grey 8 m plaza (x 2..10, y 2..10), a flat-roofed
// 6 m building (x 25..35, y 18..26) and a 7 m tree with a 3 m crown radius at (15, 20).
PointCloud synthetic_site(bool classified) {
  PointCloud cloud;
  cloud.origin = Eigen::Vector3d(500000.0, 4000000.0, 10.0);
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  std::normal_distribution<float> noise(0.0f, 0.02f);
  for (int i = 0; i < 40 * 30 * 25; ++i) {
    const float x = 40 * u(rng), y = 30 * u(rng);
    float z = 0.02f * x + noise(rng);
    Rgb8 colour{70, 130, 50};
    std::uint8_t cls = asprs::kGround;
    if (x > 2 && x < 10 && y > 2 && y < 10) colour = {150, 150, 148};
    if (x > 25 && x < 35 && y > 18 && y < 26) {
      z += 6.0f;
      colour = {140, 70, 60};
      cls = asprs::kUnclassified;
    }
    const float d = std::hypot(x - 15.0f, y - 20.0f);
    if (d < 3.0f && u(rng) < 0.8f) {  // some beams reach the ground through the crown
      z += 4.0f + 3.0f * std::sqrt(1.0f - d * d / 9.0f);
      colour = {50, 100, 40};
      cls = asprs::kUnclassified;
    }
    cloud.points.emplace_back(x, y, z);
    cloud.colors.push_back(colour);
    if (classified) cloud.classification.push_back(cls);
  }
  return cloud;
}

Zone at(const ClassifyResult& r, double x, double y) {
  const int c = static_cast<int>((x + 500000.0 - r.zones.origin_x) / r.zones.cell_size_m);
  const int row = static_cast<int>((y + 4000000.0 - r.zones.origin_y) / r.zones.cell_size_m);
  return static_cast<Zone>(r.zones.at(c, row));
}

TEST(ClassifySite, KnownSiteFromTheFilesGroundClass) {
  ClassifyOptions o;
  o.cell_m = 0.5;
  const ClassifyResult r = classify_site(synthetic_site(true), o);
  EXPECT_TRUE(r.ground_from_file);
  EXPECT_EQ(r.buildings, 1u);
  EXPECT_EQ(at(r, 30, 22), Zone::Building);
  EXPECT_EQ(at(r, 6, 6), Zone::Paving);
  EXPECT_EQ(at(r, 20, 5), Zone::Lawn);
  ASSERT_EQ(r.trees.size(), 1u);
  EXPECT_NEAR(r.trees[0].x - 500000.0, 15.0, 0.75);
  EXPECT_NEAR(r.trees[0].y - 4000000.0, 20.0, 0.75);
  EXPECT_NEAR(r.trees[0].height_m, 7.0, 0.5);
  EXPECT_NEAR(r.trees[0].crown_diameter_m, 6.0, 1.2);
  EXPECT_EQ(at(r, 15, 20), Zone::Tree);  // its drip line is protected
}

TEST(ClassifySite, GroundFilterStandsInForAMissingClass) {
  ClassifyOptions o;
  o.cell_m = 0.5;
  const ClassifyResult r = classify_site(synthetic_site(false), o);
  EXPECT_FALSE(r.ground_from_file);
  EXPECT_EQ(at(r, 30, 22), Zone::Building);
  EXPECT_EQ(r.trees.size(), 1u);
}

TEST(ClassifySite, EmptyOrGroundlessCloudIsRefused) {
  EXPECT_THROW(classify_site(PointCloud{}), std::invalid_argument);
  PointCloud c = synthetic_site(true);
  std::fill(c.classification.begin(), c.classification.end(), asprs::kUnclassified);
  c.classification[0] = asprs::kGround;  // one ground point: still classifies
  EXPECT_NO_THROW(classify_site(c));
}

// 60 m x 40 m of colourless airborne returns at 2 per m2 on ground sloping 2 %, with 4 cm of
// micro-relief, and a pond (x 20..40, y 10..30) whose surface returns lie at one level, 5 mm
// of range noise on them. `pond_fall` tilts the pond's surface (rise over run along x); `side`
// is its edge in metres.
PointCloud level_water_site(float pond_fall = 0.0f, float side = 20.0f) {
  PointCloud cloud;
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  std::normal_distribution<float> relief(0.0f, 0.04f), range(0.0f, 0.005f);
  for (int i = 0; i < 60 * 40 * 2; ++i) {
    const float x = 60 * u(rng), y = 40 * u(rng);
    const bool pond = x > 20 && x < 20 + side && y > 10 && y < 10 + side;
    const float z = pond ? -0.3f + pond_fall * (x - 20) + range(rng) : 0.02f * x + relief(rng);
    cloud.points.emplace_back(x, y, z);
    cloud.classification.push_back(asprs::kGround);
  }
  return cloud;
}

Zone zone_at(const ClassifyResult& r, double x, double y) {
  return static_cast<Zone>(r.zones.at(static_cast<int>((x - r.zones.origin_x) / r.zones.cell_size_m),
                                      static_cast<int>((y - r.zones.origin_y) / r.zones.cell_size_m)));
}

TEST(ClassifySite, LevelSheetOfReturnsIsOpenWater) {
  const ClassifyResult r = classify_site(level_water_site());
  EXPECT_EQ(zone_at(r, 30, 20), Zone::Water);
  EXPECT_EQ(zone_at(r, 24, 14), Zone::Water);
  EXPECT_EQ(zone_at(r, 10, 20), Zone::Lawn);
  EXPECT_EQ(zone_at(r, 50, 20), Zone::Lawn);
  std::size_t water = 0;
  for (auto z : r.zones.cells) water += z == static_cast<std::uint8_t>(Zone::Water);
  const double m2 = static_cast<double>(water) * r.zones.cell_size_m * r.zones.cell_size_m;
  EXPECT_GT(m2, 0.7 * 400.0);  // the window reaches over the shore: the rim is lost
  EXPECT_LT(m2, 1.05 * 400.0);
  ClassifyOptions off;
  off.water_rms_m = 0.0;
  EXPECT_EQ(zone_at(classify_site(level_water_site(), off), 30, 20), Zone::Lawn);
}

TEST(ClassifySite, SheetThatFallsOneInHundredIsNotWater) {
  // Graded paving or a drained lawn as smooth as water but not level.
  const ClassifyResult r = classify_site(level_water_site(0.01f));
  for (auto z : r.zones.cells) EXPECT_NE(z, static_cast<std::uint8_t>(Zone::Water));
}

TEST(ClassifySite, LevelPatchTooSmallForAPondIsNotWater) {
  const ClassifyResult r = classify_site(level_water_site(0.0f, 5.0f));  // 25 m2 < 50 m2
  for (auto z : r.zones.cells) EXPECT_NE(z, static_cast<std::uint8_t>(Zone::Water));
}

TEST(ClassifySite, GreenLevelGroundStaysLawn) {
  // A laser-graded sports field: as level as the pond, but colour says grass.
  PointCloud c = level_water_site();
  c.colors.assign(c.size(), Rgb8{70, 130, 50});
  const ClassifyResult r = classify_site(c);
  EXPECT_EQ(zone_at(r, 30, 20), Zone::Lawn);
}

}  // namespace
}  // namespace verdant::site
