// SPDX-License-Identifier: GPL-3.0-or-later
#include "verdant/surface/mesh.hpp"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <numeric>
#include <random>
#include <stdexcept>
#include <vector>

#include "common/file.hpp"
#include "verdant/common/kdtree.hpp"
#include "verdant/common/parallel.hpp"

namespace verdant::surface {

void TriangleMesh::check_consistent() const {
  const auto n = vertices.size();
  if (!colors.empty() && colors.size() != n) throw std::invalid_argument("mesh colours do not match its vertices");
  if (!confidence.empty() && confidence.size() != n) {
    throw std::invalid_argument("mesh confidence does not match its vertices");
  }
  for (const auto& t : triangles) {
    if (t[0] >= n || t[1] >= n || t[2] >= n) {
      throw std::invalid_argument("a mesh triangle names vertex " + std::to_string(std::max({t[0], t[1], t[2]})) +
                                  " of " + std::to_string(n));
    }
  }
}

namespace {

std::vector<Eigen::Vector3f> shifted_vertices(const TriangleMesh& mesh, const PointCloud& cloud) {
  const Eigen::Vector3f shift = (mesh.origin - cloud.origin).cast<float>();
  std::vector<Eigen::Vector3f> out(mesh.vertices.size());
  for (std::size_t i = 0; i < out.size(); ++i) out[i] = mesh.vertices[i] + shift;
  return out;
}

void require(const PointCloud& cloud) {
  cloud.check_consistent();
  if (cloud.empty()) throw std::invalid_argument("the cloud is empty: nothing to measure the mesh against");
}

double segment_squared(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  const Eigen::Vector3d ab = b - a;
  const double length = ab.squaredNorm();
  const double s = length > 0 ? std::clamp((p - a).dot(ab) / length, 0.0, 1.0) : 0.0;
  return (p - (a + s * ab)).squaredNorm();
}

// Squared distance from p to triangle abc (Ericson, Real-Time Collision Detection, 5.1.5).
double point_triangle_squared(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                              const Eigen::Vector3d& c) {
  const Eigen::Vector3d ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) return ap.squaredNorm();
  const Eigen::Vector3d bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) return bp.squaredNorm();
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) return (p - (a + d1 / (d1 - d3) * ab)).squaredNorm();
  const Eigen::Vector3d cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) return cp.squaredNorm();
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) return (p - (a + d2 / (d2 - d6) * ac)).squaredNorm();
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
    return (p - (b + (d4 - d3) / ((d4 - d3) + (d5 - d6)) * (c - b))).squaredNorm();
  }
  const double sum = va + vb + vc;
  if (!(sum > 1e-12 * (ab.squaredNorm() * ac.squaredNorm()))) {
    // A sliver or a triangle of coincident vertices: its closest point lies on an edge, and the
    // barycentric division would blow up.
    return std::min({segment_squared(p, a, b), segment_squared(p, b, c), segment_squared(p, c, a)});
  }
  const double denom = 1.0 / sum;
  return (p - (a + ab * (vb * denom) + ac * (vc * denom))).squaredNorm();
}

}  // namespace

Buffer<float> local_spacing(const PointCloud& cloud, int k) {
  require(cloud);
  if (k < 1) throw std::invalid_argument("the spacing needs at least one neighbour");
  Buffer<float> out(cloud.size());
  if (cloud.size() == 1) {
    out[0] = 0.0f;
    return out;
  }
  const KdTree tree(cloud.points);
  const std::size_t want = static_cast<std::size_t>(k) + 1;
  parallel_for(cloud.size(), 4096, [&](std::size_t begin, std::size_t end) {
    std::vector<std::uint32_t> index(want);
    std::vector<float> d2(want);
    for (std::size_t i = begin; i < end; ++i) {
      const std::size_t found = tree.knn(cloud.points[i], want, index.data(), d2.data());
      double sum = 0.0;
      for (std::size_t j = 1; j < found; ++j) sum += std::sqrt(d2[j]);
      out[i] = found > 1 ? static_cast<float>(sum / static_cast<double>(found - 1)) : 0.0f;
    }
  });
  return out;
}

void colour_from_cloud(TriangleMesh& mesh, const PointCloud& cloud, int k, bool colours) {
  require(cloud);
  const KdTree tree(cloud.points);
  colour_from_cloud(mesh, cloud, tree, local_spacing(cloud), k, colours);
}

