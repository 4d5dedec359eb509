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

// Runs body(begin, end) over [0, n) in chunks of `grain` on every core, or on the calling thread
// alone when that is already one of a parallel region's. The calling thread also reports
// progress and so may be the one that learns of a cancellation; an exception from any chunk
// stops the remaining chunks and is rethrown here, on the calling thread.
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
