// SPDX-License-Identifier: GPL-3.0-or-later
#include "verdant/common/memory.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdint>
#include <vector>

namespace verdant {
namespace {

TEST(HugePageAllocator, AFreedBlockServesTheNextRequestOfItsSize) {
  detail::BlockCache::instance().release();
  const std::size_t n = 300 << 10;  // in the 512 KiB class
  const void* first = nullptr;
  {
    ScratchVector<std::uint8_t> a(n, 0xff);
    first = a.data();
  }
  ScratchVector<std::uint8_t> b(n - 1000);  // the same class
  EXPECT_EQ(b.data(), first);
  // Reused memory is the container's to initialise, as fresh memory is: no stale bytes show.
  EXPECT_TRUE(std::all_of(b.begin(), b.end(), [](std::uint8_t v) { return v == 0; }));
}

TEST(HugePageAllocator, HugeBlocksAreAlignedAndKept) {
  auto& cache = detail::BlockCache::instance();
  cache.release();
  const std::size_t before = cache.cached_bytes();
  const void* first = nullptr;
  {
    ScratchVector<double> a(3 << 17);  // 3 MiB: two huge pages
    first = a.data();
    EXPECT_EQ(reinterpret_cast<std::uintptr_t>(a.data()) % (std::size_t{2} << 20), 0u);
    a.back() = 1.0;
  }
  EXPECT_EQ(cache.cached_bytes(), before + (std::size_t{4} << 20));
  ScratchVector<double> b(3 << 17);
  EXPECT_EQ(b.data(), first);
  EXPECT_EQ(cache.cached_bytes(), before);
}

TEST(HugePageAllocator, TheCacheIsBounded) {
  auto& cache = detail::BlockCache::instance();
  cache.release();
  const std::size_t before = cache.cached_bytes();
  {
    // Above the largest kept block: unmapped at once.
    ScratchVector<std::uint8_t> big(detail::BlockCache::kMaxBlock + 1);
  }
  EXPECT_EQ(cache.cached_bytes(), before);
  {
    // More freed at once than the cache holds: it keeps what fits and unmaps the rest.
    std::vector<ScratchVector<std::uint8_t>> many;
    for (int k = 0; k < 12; ++k) many.emplace_back(std::size_t{16} << 20);
  }
  EXPECT_LE(cache.cached_bytes(), detail::BlockCache::kCapacity);
  EXPECT_GE(cache.cached_bytes(), detail::BlockCache::kCapacity - (std::size_t{16} << 20));
  cache.release();
  EXPECT_EQ(cache.cached_bytes(), 0u);
}

TEST(HugePageAllocator, SmallRequestsStayWithOperatorNew) {
  auto& cache = detail::BlockCache::instance();
  cache.release();
  const std::size_t before = cache.cached_bytes();
  { ScratchVector<std::uint8_t> small(1000, 1); }
  EXPECT_EQ(cache.cached_bytes(), before);
}

}  // namespace
}  // namespace verdant
