// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Core>
#include <string>

#include "verdant/common/point_cloud.hpp"

namespace verdant::io {

// What a file says about its coordinate reference system. Units are reported as Verdant names
// ("m", "ft", "us-ft", "degree") where they are one of those, else as the CRS's own unit name,
// with the factor that turns one unit into metres (0 for angles and for unknown units).
struct CrsInfo {
  std::string definition;  // "EPSG:2994", or WKT; empty when the file gives no CRS
  std::string name;        // e.g. "NAD83(HARN) / Oregon GIC Lambert (ft)"
  int epsg = 0;            // 0 when not known
  std::string source;      // "GeoTIFF keys", "OGC WKT", ""
  std::string horizontal_unit = "unknown";
  double horizontal_to_metres = 0.0;
  std::string vertical_unit = "unknown";
  double vertical_to_metres = 0.0;
  bool geographic = false;  // coordinates in degrees of latitude and longitude

  bool known() const { return !definition.empty(); }
};

// Unit name and factor to metres for an EPSG/GeoTIFF unit-of-measure code (9001 metre, 9002
// foot, 9003 US survey foot, 9102 degree, ...); {"unknown", 0} for codes PROJ does not know.
std::pair<std::string, double> unit_from_epsg_code(int code);

// Fills name, epsg, units and `geographic` from `definition` (an "EPSG:N" string or WKT) through
// PROJ. Units already set (from GeoTIFF keys) are kept. Throws std::invalid_argument when PROJ
// cannot read the definition.
void describe_crs(CrsInfo& crs);

struct ReprojectResult {
  std::string source;
  std::string target;
  std::string target_unit;  // horizontal unit after reprojection
  double target_to_metres = 0.0;
};

// Transforms every point from `source` to `target` (EPSG:N or WKT) through PROJ, in float64,
// axis order x = easting/longitude. The origin is chosen anew in the target CRS. Normals are
// rotated by the local meridian convergence only to first order, so they are cleared when the
// transform is not a plain shift; a sensor pose is cleared likewise.
ReprojectResult reproject(PointCloud& cloud, const std::string& source, const std::string& target);

}  // namespace verdant::io
