// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <sys/mman.h>

#include <cstddef>
#include <cstdint>
#include <mutex>
#include <new>
#include <type_traits>
#include <utility>
#include <vector>

namespace verdant {

// Why this file exists: touching fresh memory costs one page fault per 4 KiB page, and in
// virtual machines a fault costs 10 us or more (14 us measured on the project's CI machines), so
// a 64 MiB buffer costs a quarter of a second before any work is done. Backed by transparent
// huge pages (2 MiB), the same buffer costs about 5 ms. Harmless where THP is off.

// Advises huge pages for the 2 MiB-aligned interior of a buffer (its unaligned ends stay small
// pages); use it for buffers whose allocation Verdant does not control.
inline void advise_huge_pages(const void* data, std::size_t bytes) {
  constexpr std::uintptr_t kHuge = std::uintptr_t{2} << 20;
  if (bytes < 2 * kHuge) return;
  const auto begin = (reinterpret_cast<std::uintptr_t>(data) + kHuge - 1) & ~(kHuge - 1);
  const auto end = (reinterpret_cast<std::uintptr_t>(data) + bytes) & ~(kHuge - 1);
  if (end > begin) ::madvise(reinterpret_cast<void*>(begin), end - begin, MADV_HUGEPAGE);
}

namespace detail {

// Large blocks freed by HugePageAllocator, kept for the next allocation of the same size: an
// algorithm that runs again (the next frame of a sequence, the next level of a pyramid) finds
// its buffers mapped and touched already. Unmapped and mapped afresh, they cost a page fault
// per page touched again (12 us each on these machines): TUM fr1_rpy's consecutive pairs took
// 32.7 ms a frame without the cache and 28.0 with it (27,400 -> 21,000 faults over five runs,
// as many as with glibc told by MALLOC_MMAP_THRESHOLD_ to keep its own memory). Bounded: blocks above kMaxBlock are never kept (their faults are small beside the work on
// them), nor any beyond kCapacity in all, so the process holds at most that much unused.
class BlockCache {
 public:
  static constexpr std::size_t kMaxBlock = std::size_t{32} << 20;
  static constexpr std::size_t kCapacity = std::size_t{128} << 20;

  // Never destroyed: containers in static storage may free their blocks after it would be.
  static BlockCache& instance() {
    static BlockCache* cache = new BlockCache;
    return *cache;
  }
  // A kept block of exactly `size` bytes, or nullptr.
  void* take(std::size_t size) {
    std::lock_guard<std::mutex> lock(mutex_);
    // The most recently freed first: its pages are the likeliest still in the caches.
    for (std::size_t k = blocks_.size(); k-- > 0;) {
      if (blocks_[k].second == size) {
        void* block = blocks_[k].first;
        blocks_.erase(blocks_.begin() + static_cast<std::ptrdiff_t>(k));
        cached_ -= size;
        return block;
      }
    }
    return nullptr;
  }
  // Keeps the block and returns true, or returns false (the caller unmaps it).
  bool give(void* block, std::size_t size) {
    if (size > kMaxBlock) return false;
    std::lock_guard<std::mutex> lock(mutex_);
    if (cached_ + size > kCapacity) return false;
    blocks_.emplace_back(block, size);
    cached_ += size;
    return true;
  }
  std::size_t cached_bytes() {
    std::lock_guard<std::mutex> lock(mutex_);
    return cached_;
  }
  // Unmaps every kept block (memory back to the system, e.g. after a large job); the bytes.
  std::size_t release() {
    std::lock_guard<std::mutex> lock(mutex_);
    for (const auto& [block, size] : blocks_) ::munmap(block, size);
    blocks_.clear();
    const std::size_t released = cached_;
    cached_ = 0;
    return released;
  }

