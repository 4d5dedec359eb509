// SPDX-License-Identifier: GPL-3.0-or-later
// A read-mostly map from voxel coordinates to small values: open addressing with linear probing
// over 64-bit packed keys. The NDT looks up seven voxels per point per iteration, where
// std::unordered_map's node chasing cost more than the Gaussian arithmetic.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <limits>
#include <vector>

namespace verdant {

class VoxelHash {
 public:
  static constexpr std::uint32_t kMissing = std::numeric_limits<std::uint32_t>::max();
  // Voxel coordinates must lie in [-2^20, 2^20) on each axis (21 bits each).
  static constexpr std::int64_t kLimit = std::int64_t{1} << 20;

  static bool in_range(const Eigen::Vector3i& v) {
    return (v.array() >= -kLimit).all() && (v.array() < kLimit).all();
  }
  static std::uint64_t pack(const Eigen::Vector3i& v) {
    return (static_cast<std::uint64_t>(v.x() + kLimit) << 42) | (static_cast<std::uint64_t>(v.y() + kLimit) << 21) |
           static_cast<std::uint64_t>(v.z() + kLimit);
  }

  explicit VoxelHash(std::size_t expected = 0) { rehash(expected); }

  // Inserts `value` under `key` unless the key is present; returns the stored value.
  std::uint32_t insert(std::uint64_t key, std::uint32_t value) {
    if (2 * (size_ + 1) > slots_.size()) rehash(2 * slots_.size());
    std::size_t i = slot(key);
    while (slots_[i].value != kMissing) {
      if (slots_[i].key == key) return slots_[i].value;
      i = (i + 1) & mask_;
    }
    slots_[i] = {key, value};
    ++size_;
    return value;
  }

  std::uint32_t find(std::uint64_t key) const {
    std::size_t i = slot(key);
    while (slots_[i].value != kMissing) {
      if (slots_[i].key == key) return slots_[i].value;
      i = (i + 1) & mask_;
    }
    return kMissing;
  }
  std::uint32_t find(const Eigen::Vector3i& v) const { return in_range(v) ? find(pack(v)) : kMissing; }

  std::size_t size() const { return size_; }

 private:
  struct Slot {
    std::uint64_t key = 0;
    std::uint32_t value = kMissing;
  };
  std::size_t slot(std::uint64_t key) const {
    // Fibonacci hashing: neighbouring voxels land far apart.
    return static_cast<std::size_t>((key * 0x9E3779B97F4A7C15ull) >> shift_);
  }
  void rehash(std::size_t wanted) {
    std::size_t capacity = 16;
    int bits = 4;
    while (capacity < 2 * wanted) {
      capacity *= 2;
      ++bits;
    }
    std::vector<Slot> old;
    old.swap(slots_);
    slots_.assign(capacity, Slot{});
    mask_ = capacity - 1;
    shift_ = 64 - bits;
    size_ = 0;
    for (const Slot& s : old) {
      if (s.value != kMissing) insert(s.key, s.value);
    }
  }

  std::vector<Slot> slots_;
  std::size_t mask_ = 0;
  int shift_ = 60;
  std::size_t size_ = 0;
};

}  // namespace verdant