void colour_from_cloud(TriangleMesh& mesh, const PointCloud& cloud, const KdTree& tree, const Buffer<float>& spacing,
                       int k, bool colours) {
  require(cloud);
  mesh.check_consistent();
  if (k < 1) throw std::invalid_argument("colour mapping needs k of at least 1");
  if (colours && !cloud.has_colors()) throw std::invalid_argument("the cloud has no colours to map onto the mesh");
  if (tree.size() != cloud.size() || spacing.size() != cloud.size()) {
    throw std::invalid_argument("colour mapping: the KD-tree and the spacing must be of the cloud's points");
  }
  const std::vector<Eigen::Vector3f> vertices = shifted_vertices(mesh, cloud);
  if (colours) mesh.colors.assign(vertices.size(), Rgb8{});
  mesh.confidence.assign(vertices.size(), 0.0f);
  const std::size_t want = static_cast<std::size_t>(k);
  parallel_for(vertices.size(), 2048, [&](std::size_t begin, std::size_t end) {
    std::vector<std::uint32_t> index(want);
    std::vector<float> d2(want);
    for (std::size_t i = begin; i < end; ++i) {
      const std::size_t found = tree.knn(vertices[i], want, index.data(), d2.data());
      if (colours) {
        Eigen::Vector3d sum = Eigen::Vector3d::Zero();
        for (std::size_t j = 0; j < found; ++j) {
          const Rgb8 c = cloud.colors[index[j]];
          sum += Eigen::Vector3d(c.r, c.g, c.b);
        }
        sum /= static_cast<double>(found);
        mesh.colors[i] = {static_cast<std::uint8_t>(std::lround(sum.x())), static_cast<std::uint8_t>(std::lround(sum.y())),
                          static_cast<std::uint8_t>(std::lround(sum.z()))};
      }
      const double s = std::max(1e-9, static_cast<double>(spacing[index[0]]));
      mesh.confidence[i] = static_cast<float>(1.0 / (1.0 + d2[0] / (s * s)));
    }
  });
}

std::size_t split_nonmanifold_vertices(TriangleMesh& mesh) {
  mesh.check_consistent();
  const std::size_t n = mesh.vertices.size();
  std::vector<std::uint32_t> start(n + 1, 0), incident(3 * mesh.triangles.size());
  for (const auto& t : mesh.triangles) {
    for (std::uint32_t v : t) ++start[v + 1];
  }
  std::partial_sum(start.begin(), start.end(), start.begin());
  {
    std::vector<std::uint32_t> fill(start.begin(), start.end() - 1);
    for (std::uint32_t f = 0; f < mesh.triangles.size(); ++f) {
      for (std::uint32_t v : mesh.triangles[f]) incident[fill[v]++] = f;
    }
  }
  std::size_t copies = 0;
  std::vector<std::uint32_t> parent;
  std::vector<std::pair<std::uint32_t, std::uint32_t>> neighbour_face;  // (neighbour, local face)
  for (std::uint32_t x = 0; x < n; ++x) {
    const std::uint32_t first = start[x], count = start[x + 1] - start[x];
    if (count < 2) continue;
    parent.resize(count);
    std::iota(parent.begin(), parent.end(), 0u);
    auto find = [&](std::uint32_t a) {
      while (parent[a] != a) a = parent[a] = parent[parent[a]];
      return a;
    };
    // Two faces round x share a piece when they share an edge (x, w).
    neighbour_face.clear();
    for (std::uint32_t k = 0; k < count; ++k) {
      for (std::uint32_t w : mesh.triangles[incident[first + k]]) {
        if (w != x) neighbour_face.emplace_back(w, k);
      }
    }
    std::sort(neighbour_face.begin(), neighbour_face.end());
    for (std::size_t i = 1; i < neighbour_face.size(); ++i) {
      if (neighbour_face[i].first == neighbour_face[i - 1].first) {
        parent[find(neighbour_face[i].second)] = find(neighbour_face[i - 1].second);
      }
    }
    // The piece of the first face keeps x; every other piece gets a copy.
    std::vector<std::pair<std::uint32_t, std::uint32_t>> piece_vertex;  // (root, vertex)
    piece_vertex.emplace_back(find(0), x);
    for (std::uint32_t k = 0; k < count; ++k) {
      const std::uint32_t root = find(k);
      std::uint32_t target = x;
      auto it = std::find_if(piece_vertex.begin(), piece_vertex.end(), [&](const auto& pv) { return pv.first == root; });
      if (it == piece_vertex.end()) {
        target = static_cast<std::uint32_t>(mesh.vertices.size());
        mesh.vertices.push_back(mesh.vertices[x]);
        if (!mesh.colors.empty()) mesh.colors.push_back(mesh.colors[x]);
        if (!mesh.confidence.empty()) mesh.confidence.push_back(mesh.confidence[x]);
        piece_vertex.emplace_back(root, target);
        ++copies;
      } else {
        target = it->second;
      }
      if (target != x) {
        for (auto& v : mesh.triangles[incident[first + k]]) {
          if (v == x) v = target;
        }
      }
    }
  }
  return copies;
}

