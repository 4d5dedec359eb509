// SPDX-License-Identifier: GPL-3.0-or-later
// LAS reader (ASPRS LAS 1.0-1.4, R15). Debian has no LAS library, so this is Verdant's own.
//
// Every offset and count in the header is checked against the file size before it is used;
// records that the header describes wrongly but harmlessly (a VLR count that runs past the point
// data, bounds that disagree with the points) become warnings, the rest errors.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <mutex>
#include <string>
#include <tuple>

#include "verdant/common/errors.hpp"
#include "verdant/common/memory.hpp"
#include "verdant/common/parallel.hpp"
#include "verdant/io/cloud_io.hpp"
#include "verdant/io/crs.hpp"

namespace verdant::io {
namespace {

template <typename T>
T get(const char* data, std::size_t offset) {
  T value;
  std::memcpy(&value, data + offset, sizeof(T));
  return value;
}

std::string fixed_string(const char* data, std::size_t size) {
  std::size_t n = 0;
  while (n < size && data[n] != '\0') ++n;
  return std::string(data, n);
}

// Bytes of each point data record format's own fields (LAS 1.4 R15, tables 7-17).
constexpr std::size_t kBaseRecordLength[] = {20, 28, 26, 34, 57, 63, 30, 36, 38, 59, 67};
constexpr std::size_t kHeaderSize12 = 227;
constexpr std::size_t kHeaderSize13 = 235;
constexpr std::size_t kHeaderSize14 = 375;
constexpr std::size_t kVlrHeader = 54;
constexpr std::size_t kEvlrHeader = 60;

struct LasHeader {
  int major = 1;
  int minor = 0;
  std::uint16_t global_encoding = 0;
  std::size_t header_size = 0;
  std::uint64_t point_offset = 0;
  std::uint32_t vlr_count = 0;
  int format = 0;
  std::size_t record_length = 0;
  std::uint64_t points = 0;
  Eigen::Vector3d scale, offset;
  Bounds bounds;
  std::uint64_t evlr_offset = 0;
  std::uint32_t evlr_count = 0;
};

struct Record {
  std::string user;
  std::uint16_t id = 0;
  const char* data = nullptr;
  std::size_t size = 0;
};

// Extra bytes descriptor (LAS 1.4 R15, table 24), reduced to what decoding needs.
struct ExtraDimension {
  std::string name;
  std::size_t offset = 0;  // within the record, after the format's own fields
  int type = 0;            // 1..10 scalar types; 0 = undocumented bytes (skipped)
  std::size_t size = 0;
  double scale = 1.0;
  double add = 0.0;
};

constexpr std::size_t kExtraTypeSize[] = {0, 1, 1, 2, 2, 4, 4, 8, 8, 4, 8};

[[noreturn]] void bad(const std::string& what) { throw FormatError(what); }

LasHeader parse_header(const char* data, std::size_t size, std::vector<std::string>& warnings) {
  if (size == 0) bad("the file is empty (0 bytes); it is not a LAS file");
  if (size < 4 || std::memcmp(data, "LASF", 4) != 0) {
    bad("not a LAS file: it does not start with 'LASF'");
  }
  if (size < kHeaderSize12) {
    bad("truncated LAS header: " + std::to_string(size) + " bytes, a header needs " +
        std::to_string(kHeaderSize12));
  }
  LasHeader h;
  h.major = static_cast<unsigned char>(data[24]);
  h.minor = static_cast<unsigned char>(data[25]);
  if (h.major != 1 || h.minor > 4) {
    bad("LAS version " + std::to_string(h.major) + "." + std::to_string(h.minor) +
        " is not one Verdant reads (1.0 to 1.4)");
  }
  h.global_encoding = get<std::uint16_t>(data, 6);
  h.header_size = get<std::uint16_t>(data, 94);
  h.point_offset = get<std::uint32_t>(data, 96);
  h.vlr_count = get<std::uint32_t>(data, 100);
  const int raw_format = static_cast<unsigned char>(data[104]);
  h.record_length = get<std::uint16_t>(data, 105);
  h.points = get<std::uint32_t>(data, 107);
  for (int k = 0; k < 3; ++k) {
    h.scale[k] = get<double>(data, 131 + 8 * static_cast<std::size_t>(k));
    h.offset[k] = get<double>(data, 155 + 8 * static_cast<std::size_t>(k));
    h.bounds.max[k] = get<double>(data, 179 + 16 * static_cast<std::size_t>(k));
    h.bounds.min[k] = get<double>(data, 187 + 16 * static_cast<std::size_t>(k));
  }
  const std::size_t minimum_header =
      h.minor >= 4 ? kHeaderSize14 : (h.minor == 3 ? kHeaderSize13 : kHeaderSize12);
  if (h.header_size < minimum_header) {
    bad("LAS " + std::to_string(h.major) + "." + std::to_string(h.minor) + " header size is " +
        std::to_string(h.header_size) + " bytes; this version needs at least " +
        std::to_string(minimum_header));
  }
  if (size < h.header_size) {
    bad("truncated LAS header: the header says " + std::to_string(h.header_size) +
        " bytes, the file has " + std::to_string(size));
  }
  if (h.minor >= 4) {
    h.evlr_offset = get<std::uint64_t>(data, 235);
    h.evlr_count = get<std::uint32_t>(data, 243);
    const std::uint64_t points64 = get<std::uint64_t>(data, 247);
    if (h.points != 0 && points64 != h.points) {
      warnings.push_back("the legacy point count (" + std::to_string(h.points) +
                         ") differs from the LAS 1.4 count (" + std::to_string(points64) +
                         "); the LAS 1.4 count is used");
    }
    h.points = points64;
  }
  // LASzip marks compressed files by setting bit 7 (and 6) of the format byte.
  if ((raw_format & 0xc0) != 0) {
    bad("this is a LAZ (compressed LAS) file, which Verdant does not decompress; convert it to "
        "LAS first, e.g. 'laszip -i in.laz -o out.las', 'pdal translate in.laz out.las' or "
        "'npx laz-perf'");
  }
  h.format = raw_format;
  if (h.format > 10) {
    bad("LAS point format " + std::to_string(h.format) + " does not exist (0 to 10)");
  }
  if (h.format >= 6 && h.minor < 4) {
    warnings.push_back("point format " + std::to_string(h.format) + " in a LAS 1." +
                       std::to_string(h.minor) + " file (formats 6-10 are LAS 1.4); read anyway");
  }
  if (h.record_length < kBaseRecordLength[h.format]) {
    bad("point record length " + std::to_string(h.record_length) + " is shorter than format " +
        std::to_string(h.format) + " needs (" + std::to_string(kBaseRecordLength[h.format]) + ")");
  }
  if (h.point_offset < h.header_size || h.point_offset > size) {
    bad("the offset to the point data (" + std::to_string(h.point_offset) +
        ") lies outside the file (header " + std::to_string(h.header_size) + " bytes, file " +
        std::to_string(size) + ")");
  }
  const std::uint64_t available = size - h.point_offset;
  if (h.points > available / h.record_length) {
    bad("truncated file: the header declares " + std::to_string(h.points) + " points of " +
        std::to_string(h.record_length) + " bytes but only " + std::to_string(available) +
        " bytes follow the header (" + std::to_string(available / h.record_length) +
        " points); was the download cut short?");
  }
  for (int k = 0; k < 3; ++k) {
    if (!std::isfinite(h.scale[k]) || h.scale[k] == 0.0 || !std::isfinite(h.offset[k])) {
      bad("the header's scale or offset for axis " + std::string(1, "xyz"[k]) +
          " is zero or not finite");
    }
  }
  return h;
}

std::vector<Record> read_vlrs(const char* data, std::size_t size, const LasHeader& h,
                              std::vector<std::string>& warnings) {
  std::vector<Record> records;
  std::size_t pos = h.header_size;
  for (std::uint32_t i = 0; i < h.vlr_count; ++i) {
    if (pos + kVlrHeader > h.point_offset) {
      warnings.push_back("the header announces " + std::to_string(h.vlr_count) +
                         " variable length records but only " + std::to_string(i) +
                         " fit before the point data; the rest were ignored");
      break;
    }
    Record r;
    r.user = fixed_string(data + pos + 2, 16);
    r.id = get<std::uint16_t>(data, pos + 18);
    r.size = get<std::uint16_t>(data, pos + 20);
    r.data = data + pos + kVlrHeader;
    if (pos + kVlrHeader + r.size > h.point_offset) {
      warnings.push_back("variable length record " + std::to_string(i) + " (" + r.user + " " +
                         std::to_string(r.id) +
                         ") runs past the start of the point data; it and "
                         "the rest were ignored");
      break;
    }
    records.push_back(r);
    pos += kVlrHeader + r.size;
  }
  if (h.evlr_count > 0) {
    std::uint64_t epos = h.evlr_offset;
    for (std::uint32_t i = 0; i < h.evlr_count; ++i) {
      // Written as subtractions: a hostile offset near 2^64 must not wrap around.
      if (epos < h.point_offset || epos > size || size - epos < kEvlrHeader) {
        warnings.push_back("extended variable length record " + std::to_string(i) +
                           " lies outside the file; it and the rest were ignored");
        break;
      }
      Record r;
      r.user = fixed_string(data + epos + 2, 16);
      r.id = get<std::uint16_t>(data, epos + 18);
      const auto length = get<std::uint64_t>(data, epos + 20);
      if (length > size - epos - kEvlrHeader) {
        warnings.push_back("extended variable length record " + std::to_string(i) +
                           " runs past the end of the file; it and the rest were ignored");
        break;
      }
      r.size = static_cast<std::size_t>(length);
      r.data = data + epos + kEvlrHeader;
      records.push_back(r);
      epos += kEvlrHeader + length;  // cannot wrap: length <= size - epos - kEvlrHeader
    }
  }
  return records;
}

// GeoTIFF keys (GeoKeyDirectoryTag, LAS 1.4 R15 section 2.5): the projected or geographic CRS
// code and the linear and vertical unit codes.
void read_geokeys(const Record& r, CrsInfo& crs, std::vector<std::string>& warnings) {
  if (r.size < 8 || r.size % 2 != 0) {
    warnings.push_back("the GeoTIFF key directory is malformed (" + std::to_string(r.size) +
                       " bytes); its CRS was ignored");
    return;
  }
  const auto word = [&](std::size_t i) { return get<std::uint16_t>(r.data, 2 * i); };
  const std::size_t keys = word(3);
  if (4 + 4 * keys > r.size / 2) {
    warnings.push_back("the GeoTIFF key directory announces " + std::to_string(keys) +
                       " keys but holds " + std::to_string((r.size / 2 - 4) / 4) +
                       "; its CRS was ignored");
    return;
  }
  int projected = 0, geographic = 0, linear_units = 0, vertical_units = 0, vertical = 0;
  for (std::size_t k = 0; k < keys; ++k) {
    const std::uint16_t id = word(4 + 4 * k);
    const std::uint16_t location = word(5 + 4 * k);
    const std::uint16_t value = word(7 + 4 * k);
    if (location != 0) continue;  // values held in the double or ASCII tables are not needed
    if (id == 3072) projected = value;
    if (id == 2048) geographic = value;
    if (id == 3076) linear_units = value;
    if (id == 4096) vertical = value;
    if (id == 4099) vertical_units = value;
  }
  crs.source = "GeoTIFF keys";
  const int code = projected != 0 && projected != 32767     ? projected
                   : geographic != 0 && geographic != 32767 ? geographic
                                                            : 0;
  if (code != 0) crs.definition = "EPSG:" + std::to_string(code);
  if (code != 0 && vertical != 0 && vertical != 32767) {
    crs.definition += "+" + std::to_string(vertical);  // a compound CRS, as PROJ writes it
  }
  if (linear_units != 0) {
    std::tie(crs.horizontal_unit, crs.horizontal_to_metres) = unit_from_epsg_code(linear_units);
  }
  if (vertical_units != 0) {
    std::tie(crs.vertical_unit, crs.vertical_to_metres) = unit_from_epsg_code(vertical_units);
  }
}

std::vector<ExtraDimension> read_extra_bytes(const Record& r, std::size_t extra_size,
                                             std::vector<std::string>& warnings) {
  std::vector<ExtraDimension> dims;
  constexpr std::size_t kDescriptor = 192;
  if (r.size % kDescriptor != 0) {
    warnings.push_back(
        "the extra bytes record is not a whole number of descriptors; the extra "
        "bytes were read past");
    return dims;
  }
  std::size_t offset = 0;
  for (std::size_t i = 0; i < r.size / kDescriptor; ++i) {
    const char* d = r.data + i * kDescriptor;
    const int type = static_cast<unsigned char>(d[2]);
    const int options = static_cast<unsigned char>(d[3]);
    const std::string name = fixed_string(d + 4, 32);
    if (type == 0) {
      offset += static_cast<std::size_t>(options);  // undocumented bytes: options is the size
      continue;
    }
    if (type > 30) {
      warnings.push_back("extra bytes '" + name + "' have the unknown type " +
                         std::to_string(type) + "; they and the rest were read past");
      break;
    }
    // Types 11-30 are the deprecated 2- and 3-element arrays of types 1-10; each element becomes
    // a field of its own, "name[0]" and so on.
    const int base = (type - 1) % 10 + 1;
    const int elements = type <= 10 ? 1 : (type <= 20 ? 2 : 3);
    for (int e = 0; e < elements; ++e) {
      ExtraDimension dim;
      dim.type = base;
      dim.size = kExtraTypeSize[base];
      dim.name = elements == 1 ? name : name + "[" + std::to_string(e) + "]";
      if (options & 0x08) dim.scale = get<double>(d, 112 + 8 * static_cast<std::size_t>(e));
      if (options & 0x10) dim.add = get<double>(d, 136 + 8 * static_cast<std::size_t>(e));
      dim.offset = offset;
      offset += dim.size;
      if (!name.empty()) dims.push_back(dim);
    }
    if (offset > extra_size) {
      warnings.push_back(
          "the extra bytes descriptors describe more bytes than the records hold; "
          "the extra bytes were read past");
      return {};
    }
  }
  return dims;
}

double extra_value(const char* p, int type) {
  switch (type) {
    case 1:
      return get<std::uint8_t>(p, 0);
    case 2:
      return get<std::int8_t>(p, 0);
    case 3:
      return get<std::uint16_t>(p, 0);
    case 4:
      return get<std::int16_t>(p, 0);
    case 5:
      return get<std::uint32_t>(p, 0);
    case 6:
      return get<std::int32_t>(p, 0);
    case 7:
      return static_cast<double>(get<std::uint64_t>(p, 0));
    case 8:
      return static_cast<double>(get<std::int64_t>(p, 0));
    case 9:
      return get<float>(p, 0);
    default:
      return get<double>(p, 0);
  }
}

// Byte offset of the RGB triple within a record, or 0 when the format has none.
std::size_t rgb_offset(int format) {
  switch (format) {
    case 2:
      return 20;
    case 3:
    case 5:
      return 28;
    case 7:
    case 8:
    case 10:
      return 30;
    default:
      return 0;
  }
}

}  // namespace

ReadResult read_las_buffer(const char* data, std::size_t size, const ReadOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  ReadResult result;
  ReadReport& report = result.report;
  report.format = "las";
  report.encoding = "binary";
  const LasHeader h = parse_header(data, size, report.warnings);
  report.version = std::to_string(h.major) + "." + std::to_string(h.minor);
  report.point_format = h.format;
  report.header_bounds = h.bounds;
  report.header_points = h.points;

  const auto records = read_vlrs(data, size, h, report.warnings);
  std::vector<ExtraDimension> extras;
  const std::size_t extra_size = h.record_length - kBaseRecordLength[h.format];
  std::string wkt;
  for (const Record& r : records) {
    if (r.user == "LASF_Projection" && r.id == 34735) read_geokeys(r, report.crs, report.warnings);
    if (r.user == "LASF_Projection" && r.id == 2112) wkt = fixed_string(r.data, r.size);
    if (r.user == "LASF_Spec" && r.id == 4)
      extras = read_extra_bytes(r, extra_size, report.warnings);
    if (r.user == "laszip encoded") {
      bad("this LAS file carries a LASzip record, so its points are compressed (LAZ); convert it "
          "to LAS first, e.g. 'laszip -i in.laz -o out.las' or 'pdal translate in.laz out.las'");
    }
  }
  // WKT wins where both are present: LAS 1.4 makes it the CRS of record.
  if (!wkt.empty()) {
    const CrsInfo from_keys = report.crs;
    report.crs = CrsInfo{};
    report.crs.definition = wkt;
    report.crs.source = "OGC WKT";
    if (from_keys.horizontal_to_metres > 0) {
      report.crs.horizontal_unit = from_keys.horizontal_unit;
      report.crs.horizontal_to_metres = from_keys.horizontal_to_metres;
    }
  }
  if (report.crs.known()) {
    try {
      describe_crs(report.crs);
    } catch (const std::invalid_argument& e) {
      report.warnings.push_back(std::string("the file's CRS could not be read (") + e.what() +
                                "); units are unknown unless given");
      report.crs = CrsInfo{};
    }
  }

  const auto n = static_cast<std::size_t>(h.points);
  const char* body = data + h.point_offset;
  const std::size_t stride = h.record_length;
  const bool extended = h.format >= 6;
  const std::size_t rgb = rgb_offset(h.format);
  PointCloud& cloud = result.cloud;
  if (n > 0) {
    // The first point's whole-unit position becomes the origin, so state-plane and UTM
    // coordinates keep their millimetres in float32.
    Eigen::Vector3d first;
    for (int k = 0; k < 3; ++k) {
      first[k] =
          get<std::int32_t>(body, 4 * static_cast<std::size_t>(k)) * h.scale[k] + h.offset[k];
    }
    cloud.origin = first.array().round();
  }
  resize_huge(cloud.points, n);
  resize_huge(cloud.intensity, n);
  resize_huge(cloud.classification, n);
  resize_huge(cloud.return_number, n);
  resize_huge(cloud.number_of_returns, n);
  std::vector<std::uint16_t> rgb16;
  resize_huge(rgb16, rgb != 0 ? 3 * n : 0);
  for (const auto& dim : extras) resize_huge(cloud.add_scalar_field(dim.name).values, n);

  ProgressReporter progress(options.progress);
  const Eigen::Vector3d origin = cloud.origin;
  // Exact float64 bounds, to check the header's against (float32 offsets would blur them).
  Bounds exact{Eigen::Vector3d::Constant(HUGE_VAL), Eigen::Vector3d::Constant(-HUGE_VAL)};
  std::mutex exact_mutex;
  parallel_for(
      n, 1 << 15,
      [&](std::size_t begin, std::size_t end) {
        Bounds local{Eigen::Vector3d::Constant(HUGE_VAL), Eigen::Vector3d::Constant(-HUGE_VAL)};
        for (std::size_t i = begin; i < end; ++i) {
          const char* p = body + i * stride;
          for (int k = 0; k < 3; ++k) {
            // In float64 first: scale * X + offset, less the origin, then to float32.
            const double v =
                get<std::int32_t>(p, 4 * static_cast<std::size_t>(k)) * h.scale[k] + h.offset[k];
            local.min[k] = std::min(local.min[k], v);
            local.max[k] = std::max(local.max[k], v);
            cloud.points[i][k] = static_cast<float>(v - origin[k]);
          }
          cloud.intensity[i] = get<std::uint16_t>(p, 12);
          const auto returns = static_cast<unsigned char>(p[14]);
          if (extended) {
            cloud.return_number[i] = returns & 0x0f;
            cloud.number_of_returns[i] = static_cast<std::uint8_t>(returns >> 4);
            cloud.classification[i] = static_cast<unsigned char>(p[16]);
          } else {
            cloud.return_number[i] = returns & 0x07;
            cloud.number_of_returns[i] = (returns >> 3) & 0x07;
            cloud.classification[i] = static_cast<unsigned char>(p[15]) & 0x1f;
          }
          if (rgb != 0) {
            for (std::size_t c = 0; c < 3; ++c)
              rgb16[3 * i + c] = get<std::uint16_t>(p, rgb + 2 * c);
          }
          const char* extra = p + kBaseRecordLength[h.format];
          for (std::size_t j = 0; j < extras.size(); ++j) {
            cloud.scalar_fields[j].values[i] =
                extra_value(extra + extras[j].offset, extras[j].type) * extras[j].scale +
                extras[j].add;
          }
        }
        const std::lock_guard<std::mutex> lock(exact_mutex);
        exact.min = exact.min.cwiseMin(local.min);
        exact.max = exact.max.cwiseMax(local.max);
      },
      &progress);

  if (rgb != 0) {
    // The specification says 16-bit colour, but many writers store 0-255: scale only when a
    // value above 255 shows the file really uses the 16-bit range.
    const std::uint16_t max_value =
        rgb16.empty() ? 0 : *std::max_element(rgb16.begin(), rgb16.end());
    const int shift = max_value > 255 ? 8 : 0;
    resize_huge(cloud.colors, n);
    for (std::size_t i = 0; i < n; ++i) {
      cloud.colors[i] = {static_cast<std::uint8_t>(rgb16[3 * i] >> shift),
                         static_cast<std::uint8_t>(rgb16[3 * i + 1] >> shift),
                         static_cast<std::uint8_t>(rgb16[3 * i + 2] >> shift)};
    }
  }

  if (n > 0) {
    // Writers round the header's bounds; half a unit of the scale either way is agreement.
    const Eigen::Vector3d tolerance = h.scale.cwiseAbs() + Eigen::Vector3d::Constant(1e-9);
    if (((exact.min - h.bounds.min).cwiseAbs() - tolerance).maxCoeff() > 0.0 ||
        ((exact.max - h.bounds.max).cwiseAbs() - tolerance).maxCoeff() > 0.0) {
      report.warnings.push_back(
          "the header's bounds disagree with the points' bounds; the points "
          "were kept as they are");
    }
    report.exact_bounds = exact;
  }
  report.points_in_file = n;
  report.width = static_cast<std::uint32_t>(
      std::min<std::size_t>(n, std::numeric_limits<std::uint32_t>::max()));
  report.height = 1;
  // Integer coordinates times a finite scale plus a finite offset are always finite: there is
  // nothing for drop_non_finite to drop.
  progress.finish();
  report.read_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  return result;
}

}  // namespace verdant::io
