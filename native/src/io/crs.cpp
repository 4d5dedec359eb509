// SPDX-License-Identifier: GPL-3.0-or-later
// Coordinate reference systems through PROJ: what a CRS's units are, and reprojection.
#include "verdant/io/crs.hpp"

#include <proj.h>

#include <cmath>
#include <cstdlib>
#include <map>
#include <memory>
#include <mutex>
#include <stdexcept>
#include <tuple>
#include <vector>

#include "verdant/common/errors.hpp"

namespace verdant::io {
namespace {

// A PROJ context that keeps its last log message instead of printing it to stderr.
class Context {
 public:
  Context() : ctx_(proj_context_create()) {
    if (ctx_ == nullptr) throw Error("PROJ could not create a context");
    proj_log_func(ctx_, this, [](void* self, int, const char* message) {
      static_cast<Context*>(self)->last_ = message ? message : "";
    });
  }
  ~Context() { proj_context_destroy(ctx_); }
  Context(const Context&) = delete;
  Context& operator=(const Context&) = delete;

  PJ_CONTEXT* get() const { return ctx_; }
  std::string why() const {
    const int error = proj_context_errno(ctx_);
    std::string text = error != 0 ? proj_context_errno_string(ctx_, error) : "";
    if (!last_.empty()) text += (text.empty() ? "" : ": ") + last_;
    return text.empty() ? "unknown reason" : text;
  }

