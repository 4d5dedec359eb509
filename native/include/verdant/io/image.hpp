// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace verdant::io {

// A decoded raster: 8-bit images in `data8`, 16-bit ones (depth) in `data16`, row-major,
// channels interleaved.
struct Image {
  int width = 0;
  int height = 0;
  int channels = 0;  // 1 grey, 3 RGB, 4 RGBA
  int bits = 8;      // 8 or 16
  std::vector<std::uint8_t> data8;
  std::vector<std::uint16_t> data16;

  std::size_t pixels() const { return static_cast<std::size_t>(width) * static_cast<std::size_t>(height); }
};

// PNG (libpng), JPEG (libjpeg-turbo) and TIFF (libtiff), told apart by their content. 16-bit
// PNG and TIFF stay 16-bit; palette and grey-alpha images become RGB and grey. Throws IoError
// when the file cannot be read and FormatError when it is not a valid image of those formats.
Image read_image(const std::string& path);
Image decode_image(const std::uint8_t* data, std::size_t size, const std::string& name = "image");

// Writes a 8-bit grey, RGB or RGBA or a 16-bit grey PNG atomically (temporary file, rename).
void write_png(const Image& image, const std::string& path);

}  // namespace verdant::io
