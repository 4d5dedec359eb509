// SPDX-License-Identifier: GPL-3.0-or-later
// libFuzzer entry for the calibration parsers (XML, JSON, text) and the Azure Kinect modes.
#include <cstddef>
#include <cstdint>
#include <string>

#include "verdant/common/errors.hpp"
#include "verdant/io/rgbd.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  try {
    const auto calibration =
        verdant::io::parse_calibration(std::string(reinterpret_cast<const char*>(data), size), "fuzz");
    // Raw Azure Kinect calibrations are resolved for every depth mode.
    for (const auto& [w, h] : {std::pair{640, 576}, {320, 288}, {1024, 1024}, {512, 512}}) {
      verdant::io::resolve_for_frames(calibration, w, h, 1280, 720);
    }
  } catch (const verdant::FormatError&) {
  } catch (const std::invalid_argument&) {
  }
  return 0;
}