MeshQuality mesh_quality(const TriangleMesh& mesh, const PointCloud& cloud, const MeshQualityOptions& options) {
  require(cloud);
  mesh.check_consistent();
  if (mesh.empty()) throw std::invalid_argument("the mesh has no triangles");
  if (options.samples == 0) throw std::invalid_argument("the quality measure needs at least one surface sample");
  MeshQuality q;
  q.vertices = mesh.vertices.size();
  q.triangles = mesh.triangles.size();
  const std::vector<Eigen::Vector3f> v = shifted_vertices(mesh, cloud);

  // Topology: edges as sorted (low, high) keys; counts give boundary and non-manifold edges.
  std::vector<std::uint64_t> edges;
  edges.reserve(3 * mesh.triangles.size());
  for (const auto& t : mesh.triangles) {
    for (int e = 0; e < 3; ++e) {
      std::uint64_t a = t[e], b = t[(e + 1) % 3];
      if (a > b) std::swap(a, b);
      edges.push_back(a << 32 | b);
    }
  }
  std::sort(edges.begin(), edges.end());
  for (std::size_t i = 0; i < edges.size();) {
    std::size_t j = i;
    while (j < edges.size() && edges[j] == edges[i]) ++j;
    const std::size_t count = j - i;
    if (count == 1) {
      ++q.boundary_edges;
      q.boundary_length_m += (v[edges[i] >> 32] - v[edges[i] & 0xffffffffu]).norm();
    } else if (count > 2) {
      ++q.non_manifold_edges;
    }
    i = j;
  }
  // Vertex manifoldness: the edges opposite a vertex (its link) must form one path or cycle, or
  // two surfaces touch at the vertex. Union-find over the link's vertices counts its pieces.
  std::vector<std::uint32_t> start(v.size() + 1, 0), incident(3 * mesh.triangles.size());
  for (const auto& t : mesh.triangles) {
    for (int e = 0; e < 3; ++e) ++start[t[e] + 1];
  }
  std::partial_sum(start.begin(), start.end(), start.begin());
  {
    std::vector<std::uint32_t> fill(start.begin(), start.end() - 1);
    for (std::uint32_t f = 0; f < mesh.triangles.size(); ++f) {
      for (int e = 0; e < 3; ++e) incident[fill[mesh.triangles[f][e]]++] = f;
    }
  }
  std::vector<std::size_t> bad(static_cast<std::size_t>(worker_count()) + 1, 0);
  parallel_for(v.size(), 4096, [&](std::size_t begin, std::size_t end) {
    std::vector<std::uint32_t> nodes, parent;
    std::size_t local = 0;
    for (std::size_t x = begin; x < end; ++x) {
      nodes.clear();
      for (std::uint32_t k = start[x]; k < start[x + 1]; ++k) {
        for (std::uint32_t w : mesh.triangles[incident[k]]) {
          if (w != x) nodes.push_back(w);
        }
      }
      if (nodes.empty()) continue;
      std::sort(nodes.begin(), nodes.end());
      nodes.erase(std::unique(nodes.begin(), nodes.end()), nodes.end());
      parent.resize(nodes.size());
      std::iota(parent.begin(), parent.end(), 0u);
      auto find = [&](std::uint32_t a) {
        while (parent[a] != a) a = parent[a] = parent[parent[a]];
        return a;
      };
      auto id = [&](std::uint32_t w) {
        return static_cast<std::uint32_t>(std::lower_bound(nodes.begin(), nodes.end(), w) - nodes.begin());
      };
      std::size_t pieces = nodes.size();
      for (std::uint32_t k = start[x]; k < start[x + 1]; ++k) {
        const auto& t = mesh.triangles[incident[k]];
        std::uint32_t other[2], n = 0;
        for (std::uint32_t w : t) {
          if (w != x && n < 2) other[n++] = w;
        }
        if (n < 2) continue;  // a degenerate triangle repeating the vertex
        const std::uint32_t a = find(id(other[0])), b = find(id(other[1]));
        if (a != b) {
          parent[a] = b;
          --pieces;
        }
      }
      if (pieces > 1) ++local;
    }
#pragma omp critical(verdant_mesh_manifold)
    bad[0] += local;
  });
  q.non_manifold_vertices = bad[0];
  q.manifold = q.non_manifold_edges == 0 && q.non_manifold_vertices == 0;
  q.watertight = q.manifold && q.boundary_edges == 0;

  // Uniform samples over the surface (area-weighted triangle, then uniform barycentrics).
  std::vector<double> cumulative(mesh.triangles.size());
  double area = 0.0;
  for (std::size_t f = 0; f < mesh.triangles.size(); ++f) {
    const auto& t = mesh.triangles[f];
    area += 0.5 * static_cast<double>((v[t[1]] - v[t[0]]).cross(v[t[2]] - v[t[0]]).norm());
    cumulative[f] = area;
  }
  q.area_m2 = area;
  if (!(area > 0)) throw std::invalid_argument("every mesh triangle is degenerate (zero area)");
  std::vector<Eigen::Vector3f> samples(options.samples);
  std::mt19937_64 rng(options.seed);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  for (auto& s : samples) {
    const double pick = uniform(rng) * area;
    const std::size_t f = std::min<std::size_t>(
        static_cast<std::size_t>(std::lower_bound(cumulative.begin(), cumulative.end(), pick) - cumulative.begin()),
        cumulative.size() - 1);
    const auto& t = mesh.triangles[f];
    const double r1 = std::sqrt(uniform(rng)), r2 = uniform(rng);
    s = (static_cast<float>(1.0 - r1) * v[t[0]] + static_cast<float>(r1 * (1.0 - r2)) * v[t[1]] +
         static_cast<float>(r1 * r2) * v[t[2]]);
  }

  const KdTree data(cloud.points);
  const Buffer<float> spacing = local_spacing(cloud);
  {
    std::vector<float> sorted(spacing.begin(), spacing.end());
    std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
    q.point_spacing_m = sorted[sorted.size() / 2];
  }
  std::vector<float> distance(samples.size());
  std::vector<std::uint8_t> outside(samples.size());
  parallel_for(samples.size(), 4096, [&](std::size_t begin, std::size_t end) {
    for (std::size_t i = begin; i < end; ++i) {
      const auto [j, d2] = data.nearest(samples[i]);
      distance[i] = std::sqrt(d2);
      outside[i] = distance[i] > options.support_spacings * spacing[j] ? 1 : 0;
    }
  });
  double sum = 0.0, worst = 0.0;
  std::size_t out = 0;
  for (std::size_t i = 0; i < samples.size(); ++i) {
    sum += distance[i];
    worst = std::max(worst, static_cast<double>(distance[i]));
    out += outside[i];
  }
  q.surface_mean_distance_m = sum / static_cast<double>(samples.size());
  q.surface_max_distance_m = worst;
  q.fraction_outside_support = static_cast<double>(out) / static_cast<double>(samples.size());
  q.area_outside_support_m2 = q.fraction_outside_support * area;

  // Point-to-triangle distance of every input point over the triangles whose centroids are
  // nearest (exact for meshes whose triangles are no larger than their neighbourhood).
  std::vector<Eigen::Vector3f> centroids(mesh.triangles.size());
  for (std::size_t f = 0; f < centroids.size(); ++f) {
    const auto& t = mesh.triangles[f];
    centroids[f] = (v[t[0]] + v[t[1]] + v[t[2]]) / 3.0f;
  }
  const KdTree faces(centroids);
  std::vector<float> back(cloud.size());
  constexpr std::size_t kFaces = 8;
  parallel_for(cloud.size(), 2048, [&](std::size_t begin, std::size_t end) {
    std::uint32_t index[kFaces];
    float d2[kFaces];
    for (std::size_t i = begin; i < end; ++i) {
      const Eigen::Vector3d p = cloud.points[i].cast<double>();
      const std::size_t found = faces.knn(cloud.points[i], kFaces, index, d2);
      double best = std::numeric_limits<double>::infinity();
      for (std::size_t k = 0; k < found; ++k) {
        const auto& t = mesh.triangles[index[k]];
        best = std::min(best, point_triangle_squared(p, v[t[0]].cast<double>(), v[t[1]].cast<double>(),
                                                     v[t[2]].cast<double>()));
      }
      back[i] = static_cast<float>(std::sqrt(best));
    }
  });
  q.mean_distance_m = std::accumulate(back.begin(), back.end(), 0.0) / static_cast<double>(back.size());
  q.max_distance_m = *std::max_element(back.begin(), back.end());
  return q;
}

