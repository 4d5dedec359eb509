// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <omp.h>

#include <algorithm>
#include <atomic>
#include <cstddef>
#include <exception>
#include <mutex>

#include "verdant/common/progress.hpp"

namespace verdant {

// Number of threads parallel work uses: OpenMP's default (all cores, or OMP_NUM_THREADS).
inline int worker_count() { return omp_get_max_threads(); }

namespace detail {
inline std::atomic<int>& threads_keeping_work() {
  static std::atomic<int> count{0};
  return count;
}
inline bool& keeping_work() {
  thread_local bool keep = false;
  return keep;
}
}  // namespace detail

// Set on a thread whose work must stay on it, while its caller runs other work on the other
// cores (a sequence registers its loop closures on one core while its chain of consecutive
// pairs runs on the other). Parallel work elsewhere then runs on its calling thread too, since
// a team of threads would only spin against the kept work; it uses every core again once no
// thread keeps its work.
inline void keep_work_on_this_thread(bool keep) {
  if (keep == detail::keeping_work()) return;
  detail::keeping_work() = keep;
  detail::threads_keeping_work().fetch_add(keep ? 1 : -1);
}
inline bool keeps_work_on_this_thread() { return detail::keeping_work(); }

// True where parallel work runs on the calling thread alone: inside a parallel region (whose
// threads already hold the cores), or while some thread keeps its work on it.
inline bool work_stays_here() {
  return omp_in_parallel() || detail::keeping_work() || detail::threads_keeping_work().load() > 0;
}

// Runs body(begin, end) over [0, n) in chunks of `grain` on every core, or on the calling thread
// alone when that is already one of a parallel region's or keeps its work (work_stays_here). The
// calling thread also reports progress and so may be the one that learns of a cancellation; an
// exception from any chunk stops the remaining chunks and is rethrown here, on the calling thread.
template <typename Body>
void parallel_for(std::size_t n, std::size_t grain, Body&& body,
                  ProgressReporter* progress = nullptr) {
  if (n == 0) return;
  grain = std::max<std::size_t>(grain, 1);
  const std::size_t chunks = (n + grain - 1) / grain;
  if (chunks == 1) {
    // One chunk: no team to start and join (a registration has many such small loops: NDT's
    // coarse levels, a few thousand correspondences).
    body(std::size_t{0}, n);
    if (progress != nullptr) progress->update(1.0);
    return;
  }
  if (work_stays_here() && !omp_in_parallel()) {
    // The same chunks in order, as a team of one would run them (bodies that sum per chunk
    // then give the same bits).
    for (std::size_t chunk = 0; chunk < chunks; ++chunk) {
      const std::size_t begin = chunk * grain;
      body(begin, std::min(n, begin + grain));
      if (progress != nullptr)
        progress->update(static_cast<double>(chunk + 1) / static_cast<double>(chunks));
    }
    return;
  }
  std::atomic<std::size_t> done{0};
  std::atomic<bool> stop{false};
  std::exception_ptr failure;
  std::mutex failure_mutex;
  // Inside another parallel region (register_batch runs whole registrations on each core) the
  // work stays on the calling thread: the cores are taken, and more threads than cores only
  // spin against each other.
#pragma omp parallel for schedule(dynamic, 1) if (!omp_in_parallel())
  for (std::size_t chunk = 0; chunk < chunks; ++chunk) {
    if (stop.load(std::memory_order_relaxed)) continue;
    try {
      const std::size_t begin = chunk * grain;
      body(begin, std::min(n, begin + grain));
      const std::size_t finished = done.fetch_add(1) + 1;
      if (progress != nullptr && omp_get_thread_num() == 0) {
        progress->update(static_cast<double>(finished) / static_cast<double>(chunks));
      }
    } catch (...) {
      std::lock_guard<std::mutex> lock(failure_mutex);
      if (!failure) failure = std::current_exception();
      stop = true;
    }
  }
  if (failure) std::rethrow_exception(failure);
}

}  // namespace verdant
