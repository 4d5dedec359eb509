// SPDX-License-Identifier: GPL-3.0-or-later
// libFuzzer entry for the PNG, JPEG and TIFF decoders behind RGB-D frames.
#include <cstddef>
#include <cstdint>

#include "verdant/common/errors.hpp"
#include "verdant/io/image.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  try {
    verdant::io::decode_image(data, size, "fuzz");
  } catch (const verdant::FormatError&) {
  }
  return 0;
}
