// SPDX-License-Identifier: GPL-3.0-or-later
#include "verdant/surface/screened_poisson.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <stdexcept>

#include "support/test_support.hpp"
#include "verdant/common/errors.hpp"
#include "verdant/io/cloud_io.hpp"

namespace verdant::surface {
namespace {

// n points on a sphere of radius r about c (Fibonacci lattice), with outward normals when asked.
PointCloud sphere(std::size_t n, bool normals, double r = 1.0, Eigen::Vector3f c = Eigen::Vector3f::Zero()) {
  PointCloud cloud;
  const double golden = M_PI * (3.0 - std::sqrt(5.0));
  for (std::size_t i = 0; i < n; ++i) {
    const double z = 1.0 - 2.0 * (static_cast<double>(i) + 0.5) / static_cast<double>(n);
    const double s = std::sqrt(1.0 - z * z), a = golden * static_cast<double>(i);
    const Eigen::Vector3f u(static_cast<float>(s * std::cos(a)), static_cast<float>(s * std::sin(a)), static_cast<float>(z));
    cloud.points.push_back(c + static_cast<float>(r) * u);
    if (normals) cloud.normals.push_back(u);
  }
  return cloud;
}

double signed_volume(const TriangleMesh& mesh) {
  double v = 0.0;
  for (const auto& t : mesh.triangles) {
    const Eigen::Vector3d a = mesh.vertices[t[0]].cast<double>(), b = mesh.vertices[t[1]].cast<double>(),
                          c = mesh.vertices[t[2]].cast<double>();
    v += a.dot(b.cross(c)) / 6.0;
  }
  return v;
}

double worst_radius_error(const TriangleMesh& mesh, double r = 1.0, Eigen::Vector3f c = Eigen::Vector3f::Zero()) {
  double worst = 0.0;
  for (const auto& v : mesh.vertices) worst = std::max(worst, std::abs(static_cast<double>((v - c).norm()) - r));
  return worst;
}

ScreenedPoissonOptions closed(int depth) {
  ScreenedPoissonOptions o;
  o.depth = depth;
  o.trim = PoissonTrim::kNone;
  return o;
}

TEST(ScreenedPoisson, ASphereIsClosedRoundAndFacesOut) {
  ScreenedPoissonReport report;
  const auto mesh = screened_poisson(sphere(4000, true), closed(6), report);
  EXPECT_FALSE(report.normals_estimated);
  EXPECT_FALSE(report.inward_normals_flipped);
  EXPECT_TRUE(report.converged);
  ASSERT_EQ(report.depths.size(), 2u);  // the full base grid at depth 5, then the band at 6
  EXPECT_LT(report.depths[1].unknowns, 65u * 65u * 65u / 2);
  EXPECT_NEAR(report.iso_value, 0.5, 0.02);
  ASSERT_GT(mesh.triangles.size(), 10000u);
  EXPECT_LT(worst_radius_error(mesh), 0.005);  // a cell at depth 6 is 0.034
  const auto q = mesh_quality(mesh, sphere(4000, false));
  EXPECT_TRUE(q.watertight);
  EXPECT_NEAR(signed_volume(mesh), 4.0 / 3.0 * M_PI, 0.02);  // positive: the triangles face out
}

TEST(ScreenedPoisson, DensityThatChangesAcrossTheCloudLeavesNoCracksBetweenDepths) {
  // Dense on the upper half, forty times sparser below: the sparse points splat at coarser
  // depths, so the finest band ends inside the cloud; the surface must still close.
  PointCloud cloud;
  const PointCloud dense = sphere(40000, true), sparse = sphere(1000, true);
  for (const PointCloud* part : {&dense, &sparse}) {
    for (std::size_t i = 0; i < part->size(); ++i) {
      if ((part->points[i].z() > 0) == (part == &dense)) {
        cloud.points.push_back(part->points[i]);
        cloud.normals.push_back(part->normals[i]);
      }
    }
  }
  ScreenedPoissonReport report;
  const auto mesh = screened_poisson(cloud, closed(7), report);
  EXPECT_TRUE(report.converged);
  const auto q = mesh_quality(mesh, cloud);
  EXPECT_TRUE(q.watertight) << q.boundary_edges << " boundary edges, " << q.non_manifold_edges << " non-manifold";
  EXPECT_LT(worst_radius_error(mesh), 0.03);
}

TEST(ScreenedPoisson, TheSurfaceScalesAndMovesWithTheCloud) {
  // Eq. 6: the reconstruction is scale invariant. A sphere of 1,000 m at (5000, 0, 0) gives the
  // unit sphere's mesh scaled and moved.
  ScreenedPoissonReport unit_report, big_report;
  const auto unit = screened_poisson(sphere(3000, true), closed(6), unit_report);
  const Eigen::Vector3f centre(5000.0f, 0.0f, 0.0f);
  const auto big = screened_poisson(sphere(3000, true, 1000.0, centre), closed(6), big_report);
  ASSERT_EQ(unit.triangles.size(), big.triangles.size());
  EXPECT_NEAR(big_report.cell_size_m, 1000.0 * unit_report.cell_size_m, 1e-3 * big_report.cell_size_m);
  double worst = 0.0;
  for (std::size_t i = 0; i < unit.vertices.size(); ++i) {
    worst = std::max(worst, static_cast<double>((big.vertices[i] - centre - 1000.0f * unit.vertices[i]).norm()));
  }
  EXPECT_LT(worst, 1.0);  // float rounding of coordinates near 5,000 m, a thousandth of a cell
}

TEST(ScreenedPoisson, RunsGiveTheSameMeshOnAnyNumberOfThreads) {
  ScreenedPoissonReport a_report, b_report;
  const auto a = screened_poisson(sphere(5000, true), closed(7), a_report);
  const int threads = omp_get_max_threads();
  omp_set_num_threads(1);
  const auto b = screened_poisson(sphere(5000, true), closed(7), b_report);
  omp_set_num_threads(threads);
  ASSERT_EQ(a.triangles.size(), b.triangles.size());
  for (std::size_t i = 0; i < a.vertices.size(); ++i) ASSERT_EQ(a.vertices[i], b.vertices[i]);
  for (std::size_t i = 0; i < a.triangles.size(); ++i) ASSERT_EQ(a.triangles[i], b.triangles[i]);
}

TEST(ScreenedPoisson, DirichletAndNeumannBoundariesBothCloseASphere) {
  for (const auto boundary : {PoissonBoundary::kNeumann, PoissonBoundary::kDirichlet}) {
    auto o = closed(6);
    o.boundary = boundary;
    ScreenedPoissonReport report;
    const auto mesh = screened_poisson(sphere(3000, true), o, report);
    EXPECT_LT(worst_radius_error(mesh), 0.01);
    EXPECT_TRUE(mesh_quality(mesh, sphere(3000, false)).watertight);
  }
}

TEST(ScreenedPoisson, ScreeningPullsTheSurfaceOntoThePoints) {
  // A cube's corners are where plain Poisson rounds most; the screening term holds the surface
  // to the samples (Kazhdan & Hoppe's Fig. 6).
  PointCloud cube;
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  for (int face = 0; face < 6; ++face) {
    const int axis = face / 2;
    const float side = face % 2 ? 1.0f : -1.0f;
    for (int i = 0; i < 2000; ++i) {
      Eigen::Vector3f p(u(rng), u(rng), u(rng));
      p[axis] = side;
      Eigen::Vector3f n = Eigen::Vector3f::Zero();
      n[axis] = side;
      cube.points.push_back(p);
      cube.normals.push_back(n);
    }
  }
  double distance[2];
  for (int screened = 0; screened < 2; ++screened) {
    auto o = closed(6);
    o.screening = screened ? 4.0 : 0.0;
    ScreenedPoissonReport report;
    distance[screened] = mesh_quality(screened_poisson(cube, o, report), cube).mean_distance_m;
  }
  EXPECT_LT(distance[1], 0.5 * distance[0]) << "plain " << distance[0] << ", screened " << distance[1];
}

TEST(ScreenedPoisson, InwardNormalsGiveTheSameSurfaceFacingOut) {
  PointCloud inward = sphere(3000, true);
  for (auto& n : inward.normals) n = -n;
  ScreenedPoissonReport report;
  const auto mesh = screened_poisson(inward, closed(6), report);
  EXPECT_TRUE(report.inward_normals_flipped);
  EXPECT_LT(worst_radius_error(mesh), 0.01);
  EXPECT_NEAR(signed_volume(mesh), 4.0 / 3.0 * M_PI, 0.05);
}

TEST(ScreenedPoisson, NormalsWithRandomSignsAreReplacedByPropagatedOnes) {
  PointCloud mixed = sphere(4000, true);
  std::mt19937 rng(11);
  for (auto& n : mixed.normals) {
    if (rng() & 1) n = -n;
  }
  ScreenedPoissonReport report;
  const auto mesh = screened_poisson(mixed, closed(6), report);
  EXPECT_TRUE(report.normals_reoriented);
  EXPECT_TRUE(report.normals_estimated);
  EXPECT_LT(worst_radius_error(mesh), 0.01);
  EXPECT_TRUE(mesh_quality(mesh, mixed).watertight);
}

TEST(ScreenedPoisson, CloudsWithoutNormalsGetThem) {
  ScreenedPoissonReport report;
  const auto mesh = screened_poisson(sphere(4000, false), closed(6), report);
  EXPECT_TRUE(report.normals_estimated);
  EXPECT_LT(worst_radius_error(mesh), 0.01);
  EXPECT_GT(std::abs(signed_volume(mesh)), 4.0);
}

TEST(ScreenedPoisson, AutomaticTrimmingRemovesTheSurfaceNoPointExplains) {
  // An open cap (the upper third of a sphere): closed by Poisson into a bubble, trimmed back to
  // the cap by --trim auto without any setting.
  PointCloud all = sphere(30000, true), cap;
  for (std::size_t i = 0; i < all.size(); ++i) {
    if (all.points[i].z() > 0.33f) {
      cap.points.push_back(all.points[i]);
      cap.normals.push_back(all.normals[i]);
    }
  }
  ScreenedPoissonReport closed_report, trimmed_report;
  const auto bubble = screened_poisson(cap, closed(7), closed_report);
  ScreenedPoissonOptions o;
  o.depth = 7;
  const auto trimmed = screened_poisson(cap, o, trimmed_report);
  const auto qb = mesh_quality(bubble, cap), qt = mesh_quality(trimmed, cap);
  EXPECT_GT(qb.fraction_outside_support, 0.2);
  EXPECT_LT(qt.fraction_outside_support, 0.01);
  EXPECT_GT(trimmed_report.triangles_trimmed, trimmed.triangles.size() / 3);
  EXPECT_TRUE(qt.manifold);
  EXPECT_FALSE(qt.watertight);
  // The cap itself stays: its area is 2 pi r h = 2 pi (1 - 0.33) = 4.21, and the rim may keep
  // up to two spacings (2 x 0.022) of the bubble round its 4.7 of circumference.
  EXPECT_GT(qt.area_m2, 2.0 * M_PI * 0.67 - 0.05);
  EXPECT_LT(qt.area_m2, 2.0 * M_PI * 0.67 + 0.25);
}

TEST(ScreenedPoisson, VerticesTakeTheColoursOfTheirPoints) {
  PointCloud cloud = sphere(4000, true);
  for (const auto& p : cloud.points) {
    cloud.colors.push_back(p.z() > 0 ? Rgb8{200, 30, 30} : Rgb8{30, 30, 200});
  }
  ScreenedPoissonReport report;
  const auto mesh = screened_poisson(cloud, closed(6), report);
  ASSERT_EQ(mesh.colors.size(), mesh.vertices.size());
  ASSERT_EQ(mesh.confidence.size(), mesh.vertices.size());
  std::size_t right = 0, counted = 0;
  for (std::size_t i = 0; i < mesh.vertices.size(); ++i) {
    if (std::abs(mesh.vertices[i].z()) < 0.1f) continue;  // the seam mixes both
    ++counted;
    right += (mesh.vertices[i].z() > 0) == (mesh.colors[i].r > mesh.colors[i].b);
  }
  EXPECT_EQ(right, counted);
}

TEST(ScreenedPoisson, BadInputIsRefusedWithTheReason) {
  ScreenedPoissonReport report;
  const auto message = [&](const PointCloud& cloud, const ScreenedPoissonOptions& o) -> std::string {
    try {
      screened_poisson(cloud, o, report);
    } catch (const std::exception& e) {
      return e.what();
    }
    return "";
  };
  PointCloud few = sphere(20, true);
  EXPECT_NE(message(few, {}).find("at least 32 points"), std::string::npos);
  EXPECT_NE(message(PointCloud{}, {}).find("at least 32 points"), std::string::npos);
  PointCloud plane;
  for (int i = 0; i < 40; ++i)
    for (int j = 0; j < 40; ++j) {
      plane.points.emplace_back(0.1f * static_cast<float>(i), 0.1f * static_cast<float>(j), 2.0f);
      plane.normals.emplace_back(0.0f, 0.0f, 1.0f);
    }
  EXPECT_NE(message(plane, {}).find("--method terrain"), std::string::npos);
  ScreenedPoissonOptions deep;
  deep.depth = 13;
  EXPECT_NE(message(sphere(100, true), deep).find("depth must be 2 to 12"), std::string::npos);
  ScreenedPoissonOptions negative;
  negative.screening = -1.0;
  EXPECT_NE(message(sphere(100, true), negative).find("screening >= 0"), std::string::npos);
}

TEST(ScreenedPoisson, PointsWithoutAPlaceAreLeftOut) {
  PointCloud cloud = sphere(3000, true);
  cloud.points[10] = Eigen::Vector3f(std::nanf(""), 0.0f, 0.0f);
  ScreenedPoissonReport report;
  auto mesh = screened_poisson(cloud, closed(6), report);
  EXPECT_EQ(report.points_used, 2999u);
  EXPECT_FALSE(report.normals_estimated);
  EXPECT_LT(worst_radius_error(mesh), 0.01);
  // A point whose normal is unknown (zero) makes the cloud's normals incomplete: all are
  // estimated, as for a cloud without any.
  cloud = sphere(3000, true);
  cloud.normals[20] = Eigen::Vector3f::Zero();
  mesh = screened_poisson(cloud, closed(6), report);
  EXPECT_TRUE(report.normals_estimated);
  EXPECT_LT(worst_radius_error(mesh), 0.01);
}

TEST(ScreenedPoisson, ADepthBeyondTheMemoryIsRefusedWithTheEstimate) {
  const PointCloud cloud = sphere(20000, true);
  ScreenedPoissonOptions o;
  o.depth = 10;
  o.max_memory_bytes = 64.0 * 1024 * 1024;
  EXPECT_GT(screened_poisson_memory(cloud, 10), o.max_memory_bytes);
  // While the cells are coarser than the points' spacing, each depth needs about four times the
  // last (the surface's cells); once every point has cells of its own, the band grows with the
  // points alone.
  EXPECT_GT(screened_poisson_memory(cloud, 6), 3.0 * screened_poisson_memory(cloud, 5));
  EXPECT_GT(screened_poisson_memory(cloud, 10), screened_poisson_memory(cloud, 9));
  ScreenedPoissonReport report;
  try {
    screened_poisson(cloud, o, report);
    FAIL() << "depth 10 went ahead in 64 MiB";
  } catch (const Error& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("MiB"), std::string::npos) << what;
    EXPECT_NE(what.find("use --depth"), std::string::npos) << what;
  }
}

TEST(ScreenedPoissonRealData, OneBunnyScanFollowsItsPoints) {
  VERDANT_SHARED_FILE(path, "stanford-bunny-scans/bun000.ply");
  const PointCloud scan = io::read_cloud(path).cloud;
  ScreenedPoissonOptions o;
  o.depth = 7;
  ScreenedPoissonReport report;
  const auto mesh = screened_poisson(scan, o, report);
  EXPECT_TRUE(report.normals_estimated);  // the scan has none
  EXPECT_TRUE(report.converged);
  const auto q = mesh_quality(mesh, scan);
  EXPECT_LT(q.mean_distance_m, 0.3e-3);  // a cell is 1.3 mm
  EXPECT_LT(q.fraction_outside_support, 0.01);
  EXPECT_TRUE(q.manifold);
  EXPECT_GT(q.area_m2, 0.015);  // the scan's side of the bunny, not a scrap of it
}

}  // namespace
}  // namespace verdant::surface
