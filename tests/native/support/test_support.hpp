// SPDX-License-Identifier: GPL-3.0-or-later
// Shared by the native tests: where the real data lives, and scratch files.
#pragma once

#include <gtest/gtest.h>
#include <stdlib.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <string_view>

namespace verdant::test {

inline std::filesystem::path shared_data_dir() {
  if (const char* env = std::getenv("VERDANT_DATA"); env != nullptr && *env != '\0') return env;
  return VERDANT_DEFAULT_DATA_DIR;
}

inline bool running_in_ci() {
  const char* ci = std::getenv("CI");
  return ci != nullptr && std::string_view(ci) == "true";
}

// Resolves a file of ../shared/data into `var`. Under CI (CI=true) a missing file fails the
// test; elsewhere the test is skipped with a message saying where the data should be.
#define VERDANT_SHARED_FILE(var, relative)                                               \
  std::string var;                                                                       \
  do {                                                                                   \
    const auto verdant_path_ = ::verdant::test::shared_data_dir() / (relative);          \
    if (!std::filesystem::exists(verdant_path_)) {                                       \
      if (::verdant::test::running_in_ci()) {                                            \
        FAIL() << "shared data missing under CI: " << verdant_path_;                     \
      } else {                                                                           \
        GTEST_SKIP() << "shared data not found at " << verdant_path_                     \
                     << " (put ../shared/data beside the checkout or set VERDANT_DATA)"; \
      }                                                                                  \
    }                                                                                    \
    var = verdant_path_.string();                                                        \
  } while (0)

// A fresh directory under the system temp folder, removed with everything in it.
class TempDir {
 public:
  TempDir() {
    std::string pattern = (std::filesystem::temp_directory_path() / "verdant-test-XXXXXX").string();
    if (::mkdtemp(pattern.data()) == nullptr) throw std::runtime_error("mkdtemp failed");
    path_ = pattern;
  }
  ~TempDir() {
    std::error_code ignored;
    std::filesystem::remove_all(path_, ignored);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;

  std::string file(const std::string& name) const { return (path_ / name).string(); }
  const std::filesystem::path& path() const { return path_; }

  std::string write(const std::string& name, std::string_view content) const {
    const std::string p = file(name);
    std::ofstream out(p, std::ios::binary);
    out.write(content.data(), static_cast<std::streamsize>(content.size()));
    return p;
  }

 private:
  std::filesystem::path path_;
};

inline std::string read_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

}  // namespace verdant::test
