// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstddef>
#include <optional>
#include <string>

#include "verdant/common/point_cloud.hpp"
#include "verdant/io/image.hpp"

namespace verdant::io {

// A pinhole camera with the rational Brown-Conrady lens model of OpenCV and the Azure Kinect
// (k1..k6 radial, p1, p2 tangential); all zeros is an undistorted camera.
struct CameraIntrinsics {
  int width = 0;
  int height = 0;
  double fx = 0.0, fy = 0.0, cx = 0.0, cy = 0.0;
  std::array<double, 8> distortion{};  // k1 k2 p1 p2 k3 k4 k5 k6 (OpenCV order)

  bool distorted() const;
  // Throws std::invalid_argument naming what is wrong (non-positive focal length, ...).
  void check(const std::string& what) const;
};

// How a depth frame becomes metres and where its colour comes from.
struct RgbdCalibration {
  CameraIntrinsics depth;
  // When empty the colour image is registered to the depth image (same pixels), as in TUM and
  // most frame folders; otherwise colour is looked up by projecting into the colour camera.
  std::optional<CameraIntrinsics> color;
  Eigen::Matrix4d T_color_depth = Eigen::Matrix4d::Identity();  // metres
  double depth_unit_m = 0.001;  // metres per depth value (TUM: 1/5000, Kinect/Open3D: 1/1000)
  std::string source;           // where it came from, for the report
  // An Azure Kinect / Orbbec Femto calibration.json holds the sensors' raw, resolution-free
  // parameters; they become intrinsics once the frame sizes are known (resolve_for_frames).
  std::string raw_azure_json;
};

// Reads intrinsics from a file in any of the common forms, told apart by content:
// PCL grabber XML (<depth><focal_length_x>... <z_multiplication_factor>), Open3D camera JSON
// ({"width", "height", "intrinsic_matrix": column-major 3x3}), Azure Kinect calibration JSON
// ({"CalibrationInformation": {"Cameras": [...]}}), or text: "fx fy cx cy [depth_factor]" (TUM
// style: the depth factor divides, 5000 for TUM) or "key: value" lines (fx, fy, cx, cy, width,
// height, depth_factor, depth_unit_m, k1.., p1, p2). Throws FormatError naming what is missing.
RgbdCalibration read_calibration(const std::string& path);
RgbdCalibration parse_calibration(const std::string& text, const std::string& name);

// Published calibrations by name: "tum-fr1", "tum-fr2", "tum-fr3" (Sturm et al. 2012, depth
// factor 5000), "kinect" (525, 525, 319.5, 239.5, millimetres). Throws std::invalid_argument.
RgbdCalibration preset_calibration(const std::string& name);

// Fills the intrinsics of an Azure Kinect calibration for the depth mode and colour resolution
// that the frame sizes imply (NFOV 640x576 / 320x288, WFOV 1024x1024 / 512x512; colour 720p to
// 3072p), as the Sensor SDK's mode-specific calibration does. Other calibrations pass through.
RgbdCalibration resolve_for_frames(const RgbdCalibration& calibration, int depth_width,
                                   int depth_height, int color_width, int color_height);

struct RgbdOptions {
  double min_depth_m = 0.1;
  double max_depth_m = 10.0;
  // Flying pixels: a pixel whose depth differs from a 4-neighbour by more than this share of its
  // own depth sits on a depth discontinuity and is dropped. 0 keeps them.
  double edge_jump_ratio = 0.04;
  int stride = 1;  // use every n-th pixel in each direction
  bool drop_uncoloured = true;  // points the colour camera does not see (separate colour camera)
};

struct RgbdFrameResult {
  PointCloud cloud;  // camera frame (x right, y down, z forward), metres; sensor at the origin
  std::size_t pixels = 0;
  std::size_t valid = 0;
  std::size_t no_depth = 0;
  std::size_t out_of_range = 0;
  std::size_t edge_rejected = 0;
  std::size_t uncoloured = 0;
};

// Back-projects a 16-bit depth image (and colours it from `color`, 8-bit RGB, RGBA or grey,
// when given) through the calibration. Throws std::invalid_argument for images that do not fit
// the calibration (sizes, bit depth).
RgbdFrameResult depth_to_cloud(const Image& depth, const Image* color,
                               const RgbdCalibration& calibration, const RgbdOptions& options = {});

}  // namespace verdant::io
