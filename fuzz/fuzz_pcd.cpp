// SPDX-License-Identifier: GPL-3.0-or-later
// libFuzzer entry: any byte string must give a cloud or a FormatError, nothing worse.
#include <cstddef>
#include <cstdint>

#include "verdant/common/errors.hpp"
#include "verdant/io/cloud_io.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  try {
    verdant::io::read_pcd_buffer(reinterpret_cast<const char*>(data), size);
  } catch (const verdant::FormatError&) {
  } catch (const std::invalid_argument&) {
  }
  return 0;
}
