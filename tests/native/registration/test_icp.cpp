// SPDX-License-Identifier: GPL-3.0-or-later
#include "verdant/registration/icp.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

#include <algorithm>
#include <stdexcept>
#include <string>

#include "registration/clouds.hpp"
#include "verdant/common/kdtree.hpp"

namespace verdant::registration {
namespace {

using test::pose;
using test::rotation_error_deg;
using test::terrain;
using test::transformed;
using test::translation_error_m;

IcpOptions options_for(IcpMetric metric, double overlap = 1.0) {
  IcpOptions o;
  o.metric = metric;
  o.overlap = overlap;
  // Point-to-point creeps along smooth ground (linear convergence): give it room.
  o.convergence.max_iterations = metric == IcpMetric::kPointToPoint ? 400 : 100;
  return o;
}

class IcpMetrics : public ::testing::TestWithParam<IcpMetric> {};

TEST_P(IcpMetrics, KnownAnswerOnTheSamePoints) {
  const PointCloud target = terrain(8000, 1);
  const Eigen::Matrix4d truth = pose(4.0, {1, 2, 3}, {0.03, -0.02, 0.01});
  const PointCloud source = transformed(target, truth.inverse());
  const Target index(target);
  const auto r = icp(to_target_frame(source, index.origin()), index, Eigen::Matrix4d::Identity(), options_for(GetParam()));
  EXPECT_TRUE(r.converged) << r.stop_reason;
  EXPECT_LT(rotation_error_deg(truth, r.T_target_source), 1e-3);
  EXPECT_LT(translation_error_m(truth, r.T_target_source), 1e-5);
}

INSTANTIATE_TEST_SUITE_P(Both, IcpMetrics, ::testing::Values(IcpMetric::kPointToPoint, IcpMetric::kPointToPlane),
                         [](const auto& info) {
                           return info.param == IcpMetric::kPointToPoint ? "PointToPoint" : "PointToPlane";
                         });

TEST(PointToPlaneIcp, InverseRegistrationGivesTheInverse) {
  // Point-to-point is left out: on two different samplings it creeps along the surface and stops
  // a few tenths of a degree short (the reason point-to-plane is the default).
  // Two different samplings of the same ground: A onto B and B onto A compose to the identity.
  const PointCloud a = terrain(6000, 2);
  const PointCloud b = transformed(terrain(6000, 3), pose(3.0, {0, 0, 1}, {0.02, 0.01, 0.0}));
  const Target ta(a), tb(b);
  const auto ab = icp(to_target_frame(a, tb.origin()), tb, Eigen::Matrix4d::Identity(), options_for(IcpMetric::kPointToPlane, 0.95));
  const auto ba = icp(to_target_frame(b, ta.origin()), ta, Eigen::Matrix4d::Identity(), options_for(IcpMetric::kPointToPlane, 0.95));
  ASSERT_TRUE(ab.converged && ba.converged) << ab.stop_reason << " / " << ba.stop_reason;
  const Eigen::Matrix4d product = absolute_transform(ab.T_target_source, tb.origin()) *
                                  absolute_transform(ba.T_target_source, ta.origin());
  EXPECT_LT(rotation_error_deg(Eigen::Matrix4d::Identity(), product), 0.05);
  EXPECT_LT(translation_error_m(Eigen::Matrix4d::Identity(), product), 1e-3);
}

// The source covers more ground than the target: a third of its points have no partner.
struct PartialOverlap {
  PointCloud target = terrain(8000, 4, -1.0f, 0.4f);
  Eigen::Matrix4d truth = pose(3.0, {1, -1, 2}, {0.02, 0.03, -0.01});
  PointCloud source = transformed(terrain(8000, 5, -1.0f, 1.0f), truth.inverse());
};

TEST(TrimmedIcp, TrimmingRecoversWhatPlainIcpCannot) {
  const PartialOverlap scene;
  const Target index(scene.target);
  const auto source = to_target_frame(scene.source, index.origin());
  IcpOptions plain = options_for(IcpMetric::kPointToPlane, 1.0);
  IcpOptions trimmed = options_for(IcpMetric::kPointToPlane, 0.65);
  const auto a = icp(source, index, Eigen::Matrix4d::Identity(), plain);
  const auto b = icp(source, index, Eigen::Matrix4d::Identity(), trimmed);
  const double plain_error = rotation_error_deg(scene.truth, a.T_target_source);
  const double trimmed_error = rotation_error_deg(scene.truth, b.T_target_source);
  EXPECT_LT(trimmed_error, 0.1) << b.stop_reason << " after " << b.iterations;
  EXPECT_GT(plain_error, 5 * trimmed_error) << a.stop_reason << " after " << a.iterations;
  EXPECT_LT(translation_error_m(scene.truth, b.T_target_source), 2e-3);
  // Each reports the share it kept: all of it, and the k it was given.
  EXPECT_EQ(a.overlap, 1.0);
  EXPECT_EQ(b.overlap, 0.65);
}

TEST(TrimmedIcp, AutomaticOverlapFindsTheSharedPart) {
  const PartialOverlap scene;
  const Target index(scene.target);
  IcpOptions o = options_for(IcpMetric::kPointToPlane);
  o.auto_overlap = true;
  const auto r = icp(to_target_frame(scene.source, index.origin()), index, Eigen::Matrix4d::Identity(), o);
  EXPECT_TRUE(r.converged) << r.stop_reason;
  EXPECT_LT(rotation_error_deg(scene.truth, r.T_target_source), 0.1);
  // The source's x runs over [-1, 1] and the target's over [-1, 0.4]: 0.7 of it is shared, and
  // the estimate (in steps of 0.05) is reported.
  EXPECT_NEAR(r.overlap, 0.7, 0.1);
}

// The bounded correspondence search must not change the answer: the same iterations and pose
// as searching every point in full, with fixed and estimated overlap and with a distance limit,
// from the truth's 3 degrees and from 12, with a fifth of the source far off the target, and at
// reaches from below the kept pairs' distance (which leaves kept pairs beyond the bound at
// every iteration, searched again in full) to well beyond it.
TEST(TrimmedIcp, BoundedSearchGivesTheAnswerOfTheFullSearch) {
  const PartialOverlap scene;
  const Target index(scene.target);
  PointCloud cluttered = scene.source;
  std::mt19937 rng(31);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  for (std::size_t i = 0; i < 2000; ++i) {
    cluttered.points.push_back(
        Eigen::Vector3f(3.0f * u(rng), 3.0f * u(rng), 0.5f + 2.0f * std::abs(u(rng))));
  }
  const Eigen::Matrix4d far_start = pose(9.0, {1, 1, 0}, {0.05, -0.04, 0.02});
  int cases = 0;
  for (const PointCloud* cloud : {&scene.source, static_cast<const PointCloud*>(&cluttered)}) {
    const auto source = to_target_frame(*cloud, index.origin());
    for (const bool from_far : {false, true}) {
      const Eigen::Matrix4d start = from_far ? far_start : Eigen::Matrix4d::Identity().eval();
      for (int variant = 0; variant < 3; ++variant) {
        IcpOptions full = options_for(IcpMetric::kPointToPlane, 0.65);
        full.auto_overlap = variant == 1;
        if (variant == 2) full.max_correspondence_m = 0.05;
        full.search_reach = 0.0;
        const auto b = icp(source, index, start, full);
        for (const double reach : {0.5, 1.0, 2.0, 4.0}) {
          IcpOptions o = full;
          o.search_reach = reach;
          const auto a = icp(source, index, start, o);
          SCOPED_TRACE(std::string(cloud == &cluttered ? "cluttered" : "plain") + " source, " +
                       (from_far ? "far" : "near") + " start, variant " + std::to_string(variant) +
                       ", reach " + std::to_string(reach));
          EXPECT_EQ(a.iterations, b.iterations);
          EXPECT_EQ(a.converged, b.converged);
          EXPECT_LT((a.T_target_source - b.T_target_source).cwiseAbs().maxCoeff(), 1e-9);
          ++cases;
        }
      }
    }
  }
  EXPECT_EQ(cases, 48);
  // And the cluttered source still lands on the truth with the overlap estimated.
  IcpOptions o = options_for(IcpMetric::kPointToPlane);
  o.auto_overlap = true;
  const auto r =
      icp(to_target_frame(cluttered, index.origin()), index, Eigen::Matrix4d::Identity(), o);
  EXPECT_TRUE(r.converged) << r.stop_reason;
  EXPECT_LT(rotation_error_deg(scene.truth, r.T_target_source), 0.1);
}

TEST(TrimmedIcp, IterationCapIsNotConvergence) {
  const PointCloud target = terrain(4000, 6);
  const Eigen::Matrix4d truth = pose(5.0, {0, 1, 0}, {0.05, 0, 0});
  const Target index(target);
  IcpOptions o = options_for(IcpMetric::kPointToPoint);
  o.convergence.max_iterations = 2;
  const auto r = icp(to_target_frame(transformed(target, truth.inverse()), index.origin()), index,
                     Eigen::Matrix4d::Identity(), o);
  EXPECT_FALSE(r.converged);
  EXPECT_EQ(r.iterations, 2);
  EXPECT_NE(r.stop_reason.find("iteration cap"), std::string::npos);
}

TEST(TrimmedIcp, PairsBeyondTheDistanceLimitNeverCount) {
  // Far apart and a limit smaller than the gap: nothing to pair, said so.
  const PointCloud target = terrain(2000, 7);
  const Target index(target);
  IcpOptions o = options_for(IcpMetric::kPointToPoint);
  o.max_correspondence_m = 0.05;
  const auto r = icp(to_target_frame(transformed(target, pose(0, {0, 0, 1}, {5, 0, 0})), index.origin()), index,
                     Eigen::Matrix4d::Identity(), o);
  EXPECT_FALSE(r.converged);
  EXPECT_NE(r.stop_reason.find("too few correspondences"), std::string::npos);
}

TEST(PointToPlaneIcp, ATargetThatIsAllEdgeStillAligns) {
  // Twenty points of ground: a point's 16 neighbours are most of the patch, so all but a few
  // near its middle lie on the boundary, and the pairs the solve leaves out are nearly all
  // there is; it takes them back.
  const PointCloud target = terrain(20, 12, -0.6f, 0.6f);
  const Target index(target);
  const Eigen::Matrix4d truth = pose(1.0, {0, 0, 1}, {0.01, -0.005, 0.002});
  const auto r = icp(to_target_frame(transformed(target, truth.inverse()), index.origin()), index,
                     Eigen::Matrix4d::Identity(), options_for(IcpMetric::kPointToPlane, 0.95));
  std::size_t edge = 0;
  for (std::uint32_t i = 0; i < index.size(); ++i) edge += index.on_boundary(i) ? 1 : 0;
  EXPECT_GE(edge, index.size() - 3) << "the case needs all but a few points on the edge";
  EXPECT_TRUE(r.converged) << r.stop_reason;
  EXPECT_LT(rotation_error_deg(truth, r.T_target_source), 1e-3);
  EXPECT_LT(translation_error_m(truth, r.T_target_source), 1e-5);
}

TEST(Evaluate, FlatGroundIsDegenerateAlongThePlane) {
  PointCloud plane;
  for (int i = 0; i < 60; ++i) {
    for (int j = 0; j < 60; ++j) plane.points.emplace_back(0.05f * i, 0.05f * j, 0.0f);
  }
  const Target index(plane);
  RegistrationResult r;
  evaluate(to_target_frame(plane, index.origin()), index, 0.01, r);
  EXPECT_DOUBLE_EQ(r.fitness, 1.0);
  EXPECT_NEAR(r.inlier_rmse_m, 0.0, 1e-9);
  EXPECT_TRUE(r.degenerate);
  // Sliding in x and y and turning about z leave the error unchanged.
  int translations = 0, rotations = 0;
  for (const auto& w : r.weak_directions) {
    translations += w.rfind("translation", 0) == 0 ? 1 : 0;
    rotations += w.rfind("rotation", 0) == 0 ? 1 : 0;
  }
  EXPECT_EQ(translations, 2) << ::testing::PrintToString(r.weak_directions);
  EXPECT_EQ(rotations, 1) << ::testing::PrintToString(r.weak_directions);
}

TEST(Evaluate, CurvedGroundIsNotDegenerate) {
  const PointCloud target = terrain(5000, 8);
  const Target index(target);
  RegistrationResult r;
  evaluate(to_target_frame(target, index.origin()), index, 0.01, r);
  EXPECT_FALSE(r.degenerate) << ::testing::PrintToString(r.weak_directions);
  EXPECT_DOUBLE_EQ(r.fitness, 1.0);
}

// evaluate() fills in the score from its own correspondences, and the global search ranks its
// starts by fitness_at on several cores: each must be what the standalone form, or the full
// evaluation, gives, at the identity and at poses off it.
TEST(Evaluate, ScoreAndFitnessAreTheStandaloneOnes) {
  const PointCloud target = terrain(5000, 8);
  const PointCloud source = terrain(5000, 9);
  const Target index(target);
  const auto local = to_target_frame(source, index.origin());
  for (const Eigen::Matrix4d& T : {Eigen::Matrix4d(Eigen::Matrix4d::Identity()), pose(2.0, {0, 0, 1}, {0.01, 0.0, 0.0}),
                                   pose(3.0, {0, 1, 1}, {0.05, 0.0, 0.01})}) {
    RegistrationResult r;
    r.T_target_source = T;
    evaluate(local, index, 0.02, r, 0.01);
    EXPECT_GT(r.alignment_score, 0.0);
    EXPECT_DOUBLE_EQ(r.alignment_score, alignment_score(local, index, T, 0.01));
    EXPECT_GT(r.fitness, 0.0);
    EXPECT_DOUBLE_EQ(fitness_at(local, index, T, 0.02), r.fitness);
  }
  // A score reaching beyond the inlier distance comes from every pair, exactly.
  RegistrationResult wide;
  wide.T_target_source = pose(2.0, {0, 0, 1}, {0.01, 0.0, 0.0});
  evaluate(local, index, 0.005, wide, 0.01);
  EXPECT_DOUBLE_EQ(wide.alignment_score, alignment_score(local, index, wide.T_target_source, 0.01));
  RegistrationResult none;
  evaluate({}, index, 0.005, none, 0.01);
  EXPECT_EQ(none.alignment_score, 0.0);
  EXPECT_EQ(none.fitness, 0.0);
  RegistrationResult unscored;
  evaluate(local, index, 0.02, unscored);
  EXPECT_EQ(unscored.alignment_score, RegistrationResult().alignment_score);
  EXPECT_EQ(fitness_at({}, index, Eigen::Matrix4d::Identity(), 0.02), 0.0);
}

// Beyond 8,192 inliers the score is estimated from the degeneracy test's even sample of them:
// within a hundredth of the exact score, and still telling a close pose from a loose one.
TEST(Evaluate, ScoreOfALargeSourceIsEstimatedWithinAHundredth) {
  const PointCloud target = terrain(60000, 8);
  const PointCloud source = terrain(40000, 9);
  const Target index(target);
  const auto local = to_target_frame(source, index.origin());
  double previous = 2.0;
  for (const double shift : {0.0, 0.004, 0.008}) {
    const Eigen::Matrix4d T = pose(1.0, {0, 1, 1}, {0.0, 0.0, shift});
    RegistrationResult r;
    r.T_target_source = T;
    evaluate(local, index, 0.03, r, 0.01);
    const double exact = alignment_score(local, index, T, 0.01);
    EXPECT_NEAR(r.alignment_score, exact, 0.01) << "shifted " << shift << " m";
    EXPECT_LT(r.alignment_score, previous);
    previous = r.alignment_score;
  }
}

// The target's walk over the neighbour lists the normals left must give the nearest point for
// every query, from hints that are right, near, far, unlisted or out of range: nanoflann's
// KD-tree over the same points is the independent oracle.
TEST(TargetNearest, WalkAgreesWithTheTree) {
  const PointCloud target = terrain(20000, 12);
  const Target index(target);
  const KdTree oracle(index.points());
  // Lists for two thirds of the points (a fine stage touches part of the target).
  std::vector<std::uint32_t> some;
  for (std::uint32_t i = 0; i < index.size(); ++i) {
    if (i % 3 != 0) some.push_back(i);
  }
  index.require_normals(some);
  std::mt19937 rng(13);
  std::uniform_int_distribution<std::uint32_t> any(0, static_cast<std::uint32_t>(index.size() - 1));
  std::size_t checked = 0;
  for (std::uint32_t i = 0; i < index.size(); i += 7) {
    // Queries a fraction of the spacing (1.4 cm) off the surface, where the walk answers, and
    // farther, where it must hand over to the tree.
    std::normal_distribution<float> jitter(0.0f, i % 2 == 0 ? 0.002f : 0.02f);
    const Eigen::Vector3f q = index.points()[i] + Eigen::Vector3f(jitter(rng), jitter(rng), 5.0f * jitter(rng));
    const auto truth = oracle.nearest(q);
    for (const std::uint32_t hint : {i, truth.first, any(rng), static_cast<std::uint32_t>(i + 1 < index.size() ? i + 1 : 0),
                                     std::numeric_limits<std::uint32_t>::max()}) {
      const auto walked = index.nearest(q, hint);
      ASSERT_EQ(walked.second, truth.second) << "query " << i << ", hint " << hint;
      EXPECT_EQ((index.points()[walked.first] - q).squaredNorm(), (index.points()[truth.first] - q).squaredNorm());
      ++checked;
    }
  }
  EXPECT_GT(checked, 10000u);
  // Within a bound: the nearest when it is nearer, otherwise kNone and the bound, whether the
  // walk or the tree found it.
  std::size_t capped = 0;
  for (std::uint32_t i = 0; i < index.size(); i += 13) {
    const Eigen::Vector3f q =
        index.points()[i] + Eigen::Vector3f(0.01f, -0.01f, i % 2 == 0 ? 0.002f : 0.1f);
    const auto truth = oracle.nearest(q);
    for (const float bound : {0.25f * truth.second, 4.0f * truth.second}) {
      for (const std::uint32_t hint : {i, any(rng), Target::kNone}) {
        const auto [j, d] = index.nearest(q, hint, bound);
        if (truth.second < bound) {
          ASSERT_EQ(d, truth.second) << "query " << i << ", hint " << hint << ", bound " << bound;
        } else {
          ASSERT_EQ(j, Target::kNone) << "query " << i << ", hint " << hint << ", bound " << bound;
          ASSERT_EQ(d, bound);
          ++capped;
        }
      }
    }
  }
  EXPECT_GT(capped, 500u);
  // Before any normals there are no lists: the target's tree answers.
  const Target fresh(target);
  const Eigen::Vector3f q = fresh.points()[5] + Eigen::Vector3f(0.002f, 0.0f, 0.001f);
  EXPECT_EQ(fresh.nearest(q, 5).second, oracle.nearest(q).second);
}

TEST(TrimmedIcp, RejectsBadOptions) {
  const PointCloud target = terrain(500, 9);
  const Target index(target);
  const auto source = to_target_frame(target, index.origin());
  IcpOptions o;
  o.overlap = 0.0;
  EXPECT_THROW(icp(source, index, Eigen::Matrix4d::Identity(), o), std::invalid_argument);
  o.overlap = 1.5;
  EXPECT_THROW(icp(source, index, Eigen::Matrix4d::Identity(), o), std::invalid_argument);
  o = IcpOptions();
  o.convergence.max_iterations = 0;
  EXPECT_THROW(icp(source, index, Eigen::Matrix4d::Identity(), o), std::invalid_argument);
  for (const double reach :
       {-1.0, std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity()}) {
    o = IcpOptions();
    o.search_reach = reach;
    EXPECT_THROW(icp(source, index, Eigen::Matrix4d::Identity(), o), std::invalid_argument)
        << reach;
  }
  Eigen::Matrix4d scaled = Eigen::Matrix4d::Identity() * 2.0;
  scaled(3, 3) = 1.0;
  EXPECT_THROW(icp(source, index, scaled, IcpOptions()), std::invalid_argument);
  Buffer<Eigen::Vector3f> two(2, Eigen::Vector3f::Zero());
  EXPECT_THROW(icp(two, index, Eigen::Matrix4d::Identity(), IcpOptions()), std::invalid_argument);
}

}  // namespace
}  // namespace verdant::registration
