// SPDX-License-Identifier: GPL-3.0-or-later
#include "verdant/common/parallel.hpp"

#include <gtest/gtest.h>

#include <omp.h>

#include <algorithm>
#include <numeric>
#include <stdexcept>
#include <vector>

namespace verdant {
namespace {

TEST(ParallelFor, VisitsEveryIndexOnce) {
  for (const std::size_t n : {std::size_t{0}, std::size_t{1}, std::size_t{7}, std::size_t{10007}}) {
    std::vector<int> seen(n, 0);
    parallel_for(n, 64, [&](std::size_t begin, std::size_t end) {
      ASSERT_LE(end, n);
      for (std::size_t i = begin; i < end; ++i) ++seen[i];
    });
    EXPECT_EQ(std::count(seen.begin(), seen.end(), 1), static_cast<std::ptrdiff_t>(n)) << n;
  }
}

TEST(ParallelFor, RethrowsTheFirstFailureOnTheCaller) {
  EXPECT_THROW(parallel_for(1000, 10,
                            [](std::size_t begin, std::size_t) {
                              if (begin == 500) throw std::runtime_error("chunk 50");
                            }),
               std::runtime_error);
}

TEST(ParallelFor, InsideAParallelRegionStaysOnTheCallingThread) {
  // register_batch runs whole registrations on each core; their own loops must not start teams
  // of their own on cores already taken.
  const int outer = 4;
  std::vector<int> threads_seen(outer, 0), sums(outer, 0);
#pragma omp parallel for num_threads(2)
  for (int k = 0; k < outer; ++k) {
    const int me = omp_get_thread_num();
    bool elsewhere = false;
    std::vector<int> part(100, 0);
    parallel_for(100, 1, [&](std::size_t begin, std::size_t end) {
      elsewhere = elsewhere || omp_get_thread_num() != 0 || omp_get_num_threads() != 1;
      for (std::size_t i = begin; i < end; ++i) part[i] = static_cast<int>(i);
    });
    threads_seen[k] = elsewhere ? -1 : me;
    sums[k] = std::accumulate(part.begin(), part.end(), 0);
  }
  for (int k = 0; k < outer; ++k) {
    EXPECT_GE(threads_seen[k], 0) << "iteration " << k << " ran its inner loop on a team of its own";
    EXPECT_EQ(sums[k], 4950) << "iteration " << k;
  }
}

}  // namespace
}  // namespace verdant
