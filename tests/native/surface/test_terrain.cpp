// SPDX-License-Identifier: GPL-3.0-or-later
#include "verdant/surface/terrain.hpp"

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <random>
#include <stdexcept>

#include "support/test_support.hpp"
#include "verdant/io/cloud_io.hpp"

namespace verdant::surface {
namespace {

double plane(double x, double y) { return 0.1 * x - 0.2 * y + 3.0; }

// Points scattered over a 20 m x 10 m slope, optionally with a round hole and noise.
PointCloud slope(std::size_t n, double hole_radius = 0.0, double noise = 0.0, unsigned seed = 3) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> ux(0.0, 20.0), uy(0.0, 10.0);
  std::normal_distribution<double> dz(0.0, noise > 0 ? noise : 1.0);
  PointCloud cloud;
  cloud.origin = {500000.0, 4000000.0, 100.0};  // survey coordinates: the mesh keeps them
  while (cloud.size() < n) {
    const double x = ux(rng), y = uy(rng);
    if (hole_radius > 0 && std::hypot(x - 10.0, y - 5.0) < hole_radius) continue;
    cloud.points.emplace_back(static_cast<float>(x), static_cast<float>(y),
                              static_cast<float>(plane(x, y) + (noise > 0 ? dz(rng) : 0.0)));
  }
  return cloud;
}

TerrainOptions all_points(double resolution, double smoothing) {
  TerrainOptions o;
  o.ground = TerrainGround::kAll;
  o.resolution_m = resolution;
  o.smoothing = smoothing;
  return o;
}

double worst_plane_error(const TriangleMesh& mesh) {
  double worst = 0.0;
  for (const auto& v : mesh.vertices) worst = std::max(worst, std::abs(v.z() - plane(v.x(), v.y())));
  return worst;
}

TEST(Terrain, APlaneIsReproducedExactly) {
  TerrainReport report;
  const auto mesh = terrain_mesh(slope(40000), all_points(0.5, 0.0), report);
  EXPECT_EQ(report.ground_source, "all points");
  EXPECT_EQ(report.width, 40u);
  EXPECT_LT(worst_plane_error(mesh), 1e-4);
  EXPECT_EQ(mesh.origin, Eigen::Vector3d(500000.0, 4000000.0, 100.0));
  for (const auto& t : mesh.triangles) {  // counter-clockwise from above: normals point up
    const Eigen::Vector3f n = (mesh.vertices[t[1]] - mesh.vertices[t[0]]).cross(mesh.vertices[t[2]] - mesh.vertices[t[0]]);
    ASSERT_GT(n.z(), 0.0f);
  }
  // The vertices are cell centres: the outer half cell of data lies beyond the mesh's edge.
  PointCloud inside = slope(40000);
  std::vector<std::size_t> keep;
  for (std::size_t i = 0; i < inside.size(); ++i) {
    const auto& p = inside.points[i];
    if (p.x() > 0.3f && p.x() < 19.7f && p.y() > 0.3f && p.y() < 9.7f) keep.push_back(i);
  }
  inside.select(keep);
  const auto q = mesh_quality(mesh, inside);
  EXPECT_TRUE(q.manifold);
  EXPECT_LT(q.mean_distance_m, 1e-4);
}

TEST(Terrain, SmoothingKeepsAPlaneAndHalvesTheNoise) {
  TerrainReport report;
  const double sigma = 0.02;
  const auto mesh = terrain_mesh(slope(40000, 0.0, sigma), all_points(0.5, 1.0), report);
  EXPECT_TRUE(report.solver_converged);
  double sum = 0.0;
  for (const auto& v : mesh.vertices) sum += std::pow(v.z() - plane(v.x(), v.y()), 2);
  // About 50 points per cell average the noise down by ~7x; the membrane must not add bias.
  EXPECT_LT(std::sqrt(sum / static_cast<double>(mesh.vertices.size())), sigma / 2);
}

TEST(Terrain, GapsAreFilledHarmonicallyOrLeftOpen) {
  TerrainReport filled;
  TerrainOptions o = all_points(0.5, 0.0);
  o.max_gap_m = -1.0;  // fill every gap
  const auto mesh = terrain_mesh(slope(30000, 2.0), o, filled);
  EXPECT_GT(filled.filled_cells, 15u);
  // Laplace's equation keeps a linear function: the filled hole lies on the plane.
  EXPECT_LT(worst_plane_error(mesh), 1e-3);
  TerrainReport open;
  o.max_gap_m = 0.4;  // less than a cell
  const auto holed = terrain_mesh(slope(30000, 2.0), o, open);
  EXPECT_EQ(open.filled_cells, 0u);
  EXPECT_GT(open.empty_cells, 15u);
  EXPECT_GT(mesh_quality(holed, slope(30000, 2.0)).boundary_edges, mesh_quality(mesh, slope(30000, 2.0)).boundary_edges);
}

TEST(Terrain, HolesTheDataSurroundAreFilledTheLandBeyondTheSurveyIsNot) {
  // Ground points on a ring (4 m to 9 m from the centre of the slope's 20 x 10 m box, clipped
  // by it): the middle is a hole the data surround, the box's corners lie beyond the survey.
  PointCloud ring = slope(60000);
  PointCloud kept;
  kept.origin = ring.origin;
  for (const auto& p : ring.points) {
    const double r = std::hypot(p.x() - 10.0, p.y() - 5.0);
    if (r > 3.0 && r < 9.0) kept.points.push_back(p);
  }
  TerrainReport report;
  TerrainOptions o = all_points(0.5, 0.0);
  o.max_gap_m = 3.5;  // the middle is within reach of the ring
  const auto mesh = terrain_mesh(kept, o, report);
  const std::vector<std::array<double, 2>> probes{
      {500010.0, 4000005.0},   // the middle: filled, on the plane
      {500001.3, 4000000.3}};  // a corner of the grid, 0.9 m beyond the ring: no ground
  const auto z = sample_heights(mesh, probes);
  EXPECT_NEAR(z[0], 100.0 + plane(10.0, 5.0), 1e-3);
  EXPECT_TRUE(std::isnan(z[1]));
  // With every gap filled the corner is ground too.
  o.max_gap_m = -1.0;
  const auto all = terrain_mesh(kept, o, report);
  EXPECT_FALSE(std::isnan(sample_heights(all, probes)[1]));
}

TEST(Terrain, TheGroundClassOrTheFilterChoosesThePoints) {
  PointCloud cloud = slope(20000);
  cloud.classification.assign(cloud.size(), asprs::kGround);
  // A roof 6 m over the middle, classified as building.
  for (int i = 0; i < 2000; ++i) {
    cloud.points.emplace_back(9.0f + 0.001f * static_cast<float>(i % 40), 4.0f + 0.001f * static_cast<float>(i / 40),
                              static_cast<float>(plane(9.0, 4.0) + 6.0));
    cloud.classification.push_back(6);
  }
  TerrainReport report;
  TerrainOptions o;
  o.resolution_m = 0.5;
  PointCloud ground;
  const auto mesh = terrain_mesh(cloud, o, report, {}, &ground);
  EXPECT_EQ(report.ground_source, "classification");
  EXPECT_EQ(report.ground_points, 20000u);
  EXPECT_EQ(ground.size(), 20000u);
  EXPECT_LT(worst_plane_error(mesh), 0.05);
  o.ground = TerrainGround::kAll;
  const auto roofed = terrain_mesh(cloud, o, report);
  EXPECT_GT(worst_plane_error(roofed), 1.0);
}

TEST(Terrain, BadInputGetsAClearError) {
  TerrainReport report;
  EXPECT_THROW(terrain_mesh(PointCloud{}, all_points(0.5, 1.0), report), std::invalid_argument);
  PointCloud two;
  two.points = {{0, 0, 0}, {1, 1, 0}};
  EXPECT_THROW(terrain_mesh(two, all_points(0.5, 1.0), report), std::invalid_argument);
  PointCloud line;
  for (int i = 0; i < 10; ++i) line.points.emplace_back(0.0f, 0.0f, static_cast<float>(i));
  EXPECT_THROW(terrain_mesh(line, all_points(0.0, 1.0), report), std::invalid_argument);
  try {
    terrain_mesh(slope(1000), all_points(1e-4, 1.0), report);
    FAIL() << "a 2-billion-cell grid was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("use a resolution of at least"), std::string::npos) << e.what();
  }
  TerrainOptions classified = all_points(0.5, 1.0);
  classified.ground = TerrainGround::kClassified;
  EXPECT_THROW(terrain_mesh(slope(1000), classified, report), std::invalid_argument);
  EXPECT_THROW(terrain_mesh(slope(1000), all_points(-1.0, 1.0), report), std::invalid_argument);
  EXPECT_THROW(terrain_mesh(slope(1000), all_points(0.5, -1.0), report), std::invalid_argument);
}

TEST(TerrainRealData, AutzenGroundClass) {
  VERDANT_SHARED_FILE(path, "pdal-autzen/autzen_trim.las");
  PointCloud cloud = io::read_cloud(path).cloud;
  scale_coordinates(cloud, Eigen::Vector3d::Constant(0.3048));  // the file is in international feet
  TerrainReport report;
  PointCloud ground;
  const auto mesh = terrain_mesh(cloud, TerrainOptions{}, report, {}, &ground);
  EXPECT_EQ(report.ground_source, "classification");
  EXPECT_TRUE(report.solver_converged);
  ASSERT_FALSE(mesh.colors.empty());
  const auto q = mesh_quality(mesh, ground);
  EXPECT_LT(q.mean_distance_m, 0.1);  // ground points to the mesh, at ~1.8 m cells
  EXPECT_TRUE(q.manifold) << q.non_manifold_edges << " edges, " << q.non_manifold_vertices << " vertices";
}

}  // namespace
}  // namespace verdant::surface
