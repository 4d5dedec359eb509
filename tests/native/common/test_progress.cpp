// SPDX-License-Identifier: GPL-3.0-or-later
#include "verdant/common/progress.hpp"

#include <gtest/gtest.h>

#include <vector>

#include "verdant/common/errors.hpp"

namespace verdant {
namespace {

TEST(ProgressReporter, EmptyCallbackIsSilent) {
  const ProgressCallback none;
  ProgressReporter reporter(none);
  EXPECT_NO_THROW(reporter.update(0.5));
  EXPECT_NO_THROW(reporter.finish());
}

TEST(ProgressReporter, ReportsClampedFractionsAndFinishes) {
  std::vector<double> seen;
  const ProgressCallback record = [&](double f) {
    seen.push_back(f);
    return true;
  };
  ProgressReporter reporter(record, std::chrono::milliseconds(0));
  reporter.update(-1.0);
  reporter.update(0.5);
  reporter.update(7.0);
  reporter.finish();
  EXPECT_EQ(seen, (std::vector<double>{0.0, 0.5, 1.0, 1.0}));
}

TEST(ProgressReporter, FalseCancels) {
  const ProgressCallback stop = [](double) { return false; };
  ProgressReporter reporter(stop, std::chrono::milliseconds(0));
  EXPECT_THROW(reporter.update(0.1), Cancelled);
}

TEST(ProgressReporter, ThrottlesCalls) {
  int calls = 0;
  const ProgressCallback count = [&](double) {
    ++calls;
    return true;
  };
  ProgressReporter reporter(count, std::chrono::hours(1));
  for (int i = 0; i < 1000; ++i) reporter.update(i / 1000.0);
  EXPECT_EQ(calls, 0);  // the first interval has not passed
  reporter.finish();
  EXPECT_EQ(calls, 1);
}

}  // namespace
}  // namespace verdant
