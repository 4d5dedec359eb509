// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "verdant/common/point_cloud.hpp"
#include "verdant/common/progress.hpp"

namespace verdant::io {

enum class CloudFormat { kAuto, kPly, kPcd };

enum class PlyEncoding { kAscii, kBinaryLittleEndian, kBinaryBigEndian };

struct ReadOptions {
  // Points with a NaN or infinite coordinate carry no position; ingest drops them (DESIGN.md).
  // Keep them only when the grid of an organized cloud matters more than clean geometry.
  bool drop_non_finite = true;
  CloudFormat format = CloudFormat::kAuto;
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
  double read_ms = 0.0;
};

struct ReadResult {
  PointCloud cloud;
  ReadReport report;
};

// Reads a PLY or PCD file; with format kAuto the content decides (magic), then the extension.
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
