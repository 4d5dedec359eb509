// SPDX-License-Identifier: GPL-3.0-or-later
#include "verdant/surface/mesh.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include "verdant/io/cloud_io.hpp"

namespace verdant::surface {
namespace {

namespace fs = std::filesystem;

// The unit square as two triangles.
TriangleMesh square() {
  TriangleMesh m;
  m.vertices = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}};
  m.triangles = {{0, 1, 2}, {0, 2, 3}};
  return m;
}

TriangleMesh tetrahedron() {
  TriangleMesh m;
  m.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  m.triangles = {{0, 2, 1}, {0, 1, 3}, {1, 2, 3}, {0, 3, 2}};
  return m;
}

PointCloud grid_on_square(float z, int n = 50) {
  PointCloud c;
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < n; ++j) c.points.emplace_back((static_cast<float>(i) + 0.5f) / static_cast<float>(n),
                                                       (static_cast<float>(j) + 0.5f) / static_cast<float>(n), z);
  }
  return c;
}

TEST(MeshQuality, KnownAnswersOnASquare) {
  const auto q = mesh_quality(square(), grid_on_square(0.0f));
  EXPECT_NEAR(q.area_m2, 1.0, 1e-9);
  EXPECT_NEAR(q.boundary_length_m, 4.0, 1e-6);
  EXPECT_EQ(q.boundary_edges, 4u);
  EXPECT_TRUE(q.manifold);
  EXPECT_FALSE(q.watertight);
  EXPECT_LT(q.mean_distance_m, 1e-7);
  EXPECT_LT(q.fraction_outside_support, 0.01);
  // Lifted 10 cm, the data lie 10 cm from the surface everywhere.
  const auto lifted = mesh_quality(square(), grid_on_square(0.1f));
  EXPECT_NEAR(lifted.mean_distance_m, 0.1, 1e-5);
  EXPECT_NEAR(lifted.max_distance_m, 0.1, 1e-5);
}

TEST(MeshQuality, SurfaceFarFromTheDataIsOutsideItsSupport) {
  // Data on the left half only: the right half of the square is unsupported.
  PointCloud half;
  for (const auto& p : grid_on_square(0.0f).points) {
    if (p.x() < 0.5f) half.points.push_back(p);
  }
  const auto q = mesh_quality(square(), half);
  EXPECT_NEAR(q.fraction_outside_support, 0.5, 0.05);
}

TEST(MeshQuality, TopologyFlags) {
  PointCloud data;
  data.points = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {0.3f, 0.3f, 0.3f}};
  const auto closed = mesh_quality(tetrahedron(), data);
  EXPECT_TRUE(closed.watertight);
  EXPECT_EQ(closed.boundary_edges, 0u);
  // Two triangles touching at one vertex (a bow tie): not manifold there.
  TriangleMesh bowtie;
  bowtie.vertices = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {-1, 0, 0}, {-1, -1, 0}};
  bowtie.triangles = {{0, 1, 2}, {0, 3, 4}};
  const auto tie = mesh_quality(bowtie, data);
  EXPECT_EQ(tie.non_manifold_vertices, 1u);
  EXPECT_FALSE(tie.manifold);
  // Three triangles on one edge.
  TriangleMesh fin = square();
  fin.vertices.emplace_back(0.5f, 0.5f, 1.0f);
  fin.triangles.push_back({0, 2, 4});
  EXPECT_EQ(mesh_quality(fin, data).non_manifold_edges, 1u);
}