namespace {

std::string number(double value) {
  char text[64];
  std::snprintf(text, sizeof(text), "%.17g", value);
  return text;
}

bool ends_with(const std::string& s, const char* suffix) {
  const std::size_t n = std::strlen(suffix);
  if (s.size() < n) return false;
  for (std::size_t i = 0; i < n; ++i) {
    if (std::tolower(static_cast<unsigned char>(s[s.size() - n + i])) != suffix[i]) return false;
  }
  return true;
}

}  // namespace

void write_mesh(const TriangleMesh& mesh, const std::string& path, MeshFormat format, const std::string& comment) {
  mesh.check_consistent();
  if (comment.find_first_of("\r\n") != std::string::npos) throw std::invalid_argument("a mesh comment must be one line");
  if (format == MeshFormat::kAuto) {
    if (ends_with(path, ".ply")) {
      format = MeshFormat::kPly;
    } else if (ends_with(path, ".obj")) {
      format = MeshFormat::kObj;
    } else {
      throw std::invalid_argument(path + ": give a .ply or .obj file name for the mesh");
    }
  }
  const std::string origin = number(mesh.origin.x()) + " " + number(mesh.origin.y()) + " " + number(mesh.origin.z());
  detail::AtomicFile file(path);
  const bool colours = !mesh.colors.empty(), confidence = !mesh.confidence.empty();
  if (format == MeshFormat::kPly) {
    std::string header = "ply\nformat binary_little_endian 1.0\ncomment written by Verdant " VERDANT_VERSION "\n";
    if (!comment.empty()) header += "comment " + comment + "\n";
    header += "obj_info verdant_origin " + origin + "\n";
    header += "element vertex " + std::to_string(mesh.vertices.size()) + "\n";
    header += "property float x\nproperty float y\nproperty float z\n";
    if (colours) header += "property uchar red\nproperty uchar green\nproperty uchar blue\n";
    if (confidence) header += "property float confidence\n";
    header += "element face " + std::to_string(mesh.triangles.size()) + "\n";
    header += "property list uchar uint vertex_indices\nend_header\n";
    file.write(header);
    const std::size_t stride = 12 + (colours ? 3 : 0) + (confidence ? 4 : 0);
    std::vector<char> block;
    constexpr std::size_t kChunk = 65536;
    for (std::size_t first = 0; first < mesh.vertices.size(); first += kChunk) {
      const std::size_t last = std::min(mesh.vertices.size(), first + kChunk);
      block.resize((last - first) * stride);
      char* out = block.data();
      for (std::size_t i = first; i < last; ++i) {
        std::memcpy(out, mesh.vertices[i].data(), 12);
        out += 12;
        if (colours) {
          *out++ = static_cast<char>(mesh.colors[i].r);
          *out++ = static_cast<char>(mesh.colors[i].g);
          *out++ = static_cast<char>(mesh.colors[i].b);
        }
        if (confidence) {
          std::memcpy(out, &mesh.confidence[i], 4);
          out += 4;
        }
      }
      file.write(block.data(), block.size());
    }
    for (std::size_t first = 0; first < mesh.triangles.size(); first += kChunk) {
      const std::size_t last = std::min(mesh.triangles.size(), first + kChunk);
      block.resize((last - first) * 13);
      char* out = block.data();
      for (std::size_t f = first; f < last; ++f) {
        *out++ = 3;
        std::memcpy(out, mesh.triangles[f].data(), 12);
        out += 12;
      }
      file.write(block.data(), block.size());
    }
  } else {
    std::string text = "# written by Verdant " VERDANT_VERSION "\n";
    if (!comment.empty()) text += "# " + comment + "\n";
    text += "# verdant_origin " + origin + "\n";
    char line[160];
    for (std::size_t i = 0; i < mesh.vertices.size(); ++i) {
      const auto& p = mesh.vertices[i];
      if (colours) {
        std::snprintf(line, sizeof(line), "v %.9g %.9g %.9g %.4f %.4f %.4f\n", p.x(), p.y(), p.z(),
                      mesh.colors[i].r / 255.0, mesh.colors[i].g / 255.0, mesh.colors[i].b / 255.0);
      } else {
        std::snprintf(line, sizeof(line), "v %.9g %.9g %.9g\n", p.x(), p.y(), p.z());
      }
      text += line;
      if (text.size() > (1u << 20)) {
        file.write(text);
        text.clear();
      }
    }
    for (const auto& t : mesh.triangles) {
      std::snprintf(line, sizeof(line), "f %u %u %u\n", t[0] + 1, t[1] + 1, t[2] + 1);
      text += line;
      if (text.size() > (1u << 20)) {
        file.write(text);
        text.clear();
      }
    }
    file.write(text);
  }
  file.commit();
}

}  // namespace verdant::surface

