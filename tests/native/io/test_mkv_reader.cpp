// SPDX-License-Identifier: GPL-3.0-or-later
// The recordings themselves are made by FFmpeg and mkvtoolnix in the Python tests
// (tests/python/core/test_rgbd_recording.py); here, the colour conversions and the refusals.
#include "verdant/io/mkv.hpp"

#include <gtest/gtest.h>

#include <vector>

#include "support/test_support.hpp"
#include "verdant/common/errors.hpp"

namespace verdant::io {
namespace {

// BT.601 limited range: Y 16..235, U and V 16..240 around 128.
std::vector<std::uint8_t> nv12(int w, int h, std::uint8_t y, std::uint8_t u, std::uint8_t v) {
  std::vector<std::uint8_t> data(static_cast<std::size_t>(w) * h, y);
  for (int i = 0; i < w * h / 4; ++i) {
    data.push_back(u);
    data.push_back(v);
  }
  return data;
}

TEST(MkvColour, Nv12KnownColours) {
  const auto check = [](std::uint8_t y, std::uint8_t u, std::uint8_t v, int r, int g, int b) {
    const std::vector<std::uint8_t> data = nv12(4, 2, y, u, v);
    const Image image = nv12_to_rgb(data.data(), data.size(), 4, 2);
    ASSERT_EQ(image.channels, 3);
    for (int i = 0; i < 8; ++i) {
      EXPECT_NEAR(image.data8[3 * i], r, 2);
      EXPECT_NEAR(image.data8[3 * i + 1], g, 2);
      EXPECT_NEAR(image.data8[3 * i + 2], b, 2);
    }
  };
  check(235, 128, 128, 255, 255, 255);  // white
  check(16, 128, 128, 0, 0, 0);         // black
  check(81, 90, 240, 255, 0, 0);        // red (BT.601 coefficients of pure red)
  check(145, 54, 34, 0, 255, 0);        // green
  check(41, 240, 110, 0, 0, 255);       // blue
}

TEST(MkvColour, Yuy2MatchesNv12) {
  // Y0 U Y1 V: two pixels of different luma sharing one chroma pair.
  const std::vector<std::uint8_t> yuy2{81, 90, 235, 240};
  const Image image = yuy2_to_rgb(yuy2.data(), yuy2.size(), 2, 1);
  EXPECT_NEAR(image.data8[0], 255, 2);  // red
  EXPECT_NEAR(image.data8[1], 0, 2);
  EXPECT_GT(image.data8[3], 250);       // brighter luma, same chroma: saturates toward pink
}

TEST(MkvColour, WrongSizesAreRefused) {
  const std::vector<std::uint8_t> data = nv12(4, 2, 100, 128, 128);
  EXPECT_THROW(nv12_to_rgb(data.data(), data.size() - 1, 4, 2), FormatError);  // truncated
  EXPECT_THROW(nv12_to_rgb(data.data(), data.size(), 3, 2), std::invalid_argument);  // odd
  EXPECT_THROW(yuy2_to_rgb(data.data(), 7, 2, 2), FormatError);
  EXPECT_THROW(yuy2_to_rgb(data.data(), 8, 0, 2), std::invalid_argument);
}

TEST(MkvReader, MissingFileIsAnIoError) {
  test::TempDir dir;
  EXPECT_THROW(MkvReader(dir.file("missing.mkv")), IoError);
  EXPECT_THROW(MkvReader(dir.path().string()), IoError);  // a folder
}

TEST(MkvReader, OtherFilesAreFormatErrors) {
  test::TempDir dir;
  for (const std::string& body :
       {std::string(), std::string("ply\nformat ascii 1.0\nend_header\n"),
        std::string("\x1a\x45\xdf\xa3", 4) + std::string(12, '\xff')}) {  // EBML magic, then junk
    const std::string path = dir.write("bad.mkv", body);
    try {
      MkvReader reader(path);
      FAIL() << "read " << body.size() << " bytes of junk as a recording";
    } catch (const FormatError& e) {
      EXPECT_NE(std::string(e.what()).find("bad.mkv"), std::string::npos);
    }
  }
}

}  // namespace
}  // namespace verdant::io
