// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <chrono>
#include <functional>

namespace verdant {

// Long work reports its fraction done in [0, 1]; returning false asks it to stop, and the work
// then throws verdant::Cancelled. An empty callback means "no reporting".
using ProgressCallback = std::function<bool(double fraction)>;

// Calls the callback at most every `interval` so that a callback into Python (which takes the
// GIL) costs nothing measurable in a tight loop.
class ProgressReporter {
 public:
  explicit ProgressReporter(const ProgressCallback& callback,
                            std::chrono::milliseconds interval = std::chrono::milliseconds(50));

  // Throws Cancelled when the callback returns false.
  void update(double fraction);
  // Always calls the callback (if any) with 1.0.
  void finish();

 private:
  const ProgressCallback& callback_;
  std::chrono::milliseconds interval_;
  std::chrono::steady_clock::time_point last_;
};

}  // namespace verdant
