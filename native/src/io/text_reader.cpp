// SPDX-License-Identifier: GPL-3.0-or-later
// Text point clouds: XYZ, CSV, TXT, PTS exports of photogrammetry and scanner software. One line
// per point, columns named by a spec, by a header line, or (for the usual widths only) assumed
// and reported. Parsed in parallel chunks cut at line ends.
#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <limits>
#include <mutex>

#include "io/text.hpp"
#include "verdant/common/errors.hpp"
#include "verdant/common/parallel.hpp"
#include "verdant/io/cloud_io.hpp"

namespace verdant::io {
namespace {

enum Column : int { kX, kY, kZ, kNx, kNy, kNz, kR, kG, kB, kIntensity, kClass, kKnown, kSkip = -1 };

std::string lower(std::string_view s) {
  std::string out(s);
  std::transform(out.begin(), out.end(), out.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return out;
}

// Known names (case-insensitive; "//x" as CloudCompare writes it) -> column; others are kept as
// scalar fields under their own name, "_" and "skip" are read past.
int column_of(const std::string& raw) {
  std::string name = lower(raw);
  while (!name.empty() && (name.front() == '/' || name.front() == '#')) name.erase(0, 1);
  if (name == "x") return kX;
  if (name == "y") return kY;
  if (name == "z") return kZ;
  if (name == "nx" || name == "normal_x") return kNx;
  if (name == "ny" || name == "normal_y") return kNy;
  if (name == "nz" || name == "normal_z") return kNz;
  if (name == "r" || name == "red") return kR;
  if (name == "g" || name == "green") return kG;
  if (name == "b" || name == "blue") return kB;
  if (name == "i" || name == "intensity") return kIntensity;
  if (name == "classification" || name == "class") return kClass;
  if (name == "_" || name == "skip" || name.empty()) return kSkip;
  return kKnown;  // a scalar field
}

struct Layout {
  std::vector<std::string> names;  // as given
  std::vector<int> column;         // kX.. or kKnown (scalar field) or kSkip
  std::vector<std::size_t> field;  // scalar field index for kKnown columns
  std::size_t scalar_count = 0;
  bool has(int c) const { return std::find(column.begin(), column.end(), c) != column.end(); }
};

Layout make_layout(const std::vector<std::string>& names) {
  Layout layout;
  layout.names = names;
  for (const auto& name : names) {
    int c = column_of(name);
    if (c >= 0 && c < kKnown && layout.has(c)) {
      throw std::invalid_argument("column '" + name + "' is named twice");
    }
    layout.column.push_back(c);
    layout.field.push_back(c == kKnown ? layout.scalar_count++ : 0);
  }
  for (int c : {kX, kY, kZ}) {
    if (!layout.has(c)) {
      throw std::invalid_argument("the columns (" + std::to_string(names.size()) +
                                  ") do not name x, y and z; say which columns they are, e.g. "
                                  "--columns x,y,z,r,g,b");
    }
  }
  return layout;
}

std::vector<std::string> split_spec(const std::string& spec) {
  std::vector<std::string> names;
  std::string current;
  for (char c : spec) {
    if (c == ',' || c == ' ' || c == ';' || c == '\t') {
      if (!current.empty()) names.push_back(current);
      current.clear();
    } else {
      current += c;
    }
  }
  if (!current.empty()) names.push_back(current);
  return names;
}

char detect_delimiter(std::string_view line) {
  if (line.find(',') != std::string_view::npos) return ',';
  if (line.find(';') != std::string_view::npos) return ';';
  return ' ';  // any run of spaces and tabs
}

void split(std::string_view line, char delimiter, std::vector<std::string_view>& out) {
  out.clear();
  if (delimiter == ' ') {
    std::size_t i = 0;
    while (i < line.size()) {
      while (i < line.size() && text::is_space(line[i])) ++i;
      const std::size_t start = i;
      while (i < line.size() && !text::is_space(line[i])) ++i;
      if (i > start) out.push_back(line.substr(start, i - start));
    }
    return;
  }
  std::size_t start = 0;
  while (true) {
    const std::size_t end = line.find(delimiter, start);
    std::string_view token =
        line.substr(start, end == std::string_view::npos ? line.npos : end - start);
    while (!token.empty() && text::is_space(token.front())) token.remove_prefix(1);
    while (!token.empty() && text::is_space(token.back())) token.remove_suffix(1);
    out.push_back(token);
    if (end == std::string_view::npos) break;
    start = end + 1;
  }
}

bool is_comment(std::string_view line) {
  std::size_t i = 0;
  while (i < line.size() && text::is_space(line[i])) ++i;
  if (i == line.size()) return true;  // blank
  return line[i] == '#' || line.substr(i, 2) == "//";
}

std::string_view trim_cr(std::string_view line) {
  if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
  return line;
}

struct Chunk {
  std::vector<Eigen::Vector3d> xyz;
  std::vector<Eigen::Vector3f> normals;
  std::vector<Eigen::Vector3f> colors;  // raw values, scaled once the whole file is known
  std::vector<std::uint16_t> intensity;
  std::vector<std::uint8_t> classification;
  std::vector<std::vector<double>> scalars;
};

std::size_t line_number_at(std::string_view data, std::size_t offset) {
  return 1 + static_cast<std::size_t>(std::count(
                 data.begin(), data.begin() + static_cast<std::ptrdiff_t>(offset), '\n'));
}

}  // namespace

ReadResult read_text_buffer(const char* data_ptr, std::size_t size, const ReadOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  const std::string_view data(data_ptr, size);
  if (size == 0) throw FormatError("the file is empty (0 bytes); it holds no points");
  ReadResult result;
  ReadReport& report = result.report;
  report.format = "text";

  // The first line that is neither blank nor a comment decides the delimiter, and may be a
  // header (it has a token that is not a number) or a Leica PTS point count (a lone integer).
  std::size_t pos = 0;
  std::string_view first;
  std::size_t first_start = 0;
  std::string_view last_comment;  // CloudCompare writes its header as "//X,Y,Z,..."
  while (pos < size) {
    const std::size_t eol = std::min(size, data.find('\n', pos));
    const std::string_view line = trim_cr(data.substr(pos, eol - pos));
    if (!is_comment(line)) {
      first = line;
      first_start = pos;
      break;
    }
    if (line.find_first_not_of(" \t") != std::string_view::npos) last_comment = line;
    pos = eol + 1;
  }
  if (first.empty()) throw FormatError("the file holds no data lines, only comments or blanks");
  const char delimiter = options.delimiter != '\0' ? options.delimiter : detect_delimiter(first);
  report.encoding = delimiter == ',' ? "csv" : (delimiter == ';' ? "semicolon" : "whitespace");
  std::vector<std::string_view> tokens;
  split(first, delimiter, tokens);
  std::size_t body = first_start;
  bool header_line = false;
  for (auto t : tokens) header_line |= !text::parse_double(t).has_value();
  if (!header_line && tokens.size() == 1 && text::parse_uint64(tokens[0])) {
    report.warnings.push_back("the first line holds one integer (" + std::string(tokens[0]) +
                              "), read as a PTS point count and skipped");
    body = std::min(size, data.find('\n', first_start) + 1);
    const std::size_t eol = std::min(size, data.find('\n', body));
    split(trim_cr(data.substr(body, eol - body)), delimiter, tokens);
  }

  std::vector<std::string> names = split_spec(options.columns);
  if (!header_line && names.empty() && !last_comment.empty()) {
    // A commented line just above the data that names as many columns as the data has, x, y
    // and z among them, is a header.
    std::string_view stripped = last_comment;
    while (!stripped.empty() && (stripped.front() == '/' || stripped.front() == '#' ||
                                 text::is_space(stripped.front()))) {
      stripped.remove_prefix(1);
    }
    std::vector<std::string_view> cells;
    split(stripped, delimiter, cells);
    std::vector<std::string> header(cells.begin(), cells.end());
    int xyz = 0;
    for (const auto& h : header) xyz += column_of(h) <= kZ && column_of(h) >= kX ? 1 : 0;
    if (header.size() == tokens.size() && xyz == 3) names = header;
  }
  if (header_line) {
    std::vector<std::string> header;
    for (auto t : tokens) header.emplace_back(t);
    body = std::min(size, data.find('\n', first_start) + 1);
    if (names.empty()) names = header;
  }
  if (names.empty()) {
    // Without a spec or a header only the usual layouts are assumed, and the report says so.
    switch (tokens.size()) {
      case 3:
        names = {"x", "y", "z"};
        break;
      case 4:
        names = {"x", "y", "z", "intensity"};
        break;
      case 6:
        names = {"x", "y", "z", "r", "g", "b"};
        break;
      case 7:
        names = {"x", "y", "z", "intensity", "r", "g", "b"};
        break;
      default:
        throw FormatError("lines have " + std::to_string(tokens.size()) +
                          " values and no header names them; say which columns they are, e.g. "
                          "--columns x,y,z,nx,ny,nz,r,g,b");
    }
    std::string assumed;
    for (const auto& n : names) assumed += (assumed.empty() ? "" : ",") + n;
    report.warnings.push_back("columns assumed from " + std::to_string(tokens.size()) +
                              " values per line: " + assumed + " (give --columns to change)");
  }
  Layout layout;
  try {
    layout = make_layout(names);
  } catch (const std::invalid_argument& e) {
    if (!options.columns.empty()) throw;  // the caller's spec is wrong
    throw FormatError(std::string("the header line does not name the columns: ") + e.what());
  }
  const bool normals = layout.has(kNx) && layout.has(kNy) && layout.has(kNz);
  const bool colors = layout.has(kR) && layout.has(kG) && layout.has(kB);

  // Chunks of about 1 MiB, cut just after a newline, parsed on every core.
  std::vector<std::size_t> cuts{body};
  constexpr std::size_t kChunkBytes = 1 << 20;
  while (cuts.back() < size) {
    std::size_t next = cuts.back() + kChunkBytes;
    if (next >= size) {
      next = size;
    } else {
      const std::size_t eol = data.find('\n', next);
      next = eol == std::string_view::npos ? size : eol + 1;
    }
    cuts.push_back(next);
  }
  std::vector<Chunk> chunks(cuts.size() - 1);
  ProgressReporter progress(options.progress);
  parallel_for(
      chunks.size(), 1,
      [&](std::size_t begin, std::size_t end) {
        std::vector<std::string_view> cells;
        for (std::size_t c = begin; c < end; ++c) {
          Chunk& chunk = chunks[c];
          chunk.scalars.resize(layout.scalar_count);
          std::size_t p = cuts[c];
          while (p < cuts[c + 1]) {
            const std::size_t eol = std::min(cuts[c + 1], data.find('\n', p));
            const std::string_view line = trim_cr(data.substr(p, eol - p));
            const std::size_t line_start = p;
            p = eol + 1;
            if (is_comment(line)) continue;
            split(line, delimiter, cells);
            if (cells.size() < names.size()) {
              throw FormatError("line " + std::to_string(line_number_at(data, line_start)) +
                                " has " + std::to_string(cells.size()) + " values; the columns " +
                                "name " + std::to_string(names.size()));
            }
            double v[kKnown] = {0};
            for (std::size_t k = 0; k < names.size(); ++k) {
              const int col = layout.column[k];
              if (col == kSkip) continue;
              const auto value = text::parse_double(cells[k]);
              if (!value) {
                throw FormatError("line " + std::to_string(line_number_at(data, line_start)) +
                                  ": '" + std::string(cells[k]) + "' is not a number (column " +
                                  names[k] + ")");
              }
              if (col == kKnown) {
                chunk.scalars[layout.field[k]].push_back(*value);
              } else {
                v[col] = *value;
              }
            }
            chunk.xyz.emplace_back(v[kX], v[kY], v[kZ]);
            if (normals) {
              chunk.normals.emplace_back(static_cast<float>(v[kNx]), static_cast<float>(v[kNy]),
                                         static_cast<float>(v[kNz]));
            }
            if (colors) {
              chunk.colors.emplace_back(static_cast<float>(v[kR]), static_cast<float>(v[kG]),
                                        static_cast<float>(v[kB]));
            }
            if (layout.has(kIntensity)) {
              chunk.intensity.push_back(static_cast<std::uint16_t>(std::clamp(
                  std::isfinite(v[kIntensity]) ? std::round(v[kIntensity]) : 0.0, 0.0, 65535.0)));
            }
            if (layout.has(kClass)) {
              chunk.classification.push_back(static_cast<std::uint8_t>(
                  std::clamp(std::isfinite(v[kClass]) ? std::round(v[kClass]) : 0.0, 0.0, 255.0)));
            }
          }
        }
      },
      &progress);

  std::size_t n = 0;
  for (const auto& chunk : chunks) n += chunk.xyz.size();
  PointCloud& cloud = result.cloud;
  // The first finite point's whole-unit position is the origin (survey coordinates in text).
  const auto first_finite = [&]() -> Eigen::Vector3d {
    for (const auto& chunk : chunks) {
      for (const auto& p : chunk.xyz) {
        if (p.allFinite()) return p.array().round();
      }
    }
    return Eigen::Vector3d::Zero();
  };
  cloud.origin = first_finite();
  cloud.points.reserve(n);
  float color_max = 0.0f;
  for (const auto& chunk : chunks) {
    for (const auto& c : chunk.colors) {
      if (c.allFinite()) color_max = std::max(color_max, c.maxCoeff());
    }
  }
  // Colour in 0..1 (floats) or 0..255, decided from the data; 16-bit colour above 255.
  const float color_scale =
      color_max <= 1.0f ? 255.0f : (color_max > 255.0f ? 255.0f / 65535.0f : 1.0f);
  for (std::size_t j = 0; j < layout.names.size(); ++j) {
    if (layout.column[j] == kKnown) cloud.add_scalar_field(layout.names[j]).values.reserve(n);
  }
  for (auto& chunk : chunks) {
    for (const auto& p : chunk.xyz) cloud.points.push_back((p - cloud.origin).cast<float>());
    cloud.normals.insert(cloud.normals.end(), chunk.normals.begin(), chunk.normals.end());
    for (const auto& c : chunk.colors) {
      auto channel = [&](float x) {
        return static_cast<std::uint8_t>(
            std::clamp(std::isfinite(x) ? std::round(x * color_scale) : 0.0f, 0.0f, 255.0f));
      };
      cloud.colors.push_back({channel(c.x()), channel(c.y()), channel(c.z())});
    }
    cloud.intensity.insert(cloud.intensity.end(), chunk.intensity.begin(), chunk.intensity.end());
    cloud.classification.insert(cloud.classification.end(), chunk.classification.begin(),
                                chunk.classification.end());
    for (std::size_t f = 0; f < chunk.scalars.size(); ++f) {
      auto& values = cloud.scalar_fields[f].values;
      values.insert(values.end(), chunk.scalars[f].begin(), chunk.scalars[f].end());
    }
    chunk = Chunk{};
  }
  report.points_in_file = n;
  report.width = static_cast<std::uint32_t>(
      std::min<std::size_t>(n, std::numeric_limits<std::uint32_t>::max()));
  report.height = 1;
  if (options.drop_non_finite) {
    const auto removed = remove_non_finite(cloud);
    report.dropped_non_finite = removed.removed_points;
    report.cleared_normals = removed.cleared_normals;
  }
  progress.finish();
  report.read_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  return result;
}

}  // namespace verdant::io
