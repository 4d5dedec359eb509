// SPDX-License-Identifier: GPL-3.0-or-later
// Zone outlines: the scene matrix M traced back into polygons for the CAD plan.
#include <cpl_error.h>
#include <cpl_string.h>
#include <gdal.h>
#include <gdal_alg.h>
#include <gdal_frmts.h>
#include <ogr_api.h>
#include <ogrsf_frmts.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <mutex>
#include <stdexcept>
#include <string>

#include "verdant/layout/layout.hpp"

namespace verdant::layout {

namespace {

struct DatasetCloser {
  void operator()(void* ds) const { GDALClose(ds); }
};
using Dataset = std::unique_ptr<void, DatasetCloser>;
struct FeatureDestroyer {
  void operator()(void* f) const { OGR_F_Destroy(f); }
};
struct GeometryDestroyer {
  void operator()(void* g) const { OGR_G_DestroyGeometry(g); }
};

GDALDriverH driver(const char* name) {
  // Only the two in-memory drivers are needed; registering just them keeps the start-up free
  // of GDAL's plugin scan.
  static std::once_flag once;
  std::call_once(once, [] {
    GDALRegister_MEM();
    RegisterOGRMEM();
  });
  GDALDriverH d = GDALGetDriverByName(name);
  if (d == nullptr) throw std::runtime_error(std::string("GDAL has no '") + name + "' driver");
  return d;
}

std::string gdal_error(const char* what) {
  const char* msg = CPLGetLastErrorMsg();
  return std::string(what) + (msg != nullptr && *msg != '\0' ? std::string(": ") + msg : "");
}

Ring ring_of(OGRGeometryH ring) {
  Ring out;
  const int n = OGR_G_GetPointCount(ring);
  out.reserve(static_cast<std::size_t>(std::max(0, n)));
  for (int i = 0; i < n; ++i) out.push_back({OGR_G_GetX(ring, i), OGR_G_GetY(ring, i)});
  // OGR rings repeat their first vertex; Verdant's rings are implicitly closed.
  if (out.size() > 1 && out.front().x == out.back().x && out.front().y == out.back().y)
    out.pop_back();
  return out;
}

void collect(OGRGeometryH polygon, Zone label, std::vector<LabelledPolygon>& out) {
  const OGRwkbGeometryType type = wkbFlatten(OGR_G_GetGeometryType(polygon));
  if (type == wkbMultiPolygon || type == wkbGeometryCollection) {
    for (int i = 0; i < OGR_G_GetGeometryCount(polygon); ++i)
      collect(OGR_G_GetGeometryRef(polygon, i), label, out);
    return;
  }
  if (type != wkbPolygon || OGR_G_GetGeometryCount(polygon) == 0) return;
  LabelledPolygon p;
  p.label = label;
  p.outer = ring_of(OGR_G_GetGeometryRef(polygon, 0));
  if (p.outer.size() < 3) return;
  for (int i = 1; i < OGR_G_GetGeometryCount(polygon); ++i) {
    Ring hole = ring_of(OGR_G_GetGeometryRef(polygon, i));
    if (hole.size() >= 3) p.holes.push_back(std::move(hole));
  }
  out.push_back(std::move(p));
}

}  // namespace

std::vector<LabelledPolygon> vectorize_zones(const ZoneRaster& zones, double tolerance_m,
                                             const std::vector<Zone>& skip) {
  zones.validate();
  if (!(tolerance_m >= 0.0) || !std::isfinite(tolerance_m))
    throw std::invalid_argument("outline tolerance must be zero or a positive number of metres");

  CPLErrorReset();
  Dataset raster(GDALCreate(driver("MEM"), "", zones.width, zones.height, 1, GDT_Byte, nullptr));
  if (!raster) throw std::runtime_error(gdal_error("GDAL could not make an in-memory raster"));
  // Row r of M lies at y0 + r * cell, so the pixel height is positive (north is up the rows).
  double transform[6] = {zones.origin_x,   zones.cell_size_m, 0.0, zones.origin_y, 0.0,
                         zones.cell_size_m};
  GDALSetGeoTransform(raster.get(), transform);
  GDALRasterBandH band = GDALGetRasterBand(raster.get(), 1);
  if (GDALRasterIO(band, GF_Write, 0, 0, zones.width, zones.height,
                   const_cast<std::uint8_t*>(zones.cells.data()), zones.width, zones.height,
                   GDT_Byte, 0, 0) != CE_None) {
    throw std::runtime_error(gdal_error("GDAL could not fill the in-memory raster"));
  }

  Dataset vectors(GDALCreate(driver("Memory"), "", 0, 0, 0, GDT_Unknown, nullptr));
  if (!vectors) throw std::runtime_error(gdal_error("GDAL could not make an in-memory layer"));
  OGRLayerH layer = GDALDatasetCreateLayer(vectors.get(), "zones", nullptr, wkbPolygon, nullptr);
  OGRFieldDefnH field = OGR_Fld_Create("label", OFTInteger);
  const OGRErr made = layer != nullptr ? OGR_L_CreateField(layer, field, TRUE) : OGRERR_FAILURE;
  OGR_Fld_Destroy(field);
  if (made != OGRERR_NONE) throw std::runtime_error(gdal_error("GDAL could not make the layer"));
  if (GDALPolygonize(band, nullptr, layer, 0, nullptr, nullptr, nullptr) != CE_None)
    throw std::runtime_error(gdal_error("GDAL could not trace the zone outlines"));

  std::vector<LabelledPolygon> out;
  OGR_L_ResetReading(layer);
  for (;;) {
    std::unique_ptr<void, FeatureDestroyer> feature(OGR_L_GetNextFeature(layer));
    if (!feature) break;
    const int label = OGR_F_GetFieldAsInteger(feature.get(), 0);
    const Zone zone = static_cast<Zone>(label);
    if (std::find(skip.begin(), skip.end(), zone) != skip.end()) continue;
    OGRGeometryH traced = OGR_F_GetGeometryRef(feature.get());
    if (traced == nullptr) continue;
    if (tolerance_m > 0.0) {
      std::unique_ptr<void, GeometryDestroyer> simple(
          OGR_G_SimplifyPreserveTopology(traced, tolerance_m));
      if (simple) {
        collect(simple.get(), zone, out);
        continue;
      }
    }
    collect(traced, zone, out);
  }
  return out;
}

}  // namespace verdant::layout