TEST(SplitNonmanifoldVertices, ABowTieBecomesTwoFans) {
  TriangleMesh bowtie;
  bowtie.vertices = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {-1, 0, 0}, {-1, -1, 0}};
  bowtie.triangles = {{0, 1, 2}, {0, 3, 4}};
  bowtie.confidence = {1, 1, 1, 1, 0.5f};
  EXPECT_EQ(split_nonmanifold_vertices(bowtie), 1u);
  ASSERT_EQ(bowtie.vertices.size(), 6u);
  EXPECT_EQ(bowtie.vertices[5], bowtie.vertices[0]);
  EXPECT_EQ(bowtie.confidence.size(), 6u);
  PointCloud data;
  data.points = {{0, 0, 0}, {1, 0, 0}, {-1, 0, 0}};
  EXPECT_TRUE(mesh_quality(bowtie, data).manifold);
  // A manifold mesh is left alone.
  TriangleMesh closed = tetrahedron();
  EXPECT_EQ(split_nonmanifold_vertices(closed), 0u);
  EXPECT_EQ(closed.vertices.size(), 4u);
}

TEST(MeshQuality, BadInputGetsAClearError) {
  EXPECT_THROW(mesh_quality(TriangleMesh{}, grid_on_square(0)), std::invalid_argument);
  EXPECT_THROW(mesh_quality(square(), PointCloud{}), std::invalid_argument);
  TriangleMesh broken = square();
  broken.triangles.push_back({0, 1, 9});
  EXPECT_THROW(mesh_quality(broken, grid_on_square(0)), std::invalid_argument);
  TriangleMesh flat;
  flat.vertices = {{0, 0, 0}, {1, 0, 0}, {2, 0, 0}};
  flat.triangles = {{0, 1, 2}};
  EXPECT_THROW(mesh_quality(flat, grid_on_square(0)), std::invalid_argument);
}

TEST(ColourFromCloud, VerticesTakeTheirNeighboursColour) {
  TriangleMesh m = square();
  PointCloud c = grid_on_square(0.0f);
  for (const auto& p : c.points) {
    c.colors.push_back(p.x() < 0.5f ? Rgb8{200, 10, 10} : Rgb8{10, 10, 200});
  }
  colour_from_cloud(m, c, 4);
  ASSERT_EQ(m.colors.size(), 4u);
  EXPECT_EQ(m.colors[0], (Rgb8{200, 10, 10}));
  EXPECT_EQ(m.colors[1], (Rgb8{10, 10, 200}));
  for (float conf : m.confidence) EXPECT_GT(conf, 0.2f);
  // A vertex far from every point has little confidence.
  m.vertices[2] = {5, 5, 5};
  colour_from_cloud(m, c, 4);
  EXPECT_LT(m.confidence[2], 0.01f);
  PointCloud grey = grid_on_square(0.0f);
  EXPECT_THROW(colour_from_cloud(m, grey, 4), std::invalid_argument);  // no colours to map
}

TEST(WriteMesh, PlyAndObjKeepTheOriginAndAreWholeOrAbsent) {
  const fs::path dir = fs::temp_directory_path() / "verdant-test-write-mesh";
  fs::remove_all(dir);
  fs::create_directories(dir);
  TriangleMesh m = square();
  m.origin = {500000.0, 4000000.0, 12.5};
  m.colors.assign(4, Rgb8{1, 2, 3});
  write_mesh(m, (dir / "square.ply").string());
  const auto read = io::read_cloud((dir / "square.ply").string());
  EXPECT_EQ(read.cloud.size(), 4u);
  EXPECT_EQ(read.cloud.origin, m.origin);
  EXPECT_TRUE(read.cloud.has_colors());
  write_mesh(m, (dir / "square.obj").string());
  std::ifstream obj(dir / "square.obj");
  std::stringstream text;
  text << obj.rdbuf();
  EXPECT_NE(text.str().find("# verdant_origin 500000 4000000 12.5"), std::string::npos);
  EXPECT_NE(text.str().find("f 1 3 4"), std::string::npos);
  EXPECT_THROW(write_mesh(m, (dir / "square.stl").string()), std::invalid_argument);
  EXPECT_THROW(write_mesh(m, (dir / "missing" / "square.ply").string()), std::exception);
  std::size_t files = 0;
  for ([[maybe_unused]] const auto& entry : fs::directory_iterator(dir)) ++files;
  EXPECT_EQ(files, 2u);  // no temporary left behind
  fs::remove_all(dir);
}

}  // namespace
}  // namespace verdant::surface
