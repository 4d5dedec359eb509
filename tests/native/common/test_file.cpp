// SPDX-License-Identifier: GPL-3.0-or-later
#include "common/file.hpp"

#include <gtest/gtest.h>

#include <filesystem>

#include "support/test_support.hpp"
#include "verdant/common/errors.hpp"

namespace verdant::detail {
namespace {

using test::TempDir;

TEST(MappedFile, MapsTheWholeFile) {
  TempDir dir;
  const auto path = dir.write("a.bin", std::string("hello\0world", 11));
  const MappedFile file(path);
  EXPECT_EQ(file.size(), 11u);
  EXPECT_EQ(file.view(), std::string_view("hello\0world", 11));
}

TEST(MappedFile, EmptyFileHasNoData) {
  TempDir dir;
  const MappedFile file(dir.write("empty", ""));
  EXPECT_EQ(file.size(), 0u);
}

TEST(MappedFile, MissingFileAndDirectoryAreIoErrors) {
  TempDir dir;
  try {
    MappedFile file(dir.file("missing.ply"));
    FAIL() << "expected IoError";
  } catch (const IoError& e) {
    EXPECT_NE(std::string(e.what()).find("No such file"), std::string::npos) << e.what();
  }
  try {
    MappedFile file(dir.path().string());
    FAIL() << "expected IoError";
  } catch (const IoError& e) {
    EXPECT_NE(std::string(e.what()).find("is a directory"), std::string::npos) << e.what();
  }
}

TEST(AtomicFile, CommitRenamesIntoPlace) {
  TempDir dir;
  const auto path = dir.file("out.txt");
  {
    AtomicFile file(path);
    file.write("new content");
    EXPECT_FALSE(std::filesystem::exists(path));  // nothing at the destination until commit
    file.commit();
  }
  EXPECT_EQ(test::read_file(path), "new content");
  EXPECT_EQ(std::distance(std::filesystem::directory_iterator(dir.path()),
                          std::filesystem::directory_iterator()),
            1);
}

TEST(AtomicFile, WithoutCommitTheOldFileSurvivesAndNoTempRemains) {
  TempDir dir;
  const auto path = dir.write("out.txt", "old");
  {
    AtomicFile file(path);
    file.write("half of the new");
    // destroyed without commit, as when an exception unwinds
  }
  EXPECT_EQ(test::read_file(path), "old");
  EXPECT_EQ(std::distance(std::filesystem::directory_iterator(dir.path()),
                          std::filesystem::directory_iterator()),
            1);
}

TEST(AtomicFile, RefusesMissingDirectoryAndDirectoryTarget) {
  TempDir dir;
  EXPECT_THROW(AtomicFile(dir.file("no/such/dir/out.ply")), IoError);
  EXPECT_THROW(AtomicFile(dir.path().string()), IoError);
  EXPECT_THROW(AtomicFile(""), std::invalid_argument);
}

}  // namespace
}  // namespace verdant::detail