namespace verdant::surface {

std::vector<double> sample_heights(const TriangleMesh& mesh,
                                   const std::vector<std::array<double, 2>>& xy) {
  mesh.check_consistent();
  std::vector<double> out(xy.size(), std::numeric_limits<double>::quiet_NaN());
  if (mesh.triangles.empty() || xy.empty()) return out;
  // Triangles bucketed by their bounding boxes on a grid of about one triangle per cell.
  double x0 = std::numeric_limits<double>::infinity(), y0 = x0, x1 = -x0, y1 = -x0;
  for (const auto& v : mesh.vertices) {
    x0 = std::min(x0, static_cast<double>(v.x()));
    y0 = std::min(y0, static_cast<double>(v.y()));
    x1 = std::max(x1, static_cast<double>(v.x()));
    y1 = std::max(y1, static_cast<double>(v.y()));
  }
  const double area = std::max((x1 - x0) * (y1 - y0), 1e-12);
  const double cell = std::max(std::sqrt(area / static_cast<double>(mesh.triangles.size())) * 2.0, 1e-6);
  const int w = static_cast<int>((x1 - x0) / cell) + 1, h = static_cast<int>((y1 - y0) / cell) + 1;
  std::vector<std::vector<std::uint32_t>> buckets(static_cast<std::size_t>(w) * static_cast<std::size_t>(h));
  for (std::uint32_t t = 0; t < mesh.triangles.size(); ++t) {
    double tx0 = std::numeric_limits<double>::infinity(), ty0 = tx0, tx1 = -tx0, ty1 = -tx0;
    for (std::uint32_t i : mesh.triangles[t]) {
      tx0 = std::min(tx0, static_cast<double>(mesh.vertices[i].x()));
      ty0 = std::min(ty0, static_cast<double>(mesh.vertices[i].y()));
      tx1 = std::max(tx1, static_cast<double>(mesh.vertices[i].x()));
      ty1 = std::max(ty1, static_cast<double>(mesh.vertices[i].y()));
    }
    for (int r = static_cast<int>((ty0 - y0) / cell); r <= std::min(h - 1, static_cast<int>((ty1 - y0) / cell)); ++r) {
      for (int c = static_cast<int>((tx0 - x0) / cell); c <= std::min(w - 1, static_cast<int>((tx1 - x0) / cell)); ++c) {
        buckets[static_cast<std::size_t>(r) * w + c].push_back(t);
      }
    }
  }
  for (std::size_t k = 0; k < xy.size(); ++k) {
    const double px = xy[k][0] - mesh.origin.x(), py = xy[k][1] - mesh.origin.y();
    const int c = static_cast<int>(std::floor((px - x0) / cell)), r = static_cast<int>(std::floor((py - y0) / cell));
    if (c < 0 || r < 0 || c >= w || r >= h) continue;
    for (std::uint32_t t : buckets[static_cast<std::size_t>(r) * w + c]) {
      const auto& a = mesh.vertices[mesh.triangles[t][0]];
      const auto& b = mesh.vertices[mesh.triangles[t][1]];
      const auto& d = mesh.vertices[mesh.triangles[t][2]];
      const double det = (b.y() - d.y()) * (a.x() - d.x()) + (d.x() - b.x()) * (a.y() - d.y());
      if (std::abs(det) < 1e-18) continue;  // vertical or degenerate seen from above
      const double l1 = ((b.y() - d.y()) * (px - d.x()) + (d.x() - b.x()) * (py - d.y())) / det;
      const double l2 = ((d.y() - a.y()) * (px - d.x()) + (a.x() - d.x()) * (py - d.y())) / det;
      const double l3 = 1.0 - l1 - l2;
      if (l1 < -1e-9 || l2 < -1e-9 || l3 < -1e-9) continue;
      out[k] = mesh.origin.z() + l1 * a.z() + l2 * b.z() + l3 * d.z();
      break;
    }
  }
  return out;
}

}  // namespace verdant::surface
