// SPDX-License-Identifier: GPL-3.0-or-later
// The paper's surface comparisons through CGAL and PCL. Only the conversions are ours.
#include "verdant/surface/comparisons.hpp"

#include <CGAL/Advancing_front_surface_reconstruction.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Surface_mesh.h>
#include <CGAL/compute_average_spacing.h>
#include <CGAL/poisson_surface_reconstruction.h>
#include <pcl/kdtree/kdtree_flann.h>
#include <pcl/point_types.h>
#include <pcl/surface/gp3.h>

#include <array>
#include <chrono>
#include <stdexcept>
#include <utility>
#include <vector>

#include "verdant/common/errors.hpp"
#include "verdant/preprocess/normals.hpp"

namespace verdant::surface {

namespace {

using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
using Point3 = Kernel::Point_3;
using Vector3 = Kernel::Vector_3;

void require(const PointCloud& cloud, std::size_t minimum, const char* method) {
  cloud.check_consistent();
  if (cloud.size() < minimum) {
    throw std::invalid_argument(std::string(method) + " needs at least " + std::to_string(minimum) + " points; the cloud has " +
                                std::to_string(cloud.size()));
  }
}

// The cloud's own normals where every point has one, else PCA normals (propagated).
PointCloud with_normals(const PointCloud& cloud, ComparisonReport& report) {
  PointCloud out = cloud;
  bool complete = out.has_normals();
  if (complete) {
    for (const auto& n : out.normals) complete = complete && n.squaredNorm() > 0.5f;
  }
  if (!complete) {
    preprocess::NormalOptions o;
    o.orientation = preprocess::NormalOrientation::kPropagate;
    preprocess::estimate_normals(out, o);
    report.normals_estimated = true;
  }
  return out;
}

// CGAL's messages end in a newline; errors here are one line.
std::string one_line(std::string text) {
  for (char& c : text) {
    if (c == '\n' || c == '\r') c = ' ';
  }
  while (!text.empty() && text.back() == ' ') text.pop_back();
  return text;
}

double elapsed(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t).count();
}

}  // namespace

TriangleMesh poisson_cgal(const PointCloud& cloud, ComparisonReport& report) {
  const auto start = std::chrono::steady_clock::now();
  require(cloud, 30, "CGAL's Poisson reconstruction");
  report = {"poisson (CGAL)", false, 0.0};
  const PointCloud oriented = with_normals(cloud, report);
  std::vector<std::pair<Point3, Vector3>> points;
  points.reserve(oriented.size());
  for (std::size_t i = 0; i < oriented.size(); ++i) {
    const auto& p = oriented.points[i];
    const auto& n = oriented.normals[i];
    if (n.squaredNorm() < 0.5f) continue;  // a degenerate neighbourhood: no normal to give
    points.emplace_back(Point3(p.x(), p.y(), p.z()), Vector3(n.x(), n.y(), n.z()));
  }
  if (points.size() < 30) throw std::invalid_argument("fewer than 30 points have a normal: nothing for Poisson to integrate");
  // Poisson closes every surface; on an open, one-sided cloud (terrain, a facade) the implicit
  // function has no inside, and CGAL's surface mesher refines without end or asserts. Such a
  // cloud shows itself by normals that mostly agree: their mean has a length near one, where a
  // closed object's is near zero.
  Vector3 mean(0, 0, 0);
  for (const auto& pn : points) mean = mean + pn.second;
  const double agreement = std::sqrt(mean.squared_length()) / static_cast<double>(points.size());
  if (agreement > 0.7) {
    throw Error("the cloud is an open, one-sided surface (its normals agree to " + std::to_string(agreement) +
                "), which CGAL's Poisson cannot close; open surfaces such as terrain suit --method terrain");
  }
  const double spacing = CGAL::compute_average_spacing<CGAL::Sequential_tag>(
      points, 6, CGAL::parameters::point_map(CGAL::First_of_pair_property_map<std::pair<Point3, Vector3>>()));
  CGAL::Surface_mesh<Point3> surface;
  bool ok = false;
  try {
    ok = CGAL::poisson_surface_reconstruction_delaunay(
        points.begin(), points.end(), CGAL::First_of_pair_property_map<std::pair<Point3, Vector3>>(),
        CGAL::Second_of_pair_property_map<std::pair<Point3, Vector3>>(), surface, spacing);
  } catch (const CGAL::Failure_exception& e) {
    // CGAL's surface mesher asserts on some open or nearly flat clouds (terrain above all).
    throw Error("CGAL's Poisson reconstruction failed on this cloud (" + one_line(e.message()) +
                "); open surfaces such as terrain suit --method terrain");
  }
  if (!ok) throw Error("CGAL's Poisson solver failed (it found no inside point or did not converge)");
  TriangleMesh mesh;
  mesh.origin = cloud.origin;
  std::vector<std::uint32_t> index(surface.number_of_vertices() + surface.number_of_removed_vertices());
  for (auto v : surface.vertices()) {
    index[v.idx()] = static_cast<std::uint32_t>(mesh.vertices.size());
    const Point3& p = surface.point(v);
    mesh.vertices.emplace_back(static_cast<float>(p.x()), static_cast<float>(p.y()), static_cast<float>(p.z()));
  }
  for (auto f : surface.faces()) {
    std::array<std::uint32_t, 3> t{};
    int k = 0;
    for (auto v : CGAL::vertices_around_face(surface.halfedge(f), surface)) {
      if (k < 3) t[static_cast<std::size_t>(k)] = index[v.idx()];
      ++k;
    }
    if (k == 3) mesh.triangles.push_back(t);
  }
  report.elapsed_ms = elapsed(start);
  return mesh;
}

