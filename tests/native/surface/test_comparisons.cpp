// SPDX-License-Identifier: GPL-3.0-or-later
#include "verdant/surface/comparisons.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <stdexcept>

namespace verdant::surface {
namespace {

// Points on the unit sphere (Fibonacci lattice), with outward normals when asked.
PointCloud sphere(std::size_t n, bool normals) {
  PointCloud c;
  const double golden = M_PI * (3.0 - std::sqrt(5.0));
  for (std::size_t i = 0; i < n; ++i) {
    const double z = 1.0 - 2.0 * (static_cast<double>(i) + 0.5) / static_cast<double>(n);
    const double r = std::sqrt(1.0 - z * z), a = golden * static_cast<double>(i);
    const Eigen::Vector3f p(static_cast<float>(r * std::cos(a)), static_cast<float>(r * std::sin(a)), static_cast<float>(z));
    c.points.push_back(p);
    if (normals) c.normals.push_back(p);
  }
  return c;
}

double worst_radius_error(const TriangleMesh& mesh) {
  double worst = 0.0;
  for (const auto& v : mesh.vertices) worst = std::max(worst, std::abs(static_cast<double>(v.norm()) - 1.0));
  return worst;
}

TEST(PoissonCgal, ASphereWithNormalsIsClosedAndRound) {
  ComparisonReport report;
  const auto mesh = poisson_cgal(sphere(3000, true), report);
  EXPECT_FALSE(report.normals_estimated);
  ASSERT_GT(mesh.triangles.size(), 200u);  // CGAL's mesher: facets of about 30 spacings' radius bound
  EXPECT_LT(worst_radius_error(mesh), 0.05);
  const auto q = mesh_quality(mesh, sphere(3000, false));
  EXPECT_TRUE(q.watertight);
  EXPECT_LT(q.mean_distance_m, 0.02);  // the chords of facets some 0.2 rad across
}

TEST(PoissonCgal, NormalsAreEstimatedWhenMissing) {
  ComparisonReport report;
  const auto mesh = poisson_cgal(sphere(3000, false), report);
  EXPECT_TRUE(report.normals_estimated);
  EXPECT_LT(worst_radius_error(mesh), 0.05);
}

TEST(GreedyProjectionPcl, ScatteredPointsOnAPlaneBecomeASheetOnIt) {
  // Scattered, not a regular grid: on co-circular points the greedy triangulation may overlap.
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> u(0.0f, 2.0f);
  PointCloud sheet;
  for (int i = 0; i < 3000; ++i) {
    sheet.points.emplace_back(u(rng), u(rng), 0.0f);
    sheet.normals.emplace_back(0.0f, 0.0f, 1.0f);
  }
  ComparisonReport report;
  const auto mesh = greedy_projection_pcl(sheet, 0.0, report);
  ASSERT_GT(mesh.triangles.size(), 4000u);  // about two per point
  const auto q = mesh_quality(mesh, sheet);
  EXPECT_LT(q.mean_distance_m, 1e-3);  // in the plane; a few points sit beside small holes
  // Greedy projection leaves holes where the sampling is irregular (its edges are bounded by
  // mu times each point's nearest-neighbour distance): about 2.6 of the 4 m^2 are covered.
  EXPECT_GT(q.area_m2, 2.0);
  EXPECT_LT(q.area_m2, 4.05);
}

TEST(AdvancingFrontCgal, ASphereWithoutNormals) {
  ComparisonReport report;
  const auto mesh = advancing_front_cgal(sphere(2000, false), report);
  ASSERT_GT(mesh.triangles.size(), 3000u);  // a closed sphere has 2n - 4
  EXPECT_LT(mesh_quality(mesh, sphere(2000, false)).mean_distance_m, 1e-6);  // vertices are the points
}

TEST(Comparisons, TooFewPointsGetAClearError) {
  ComparisonReport report;
  PointCloud few = sphere(10, true);
  EXPECT_THROW(poisson_cgal(few, report), std::invalid_argument);
  PointCloud two = sphere(2, true);
  EXPECT_THROW(greedy_projection_pcl(two, 0.0, report), std::invalid_argument);
  EXPECT_THROW(advancing_front_cgal(two, report), std::invalid_argument);
}

}  // namespace
}  // namespace verdant::surface
