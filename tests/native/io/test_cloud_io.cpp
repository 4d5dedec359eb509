// SPDX-License-Identifier: GPL-3.0-or-later
#include <gtest/gtest.h>

#include "support/test_support.hpp"
#include "verdant/common/errors.hpp"
#include "verdant/io/cloud_io.hpp"

namespace verdant::io {
namespace {

using test::TempDir;

const char* const kPly =
    "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
    "property float z\nend_header\n1 2 3\n";
const char* const kPcd =
    "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1\n"
    "HEIGHT 1\nPOINTS 1\nDATA ascii\n1 2 3\n";

std::string error_of(const std::string& path) {
  try {
    read_cloud(path);
  } catch (const Error& e) {
    return e.what();
  }
  return "no error";
}

TEST(ReadCloud, ContentDecidesOverTheExtension) {
  TempDir dir;
  EXPECT_EQ(read_cloud(dir.write("scan.txt", kPly)).report.format, "ply");
  EXPECT_EQ(read_cloud(dir.write("scan.ply", kPcd)).report.format, "pcd");
  EXPECT_EQ(read_cloud(dir.write("scan", kPcd)).cloud.points[0], Eigen::Vector3f(1, 2, 3));
}

TEST(ReadCloud, ExplicitFormatIsObeyed) {
  TempDir dir;
  ReadOptions options;
  options.format = CloudFormat::kPcd;
  EXPECT_THROW(read_cloud(dir.write("scan.ply", kPly), options), FormatError);
}

TEST(ReadCloud, ErrorsNameTheFileAndTheWayOut) {
  TempDir dir;
  const std::string empty = error_of(dir.write("empty.ply", ""));
  EXPECT_NE(empty.find("empty.ply"), std::string::npos) << empty;
  EXPECT_NE(empty.find("empty (0 bytes)"), std::string::npos) << empty;
  const std::string unknown = error_of(dir.write("scan.e57", "ASTM-E57 binary"));
  EXPECT_NE(unknown.find("'.e57' files are not supported"), std::string::npos) << unknown;
  const std::string laz = error_of(dir.write("site.laz", "\x01\x02 compressed bytes"));
  EXPECT_NE(laz.find("convert it to LAS"), std::string::npos) << laz;
  const std::string truncated = error_of(dir.write("cut.ply", std::string(kPly).substr(0, 40)));
  EXPECT_NE(truncated.find("cut.ply: "), std::string::npos) << truncated;
  EXPECT_THROW(read_cloud(dir.file("missing.pcd")), IoError);
  EXPECT_THROW(read_cloud(dir.path().string()), IoError);
}

}  // namespace
}  // namespace verdant::io
