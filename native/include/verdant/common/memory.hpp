// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <sys/mman.h>

#include <cstddef>
#include <cstdint>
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

// An allocator for large buffers: allocations of 1 MiB and more are whole 2 MiB-aligned
// mappings advised for huge pages, smaller ones come from operator new.
template <typename T>
class HugePageAllocator {
 public:
  using value_type = T;
  HugePageAllocator() = default;
  template <typename U>
  HugePageAllocator(const HugePageAllocator<U>&) {}

  T* allocate(std::size_t n) {
    const std::size_t bytes = n * sizeof(T);
    if (bytes < kThreshold) return static_cast<T*>(::operator new(bytes));
    const std::size_t size = round_up(bytes);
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
    if (bytes < kThreshold) {
      ::operator delete(p);
    } else {
      ::munmap(p, round_up(bytes));
    }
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
  // From 1 MiB a whole huge page (at most 1 MiB spare) is cheaper than 256 small faults.
  static constexpr std::size_t kThreshold = std::size_t{1} << 20;
  static std::size_t round_up(std::size_t bytes) { return (bytes + kHuge - 1) & ~(kHuge - 1); }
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
