// SPDX-License-Identifier: GPL-3.0-or-later
#include "verdant/common/parallel.hpp"

#include <gtest/gtest.h>

#include <omp.h>

#include <algorithm>
#include <numeric>
#include <stdexcept>
#include <thread>
#include <utility>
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

TEST(ParallelFor, KeptWorkRunsTheSameChunksInOrderOnItsThread) {
  // A sequence's loop closures' worker keeps its work on its thread, and the chain's parallel
  // work meanwhile stays on the chain's: bodies that sum per chunk must see the chunks a team
  // would, so that the bits do not change.
  const auto run = [](std::vector<std::pair<std::size_t, std::size_t>>& chunks) {
    const auto caller = std::this_thread::get_id();
    bool elsewhere = false;
    parallel_for(1000, 64, [&](std::size_t begin, std::size_t end) {
      elsewhere = elsewhere || std::this_thread::get_id() != caller || omp_in_parallel();
      chunks.emplace_back(begin, end);
    });
    return !elsewhere;
  };
  const auto expect_in_order = [](const std::vector<std::pair<std::size_t, std::size_t>>& chunks) {
    ASSERT_EQ(chunks.size(), 16u);
    for (std::size_t c = 0; c < chunks.size(); ++c) {
      EXPECT_EQ(chunks[c].first, 64 * c);
      EXPECT_EQ(chunks[c].second, std::min<std::size_t>(1000, 64 * (c + 1)));
    }
  };
  EXPECT_FALSE(work_stays_here());
  keep_work_on_this_thread(true);
  EXPECT_TRUE(keeps_work_on_this_thread());
  std::vector<std::pair<std::size_t, std::size_t>> here;
  EXPECT_TRUE(run(here));
  expect_in_order(here);
  // Another thread's parallel work stays on that thread while this one keeps its work.
  bool other_stayed = false, other_keeps = true;
  std::vector<std::pair<std::size_t, std::size_t>> there;
  std::thread([&] {
    other_keeps = keeps_work_on_this_thread();
    other_stayed = work_stays_here() && run(there);
  }).join();
  EXPECT_FALSE(other_keeps);
  EXPECT_TRUE(other_stayed);
  expect_in_order(there);
  // A failure still reaches the caller.
  EXPECT_THROW(parallel_for(100, 10,
                            [](std::size_t begin, std::size_t) {
                              if (begin == 50) throw std::runtime_error("chunk 5");
                            }),
               std::runtime_error);
  keep_work_on_this_thread(true);  // setting it twice counts once
  keep_work_on_this_thread(false);
  EXPECT_FALSE(keeps_work_on_this_thread());
  EXPECT_FALSE(work_stays_here());
}

}  // namespace
}  // namespace verdant
