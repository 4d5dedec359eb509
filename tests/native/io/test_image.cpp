// SPDX-License-Identifier: GPL-3.0-or-later
#include "verdant/io/image.hpp"

#include <gtest/gtest.h>

#include "support/test_support.hpp"
#include "verdant/common/errors.hpp"

namespace verdant::io {
namespace {

TEST(Image, SixteenBitPngRoundTrip) {
  test::TempDir dir;
  Image depth;
  depth.width = 7;
  depth.height = 5;
  depth.channels = 1;
  depth.bits = 16;
  for (int i = 0; i < 35; ++i) depth.data16.push_back(static_cast<std::uint16_t>(i * 1871));
  write_png(depth, dir.file("d.png"));
  const Image back = read_image(dir.file("d.png"));
  EXPECT_EQ(back.bits, 16);
  EXPECT_EQ(back.width, 7);
  EXPECT_EQ(back.data16, depth.data16);  // byte order handled: PNG is big-endian
}

TEST(Image, RgbPngRoundTrip) {
  test::TempDir dir;
  Image rgb;
  rgb.width = 3;
  rgb.height = 2;
  rgb.channels = 3;
  rgb.data8 = {255, 0, 0, 0, 255, 0, 0, 0, 255, 1, 2, 3, 4, 5, 6, 7, 8, 9};
  write_png(rgb, dir.file("c.png"));
  EXPECT_EQ(read_image(dir.file("c.png")).data8, rgb.data8);
}

TEST(Image, BadFilesAreFormatErrors) {
  test::TempDir dir;
  Image grey;
  grey.width = grey.height = 4;
  grey.channels = 1;
  grey.data8.assign(16, 100);
  write_png(grey, dir.file("g.png"));
  const std::string bytes = test::read_file(dir.file("g.png"));
  EXPECT_THROW(read_image(dir.write("cut.png", bytes.substr(0, bytes.size() / 2))), FormatError);
  EXPECT_THROW(read_image(dir.write("empty.png", "")), FormatError);
  EXPECT_THROW(read_image(dir.write("text.png", "hello, not an image")), FormatError);
  EXPECT_THROW(read_image(dir.write("jpeg.jpg", "\xff\xd8\xff\xe0 broken")), FormatError);
  EXPECT_THROW(read_image(dir.write("tiff.tif", std::string("II*\0\x08\0\0\0garbage", 15))), FormatError);
  EXPECT_THROW(read_image(dir.file("missing.png")), IoError);
}

TEST(ImageRealData, TiffJpegAndPngFrames) {
  VERDANT_SHARED_FILE(depth, "pcl-test/grabber_sequences/tiff/frame_20121214T142255.814212_depth.tiff");
  const Image d = read_image(depth);
  EXPECT_EQ(d.bits, 16);
  EXPECT_EQ(d.width, 640);
  EXPECT_EQ(d.height, 480);
  VERDANT_SHARED_FILE(rgb, "pcl-test/grabber_sequences/tiff/frame_20121214T142255.814212_rgb.tiff");
  EXPECT_EQ(read_image(rgb).channels, 3);
  VERDANT_SHARED_FILE(jpeg, "open3d-testdata-rgbd/color/00000.jpg");
  const Image j = read_image(jpeg);
  EXPECT_EQ(j.channels, 3);
  EXPECT_EQ(j.bits, 8);
  VERDANT_SHARED_FILE(png, "tum-rgbd-fr1-rpy/depth/1305031229.528784.png");
  EXPECT_EQ(read_image(png).bits, 16);
}

}  // namespace
}  // namespace verdant::io
