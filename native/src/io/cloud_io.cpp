// SPDX-License-Identifier: GPL-3.0-or-later
#include <algorithm>
#include <cctype>
#include <chrono>
#include <cstdio>
#include <string_view>

#include "common/file.hpp"
#include "verdant/common/errors.hpp"
#include "verdant/io/cloud_io.hpp"

namespace verdant::io {
namespace {

std::string lower_extension(const std::string& path) {
  const auto slash = path.find_last_of('/');
  const auto dot = path.find_last_of('.');
  if (dot == std::string::npos || (slash != std::string::npos && dot < slash)) return {};
  std::string ext = path.substr(dot + 1);
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return ext;
}

// The content decides, so that a PLY saved as ".txt" still reads; the extension is the fallback.
CloudFormat sniff(std::string_view head, const std::string& path) {
  if (head.substr(0, 4) == "ply\n" || head.substr(0, 5) == "ply\r\n") return CloudFormat::kPly;
  if (head.substr(0, 4) == "LASF") return CloudFormat::kLas;
  for (std::string_view key : {"# .PCD", "VERSION", "FIELDS"}) {
    if (head.substr(0, key.size()) == key) return CloudFormat::kPcd;
  }
  const std::string ext = lower_extension(path);
  if (ext == "ply") return CloudFormat::kPly;
  if (ext == "pcd") return CloudFormat::kPcd;
  if (ext == "las") return CloudFormat::kLas;
  for (const char* text : {"xyz", "csv", "txt", "pts", "asc", "neu"}) {
    if (ext == text) return CloudFormat::kText;
  }
  if (ext == "laz") {
    throw FormatError(path +
                      ": LAZ (compressed LAS) is not read yet; convert it to LAS first, e.g. "
                      "'laszip -i in.laz -o out.las' or 'pdal translate in.laz out.las'");
  }
  throw FormatError(path +
                    ": not a point-cloud format Verdant reads (PLY, PCD, LAS, or XYZ/CSV/TXT "
                    "text); " +
                    (ext.empty() ? std::string("the file has no extension and its content ")
                                 : "'." + ext + "' files are not supported and the content ") +
                    "does not look like any of them");
}

}  // namespace

ReadResult read_cloud(const std::string& path, const ReadOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  const detail::MappedFile file(path);
  if (file.size() == 0)
    throw FormatError(path + ": the file is empty (0 bytes); it holds no points");
  const CloudFormat format = options.format == CloudFormat::kAuto
                                 ? sniff(file.view().substr(0, 16), path)
                                 : options.format;
  ReadResult result;
  try {
    switch (format) {
      case CloudFormat::kPly:
        result = read_ply_buffer(file.data(), file.size(), options);
        break;
      case CloudFormat::kPcd:
        result = read_pcd_buffer(file.data(), file.size(), options);
        break;
      case CloudFormat::kLas:
      case CloudFormat::kAuto:
        result = read_las_buffer(file.data(), file.size(), options);
        break;
      case CloudFormat::kText:
        result = read_text_buffer(file.data(), file.size(), options);
        break;
    }
  } catch (const FormatError& e) {
    throw FormatError(path + ": " + e.what());
  }
  result.report.read_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  return result;
}

ReadResult read_ply(const std::string& path, const ReadOptions& options) {
  ReadOptions ply = options;
  ply.format = CloudFormat::kPly;
  return read_cloud(path, ply);
}

ReadResult read_las(const std::string& path, const ReadOptions& options) {
  ReadOptions las = options;
  las.format = CloudFormat::kLas;
  return read_cloud(path, las);
}

ReadResult read_text(const std::string& path, const ReadOptions& options) {
  ReadOptions text = options;
  text.format = CloudFormat::kText;
  return read_cloud(path, text);
}

ReadResult read_pcd(const std::string& path, const ReadOptions& options) {
  ReadOptions pcd = options;
  pcd.format = CloudFormat::kPcd;
  return read_cloud(path, pcd);
}

}  // namespace verdant::io