 private:
  std::mutex mutex_;
  std::vector<std::pair<void*, std::size_t>> blocks_;  // a few dozen: a scan is quicker than a map
  std::size_t cached_ = 0;
};

}  // namespace detail

// Memory the allocator keeps for reuse (below), and its return to the system: for a long-lived
// process (a Blender session) between jobs, where a cache of up to 128 MiB would otherwise
// stay mapped while nothing runs. Returns the bytes released.
inline std::size_t cached_block_bytes() { return detail::BlockCache::instance().cached_bytes(); }
inline std::size_t release_cached_blocks() { return detail::BlockCache::instance().release(); }

// An allocator for large buffers: allocations of 1 MiB and more are whole 2 MiB-aligned
// mappings advised for huge pages, those from 128 KiB mappings of the next power of two, and
// both are kept for reuse when freed (detail::BlockCache); smaller ones come from operator new.
template <typename T>
class HugePageAllocator {
 public:
  using value_type = T;

  HugePageAllocator() = default;
  template <typename U>
  HugePageAllocator(const HugePageAllocator<U>&) {}

  T* allocate(std::size_t n) {
    const std::size_t bytes = n * sizeof(T);
    if (bytes < kMapped) return static_cast<T*>(::operator new(bytes));
    const std::size_t size = block_size(bytes);
    if (void* kept = detail::BlockCache::instance().take(size)) return static_cast<T*>(kept);
    if (size < kThreshold) {
      void* raw = ::mmap(nullptr, size, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
      if (raw == MAP_FAILED) throw std::bad_alloc();
      return static_cast<T*>(raw);
    }
    // Over-map by one huge page, then unmap the ends so that what remains is aligned.
    void* raw =
        ::mmap(nullptr, size + kHuge, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
    if (raw == MAP_FAILED) throw std::bad_alloc();
    const auto start = reinterpret_cast<std::uintptr_t>(raw);
    const auto aligned = (start + kHuge - 1) & ~(kHuge - 1);
    if (aligned > start) ::munmap(raw, aligned - start);
    const std::uintptr_t tail = start + size + kHuge - (aligned + size);
    if (tail > 0) ::munmap(reinterpret_cast<void*>(aligned + size), tail);
    ::madvise(reinterpret_cast<void*>(aligned), size, MADV_HUGEPAGE);
    return reinterpret_cast<T*>(aligned);
  }

  void deallocate(T* p, std::size_t n) noexcept {
    const std::size_t bytes = n * sizeof(T);
    if (bytes < kMapped) {
      ::operator delete(p);
      return;
    }
    const std::size_t size = block_size(bytes);
    if (!detail::BlockCache::instance().give(p, size)) ::munmap(p, size);
  }

  template <typename U>
  bool operator==(const HugePageAllocator<U>&) const {
    return true;
  }
  template <typename U>
  bool operator!=(const HugePageAllocator<U>&) const {
    return false;
  }

 private:
  static constexpr std::size_t kHuge = std::size_t{2} << 20;
  // glibc's own mmap threshold: below it operator new reuses its heap.
  static constexpr std::size_t kMapped = std::size_t{128} << 10;
  // From 1 MiB a whole huge page (at most 1 MiB spare) is cheaper than 256 small faults.
  static constexpr std::size_t kThreshold = std::size_t{1} << 20;
  // Sizes in classes, so that a block freed fits the next request of about its size.
  static std::size_t block_size(std::size_t bytes) {
    if (bytes >= kThreshold) return (bytes + kHuge - 1) & ~(kHuge - 1);
    std::size_t size = kMapped;
    while (size < bytes) size *= 2;
    return size;
  }
};

// Large scratch arrays inside the algorithms.
template <typename T>
using ScratchVector = std::vector<T, HugePageAllocator<T>>;

// Reserves room for n elements of a std::vector and advises huge pages before anything touches
// the memory; call it before the resize() or push_backs that fill a large output vector.
template <typename T, typename A>
void reserve_huge(std::vector<T, A>& v, std::size_t n) {
  if (n <= v.capacity()) return;
  v.reserve(n);
  advise_huge_pages(v.data(), n * sizeof(T));
}

template <typename T, typename A>
void resize_huge(std::vector<T, A>& v, std::size_t n) {
  reserve_huge(v, n);
  v.resize(n);
}

}  // namespace verdant
