// SPDX-License-Identifier: GPL-3.0-or-later
// RGB-D frames to coloured clouds: calibration files in their common forms, lens undistortion,
// depth-to-colour registration, depth range and flying-pixel filtering, back-projection.
#include "verdant/io/rgbd.hpp"

#include <tinyxml2.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cctype>
#include <cmath>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>

#include "common/file.hpp"
#include "io/text.hpp"
#include "verdant/common/errors.hpp"

namespace verdant::io {

bool CameraIntrinsics::distorted() const {
  return std::any_of(distortion.begin(), distortion.end(), [](double d) { return d != 0.0; });
}

void CameraIntrinsics::check(const std::string& what) const {
  auto finite = [](double v) { return std::isfinite(v); };
  if (!(finite(fx) && fx > 0 && finite(fy) && fy > 0)) {
    throw std::invalid_argument(what + ": focal lengths must be positive (fx " + std::to_string(fx) +
                                ", fy " + std::to_string(fy) + ")");
  }
  if (!finite(cx) || !finite(cy)) throw std::invalid_argument(what + ": principal point is not finite");
  for (double d : distortion)
    if (!finite(d)) throw std::invalid_argument(what + ": a distortion coefficient is not finite");
  if (width < 0 || height < 0 || width > 1 << 16 || height > 1 << 16) {
    throw std::invalid_argument(what + ": implausible image size");
  }
}

namespace {

// ---- calibration files ---------------------------------------------------------------------

RgbdCalibration from_pcl_xml(const std::string& text, const std::string& name) {
  tinyxml2::XMLDocument document;
  // The grabber's file has two root elements (<rgb> and <depth>): wrap them in one.
  if (document.Parse(("<calibration>" + text.substr(text.find("?>") == std::string::npos ? 0 : text.find("?>") + 2) +
                      "</calibration>").c_str()) != tinyxml2::XML_SUCCESS) {
    throw FormatError(name + ": not well-formed XML (" + std::string(document.ErrorStr()) + ")");
  }
  const tinyxml2::XMLElement* root = document.RootElement();
  auto camera = [&](const char* tag, CameraIntrinsics& c, double* factor) {
    const tinyxml2::XMLElement* e = root->FirstChildElement(tag);
    if (e == nullptr) return false;
    auto value = [&](const char* key, double& out) {
      const tinyxml2::XMLElement* v = e->FirstChildElement(key);
      if (v == nullptr || v->QueryDoubleText(&out) != tinyxml2::XML_SUCCESS) {
        throw FormatError(name + ": <" + std::string(tag) + "> has no numeric <" + key + ">");
      }
    };
    value("focal_length_x", c.fx);
    value("focal_length_y", c.fy);
    value("principal_point_x", c.cx);
    value("principal_point_y", c.cy);
    if (factor != nullptr && e->FirstChildElement("z_multiplication_factor")) {
      value("z_multiplication_factor", *factor);
    }
    return true;
  };
  RgbdCalibration calibration;
  calibration.source = "PCL grabber XML";
  if (!camera("depth", calibration.depth, &calibration.depth_unit_m)) {
    throw FormatError(name + ": the XML has no <depth> camera");
  }
  // The grabber writes its colour camera too; its frames are registered to depth, so the two
  // sets of values are the same camera and the colour one is not used for lookup.
  return calibration;
}

RgbdCalibration from_json(const std::string& text, const std::string& name) {
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {
    throw FormatError(name + ": not valid JSON (" + std::string(e.what()) + ")");
  }
  RgbdCalibration calibration;
  try {
    if (j.contains("CalibrationInformation")) {
      calibration.source = "Azure Kinect calibration JSON";
      calibration.raw_azure_json = text;
      return calibration;
    }
    if (j.contains("intrinsic_matrix")) {
      const auto& m = j.at("intrinsic_matrix");
      if (!m.is_array() || m.size() != 9) throw FormatError(name + ": intrinsic_matrix needs 9 numbers");
      // Open3D stores the 3x3 matrix column by column.
      calibration.depth.fx = m.at(0).get<double>();
      calibration.depth.fy = m.at(4).get<double>();
      calibration.depth.cx = m.at(6).get<double>();
      calibration.depth.cy = m.at(7).get<double>();
      calibration.depth.width = j.value("width", 0);
      calibration.depth.height = j.value("height", 0);
      calibration.source = "Open3D camera JSON";
      return calibration;
    }
  } catch (const nlohmann::json::exception& e) {
    throw FormatError(name + ": unexpected value in the JSON (" + std::string(e.what()) + ")");
  }
  throw FormatError(name + ": JSON with neither 'intrinsic_matrix' (Open3D) nor "
                    "'CalibrationInformation' (Azure Kinect)");
}

RgbdCalibration from_text(const std::string& text, const std::string& name) {
  std::map<std::string, double> values;
  std::vector<double> bare;
  std::istringstream lines(text);
  std::string line;
  while (std::getline(lines, line)) {
    const auto hash = line.find('#');
    if (hash != std::string::npos) line.resize(hash);
    for (char& c : line)
      if (c == ':' || c == '=' || c == ',') c = ' ';
    const auto words = text::split_whitespace(line);
    if (words.empty()) continue;
    if (words.size() == 2 && !text::parse_double(words[0])) {
      std::string key(words[0]);
      std::transform(key.begin(), key.end(), key.begin(),
                     [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
      const auto v = text::parse_double(words[1]);
      if (!v) throw FormatError(name + ": '" + std::string(words[1]) + "' is not a number (key " + key + ")");
      values[key] = *v;
      continue;
    }
    for (auto w : words) {
      const auto v = text::parse_double(w);
      if (!v) throw FormatError(name + ": cannot read '" + std::string(w) + "' as intrinsics");
      bare.push_back(*v);
    }
  }
  RgbdCalibration calibration;
  calibration.source = "intrinsics text";
  if (!bare.empty()) {
    if (bare.size() != 4 && bare.size() != 5) {
      throw FormatError(name + ": expected 'fx fy cx cy [depth_factor]', found " +
                        std::to_string(bare.size()) + " numbers");
    }
    calibration.depth.fx = bare[0];
    calibration.depth.fy = bare[1];
    calibration.depth.cx = bare[2];
    calibration.depth.cy = bare[3];
    if (bare.size() == 5) {
      if (!(bare[4] > 0)) throw FormatError(name + ": the depth factor must be positive");
      calibration.depth_unit_m = 1.0 / bare[4];
    }
    return calibration;
  }
  for (const char* key : {"fx", "fy", "cx", "cy"}) {
    if (!values.count(key)) throw FormatError(name + ": no '" + std::string(key) + "' given");
  }
  calibration.depth.fx = values["fx"];
  calibration.depth.fy = values["fy"];
  calibration.depth.cx = values["cx"];
  calibration.depth.cy = values["cy"];
  if (values.count("width")) calibration.depth.width = static_cast<int>(values["width"]);
  if (values.count("height")) calibration.depth.height = static_cast<int>(values["height"]);
  if (values.count("depth_factor")) {
    if (!(values["depth_factor"] > 0)) throw FormatError(name + ": depth_factor must be positive");
    calibration.depth_unit_m = 1.0 / values["depth_factor"];
  }
  if (values.count("depth_unit_m")) calibration.depth_unit_m = values["depth_unit_m"];
  const char* keys[8] = {"k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6"};
  for (int i = 0; i < 8; ++i) {
    if (values.count(keys[i])) calibration.depth.distortion[static_cast<std::size_t>(i)] = values[keys[i]];
  }
  return calibration;
}

// ---- Azure Kinect mode-specific calibration (the Sensor SDK's mode_specific_calibration.c) ---

struct ModeInfo {
  double binned_w, binned_h, crop_x, crop_y;
  int out_w, out_h;
};

CameraIntrinsics azure_camera(const nlohmann::json& camera, const ModeInfo& mode) {
  const auto& p = camera.at("Intrinsics").at("ModelParameters");
  if (!p.is_array() || p.size() < 14) throw FormatError("Azure Kinect camera has fewer than 14 model parameters");
  CameraIntrinsics c;
  // Normalised parameters scale by the binned sensor size, move by the crop, and shift by half
  // a pixel to the pixel-centred convention.
  c.cx = p.at(0).get<double>() * mode.binned_w - mode.crop_x - 0.5;
  c.cy = p.at(1).get<double>() * mode.binned_h - mode.crop_y - 0.5;
  c.fx = p.at(2).get<double>() * mode.binned_w;
  c.fy = p.at(3).get<double>() * mode.binned_h;
  // Order in the file: k1..k6, codx, cody, p2, p1.
  c.distortion = {p.at(4).get<double>(),  p.at(5).get<double>(),  p.at(13).get<double>(),
                  p.at(12).get<double>(), p.at(6).get<double>(),  p.at(7).get<double>(),
                  p.at(8).get<double>(),  p.at(9).get<double>()};
  c.width = mode.out_w;
  c.height = mode.out_h;
  return c;
}

RgbdCalibration resolve_azure(const RgbdCalibration& raw, int dw, int dh, int cw, int ch) {
  const auto j = nlohmann::json::parse(raw.raw_azure_json);
  const nlohmann::json* depth = nullptr;
  const nlohmann::json* color = nullptr;
  for (const auto& camera : j.at("CalibrationInformation").at("Cameras")) {
    const std::string location = camera.value("Location", "");
    if (location == "CALIBRATION_CameraLocationD0") depth = &camera;
    if (location == "CALIBRATION_CameraLocationPV0") color = &camera;
  }
  if (depth == nullptr) throw FormatError("the Azure Kinect calibration has no depth camera (D0)");
  ModeInfo depth_mode{};
  if (dw == 640 && dh == 576) depth_mode = {1024, 1024, 192, 180, 640, 576};        // NFOV unbinned
  else if (dw == 320 && dh == 288) depth_mode = {512, 512, 96, 90, 320, 288};       // NFOV 2x2 binned
  else if (dw == 1024 && dh == 1024) depth_mode = {1024, 1024, 0, 0, 1024, 1024};   // WFOV unbinned
  else if (dw == 512 && dh == 512) depth_mode = {512, 512, 0, 0, 512, 512};         // WFOV 2x2 binned
  else {
    throw FormatError("a " + std::to_string(dw) + " x " + std::to_string(dh) +
                      " depth frame is not an Azure Kinect depth mode (640x576, 320x288, 1024x1024, "
                      "512x512)");
  }
  RgbdCalibration out = raw;
  out.raw_azure_json.clear();
  out.depth = azure_camera(*depth, depth_mode);
  out.depth_unit_m = 0.001;  // the sensor's depth is in millimetres
  if (color != nullptr && cw > 0 && ch > 0) {
    // The colour sensor is calibrated at 4096x3072 (4:3); 16:9 modes crop its top and bottom.
    const double sensor_w = color->value("SensorWidth", 4096.0);
    const double sensor_h = color->value("SensorHeight", 3072.0);
    const double scale = cw / sensor_w;
    const double binned_h = sensor_h * scale;
    ModeInfo color_mode{static_cast<double>(cw), binned_h, 0.0, (binned_h - ch) / 2.0, cw, ch};
    out.color = azure_camera(*color, color_mode);
    const auto& rt = color->at("Rt");
    Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) T(r, c) = rt.at("Rotation").at(static_cast<std::size_t>(3 * r + c)).get<double>();
      T(r, 3) = rt.at("Translation").at(static_cast<std::size_t>(r)).get<double>();  // metres
    }
    out.T_color_depth = T;
  }
  return out;
}

// ---- lens model ----------------------------------------------------------------------------

Eigen::Vector2d distort(const CameraIntrinsics& c, double x, double y) {
  const auto& d = c.distortion;
  const double r2 = x * x + y * y, r4 = r2 * r2, r6 = r4 * r2;
  const double radial = (1 + d[0] * r2 + d[1] * r4 + d[4] * r6) / (1 + d[5] * r2 + d[6] * r4 + d[7] * r6);
  return {x * radial + 2 * d[2] * x * y + d[3] * (r2 + 2 * x * x),
          y * radial + d[2] * (r2 + 2 * y * y) + 2 * d[3] * x * y};
}

// Normalised ray (x, y) of pixel (u, v); false where the lens model does not invert (far outside
// the calibrated field of view).
bool undistort(const CameraIntrinsics& c, double u, double v, double& x, double& y) {
  const double xd = (u - c.cx) / c.fx, yd = (v - c.cy) / c.fy;
  x = xd;
  y = yd;
  if (!c.distorted()) return true;
  // Fixed-point iteration on the inverse of the forward model, then a check that it holds.
  for (int i = 0; i < 30; ++i) {
    const Eigen::Vector2d e = distort(c, x, y) - Eigen::Vector2d(xd, yd);
    x -= e.x();
    y -= e.y();
    if (!std::isfinite(x) || !std::isfinite(y)) return false;
    if (e.squaredNorm() < 1e-20) break;
  }
  const Eigen::Vector2d check = distort(c, x, y);
  return (check - Eigen::Vector2d(xd, yd)).norm() < 1e-6;
}

// Per-pixel rays of a camera, undistorted once and reused for every frame of a sequence (the
// iterative inversion costs more than the rest of the back-projection).
struct RayTable {
  CameraIntrinsics camera;
  int width = 0, height = 0;
  std::vector<float> xy;  // x, y per pixel; NaN where the lens model does not invert
};

const RayTable& rays_for(const CameraIntrinsics& c, int width, int height) {
  thread_local RayTable table;
  const bool same = table.width == width && table.height == height && table.camera.fx == c.fx &&
                    table.camera.fy == c.fy && table.camera.cx == c.cx && table.camera.cy == c.cy &&
                    table.camera.distortion == c.distortion;
  if (same) return table;
  table.camera = c;
  table.width = width;
  table.height = height;
  table.xy.assign(static_cast<std::size_t>(width) * static_cast<std::size_t>(height) * 2, 0.0f);
  for (int v = 0; v < height; ++v) {
    for (int u = 0; u < width; ++u) {
      double x = 0.0, y = 0.0;
      const bool ok = undistort(c, u, v, x, y);
      const std::size_t i = 2 * (static_cast<std::size_t>(v) * static_cast<std::size_t>(width) + static_cast<std::size_t>(u));
      table.xy[i] = ok ? static_cast<float>(x) : std::numeric_limits<float>::quiet_NaN();
      table.xy[i + 1] = ok ? static_cast<float>(y) : std::numeric_limits<float>::quiet_NaN();
    }
  }
  return table;
}

Rgb8 pixel_colour(const Image& image, int u, int v) {
  const std::size_t i = (static_cast<std::size_t>(v) * static_cast<std::size_t>(image.width) +
                         static_cast<std::size_t>(u)) * static_cast<std::size_t>(image.channels);
  if (image.channels >= 3) return {image.data8[i], image.data8[i + 1], image.data8[i + 2]};
  return {image.data8[i], image.data8[i], image.data8[i]};
}

}  // namespace

RgbdCalibration parse_calibration(const std::string& text, const std::string& name) {
  std::size_t first = text.find_first_not_of(" \t\r\n");
  if (first == std::string::npos) throw FormatError(name + ": the calibration file is empty");
  RgbdCalibration calibration;
  if (text[first] == '<') {
    calibration = from_pcl_xml(text, name);
  } else if (text[first] == '{') {
    calibration = from_json(text, name);
  } else {
    calibration = from_text(text, name);
  }
  if (calibration.raw_azure_json.empty()) {
    try {
      calibration.depth.check(name);
    } catch (const std::invalid_argument& e) {
      throw FormatError(e.what());
    }
    if (!(std::isfinite(calibration.depth_unit_m) && calibration.depth_unit_m > 0)) {
      throw FormatError(name + ": the depth unit must be positive");
    }
  }
  return calibration;
}

RgbdCalibration read_calibration(const std::string& path) {
  const detail::MappedFile file(path);
  return parse_calibration(std::string(file.view()), path);
}

RgbdCalibration preset_calibration(const std::string& name) {
  RgbdCalibration c;
  c.source = "preset " + name;
  c.depth.width = 640;
  c.depth.height = 480;
  if (name == "tum-fr1") {
    c.depth.fx = 517.3, c.depth.fy = 516.5, c.depth.cx = 318.6, c.depth.cy = 255.3;
    c.depth.distortion = {0.2624, -0.9531, -0.0054, 0.0026, 1.1633, 0, 0, 0};
  } else if (name == "tum-fr2") {
    c.depth.fx = 520.9, c.depth.fy = 521.0, c.depth.cx = 325.1, c.depth.cy = 249.7;
    c.depth.distortion = {0.2312, -0.7849, -0.0033, -0.0001, 0.9172, 0, 0, 0};
  } else if (name == "tum-fr3") {
    c.depth.fx = 535.4, c.depth.fy = 539.2, c.depth.cx = 320.1, c.depth.cy = 247.6;
  } else if (name == "kinect") {
    c.depth.fx = 525.0, c.depth.fy = 525.0, c.depth.cx = 319.5, c.depth.cy = 239.5;
  } else {
    throw std::invalid_argument("unknown camera preset '" + name + "'; use tum-fr1, tum-fr2, tum-fr3 or kinect");
  }
  // TUM's depth images store 5000 units per metre (Sturm et al. 2012).
  c.depth_unit_m = name.rfind("tum", 0) == 0 ? 1.0 / 5000.0 : 0.001;
  return c;
}

RgbdCalibration resolve_for_frames(const RgbdCalibration& calibration, int depth_width,
                                   int depth_height, int color_width, int color_height) {
  if (calibration.raw_azure_json.empty()) return calibration;
  try {
    return resolve_azure(calibration, depth_width, depth_height, color_width, color_height);
  } catch (const nlohmann::json::exception& e) {
    throw FormatError("the Azure Kinect calibration is malformed (" + std::string(e.what()) + ")");
  }
}

RgbdFrameResult depth_to_cloud(const Image& depth, const Image* color,
                               const RgbdCalibration& raw_calibration, const RgbdOptions& options) {
  if (depth.bits != 16 || depth.channels != 1) {
    throw std::invalid_argument("the depth image must be 16-bit single-channel (it is " +
                                std::to_string(depth.bits) + "-bit with " +
                                std::to_string(depth.channels) + " channels)");
  }
  if (color != nullptr && (color->bits != 8 || color->channels < 1)) {
    throw std::invalid_argument("the colour image must be 8-bit");
  }
  if (!(options.min_depth_m >= 0 && options.max_depth_m > options.min_depth_m)) {
    throw std::invalid_argument("depth range: need 0 <= min_depth_m < max_depth_m");
  }
  if (options.stride < 1) throw std::invalid_argument("stride must be at least 1");
  const RgbdCalibration calibration = resolve_for_frames(
      raw_calibration, depth.width, depth.height, color ? color->width : 0, color ? color->height : 0);
  const CameraIntrinsics& k = calibration.depth;
  k.check("depth camera");
  if ((k.width != 0 && k.width != depth.width) || (k.height != 0 && k.height != depth.height)) {
    throw std::invalid_argument("the depth image is " + std::to_string(depth.width) + " x " +
                                std::to_string(depth.height) + " but the calibration is for " +
                                std::to_string(k.width) + " x " + std::to_string(k.height));
  }
  const bool registered = !calibration.color.has_value();
  if (color != nullptr && registered && (color->width != depth.width || color->height != depth.height)) {
    throw std::invalid_argument("the colour image (" + std::to_string(color->width) + " x " +
                                std::to_string(color->height) + ") is not registered to the depth "
                                "image (" + std::to_string(depth.width) + " x " +
                                std::to_string(depth.height) + "); give a calibration with the "
                                "colour camera and its extrinsics");
  }
  RgbdFrameResult result;
  const int w = depth.width, h = depth.height;
  result.pixels = static_cast<std::size_t>(w) * static_cast<std::size_t>(h);
  const double unit = calibration.depth_unit_m;
  const auto d = [&](int u, int v) { return depth.data16[static_cast<std::size_t>(v) * static_cast<std::size_t>(w) + static_cast<std::size_t>(u)]; };
  const Eigen::Matrix3d R = calibration.T_color_depth.block<3, 3>(0, 0);
  const Eigen::Vector3d t = calibration.T_color_depth.block<3, 1>(0, 3);
  PointCloud& cloud = result.cloud;
  cloud.reserve(result.pixels / static_cast<std::size_t>(options.stride * options.stride));
  const RayTable& rays = rays_for(k, w, h);
  for (int v = 0; v < h; v += options.stride) {
    for (int u = 0; u < w; u += options.stride) {
      const std::uint16_t raw = d(u, v);
      if (raw == 0) {
        ++result.no_depth;
        continue;
      }
      const double z = raw * unit;
      if (z < options.min_depth_m || z > options.max_depth_m) {
        ++result.out_of_range;
        continue;
      }
      if (options.edge_jump_ratio > 0) {
        // A depth step to any 4-neighbour larger than ratio * z marks a mixed (flying) pixel.
        bool edge = false;
        const int du[4] = {1, -1, 0, 0}, dv[4] = {0, 0, 1, -1};
        for (int n = 0; n < 4 && !edge; ++n) {
          const int uu = u + du[n], vv = v + dv[n];
          if (uu < 0 || vv < 0 || uu >= w || vv >= h) continue;
          const std::uint16_t other = d(uu, vv);
          if (other != 0 && std::abs(static_cast<double>(other) - raw) * unit > options.edge_jump_ratio * z) edge = true;
        }
        if (edge) {
          ++result.edge_rejected;
          continue;
        }
      }
      const std::size_t ray = 2 * (static_cast<std::size_t>(v) * static_cast<std::size_t>(w) + static_cast<std::size_t>(u));
      const double x = rays.xy[ray], y = rays.xy[ray + 1];
      if (std::isnan(x)) {
        ++result.out_of_range;
        continue;
      }
      const Eigen::Vector3d p(x * z, y * z, z);
      if (color != nullptr) {
        int cu = u, cv = v;
        if (!registered) {
          const Eigen::Vector3d q = R * p + t;
          bool seen = q.z() > 0;
          if (seen) {
            const CameraIntrinsics& kc = *calibration.color;
            const Eigen::Vector2d xd = distort(kc, q.x() / q.z(), q.y() / q.z());
            cu = static_cast<int>(std::lround(kc.fx * xd.x() + kc.cx));
            cv = static_cast<int>(std::lround(kc.fy * xd.y() + kc.cy));
            seen = cu >= 0 && cv >= 0 && cu < color->width && cv < color->height;
          }
          if (!seen) {
            ++result.uncoloured;
            if (options.drop_uncoloured) continue;
            cloud.points.push_back(p.cast<float>());
            cloud.colors.push_back({0, 0, 0});
            continue;
          }
        }
        cloud.colors.push_back(pixel_colour(*color, cu, cv));
      }
      cloud.points.push_back(p.cast<float>());
    }
  }
  result.valid = cloud.size();
  cloud.sensor_pose = Eigen::Matrix4d::Identity();
  return result;
}

}  // namespace verdant::io
