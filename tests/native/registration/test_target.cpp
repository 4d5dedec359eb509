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

// A square of 41 x 41 points 1 cm apart on z = 0, each moved by up to `jitter` spacings in x
// and y.
constexpr int kSide = 41;
constexpr float kSpacing = 0.01f;

PointCloud square(int n, float spacing, float jitter) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> u(-jitter, jitter);
  PointCloud cloud;
  for (int a = 0; a < n; ++a) {
    for (int b = 0; b < n; ++b) {
      cloud.points.emplace_back((static_cast<float>(a) + u(rng)) * spacing,
                                (static_cast<float>(b) + u(rng)) * spacing, 0.0f);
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

// How the square's points were judged: those of its outermost row, how many of them lie on
// the boundary, and how many of the points three or more rows in do (the target reorders its
// points, so each one's row comes from its position).
struct Judged {
  std::size_t edge = 0, edge_on_boundary = 0, inside_on_boundary = 0;
};

Judged judge_square(float jitter) {
  const Target target(square(kSide, kSpacing, jitter));
  estimate_all(target);
  Judged judged;
  for (std::uint32_t i = 0; i < target.size(); ++i) {
    const Eigen::Vector3f& p = target.points()[i];
    const int a = static_cast<int>(std::lround(p.x() / kSpacing)),
              b = static_cast<int>(std::lround(p.y() / kSpacing));
    const int ring = std::min({a, b, kSide - 1 - a, kSide - 1 - b});
    if (ring == 0) {
      ++judged.edge;
      judged.edge_on_boundary += target.on_boundary(i) ? 1 : 0;
    }
    if (ring >= 3) judged.inside_on_boundary += target.on_boundary(i) ? 1 : 0;
  }
  return judged;
}

TEST(TargetBoundary, ASquaresOutermostRowIsItsBoundaryAndItsInsideIsNot) {
  const Judged judged = judge_square(0.0f);
  EXPECT_EQ(judged.edge, 4u * (kSide - 1));
  EXPECT_EQ(judged.edge_on_boundary, judged.edge);
  EXPECT_EQ(judged.inside_on_boundary, 0u);
}

TEST(TargetBoundary, AnUnevenSamplingKeepsItsInsideOffTheBoundary) {
  // Points moved by up to a third of their spacing: the neighbours' centroid wanders, but not
  // by a quarter of their radius.
  const Judged judged = judge_square(0.33f);
  EXPECT_EQ(judged.inside_on_boundary, 0u);
  EXPECT_GE(judged.edge_on_boundary, judged.edge * 9 / 10);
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
  PointCloud with_normals = square(21, kSpacing, 0.0f);
  with_normals.normals.assign(with_normals.size(), Eigen::Vector3f::UnitZ());
  const Target given(with_normals);
  estimate_all(given);
  for (std::uint32_t i = 0; i < given.size(); ++i) EXPECT_FALSE(given.on_boundary(i));
}

}  // namespace
}  // namespace verdant::registration
