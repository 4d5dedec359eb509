// SPDX-License-Identifier: GPL-3.0-or-later
// Internal file helpers shared by the readers and writers; not part of the public API.
#pragma once

#include <cstddef>
#include <cstdio>
#include <string>
#include <string_view>
#include <vector>

#include "verdant/common/memory.hpp"

namespace verdant::detail {

// A whole file in memory, read-only. Files up to 1 GiB are read into a buffer on huge pages
// (one read call, no page faults per 4 KiB); larger ones are mapped. Throws IoError with the
// reason (missing, a directory, unreadable) and the path.
class MappedFile {
 public:
  explicit MappedFile(const std::string& path);
  ~MappedFile();
  MappedFile(const MappedFile&) = delete;
  MappedFile& operator=(const MappedFile&) = delete;

  const char* data() const { return data_; }
  std::size_t size() const { return size_; }
  std::string_view view() const { return {data_, size_}; }

 private:
  const char* data_ = nullptr;
  std::size_t size_ = 0;
  bool mapped_ = false;
  std::vector<char, HugePageAllocator<char>> buffer_;
};

// Writes to a temporary file beside `path`; commit() flushes, syncs and renames it into place.
// Destroyed without commit() (an exception on the way), it removes the temporary file, so the
// destination is either the old file or the complete new one, never a partial one.
class AtomicFile {
 public:
  explicit AtomicFile(const std::string& path);
  ~AtomicFile();
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;

  void write(const void* data, std::size_t size);
  void write(std::string_view text) { write(text.data(), text.size()); }
  void commit();

  const std::string& temp_path() const { return temp_path_; }

 private:
  [[noreturn]] void fail(const std::string& what);

  std::string path_;
  std::string temp_path_;
  std::FILE* file_ = nullptr;
  bool committed_ = false;
};

// "No such file or directory" style text for errno.
std::string errno_text(int error);

}  // namespace verdant::detail
