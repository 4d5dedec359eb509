// SPDX-License-Identifier: GPL-3.0-or-later
#include "verdant/registration/target.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numeric>
#include <random>
#include <vector>

namespace verdant::registration {
namespace {

// A square of n x n points `spacing` apart on z = 0, each moved by up to `jitter` spacings in x
// and y; `ring[i]` is how many rows point i lies in from the square's edge.
PointCloud square(int n, float spacing, float jitter, std::vector<int>& ring) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> u(-jitter, jitter);
  PointCloud cloud;
  ring.clear();
  for (int a = 0; a < n; ++a) {
    for (int b = 0; b < n; ++b) {
      cloud.points.emplace_back((static_cast<float>(a) + u(rng)) * spacing,
                                (static_cast<float>(b) + u(rng)) * spacing, 0.0f);
      ring.push_back(std::min({a, b, n - 1 - a, n - 1 - b}));
    }
  }
  return cloud;
}

// Every point's normal (and boundary) estimated, as the registrations do for their pairs.
void estimate_all(const Target& target) {
  std::vector<std::uint32_t> all(target.size());
  std::iota(all.begin(), all.end(), 0u);
  target.require_normals(all);
}

// The target reorders its points (Morton order): ring of each by position.
int ring_of(const Eigen::Vector3f& p, int n, float spacing) {
  const int a = static_cast<int>(std::lround(p.x() / spacing)),
            b = static_cast<int>(std::lround(p.y() / spacing));
  return std::min({a, b, n - 1 - a, n - 1 - b});
}

TEST(TargetBoundary, ASquaresOutermostRowIsItsBoundaryAndItsInsideIsNot) {
  const int n = 41;
  const float spacing = 0.01f;
  std::vector<int> ring;
  const Target target(square(n, spacing, 0.0f, ring));
  estimate_all(target);
  for (std::uint32_t i = 0; i < target.size(); ++i) {
    const int r = ring_of(target.points()[i], n, spacing);
    if (r == 0) {
      EXPECT_TRUE(target.on_boundary(i)) << "edge point " << i;
    }
    if (r >= 3) {
      EXPECT_FALSE(target.on_boundary(i)) << "inner point " << i << " in ring " << r;
    }
  }
}

TEST(TargetBoundary, AnUnevenSamplingKeepsItsInsideOffTheBoundary) {
  // Points moved by up to a third of their spacing: the neighbours' centroid wanders, but not
  // by a quarter of their radius.
  const int n = 41;
  const float spacing = 0.01f;
  std::vector<int> ring;
  const Target target(square(n, spacing, 0.33f, ring));
  estimate_all(target);
  std::size_t edge = 0, edge_flagged = 0;
  for (std::uint32_t i = 0; i < target.size(); ++i) {
    const int r = ring_of(target.points()[i], n, spacing);
    if (r >= 3) {
      EXPECT_FALSE(target.on_boundary(i)) << "inner point " << i << " in ring " << r;
    }
    if (r == 0) {
      ++edge;
      edge_flagged += target.on_boundary(i) ? 1 : 0;
    }
  }
  EXPECT_GE(edge_flagged, edge * 9 / 10);
}

TEST(TargetBoundary, AClosedSurfaceHasNone) {
  // A sphere sampled evenly (a Fibonacci lattice): no edge anywhere.
  PointCloud sphere;
  const int count = 4000;
  const double golden = M_PI * (3.0 - std::sqrt(5.0));
  for (int k = 0; k < count; ++k) {
    const double z = 1.0 - 2.0 * (k + 0.5) / count, r = std::sqrt(1.0 - z * z);
    sphere.points.emplace_back(static_cast<float>(r * std::cos(golden * k)),
                               static_cast<float>(r * std::sin(golden * k)), static_cast<float>(z));
  }
  const Target target(sphere);
  estimate_all(target);
  for (std::uint32_t i = 0; i < target.size(); ++i) EXPECT_FALSE(target.on_boundary(i)) << i;
}

TEST(TargetBoundary, NoneWhereTheCloudBringsItsNormals) {
  // Its neighbours are never listed, so nothing is judged.
  std::vector<int> ring;
  PointCloud with_normals = square(21, 0.01f, 0.0f, ring);
  with_normals.normals.assign(with_normals.size(), Eigen::Vector3f::UnitZ());
  const Target given(with_normals);
  estimate_all(given);
  for (std::uint32_t i = 0; i < given.size(); ++i) EXPECT_FALSE(given.on_boundary(i));
}

}  // namespace
}  // namespace verdant::registration
