// SPDX-License-Identifier: GPL-3.0-or-later
#include "verdant/registration/pipeline.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <stdexcept>
#include <vector>

#include "registration/clouds.hpp"
#include "support/test_support.hpp"
#include "verdant/common/parallel.hpp"
#include "verdant/io/cloud_io.hpp"

namespace verdant::registration {
namespace {

using test::pose;
using test::rotation_error_deg;
using test::terrain;
using test::transformed;
using test::translation_error_m;

std::string error_of(const PointCloud& source, const PointCloud& target, const PipelineOptions& options = {}) {
  try {
    register_clouds(source, target, options);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "no error";
}

// Two noisy samplings of one terrain, 8 degrees and 7.5 cm apart: the pair most tests here align.
struct NoisyPair {
  PointCloud target = terrain(15000, 21, -1.0f, 1.0f, 0.001f);
  Eigen::Matrix4d truth = pose(8.0, {0.2, -0.4, 1.0}, {0.06, 0.04, -0.02});
  PointCloud source = transformed(terrain(15000, 22, -1.0f, 1.0f, 0.001f), truth.inverse());
};

class Methods : public ::testing::TestWithParam<Method> {};

TEST_P(Methods, RecoverAKnownPose) {
  const NoisyPair pair;
  PipelineOptions o;
  o.method = GetParam();
  o.sacia.iterations = 200;  // each of PCL's SAC-IA hypotheses costs milliseconds
  const auto r = register_clouds(pair.source, pair.target, o);
  EXPECT_TRUE(r.converged) << r.stop_reason << " " << ::testing::PrintToString(r.stages);
  EXPECT_LT(rotation_error_deg(pair.truth, r.T_target_source), 0.1) << to_string(GetParam());
  EXPECT_LT(translation_error_m(pair.truth, r.T_target_source), 2e-3) << to_string(GetParam());
  EXPECT_GT(r.fitness, 0.95);
  EXPECT_LT(r.inlier_rmse_m, 0.012);  // two random samplings 1.6 cm apart: about half that
  EXPECT_GT(r.timings_ms.at("total"), 0.0);
  EXPECT_FALSE(r.degenerate) << ::testing::PrintToString(r.weak_directions);
}

INSTANTIATE_TEST_SUITE_P(All, Methods,
                         ::testing::Values(Method::kNdtTrimmedIcp, Method::kNdtIcp, Method::kIcp, Method::kNdt,
                                           Method::kSaciaFpfhIcp,
                                           Method::kSaciaShotIcp, Method::kSacia3dscIcp),
                         [](const auto& info) {
                           std::string name = to_string(info.param);
                           for (char& c : name) c = c == '-' ? '_' : c;
                           return name;
                         });

TEST(Pipeline, MethodNamesRoundTrip) {
  for (Method m : {Method::kNdtTrimmedIcp, Method::kNdtIcp, Method::kIcp, Method::kNdt, Method::kSaciaFpfhIcp,
                   Method::kSaciaShotIcp, Method::kSacia3dscIcp}) {
    EXPECT_EQ(method_from_string(to_string(m)), m);
  }
  EXPECT_THROW(method_from_string("ndt+icp"), std::invalid_argument);
}

TEST(Pipeline, SurveyCoordinatesKeepMillimetres) {
  // UTM-sized coordinates: in float32 they would have 0.5 m steps; the float64 origins and the
  // target-frame shift keep the answer exact.
  PointCloud target = terrain(10000, 23);
  target.origin = Eigen::Vector3d(512345.0, 4123456.0, 250.0);
  const Eigen::Matrix4d local = pose(5.0, {0, 0, 1}, {0.04, -0.03, 0.01});
  // The same motion about the survey point: T = S(o) local S(-o).
  Eigen::Matrix4d shift = Eigen::Matrix4d::Identity();
  shift.block<3, 1>(0, 3) = target.origin;
  const Eigen::Matrix4d truth = shift * local * shift.inverse();
  EXPECT_LT(translation_error_m(local, local_transform(truth, target.origin)), 1e-6);
  PointCloud source = transformed(terrain(10000, 24), local.inverse());
  source.origin = target.origin + Eigen::Vector3d(1000.0, -2000.0, 5.0);
  for (auto& p : source.points) p -= Eigen::Vector3f(1000.0f, -2000.0f, 5.0f);
  const auto r = register_clouds(source, target);
  EXPECT_TRUE(r.converged) << r.stop_reason;
  EXPECT_LT(rotation_error_deg(truth, r.T_target_source), 0.05);
  // An absolute translation 4,000 km from the axis of rotation turns a 1e-6 rad rotation
  // difference into metres; the error that matters is where the points are, near the origin.
  const Eigen::Matrix4d estimate = local_transform(r.T_target_source, target.origin);
  EXPECT_LT(translation_error_m(local, estimate), 2e-3);
}

TEST(Pipeline, ASensorFrameCloudPlacedOntoASurveyKeepsMillimetres) {
  // A scan in its sensor's frame (origin 0) placed by its guess onto a survey 4,000 km from the
  // origin: rounded to float32 in the survey's frame before the guess moved it, its points would
  // keep steps of a quarter metre; moved first, in float64, they keep millimetres.
  PointCloud target = terrain(10000, 23);
  target.origin = Eigen::Vector3d(512345.0, 4123456.0, 250.0);
  Eigen::Matrix4d place = pose(30.0, {0, 0, 1}, {0, 0, 0});
  place.block<3, 1>(0, 3) = target.origin + Eigen::Vector3d(0.5, -0.25, 0.0);
  // The source: the target's terrain seen from `place` (its points in the sensor's frame).
  PointCloud source = terrain(10000, 24);
  const Eigen::Matrix4d to_sensor = place.inverse();
  for (auto& p : source.points) {
    const Eigen::Vector3d absolute = target.origin + p.cast<double>();
    p = (to_sensor.block<3, 3>(0, 0) * absolute + to_sensor.block<3, 1>(0, 3)).cast<float>();
  }
  source.origin = Eigen::Vector3d::Zero();
  // The guess: 4 cm and 0.5 degrees off the truth.
  PipelineOptions options;
  options.initial = place * pose(0.5, {0, 0, 1}, {0.03, -0.02, 0.01});
  const auto r = register_clouds(source, target, options);
  EXPECT_TRUE(r.converged) << r.stop_reason;
  EXPECT_LT(rotation_error_deg(place, r.T_target_source), 0.05);
  // The error where the points are: the source's centre, moved by each transform.
  const Eigen::Vector3d centre = source.points[0].cast<double>();
  const Eigen::Vector3d a = place.block<3, 3>(0, 0) * centre + place.block<3, 1>(0, 3);
  const Eigen::Vector3d b = r.T_target_source.block<3, 3>(0, 0) * centre + r.T_target_source.block<3, 1>(0, 3);
  EXPECT_LT((a - b).norm(), 3e-3);
}

TEST(Pipeline, IdenticalCloudsGiveTheIdentity) {
  const PointCloud cloud = terrain(5000, 25);
  const auto r = register_clouds(cloud, cloud);
  EXPECT_TRUE(r.converged) << r.stop_reason;
  EXPECT_LT(rotation_error_deg(Eigen::Matrix4d::Identity(), r.T_target_source), 1e-3);
  EXPECT_LT(translation_error_m(Eigen::Matrix4d::Identity(), r.T_target_source), 1e-5);
  EXPECT_DOUBLE_EQ(r.fitness, 1.0);
}

TEST(Pipeline, CloudsThatDoNotOverlapAreNotConverged) {
  // Other ground, 30 m away: no initial overlap and no shape in common.
  const PointCloud target = terrain(5000, 26);
  PointCloud far_away;
  for (int i = 0; i < 70; ++i) {
    for (int j = 0; j < 70; ++j) far_away.points.emplace_back(30.0f + 0.03f * i, 0.03f * j, 0.3f * std::sin(0.2f * i));
  }
  for (Method m : {Method::kNdtTrimmedIcp, Method::kIcp}) {
    PipelineOptions o;
    o.method = m;
    const auto r = register_clouds(far_away, target, o);
    EXPECT_FALSE(r.converged) << to_string(m) << ": " << r.stop_reason;
    EXPECT_LT(r.fitness, 0.1);
  }
}

TEST(Pipeline, CloudsInDifferentUnitsAreNotConverged) {
  // The source in millimetres, the target in metres: nothing lines up, and the result says so.
  const PointCloud target = terrain(5000, 28);
  PointCloud millimetres = terrain(5000, 29);
  for (auto& p : millimetres.points) p *= 1000.0f;
  const auto r = register_clouds(millimetres, target);
  EXPECT_FALSE(r.converged) << r.stop_reason;
}

// The number after `marker` on the stage log's line that starts with `stage` (0 if none).
unsigned long logged_count(const RegistrationResult& r, const std::string& stage,
                           const std::string& marker) {
  for (const std::string& line : r.stages) {
    const auto at = line.find(marker);
    if (line.rfind(stage, 0) == 0 && at != std::string::npos)
      return std::stoul(line.substr(at + marker.size()));
  }
  return 0ul;
}

// How many points the fine stage ran on ("trimmed ICP on N points ..."), and how many the
// coarse grid kept ("voxel grid V m: N -> M points").
unsigned long fine_points(const RegistrationResult& r) {
  return logged_count(r, "trimmed ICP", " on ");
}
unsigned long coarse_points(const RegistrationResult& r) {
  return logged_count(r, "voxel grid", " -> ");
}

// The fine stage on a thinned grid: the stage log names the points it ran on, and the pose is
// that of the whole grid's to within the data's noise.
TEST(Pipeline, FineStageThinnedToItsCapKeepsThePose) {
  const NoisyPair pair;
  PipelineOptions all;
  all.fine_max_points = 0;
  const auto whole = register_clouds(pair.source, pair.target, all);
  PipelineOptions capped;
  capped.fine_max_points = 4000;
  const auto thinned = register_clouds(pair.source, pair.target, capped);
  ASSERT_GT(fine_points(whole), 4000u) << ::testing::PrintToString(whole.stages);
  EXPECT_EQ(fine_points(thinned), 4000u) << ::testing::PrintToString(thinned.stages);
  EXPECT_TRUE(thinned.converged) << thinned.stop_reason;
  EXPECT_LT(rotation_error_deg(pair.truth, thinned.T_target_source), 0.1);
  EXPECT_LT(translation_error_m(pair.truth, thinned.T_target_source), 2e-3);
  EXPECT_LT(rotation_error_deg(whole.T_target_source, thinned.T_target_source), 0.05);
  EXPECT_GT(thinned.fitness, 0.95);
}

// The fine stage at the coarse voxel, as stock PCL runs its ICP: on the coarse grid itself,
// point-to-point, landing on the known pose.
TEST(Pipeline, FineStageAtTheCoarseVoxelRunsOnTheCoarseGrid) {
  const NoisyPair pair;
  PipelineOptions o;
  o.voxel_size_m = 0.03;
  o.fine_voxel_size_m = 0.03;
  o.icp.metric = IcpMetric::kPointToPoint;
  const auto r = register_clouds(pair.source, pair.target, o);
  ASSERT_GT(coarse_points(r), 1000u) << ::testing::PrintToString(r.stages);
  EXPECT_EQ(fine_points(r), coarse_points(r)) << ::testing::PrintToString(r.stages);
  EXPECT_TRUE(r.converged) << r.stop_reason;
  EXPECT_LT(rotation_error_deg(pair.truth, r.T_target_source), 0.2);
  EXPECT_LT(translation_error_m(pair.truth, r.T_target_source), 3e-3);
}

// A source ten times denser than the target (its grids thin it to a twentieth or less) still
// lands on the known pose.
TEST(Pipeline, DenseSourceKeepsThePose) {
  const PointCloud target = terrain(15000, 25, -1.0f, 1.0f, 0.001f);
  const Eigen::Matrix4d truth = pose(7.0, {0.4, 0.2, 1.0}, {0.05, -0.03, 0.02});
  const PointCloud source = transformed(terrain(150000, 26, -1.0f, 1.0f, 0.001f), truth.inverse());
  PipelineOptions o;
  o.voxel_size_m = 0.05;  // the fine grid at 2.5 cm keeps about 6,400 of the 150,000 points
  const auto r = register_clouds(source, target, o);
  EXPECT_TRUE(r.converged) << r.stop_reason << " " << ::testing::PrintToString(r.stages);
  EXPECT_LT(rotation_error_deg(truth, r.T_target_source), 0.1);
  EXPECT_LT(translation_error_m(truth, r.T_target_source), 2e-3);
  EXPECT_GT(r.fitness, 0.95);
}

// NDT handing over to ICP at a loose tolerance: fewer NDT iterations, the same final pose.
TEST(Pipeline, LooseCoarseToleranceSavesNdtIterationsNotAccuracy) {
  const PointCloud target = terrain(15000, 23, -1.0f, 1.0f, 0.001f);
  const Eigen::Matrix4d truth = pose(6.0, {-0.3, 0.5, 1.0}, {-0.05, 0.03, 0.01});
  const PointCloud source = transformed(terrain(15000, 24, -1.0f, 1.0f, 0.001f), truth.inverse());
  const auto ndt_iterations = [](const RegistrationResult& r) {
    int total = 0;
    for (const std::string& stage : r.stages) {
      if (stage.rfind("NDT at ", 0) == 0 && stage.find(" iterations") != std::string::npos) {
        total += std::stoi(stage.substr(stage.find(": ") + 2));
      }
    }
    return total;
  };
  PipelineOptions tight;
  tight.coarse_tolerance_voxels = 0.0;  // NDT's own tolerances
  PipelineOptions loose;
  loose.coarse_tolerance_voxels = 0.2;
  const auto a = register_clouds(source, target, tight);
  const auto b = register_clouds(source, target, loose);
  EXPECT_TRUE(a.converged && b.converged) << a.stop_reason << " / " << b.stop_reason;
  EXPECT_LT(ndt_iterations(b), ndt_iterations(a)) << ::testing::PrintToString(a.stages)
                                                  << ::testing::PrintToString(b.stages);
  EXPECT_LT(rotation_error_deg(truth, b.T_target_source), 0.1);
  EXPECT_LT(translation_error_m(truth, b.T_target_source), 2e-3);
  // NDT alone keeps its own tolerances: the option does not touch it.
  tight.method = loose.method = Method::kNdt;
  EXPECT_EQ(ndt_iterations(register_clouds(source, target, tight)),
            ndt_iterations(register_clouds(source, target, loose)));
}

// A prepared target gives exactly what registering onto the cloud gives, however often it is
// used (its normals, estimated by the first registration, serve the next unchanged).
TEST(Pipeline, APreparedTargetGivesTheSameResultEachTime) {
  const PointCloud target = terrain(15000, 25, -1.0f, 1.0f, 0.001f);
  const Eigen::Matrix4d truth = pose(5.0, {0.1, 0.3, 1.0}, {0.04, -0.03, 0.01});
  const PointCloud source = transformed(terrain(15000, 26, -1.0f, 1.0f, 0.001f), truth.inverse());
  PipelineOptions o;
  o.voxel_size_m = 0.04;
  // With the voxel given, the target and the source's grids are made side by side (on two
  // cores): the same bits as the prepared target's path, which makes them one after the other.
  const auto direct = register_clouds(source, target, o);
  if (worker_count() >= 2) {
    EXPECT_NE(direct.stages.front().find("side by side"), std::string::npos) << direct.stages.front();
  }
  const PreparedTarget prepared(target, o);
  EXPECT_TRUE(prepared.reduced());
  EXPECT_DOUBLE_EQ(prepared.voxel_m(), 0.04);
  EXPECT_DOUBLE_EQ(prepared.fine_voxel_m(), 0.02);
  for (int run = 0; run < 2; ++run) {
    const auto again = register_clouds(source, prepared, o);
    EXPECT_TRUE(again.converged) << again.stop_reason;
    EXPECT_EQ((again.T_target_source - direct.T_target_source).cwiseAbs().maxCoeff(), 0.0) << "run " << run;
    EXPECT_EQ(again.fitness, direct.fitness);
    EXPECT_EQ(again.inlier_rmse_m, direct.inlier_rmse_m);
  }
  // Automatic voxel sizes take the prepared target's; others are refused with what it was made for.
  PipelineOptions automatic;
  EXPECT_NO_THROW(register_clouds(source, prepared, automatic));
  PipelineOptions other = o;
  other.voxel_size_m = 0.05;
  EXPECT_THROW(
      {
        try {
          register_clouds(source, prepared, other);
        } catch (const std::invalid_argument& e) {
          EXPECT_NE(std::string(e.what()).find("prepared for a voxel of 0.04"), std::string::npos) << e.what();
          throw;
        }
      },
      std::invalid_argument);
  other = o;
  other.fine_on_full_source = true;  // would index the full target, not the reduced one
  EXPECT_THROW(register_clouds(source, prepared, other), std::invalid_argument);
  EXPECT_THROW(PreparedTarget(PointCloud(), o), std::invalid_argument);
}

TEST(Pipeline, OverlapAtCountsTheSourceNearTheTarget) {
  const PointCloud target = terrain(20000, 40);
  PipelineOptions o;
  o.voxel_size_m = 0.04;
  o.reduce_target = false;  // every target point indexed: the target itself is at distance 0
  const PreparedTarget prepared(target, o);
  const Eigen::Matrix4d I = Eigen::Matrix4d::Identity();
  // Known answers: the target itself lies on it; moved 10 m away, nothing does.
  EXPECT_DOUBLE_EQ(overlap_at(target, prepared, I, 1e-6), 1.0);
  EXPECT_DOUBLE_EQ(overlap_at(target, prepared, pose(0.0, {0, 0, 1}, {10.0, 0.0, 0.0}), 0.5), 0.0);
  // The source over x in [0, 2] of a target over [-1, 1]: the half over [0, 1] lies on it (the
  // second sampling is 1 cm from the first at most: well inside 2 cm).
  const PointCloud half = terrain(20000, 41, 0.0f, 2.0f);
  EXPECT_NEAR(overlap_at(half, prepared, I, 0.02), 0.5, 0.04);
  EXPECT_NEAR(overlap_at(half, prepared, I, 0.02, 20000), 0.5, 0.02);  // every point
  // Perturbed: the source where a registration found it overlaps as the registration says.
  const Eigen::Matrix4d truth = pose(4.0, {0.2, 0.1, 1.0}, {0.05, -0.02, 0.01});
  const PointCloud moved = transformed(terrain(20000, 42), truth.inverse());
  const auto r = register_clouds(moved, prepared, o);
  ASSERT_TRUE(r.converged) << r.stop_reason;
  EXPECT_NEAR(overlap_at(moved, prepared, r.T_target_source, r.inlier_distance_m, 100000), r.fitness, 0.02);
  EXPECT_GT(r.fitness, 0.95);
  EXPECT_LT(overlap_at(moved, prepared, I, 0.01), 0.5);
  // Degenerate: an empty source overlaps nothing; a bad pose, distance or sample size is refused.
  EXPECT_DOUBLE_EQ(overlap_at(PointCloud(), prepared, I, 0.01), 0.0);
  Eigen::Matrix4d shear = I;
  shear(0, 1) = 0.2;
  EXPECT_THROW(overlap_at(target, prepared, shear, 0.01), std::invalid_argument);
  EXPECT_THROW(overlap_at(target, prepared, I, 0.0), std::invalid_argument);
  EXPECT_THROW(overlap_at(target, prepared, I, std::nan("")), std::invalid_argument);
  EXPECT_THROW(overlap_at(target, prepared, I, 0.01, 0), std::invalid_argument);
  PointCloud nan = target;
  nan.points[0] = Eigen::Vector3f::Constant(std::numeric_limits<float>::quiet_NaN());
  EXPECT_THROW(overlap_at(nan, prepared, I, 0.01), std::invalid_argument);
}

TEST(Pipeline, ABatchGivesWhatEachRegistrationGivesAlone) {
  PipelineOptions o;
  o.voxel_size_m = 0.04;
  const PointCloud a = terrain(15000, 43, -1.0f, 1.0f, 0.001f), b = terrain(15000, 44, -1.0f, 1.0f, 0.001f);
  std::vector<PointCloud> sources;
  std::vector<Eigen::Matrix4d> truths;
  for (int k = 0; k < 5; ++k) {
    truths.push_back(pose(2.0 + k, {0.1 * k, 0.2, 1.0}, {0.02 * k, -0.01, 0.005 * k}));
    sources.push_back(transformed(terrain(15000, 45 + static_cast<unsigned>(k), -1.0f, 1.0f, 0.001f),
                                  truths.back().inverse()));
  }
  // Three pairs onto one target (they must take turns) and two onto another, in mixed order,
  // against the same pairs registered one by one onto targets of their own.
  const PreparedTarget ta(a, o), tb(b, o);
  const std::vector<const PreparedTarget*> onto = {&ta, &tb, &ta, &ta, &tb};
  std::vector<BatchPair> batch;
  for (std::size_t k = 0; k < sources.size(); ++k) batch.push_back({&sources[k], onto[k], o});
  batch[3].options.icp.auto_overlap = true;  // options are each pair's own
  const std::vector<RegistrationResult> together = register_batch(batch);
  ASSERT_EQ(together.size(), batch.size());
  for (std::size_t k = 0; k < batch.size(); ++k) {
    const PreparedTarget alone(onto[k] == &ta ? a : b, o);
    const auto r = register_clouds(sources[k], alone, batch[k].options);
    EXPECT_EQ((together[k].T_target_source - r.T_target_source).cwiseAbs().maxCoeff(), 0.0) << "pair " << k;
    EXPECT_EQ(together[k].fitness, r.fitness) << "pair " << k;
    EXPECT_EQ(together[k].inlier_rmse_m, r.inlier_rmse_m) << "pair " << k;
    EXPECT_EQ(together[k].iterations, r.iterations) << "pair " << k;
    if (onto[k] == &ta) {
      EXPECT_LT(rotation_error_deg(truths[k], r.T_target_source), 0.1) << "pair " << k;
    }
  }
  EXPECT_TRUE(register_batch({}).empty());
  // One target's pairs alone run outside a team, each on every core: the same results.
  const std::vector<RegistrationResult> one_target = register_batch({batch[0], batch[2], batch[3]});
  ASSERT_EQ(one_target.size(), 3u);
  for (std::size_t j = 0; j < 3; ++j) {
    const std::size_t k = std::vector<std::size_t>{0, 2, 3}[j];
    EXPECT_EQ((one_target[j].T_target_source - together[k].T_target_source).cwiseAbs().maxCoeff(),
              0.0)
        << "pair " << k;
    EXPECT_EQ(one_target[j].iterations, together[k].iterations) << "pair " << k;
  }
  // A pair that cannot run fails the batch with its own error, once the others have run.
  PointCloud few;
  for (int i = 0; i < 5; ++i) few.points.emplace_back(0.1f * i, 0.0f, 0.0f);
  batch[1].source = &few;
  try {
    register_batch(batch);
    ADD_FAILURE() << "a source of 5 points was registered";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("at least 10"), std::string::npos) << e.what();
  }
  batch[1].source = nullptr;
  EXPECT_THROW(register_batch(batch), std::invalid_argument);
}

TEST(Pipeline, BadInputGetsAClearError) {
  const PointCloud good = terrain(2000, 30);
  EXPECT_NE(error_of(PointCloud(), good).find("source cloud has 0 points"), std::string::npos);
  EXPECT_NE(error_of(good, PointCloud()).find("target cloud has 0 points"), std::string::npos);
  PointCloud nan = good;
  for (auto& p : nan.points) p = Eigen::Vector3f::Constant(std::numeric_limits<float>::quiet_NaN());
  EXPECT_NE(error_of(nan, good).find("non-finite"), std::string::npos);
  PointCloud few;
  for (int i = 0; i < 5; ++i) few.points.emplace_back(0.1f * i, 0.0f, 0.0f);
  EXPECT_NE(error_of(few, good).find("at least 10"), std::string::npos);
  PipelineOptions huge;
  huge.voxel_size_m = 50.0;
  EXPECT_NE(error_of(good, good, huge).find("larger than the source cloud"), std::string::npos);
  PipelineOptions shear;
  shear.initial(0, 1) = 0.2;
  EXPECT_NE(error_of(good, good, shear).find("not a rigid transform"), std::string::npos);
  PipelineOptions negative;
  negative.voxel_size_m = -1.0;
  EXPECT_NE(error_of(good, good, negative).find("voxel_size_m"), std::string::npos);
  PipelineOptions tolerance;
  tolerance.coarse_tolerance_voxels = std::numeric_limits<double>::quiet_NaN();
  EXPECT_NE(error_of(good, good, tolerance).find("coarse_tolerance_voxels"), std::string::npos);
  PointCloud coincident;
  for (int i = 0; i < 50; ++i) coincident.points.emplace_back(1.0f, 2.0f, 3.0f);
  EXPECT_NE(error_of(good, coincident).find("coincide"), std::string::npos);
  // Both clouds at fault while they are prepared side by side: the target's error, as when the
  // target is prepared first.
  EXPECT_NE(error_of(good, coincident, huge).find("coincide"), std::string::npos);
}

// Real scans. The Stanford ground truth (bun.conf, see the data's SOURCE.md) gives the pose of
// bun045 in bun000's frame as W045, since W000 is the identity.
TEST(PipelineRealData, StanfordBunny045Onto000) {
  VERDANT_SHARED_FILE(source_path, "stanford-bunny-scans/bun045.ply");
  VERDANT_SHARED_FILE(target_path, "stanford-bunny-scans/bun000.ply");
  Eigen::Matrix4d truth;
  truth << 0.826351, -0.010600, 0.563056, -0.052021, 0.004137, 0.999910, 0.012754, -0.000384, -0.563140, -0.008210,
      0.826320, -0.010922, 0, 0, 0, 1;
  const PointCloud source = io::read_cloud(source_path).cloud;
  const PointCloud target = io::read_cloud(target_path).cloud;
  PipelineOptions o;
  o.voxel_size_m = 0.002;  // the setting; the stock PCL pipeline fails here
  const auto r = register_clouds(source, target, o);
  EXPECT_TRUE(r.converged) << r.stop_reason;
  EXPECT_LT(rotation_error_deg(truth, r.T_target_source), 0.1);
  EXPECT_LT(translation_error_m(truth, r.T_target_source), 3e-4);
  EXPECT_GT(r.fitness, 0.9);
  EXPECT_FALSE(r.degenerate);
}

TEST(PipelineRealData, AnIcpThrownOffTheTargetStopsAsDiverged) {
  // The bunny's 180 scan onto its 090 from the identity: 90 degrees apart, beyond NDT's basin,
  // so the fine stage starts from a poor pose, and its point-to-plane steps of 0.5-2.9 rad threw
  // the source 35 m in one step and 20 km in 50. It stops at that step, not converged, with the
  // pose before it (within the clouds' reach of the target).
  VERDANT_SHARED_FILE(source_path, "stanford-bunny-scans/bun180.ply");
  VERDANT_SHARED_FILE(target_path, "stanford-bunny-scans/bun090.ply");
  const PointCloud source = io::read_cloud(source_path).cloud;
  const PointCloud target = io::read_cloud(target_path).cloud;
  PipelineOptions o;
  o.voxel_size_m = 0.002;
  const auto r = register_clouds(source, target, o);
  EXPECT_FALSE(r.converged);
  ASSERT_FALSE(r.stages.empty());
  EXPECT_NE(r.stages.back().find("diverged: step"), std::string::npos) << r.stages.back();
  const double shift = r.T_target_source.block<3, 1>(0, 3).norm();
  EXPECT_LT(shift, 1.0);
}

TEST(PipelineRealData, PclTestBun0OntoBun4) {
  // PCL's own registration test (test/registration/test_registration.cpp): bun0 onto bun4 by
  // ICP from the identity (max correspondence 5 cm, 50 iterations) reaches a mean squared
  // distance below 0.001 and the transform it records.
  VERDANT_SHARED_FILE(source_path, "pcl-test/bun0.pcd");
  VERDANT_SHARED_FILE(target_path, "pcl-test/bun4.pcd");
  const PointCloud source = io::read_cloud(source_path).cloud;
  const PointCloud target = io::read_cloud(target_path).cloud;
  Eigen::Matrix4d expected;
  expected << 0.8806, 0.036481287330389023, -0.4724, 0.03453, -0.02354, 0.9992, 0.03326, -0.001519, 0.4732, -0.01817,
      0.8808, 0.04116, 0, 0, 0, 1;
  PipelineOptions o;
  o.method = Method::kIcp;
  o.voxel_size_m = 0.005;
  o.fine_on_full_source = true;
  o.icp.metric = IcpMetric::kPointToPoint;
  o.icp.max_correspondence_m = 0.05;
  o.icp.convergence = {50, 1e-8, 1e-8, 0.0};
  const auto r = register_clouds(source, target, o);
  EXPECT_TRUE(r.converged) << r.stop_reason;
  EXPECT_LT(r.mean_squared_distance_m2, 0.001);
  EXPECT_LT(rotation_error_deg(expected, r.T_target_source), 0.5);
  // The default pipeline on the same pair: PCL's fitness criterion as well.
  const auto ours = register_clouds(source, target);
  EXPECT_LT(ours.mean_squared_distance_m2, 0.001);
}

}  // namespace
}  // namespace verdant::registration
