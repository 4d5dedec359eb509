// SPDX-License-Identifier: GPL-3.0-or-later
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <random>

#include "support/test_support.hpp"
#include "verdant/common/errors.hpp"
#include "verdant/io/cloud_io.hpp"

namespace verdant::io {
namespace {

// A small LAS writer for known-answer files, written from the specification (LAS 1.4 R15)
// independently of the reader.
struct TestPoint {
  double x, y, z;
  std::uint16_t intensity;
  std::uint8_t return_number, number_of_returns, classification;
  std::uint16_t r, g, b;
};

template <typename T>
void put(std::string& out, std::size_t offset, T value) {
  if (out.size() < offset + sizeof(T)) out.resize(offset + sizeof(T), '\0');
  std::memcpy(&out[offset], &value, sizeof(T));
}

template <typename T>
void append(std::string& out, T value) {
  put(out, out.size(), value);
}

std::string vlr(const std::string& user, std::uint16_t id, const std::string& payload) {
  std::string r(54, '\0');
  std::memcpy(&r[2], user.data(), std::min<std::size_t>(user.size(), 16));
  put<std::uint16_t>(r, 18, id);
  put<std::uint16_t>(r, 20, static_cast<std::uint16_t>(payload.size()));
  return r + payload;
}

std::string geokeys(std::uint16_t projected_epsg, std::uint16_t linear_unit) {
  std::string keys;
  const std::vector<std::uint16_t> words = {1,    1, 0, 2,  // directory header: 2 keys
                                            3072, 0, 1, projected_epsg,
                                            3076, 0, 1, linear_unit};
  for (std::uint16_t v : words) append(keys, v);
  return vlr("LASF_Projection", 34735, keys);
}

// One extra dimension: a scaled uint16 called "height_above_ground" (type 3, options 0x08|0x10).
std::string extra_bytes_vlr() {
  std::string d(192, '\0');
  d[2] = 3;
  d[3] = 0x08 | 0x10;
  const std::string name = "height_above_ground";
  std::memcpy(&d[4], name.data(), name.size());
  put<double>(d, 112, 0.01);
  put<double>(d, 136, -5.0);
  return vlr("LASF_Spec", 4, d);
}

constexpr std::size_t kBase[] = {20, 28, 26, 34, 57, 63, 30, 36, 38, 59, 67};

std::string make_las(int minor, int format, const std::vector<TestPoint>& points,
                     const Eigen::Vector3d& scale, const Eigen::Vector3d& offset,
                     bool with_extra = false, const std::string& extra_vlrs = "") {
  const std::size_t header_size = minor >= 4 ? 375 : (minor == 3 ? 235 : 227);
  std::string vlrs = extra_vlrs;
  if (with_extra) vlrs += extra_bytes_vlr();
  const std::size_t record = kBase[format] + (with_extra ? 2 : 0);
  std::string h(header_size, '\0');
  std::memcpy(&h[0], "LASF", 4);
  h[24] = 1;
  h[25] = static_cast<char>(minor);
  put<std::uint16_t>(h, 94, static_cast<std::uint16_t>(header_size));
  put<std::uint32_t>(h, 96, static_cast<std::uint32_t>(header_size + vlrs.size()));
  const std::uint32_t vlr_count = (extra_vlrs.empty() ? 0u : 1u) + (with_extra ? 1u : 0u);
  put<std::uint32_t>(h, 100, vlr_count);
  h[104] = static_cast<char>(format);
  put<std::uint16_t>(h, 105, static_cast<std::uint16_t>(record));
  put<std::uint32_t>(h, 107,
                     minor >= 4 && format >= 6 ? 0u : static_cast<std::uint32_t>(points.size()));
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(HUGE_VAL), hi = -lo;
  for (const auto& p : points) {
    lo = lo.cwiseMin(Eigen::Vector3d(p.x, p.y, p.z));
    hi = hi.cwiseMax(Eigen::Vector3d(p.x, p.y, p.z));
  }
  for (int k = 0; k < 3; ++k) {
    put<double>(h, 131 + 8 * static_cast<std::size_t>(k), scale[k]);
    put<double>(h, 155 + 8 * static_cast<std::size_t>(k), offset[k]);
    put<double>(h, 179 + 16 * static_cast<std::size_t>(k), points.empty() ? 0.0 : hi[k]);
    put<double>(h, 187 + 16 * static_cast<std::size_t>(k), points.empty() ? 0.0 : lo[k]);
  }
  if (minor >= 4) put<std::uint64_t>(h, 247, points.size());
  std::string body;
  for (const auto& p : points) {
    std::string r(record, '\0');
    const double xyz[3] = {p.x, p.y, p.z};
    for (int k = 0; k < 3; ++k) {
      put<std::int32_t>(r, 4 * static_cast<std::size_t>(k),
                        static_cast<std::int32_t>(std::lround((xyz[k] - offset[k]) / scale[k])));
    }
    put<std::uint16_t>(r, 12, p.intensity);
    if (format >= 6) {
      r[14] = static_cast<char>(p.return_number | (p.number_of_returns << 4));
      r[16] = static_cast<char>(p.classification);
    } else {
      r[14] = static_cast<char>(p.return_number | (p.number_of_returns << 3));
      r[15] = static_cast<char>(p.classification);
    }
    std::size_t rgb = 0;
    if (format == 2) rgb = 20;
    if (format == 3 || format == 5) rgb = 28;
    if (format == 7 || format == 8 || format == 10) rgb = 30;
    if (rgb != 0) {
      put<std::uint16_t>(r, rgb, p.r);
      put<std::uint16_t>(r, rgb + 2, p.g);
      put<std::uint16_t>(r, rgb + 4, p.b);
    }
    if (with_extra) put<std::uint16_t>(r, kBase[format], static_cast<std::uint16_t>(1234));
    body += r;
  }
  return h + vlrs + body;
}

std::vector<TestPoint> survey_points() {
  // State-plane-like coordinates with millimetre resolution.
  return {{612345.678, 4512345.123, 87.250, 400, 1, 2, 2, 65535, 32768, 0},
          {612346.001, 4512350.999, 90.125, 800, 2, 2, 5, 256, 512, 1024},
          {612399.500, 4512301.250, 86.003, 65535, 1, 1, 6, 0, 0, 65280}};
}

ReadResult read_bytes(const std::string& data) { return read_las_buffer(data.data(), data.size()); }

std::string error_of(const std::string& data) {
  try {
    read_bytes(data);
  } catch (const FormatError& e) {
    return e.what();
  }
  return "no error";
}

TEST(LasReader, EveryVersionAndPointFormatKnownAnswer) {
  const auto points = survey_points();
  const Eigen::Vector3d scale(0.001, 0.001, 0.001), offset(600000, 4500000, 0);
  for (int minor = 0; minor <= 4; ++minor) {
    for (int format = 0; format <= 10; ++format) {
      if (format >= 6 && minor < 4) continue;                   // formats 6-10 are LAS 1.4
      if ((format == 4 || format == 5) && minor < 3) continue;  // waveforms came with 1.3
      SCOPED_TRACE("LAS 1." + std::to_string(minor) + " format " + std::to_string(format));
      const auto result = read_bytes(make_las(minor, format, points, scale, offset));
      const PointCloud& c = result.cloud;
      ASSERT_EQ(c.size(), points.size());
      EXPECT_EQ(result.report.point_format, format);
      EXPECT_EQ(result.report.version, "1." + std::to_string(minor));
      EXPECT_TRUE(result.report.warnings.empty());
      EXPECT_EQ(c.origin, Eigen::Vector3d(612346, 4512345, 87));
      for (std::size_t i = 0; i < points.size(); ++i) {
        const auto& p = points[i];
        EXPECT_NEAR(c.origin.x() + c.points[i].x(), p.x, 1e-5);
        EXPECT_NEAR(c.origin.y() + c.points[i].y(), p.y, 1e-5);
        EXPECT_NEAR(c.origin.z() + c.points[i].z(), p.z, 1e-5);
        EXPECT_EQ(c.intensity[i], p.intensity);
        EXPECT_EQ(c.return_number[i], p.return_number);
        EXPECT_EQ(c.number_of_returns[i], p.number_of_returns);
        EXPECT_EQ(c.classification[i], p.classification);
      }
      const bool has_rgb =
          format == 2 || format == 3 || format == 5 || format == 7 || format == 8 || format == 10;
      ASSERT_EQ(c.has_colors(), has_rgb);
      if (has_rgb) {
        // 16-bit colour (values above 255 present): the top byte is kept.
        EXPECT_EQ(c.colors[0], (Rgb8{255, 128, 0}));
        EXPECT_EQ(c.colors[1], (Rgb8{1, 2, 4}));
      }
    }
  }
}

TEST(LasReader, EightBitColourInSixteenBitsIsNotDarkened) {
  auto points = survey_points();
  for (auto& p : points) p.r = p.g = p.b = 200;
  const auto c = read_bytes(make_las(2, 3, points, {0.01, 0.01, 0.01}, {0, 0, 0})).cloud;
  EXPECT_EQ(c.colors[0], (Rgb8{200, 200, 200}));
}

TEST(LasReader, ExtraBytesAndGeoKeys) {
  const auto data =
      make_las(4, 7, survey_points(), {0.001, 0.001, 0.001}, {0, 0, 0}, true, geokeys(2994, 9002));
  const auto result = read_bytes(data);
  const ScalarField* hag = result.cloud.scalar_field("height_above_ground");
  ASSERT_NE(hag, nullptr);
  EXPECT_DOUBLE_EQ(hag->values[0], 1234 * 0.01 - 5.0);
  const CrsInfo& crs = result.report.crs;
  EXPECT_EQ(crs.definition, "EPSG:2994");
  EXPECT_EQ(crs.epsg, 2994);
  EXPECT_EQ(crs.source, "GeoTIFF keys");
  EXPECT_EQ(crs.horizontal_unit, "ft");  // from the ProjLinearUnitsGeoKey 9002
  EXPECT_DOUBLE_EQ(crs.horizontal_to_metres, 0.3048);
}

TEST(LasReader, DegenerateAndMalformedHeaders) {
  const auto points = survey_points();
  const Eigen::Vector3d scale(0.01, 0.01, 0.01), offset(0, 0, 0);
  EXPECT_TRUE(read_bytes(make_las(2, 1, {}, scale, offset)).cloud.empty());
  const std::string good = make_las(2, 3, points, scale, offset);
  EXPECT_NE(error_of("").find("empty"), std::string::npos);
  EXPECT_NE(error_of("LASX" + good.substr(4)).find("does not start with 'LASF'"),
            std::string::npos);
  EXPECT_NE(error_of(good.substr(0, 100)).find("truncated LAS header"), std::string::npos);
  EXPECT_NE(error_of(good.substr(0, good.size() - 5)).find("truncated file"), std::string::npos);
  std::string version = good;
  version[25] = 9;
  EXPECT_NE(error_of(version).find("LAS version 1.9"), std::string::npos);
  std::string format = good;
  format[104] = 11;
  EXPECT_NE(error_of(format).find("point format 11 does not exist"), std::string::npos);
  std::string laz = good;
  laz[104] = static_cast<char>(3 | 0x80);
  EXPECT_NE(error_of(laz).find("LAZ"), std::string::npos);
  std::string short_record = good;
  put<std::uint16_t>(short_record, 105, 20);
  EXPECT_NE(error_of(short_record).find("shorter than format 3 needs"), std::string::npos);
  std::string zero_scale = good;
  put<double>(zero_scale, 131, 0.0);
  EXPECT_NE(error_of(zero_scale).find("zero or not finite"), std::string::npos);
  std::string offset_out = good;
  put<std::uint32_t>(offset_out, 96, 1u << 30);
  EXPECT_NE(error_of(offset_out).find("lies outside the file"), std::string::npos);
  // A count far beyond the file: refused before anything is allocated.
  std::string huge = make_las(4, 6, points, scale, offset);
  put<std::uint64_t>(huge, 247, std::uint64_t{1} << 60);
  EXPECT_NE(error_of(huge).find("truncated file"), std::string::npos);
}

TEST(LasReader, VlrCountsThatOverrunTheHeaderAreWarnedNotFatal) {
  std::string data =
      make_las(2, 1, survey_points(), {0.01, 0.01, 0.01}, {0, 0, 0}, false, geokeys(32633, 9001));
  put<std::uint32_t>(data, 100, 5);  // five records announced, one present
  const auto result = read_bytes(data);
  EXPECT_EQ(result.cloud.size(), 3u);
  ASSERT_EQ(result.report.warnings.size(), 1u);
  EXPECT_NE(result.report.warnings[0].find("only 1 fit"), std::string::npos);
  EXPECT_EQ(result.report.crs.epsg, 32633);
}

TEST(LasReader, ExtendedRecordOffsetsNearTheTopOfTheRangeDoNotWrap) {
  // Found by fuzz_las: an EVLR offset of 2^64 - 1 made `offset + header size` wrap to a small
  // number that passed the bounds check.
  for (const std::uint64_t offset : {~std::uint64_t{0}, ~std::uint64_t{0} - 30}) {
    std::string data = make_las(4, 6, survey_points(), {0.001, 0.001, 0.001}, {0, 0, 0});
    put<std::uint64_t>(data, 235, offset);
    put<std::uint32_t>(data, 243, 1);
    const auto result = read_bytes(data);
    EXPECT_EQ(result.cloud.size(), 3u);
    const auto& w = result.report.warnings;
    EXPECT_TRUE(std::any_of(w.begin(), w.end(), [](const std::string& m) {
      return m.find("lies outside the file") != std::string::npos;
    })) << ::testing::PrintToString(w);
  }
}

TEST(LasReader, CorruptedFilesNeverCrash) {
  // Mutations of a valid file at random positions: each read either succeeds or throws a
  // FormatError, never anything worse (the fuzz target does this at scale).
  const std::string good =
      make_las(4, 8, survey_points(), {0.001, 0.001, 0.001}, {0, 0, 0}, true, geokeys(32633, 9001));
  std::mt19937 rng(5);
  std::uniform_int_distribution<std::size_t> where(0, good.size() - 1);
  std::uniform_int_distribution<int> byte(0, 255);
  for (int trial = 0; trial < 3000; ++trial) {
    std::string data = good;
    for (int k = 0; k < 1 + trial % 4; ++k) data[where(rng)] = static_cast<char>(byte(rng));
    if (trial % 7 == 0) data.resize(where(rng));
    try {
      read_bytes(data);
    } catch (const FormatError&) {
    }
  }
}

// Real files: the counts and bounds of every header.
TEST(LasReaderRealData, PdalSamplesMatchTheirHeaders) {
  VERDANT_SHARED_FILE(dir, "pdal-las-samples");
  std::size_t read_ok = 0;
  for (const auto& entry : std::filesystem::recursive_directory_iterator(dir)) {
    if (entry.path().extension() != ".las") continue;
    const std::string name = entry.path().filename().string();
    SCOPED_TRACE(name);
    if (name == "1.2-no-points.las" || name == "garbage_nVariableLength.las") {
      // Both announce more points than the file holds.
      EXPECT_THROW(read_las(entry.path().string()), FormatError);
      continue;
    }
    const auto result = read_las(entry.path().string());
    ++read_ok;
    EXPECT_EQ(result.cloud.size(), result.report.header_points);
    if (result.cloud.empty()) continue;
    const bool spurious = name == "spurious.las";  // one point outside the header's box
    bool warned = false;
    for (const auto& w : result.report.warnings)
      warned |= w.find("bounds disagree") != std::string::npos;
    EXPECT_EQ(warned, spurious);
    if (!spurious) {
      for (int k = 0; k < 3; ++k) {
        EXPECT_NEAR(result.report.exact_bounds->min[k], result.report.header_bounds->min[k], 0.011);
        EXPECT_NEAR(result.report.exact_bounds->max[k], result.report.header_bounds->max[k], 0.011);
      }
    }
  }
  EXPECT_EQ(read_ok, 22u);
}

TEST(LasReaderRealData, KnownFilesKnownFacts) {
  VERDANT_SHARED_FILE(color, "pdal-las-samples/1.2-with-color.las");
  const auto c = read_las(color);
  EXPECT_EQ(c.cloud.size(), 1065u);
  EXPECT_TRUE(c.cloud.has_colors());
  VERDANT_SHARED_FILE(v14, "pdal-las-samples/test1_4.las");
  const auto t = read_las(v14);
  EXPECT_EQ(t.report.point_format, 6);
  EXPECT_EQ(t.cloud.size(), 1000u);
  EXPECT_EQ(t.report.crs.source, "OGC WKT");
  EXPECT_EQ(t.report.crs.horizontal_unit, "us-ft");
  VERDANT_SHARED_FILE(extra, "pdal-las-samples/extrabytes.las");
  const auto e = read_las(extra);
  ASSERT_NE(e.cloud.scalar_field("Intensity"), nullptr);
  ASSERT_NE(e.cloud.scalar_field("Colors[2]"), nullptr);
  VERDANT_SHARED_FILE(geographic, "pdal-las-samples/epsg_4326.las");
  const auto g = read_las(geographic);
  EXPECT_TRUE(g.report.crs.geographic);
  EXPECT_EQ(g.report.crs.epsg, 4326);
  VERDANT_SHARED_FILE(empty, "pdal-las-samples/no-points.las");
  EXPECT_TRUE(read_las(empty).cloud.empty());
  VERDANT_SHARED_FILE(vlrs, "pdal-las-samples/lots_of_vlr.las");
  EXPECT_EQ(read_las(vlrs).cloud.size(), 1u);
}

TEST(LasReaderRealData, AutzenAndTopography) {
  VERDANT_SHARED_FILE(autzen, "pdal-autzen/autzen_trim.las");
  const auto a = read_las(autzen);
  EXPECT_EQ(a.cloud.size(), 110000u);
  EXPECT_EQ(a.report.crs.horizontal_unit, "ft");
  EXPECT_TRUE(a.cloud.has_colors());
  std::size_t ground = 0;
  for (auto cls : a.cloud.classification) ground += cls == asprs::kGround ? 1 : 0;
  EXPECT_GT(ground, 10000u);
  VERDANT_SHARED_FILE(topo, "lidr-extdata/Topography.las");
  const auto t = read_las(topo);
  EXPECT_EQ(t.cloud.size(), 73403u);
  EXPECT_EQ(t.report.crs.epsg, 2949);
  EXPECT_EQ(t.report.crs.horizontal_unit, "m");
  EXPECT_NEAR(t.report.exact_bounds->min.z(), t.report.header_bounds->min.z(), 0.001);
  VERDANT_SHARED_FILE(laz, "lidr-extdata/Topography.laz");
  try {
    read_las(laz);
    FAIL() << "LAZ must be refused";
  } catch (const FormatError& e) {
    EXPECT_NE(std::string(e.what()).find("convert it to LAS"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace verdant::io