 private:
  PJ_CONTEXT* ctx_;
  std::string last_;
};

struct PjDeleter {
  void operator()(PJ* p) const { proj_destroy(p); }
};
using Pj = std::unique_ptr<PJ, PjDeleter>;

// Verdant's unit names for the factors users meet; anything else keeps PROJ's name.
std::string unit_name(double to_metres, const char* proj_name) {
  if (std::abs(to_metres - 1.0) < 1e-12) return "m";
  if (std::abs(to_metres - 0.3048) < 1e-12) return "ft";
  if (std::abs(to_metres - 1200.0 / 3937.0) < 1e-12) return "us-ft";
  return proj_name != nullptr ? proj_name : "unknown";
}

// Unit of axis `index` of a single (not compound) CRS.
std::pair<std::string, double> axis_unit(const Context& ctx, const PJ* crs, int index) {
  Pj cs(proj_crs_get_coordinate_system(ctx.get(), crs));
  if (!cs) return {"unknown", 0.0};
  if (index >= proj_cs_get_axis_count(ctx.get(), cs.get())) return {"unknown", 0.0};
  double factor = 0.0;
  const char* name = nullptr;
  if (!proj_cs_get_axis_info(ctx.get(), cs.get(), index, nullptr, nullptr, nullptr, &factor, &name,
                             nullptr, nullptr)) {
    return {"unknown", 0.0};
  }
  return {unit_name(factor, name), factor};
}

bool is_geographic(PJ_TYPE type) {
  return type == PJ_TYPE_GEOGRAPHIC_2D_CRS || type == PJ_TYPE_GEOGRAPHIC_3D_CRS ||
         type == PJ_TYPE_GEOGRAPHIC_CRS;
}

}  // namespace

// Opening PROJ's database costs about a millisecond; the lookups below reuse one context per
// thread (PROJ contexts must not be shared between threads).
namespace {
Context& lookup_context() {
  thread_local Context ctx;
  return ctx;
}
}  // namespace

std::pair<std::string, double> unit_from_epsg_code(int code) {
  const Context& ctx = lookup_context();
  const char* name = nullptr;
  double factor = 0.0;
  const char* category = nullptr;
  const std::string text = std::to_string(code);
  if (!proj_uom_get_info_from_database(ctx.get(), "EPSG", text.c_str(), &name, &factor,
                                       &category)) {
    return {"unknown", 0.0};
  }
  if (category != nullptr && std::string(category) == "angular") return {"degree", 0.0};
  return {unit_name(factor, name), factor};
}

namespace {
// PROJ takes ~20 ms to parse a WKT; a survey's tiles all carry the same one.
struct CrsCache {
  std::mutex mutex;
  std::map<std::string, CrsInfo> entries;
};
CrsCache& crs_cache() {
  static CrsCache cache;
  return cache;
}
void describe_uncached(CrsInfo& crs);
}  // namespace

void describe_crs(CrsInfo& crs) {
  if (crs.definition.empty()) return;
  const std::string key = crs.definition + '\n' + crs.horizontal_unit + '\n' + crs.vertical_unit;
  CrsCache& cache = crs_cache();
  {
    const std::lock_guard<std::mutex> lock(cache.mutex);
    const auto hit = cache.entries.find(key);
    if (hit != cache.entries.end()) {
      const std::string source = crs.source;
      crs = hit->second;
      crs.source = source;
      return;
    }
  }
  describe_uncached(crs);
  const std::lock_guard<std::mutex> lock(cache.mutex);
  if (cache.entries.size() > 256) cache.entries.clear();
  cache.entries[key] = crs;
}

namespace {
void describe_uncached(CrsInfo& crs) {
  const Context& ctx = lookup_context();
  Pj pj(proj_create(ctx.get(), crs.definition.c_str()));
  if (!pj) {
    throw std::invalid_argument("PROJ cannot read the CRS '" + crs.definition.substr(0, 80) +
                                "': " + ctx.why());
  }
  if (proj_get_type(pj.get()) == PJ_TYPE_BOUND_CRS) {
    Pj base(proj_get_source_crs(ctx.get(), pj.get()));
    if (base) pj = std::move(base);
  }
  if (const char* name = proj_get_name(pj.get())) crs.name = name;
  if (const char* auth = proj_get_id_auth_name(pj.get(), 0)) {
    if (std::string(auth) == "EPSG") crs.epsg = std::atoi(proj_get_id_code(pj.get(), 0));
  }
  Pj horizontal;
  Pj vertical;
  if (proj_get_type(pj.get()) == PJ_TYPE_COMPOUND_CRS) {
    horizontal.reset(proj_crs_get_sub_crs(ctx.get(), pj.get(), 0));
    vertical.reset(proj_crs_get_sub_crs(ctx.get(), pj.get(), 1));
  } else {
    horizontal.reset(proj_clone(ctx.get(), pj.get()));
  }
  if (!horizontal) return;
  const PJ_TYPE type = proj_get_type(horizontal.get());
  crs.geographic = is_geographic(type);
  if (crs.horizontal_unit == "unknown") {
    if (crs.geographic) {
      crs.horizontal_unit = "degree";
      crs.horizontal_to_metres = 0.0;
    } else {
      std::tie(crs.horizontal_unit, crs.horizontal_to_metres) = axis_unit(ctx, horizontal.get(), 0);
    }
  }
  if (crs.vertical_unit == "unknown") {
    if (vertical) {
      std::tie(crs.vertical_unit, crs.vertical_to_metres) = axis_unit(ctx, vertical.get(), 0);
    } else if (type == PJ_TYPE_GEOGRAPHIC_3D_CRS) {
      std::tie(crs.vertical_unit, crs.vertical_to_metres) = axis_unit(ctx, horizontal.get(), 2);
    }
  }
}
}  // namespace

ReprojectResult reproject(PointCloud& cloud, const std::string& source, const std::string& target) {
  if (source.empty()) {
    throw std::invalid_argument(
        "the cloud has no CRS to reproject from; give the source CRS (e.g. --source-crs "
        "EPSG:2994)");
  }
  if (target.empty()) throw std::invalid_argument("no target CRS given (e.g. EPSG:32610)");
  cloud.check_consistent();
  const Context ctx;
  Pj transform(proj_create_crs_to_crs(ctx.get(), source.c_str(), target.c_str(), nullptr));
  if (!transform) {
    throw std::invalid_argument("PROJ cannot transform from '" + source.substr(0, 80) + "' to '" +
                                target.substr(0, 80) + "': " + ctx.why());
  }
  // Easting (or longitude) first, whatever axis order the CRS definitions declare.
  Pj normalized(proj_normalize_for_visualization(ctx.get(), transform.get()));
  if (normalized) transform = std::move(normalized);

  const std::size_t n = cloud.size();
  std::vector<double> x(n), y(n), z(n);
  for (std::size_t i = 0; i < n; ++i) {
    x[i] = cloud.origin.x() + cloud.points[i].x();
    y[i] = cloud.origin.y() + cloud.points[i].y();
    z[i] = cloud.origin.z() + cloud.points[i].z();
  }
  proj_errno_reset(transform.get());
  proj_trans_generic(transform.get(), PJ_FWD, x.data(), sizeof(double), n, y.data(), sizeof(double),
                     n, z.data(), sizeof(double), n, nullptr, 0, 0);
  for (std::size_t i = 0; i < n; ++i) {
    if (!std::isfinite(x[i]) || !std::isfinite(y[i]) || !std::isfinite(z[i]) || x[i] == HUGE_VAL ||
        y[i] == HUGE_VAL) {
      throw Error("PROJ could not transform point " + std::to_string(i) + " from " +
                  source.substr(0, 80) + " to " + target.substr(0, 80) +
                  " (is it outside the target CRS's area of use?)");
    }
  }
  const Eigen::Vector3d origin =
      n == 0 ? Eigen::Vector3d::Zero()
             : Eigen::Vector3d(std::round(x[0]), std::round(y[0]), std::round(z[0]));
  for (std::size_t i = 0; i < n; ++i) {
    cloud.points[i] = Eigen::Vector3f(static_cast<float>(x[i] - origin.x()),
                                      static_cast<float>(y[i] - origin.y()),
                                      static_cast<float>(z[i] - origin.z()));
  }
  cloud.origin = origin;
  cloud.normals.clear();
  cloud.sensor_pose.reset();

  CrsInfo info;
  info.definition = target;
  describe_crs(info);
  return {source, target, info.horizontal_unit, info.horizontal_to_metres};
}

}  // namespace verdant::io
