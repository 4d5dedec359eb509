// SPDX-License-Identifier: GPL-3.0-or-later
#include "verdant/common/progress.hpp"

#include <algorithm>

#include "verdant/common/errors.hpp"

namespace verdant {

ProgressReporter::ProgressReporter(const ProgressCallback& callback,
                                   std::chrono::milliseconds interval)
    : callback_(callback), interval_(interval), last_(std::chrono::steady_clock::now()) {}

void ProgressReporter::update(double fraction) {
  if (!callback_) return;
  const auto now = std::chrono::steady_clock::now();
  if (now - last_ < interval_) return;
  last_ = now;
  if (!callback_(std::clamp(fraction, 0.0, 1.0))) throw Cancelled();
}

void ProgressReporter::finish() {
  if (callback_ && !callback_(1.0)) throw Cancelled();
}

}  // namespace verdant