TriangleMesh greedy_projection_pcl(const PointCloud& cloud, double search_radius_m, ComparisonReport& report) {
  const auto start = std::chrono::steady_clock::now();
  require(cloud, 3, "greedy projection triangulation");
  report = {"gpt (PCL)", false, 0.0};
  const PointCloud oriented = with_normals(cloud, report);
  pcl::PointCloud<pcl::PointNormal>::Ptr points(new pcl::PointCloud<pcl::PointNormal>);
  points->resize(oriented.size());
  for (std::size_t i = 0; i < oriented.size(); ++i) {
    auto& q = (*points)[i];
    q.x = oriented.points[i].x();
    q.y = oriented.points[i].y();
    q.z = oriented.points[i].z();
    q.normal_x = oriented.normals[i].x();
    q.normal_y = oriented.normals[i].y();
    q.normal_z = oriented.normals[i].z();
  }
  if (!(search_radius_m > 0)) {
    const Buffer<float> spacing = local_spacing(cloud, 4);
    std::vector<float> sorted(spacing.begin(), spacing.end());
    std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
    search_radius_m = 3.0 * sorted[sorted.size() / 2];
  }
  pcl::search::KdTree<pcl::PointNormal>::Ptr tree(new pcl::search::KdTree<pcl::PointNormal>);
  tree->setInputCloud(points);
  pcl::GreedyProjectionTriangulation<pcl::PointNormal> gp3;
  gp3.setSearchRadius(search_radius_m);
  gp3.setMu(2.5);
  gp3.setMaximumNearestNeighbors(100);
  gp3.setMaximumSurfaceAngle(M_PI / 4);
  gp3.setMinimumAngle(M_PI / 18);
  gp3.setMaximumAngle(2 * M_PI / 3);
  gp3.setNormalConsistency(false);
  gp3.setInputCloud(points);
  gp3.setSearchMethod(tree);
  std::vector<pcl::Vertices> polygons;
  try {
    gp3.reconstruct(polygons);
  } catch (const pcl::PCLException& e) {
    throw Error("PCL's greedy projection failed on this cloud (" + one_line(e.what()) + ")");
  }
  TriangleMesh mesh;
  mesh.origin = cloud.origin;
  mesh.vertices = oriented.points;
  for (const auto& polygon : polygons) {
    if (polygon.vertices.size() == 3) {
      mesh.triangles.push_back({static_cast<std::uint32_t>(polygon.vertices[0]),
                                static_cast<std::uint32_t>(polygon.vertices[1]),
                                static_cast<std::uint32_t>(polygon.vertices[2])});
    }
  }
  report.elapsed_ms = elapsed(start);
  return mesh;
}

TriangleMesh advancing_front_cgal(const PointCloud& cloud, ComparisonReport& report) {
  const auto start = std::chrono::steady_clock::now();
  require(cloud, 4, "advancing front reconstruction");
  report = {"ball-pivoting (CGAL advancing front)", false, 0.0};
  std::vector<Point3> points;
  points.reserve(cloud.size());
  for (const auto& p : cloud.points) points.emplace_back(p.x(), p.y(), p.z());
  std::vector<std::array<std::size_t, 3>> facets;
  try {
    CGAL::advancing_front_surface_reconstruction(points.begin(), points.end(), std::back_inserter(facets));
  } catch (const CGAL::Failure_exception& e) {
    throw Error("CGAL's advancing front reconstruction failed on this cloud (" + one_line(e.message()) + ")");
  }
  TriangleMesh mesh;
  mesh.origin = cloud.origin;
  mesh.vertices = cloud.points;
  mesh.triangles.reserve(facets.size());
  for (const auto& f : facets) {
    mesh.triangles.push_back({static_cast<std::uint32_t>(f[0]), static_cast<std::uint32_t>(f[1]),
                              static_cast<std::uint32_t>(f[2])});
  }
  report.elapsed_ms = elapsed(start);
  return mesh;
}

}  // namespace verdant::surface
