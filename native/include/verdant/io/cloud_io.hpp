// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "verdant/common/point_cloud.hpp"
#include "verdant/common/progress.hpp"
#include "verdant/io/crs.hpp"

namespace verdant::io {

enum class CloudFormat { kAuto, kPly, kPcd, kLas, kText };

enum class PlyEncoding { kAscii, kBinaryLittleEndian, kBinaryBigEndian };

struct ReadOptions {
  // Points with a NaN or infinite coordinate carry no position; ingest drops them (DESIGN.md).
  // Keep them only when the grid of an organized cloud matters more than clean geometry.
  bool drop_non_finite = true;
  CloudFormat format = CloudFormat::kAuto;
  // Text clouds (XYZ, CSV, TXT, PTS): the column names, comma- or space-separated (x y z, nx ny
  // nz, r g b or red green blue, intensity, classification, "_" to skip; any other name becomes a
  // scalar field). Empty: a header line names them, or the usual layouts of 3, 4, 6 or 7 values
  // are assumed and the report says so.
  std::string columns;
  char delimiter = '\0';  // '\0' detects ',' or ';' or white space from the first data line
  ProgressCallback progress;
};

struct ReadReport {
  std::string format;    // "ply" or "pcd"
  std::string encoding;  // "ascii", "binary_little_endian", "binary_big_endian", "binary",
                         // "binary_compressed"
  std::size_t points_in_file = 0;
  std::size_t dropped_non_finite = 0;
  std::size_t cleared_normals = 0;  // non-finite normals of kept points, set to zero (unknown)
  // The grid of an organized cloud (PCD with HEIGHT > 1); width = points, height = 1 otherwise.
  std::uint32_t width = 0;
  std::uint32_t height = 0;
  std::vector<std::string> ignored;  // elements, properties and fields that were read past
  // Oddities that did not stop the read (a VLR count that overruns the header, bounds in the
  // header that disagree with the points): each says what was found and what was done.
  std::vector<std::string> warnings;
  std::string version;                  // "1.2" for LAS; empty for formats without versions
  int point_format = -1;                // LAS point data record format
  std::optional<Bounds> header_bounds;  // LAS header min/max, as stored
  std::uint64_t header_points = 0;      // LAS header point count
  std::optional<Bounds> exact_bounds;   // LAS: the points' bounds in float64, before the origin
  CrsInfo crs;
  double read_ms = 0.0;
};

struct ReadResult {
  PointCloud cloud;
  ReadReport report;
};

// Reads a PLY, PCD or LAS file; with format kAuto the content decides (magic), then the
// extension.
// Throws IoError when the file cannot be read and FormatError when its content is malformed;
// both messages name the file and say what to do.
ReadResult read_cloud(const std::string& path, const ReadOptions& options = {});

// PLY: ascii, binary_little_endian and binary_big_endian, any element layout (the Stanford
// scans' range_grid, faces of a mesh); the vertex element's x/y/z, normals (nx/ny/nz or
// normal_x/...) and colour (red/green/blue, uchar, ushort or float) are kept. An
// `obj_info verdant_origin X Y Z` header line sets the float64 origin.
ReadResult read_ply(const std::string& path, const ReadOptions& options = {});
ReadResult read_ply_buffer(const char* data, std::size_t size, const ReadOptions& options = {});

// PCD (ascii, binary, binary_compressed; organized or not). Counts are checked against the file
// size before anything is allocated; compressed bodies are expanded by PCL's LZF decoder.
ReadResult read_pcd(const std::string& path, const ReadOptions& options = {});
ReadResult read_pcd_buffer(const char* data, std::size_t size, const ReadOptions& options = {});

// LAS 1.0-1.4, point formats 0-10 (the waveform packets of 4, 5, 9 and 10 are read past):
// coordinates as X * scale + offset in float64, kept exact through the origin; intensity,
// classification, return number and count, 16-bit colour (scaled to 8 bits; files that store
// 0-255 in 16 bits are detected), extra bytes as scalar fields with their scale and offset, and
// the CRS from the GeoTIFF keys or the OGC WKT record. LAZ files are refused with a message
// saying how to convert them.
ReadResult read_las(const std::string& path, const ReadOptions& options = {});
ReadResult read_las_buffer(const char* data, std::size_t size, const ReadOptions& options = {});

ReadResult read_text(const std::string& path, const ReadOptions& options = {});
ReadResult read_text_buffer(const char* data, std::size_t size, const ReadOptions& options = {});

struct PlyWriteOptions {
  PlyEncoding encoding = PlyEncoding::kBinaryLittleEndian;
  bool write_normals = true;  // when the cloud has them
  bool write_colors = true;   // when the cloud has them
  std::string comment;        // one extra header comment line, e.g. what made the file
};

// Writes through a temporary file in the same directory and renames it into place, so a failed
// or interrupted write never leaves a half-written file at `path`.
void write_ply(const PointCloud& cloud, const std::string& path,
               const PlyWriteOptions& options = {});

std::string to_string(PlyEncoding encoding);
PlyEncoding ply_encoding_from_string(const std::string& name);  // throws std::invalid_argument

}  // namespace verdant::io
