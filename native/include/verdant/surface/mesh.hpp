// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <string>

#include "verdant/common/kdtree.hpp"
#include "verdant/common/point_cloud.hpp"

namespace verdant::surface {

// A triangle mesh with the clouds' float64 origin: absolute = origin + vertex. Colours and
// confidence are empty or hold one entry per vertex.
struct TriangleMesh {
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  Buffer<Eigen::Vector3f> vertices;
  Buffer<std::array<std::uint32_t, 3>> triangles;
  Buffer<Rgb8> colors;
  // How far the data support each vertex, in [0, 1]: 1 / (1 + (d / s)^2), d the distance to the
  // nearest input point and s the local point spacing there. 1 on the data, 0.5 one spacing away.
  Buffer<float> confidence;

  bool empty() const { return triangles.empty(); }
  // Throws std::invalid_argument for a triangle naming a missing vertex or attributes of the
  // wrong length.
  void check_consistent() const;
};

// Colours each vertex with the mean colour of its k nearest cloud points (KD-tree; the paper's
// colour mapping, Section II.A) and sets its confidence. The cloud must have colours for the
// first; confidence is set either way. Throws std::invalid_argument for an empty cloud or k = 0.
void colour_from_cloud(TriangleMesh& mesh, const PointCloud& cloud, int k = 8, bool colours = true);
// The same with the cloud's KD-tree and local spacing (local_spacing) given, for a caller that
// has built them already; both must be of `cloud`'s points, in its order.
void colour_from_cloud(TriangleMesh& mesh, const PointCloud& cloud, const KdTree& tree,
                       const Buffer<float>& spacing, int k = 8, bool colours = true);

// Makes every vertex manifold: where the triangles round a vertex form several fans that touch
// only at it (two patches meeting at a corner), each fan beyond the first gets its own copy of
// the vertex (position, colour and confidence alike). Returns how many copies were made.
std::size_t split_nonmanifold_vertices(TriangleMesh& mesh);

struct MeshQualityOptions {
  std::size_t samples = 200000;  // points sampled uniformly over the surface
  std::uint64_t seed = 1;
  // A surface point is outside the data's support when farther than this many local point
  // spacings from every input point.
  double support_spacings = 2.0;
};

struct MeshQuality {
  std::size_t vertices = 0, triangles = 0;
  double area_m2 = 0.0;
  // Input points to the surface (point-to-triangle): how closely the mesh follows the data.
  double mean_distance_m = 0.0, max_distance_m = 0.0;
  // Surface samples to their nearest input point: how far the mesh strays from the data,
  // never below the data's own spacing.
  double surface_mean_distance_m = 0.0, surface_max_distance_m = 0.0;
  double area_outside_support_m2 = 0.0;
  double fraction_outside_support = 0.0;
  double boundary_length_m = 0.0;
  std::size_t boundary_edges = 0;
  std::size_t non_manifold_edges = 0, non_manifold_vertices = 0;
  bool manifold = false;    // every edge in at most two triangles, every vertex one fan
  bool watertight = false;  // manifold and without boundary
  double point_spacing_m = 0.0;  // median local spacing of the input
};

// Measures `mesh` against the cloud it was made from. Throws std::invalid_argument for an empty
// mesh or cloud.
MeshQuality mesh_quality(const TriangleMesh& mesh, const PointCloud& cloud, const MeshQualityOptions& options = {});

// Local spacing of each point: the mean distance to its `k` nearest neighbours (itself excluded).
Buffer<float> local_spacing(const PointCloud& cloud, int k = 4);

enum class MeshFormat { kAuto, kPly, kObj };

// Writes PLY (binary little-endian; vertex x y z relative to an `obj_info verdant_origin X Y Z`
// line, red green blue, confidence; face vertex_indices) or OBJ (vertices relative to the origin
// given in a `# verdant_origin X Y Z` comment, colours as the common `v x y z r g b` extension).
// The format follows the extension for kAuto. Written to a temporary file and renamed, so a
// failure never leaves a partial file.
void write_mesh(const TriangleMesh& mesh, const std::string& path, MeshFormat format = MeshFormat::kAuto,
                const std::string& comment = {});

}  // namespace verdant::surface

namespace verdant::surface {

// Heights of the mesh under points (x, y in absolute site coordinates), by barycentric
// interpolation in the triangle below each point (seen from above); NaN where no triangle
// lies under a point. For planting plants on the terrain.
std::vector<double> sample_heights(const TriangleMesh& mesh,
                                   const std::vector<std::array<double, 2>>& xy);

}  // namespace verdant::surface
