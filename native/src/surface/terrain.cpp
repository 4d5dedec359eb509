// SPDX-License-Identifier: GPL-3.0-or-later
#include "verdant/surface/terrain.hpp"

#include <algorithm>
#include <array>
#include <numeric>
#include <chrono>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <vector>

#include "verdant/common/kdtree.hpp"
#include "verdant/common/parallel.hpp"

namespace verdant::surface {

namespace {

constexpr double kMaxCells = 2e7;  // ~1.8 GB of normal equations (ten doubles a node)

void check(const TerrainOptions& o) {
  if (!std::isfinite(o.resolution_m) || o.resolution_m < 0) {
    throw std::invalid_argument("the terrain resolution must be a length of at least 0 (0: automatic)");
  }
  if (!std::isfinite(o.max_gap_m)) throw std::invalid_argument("the terrain's max_gap_m must be finite");
  if (!std::isfinite(o.smoothing) || o.smoothing < 0) {
    throw std::invalid_argument("the terrain smoothing weight must be at least 0");
  }
  if (o.colour_neighbours < 1) throw std::invalid_argument("colour mapping needs at least one neighbour");
}

// The points the terrain is made of, as a cloud of their own (colours kept for the mapping).
PointCloud select_ground(const PointCloud& cloud, const TerrainOptions& o, TerrainReport& report,
                         const ProgressCallback& progress) {
  std::vector<std::size_t> keep;
  TerrainGround mode = o.ground;
  const bool classified =
      cloud.has_classification() &&
      std::any_of(cloud.classification.begin(), cloud.classification.end(), [](std::uint8_t c) { return c == asprs::kGround; });
  if (mode == TerrainGround::kClassified && !classified) {
    throw std::invalid_argument("no point is classified as ground (ASPRS class 2); use ground = filter or all");
  }
  if (mode == TerrainGround::kAuto) mode = classified ? TerrainGround::kClassified : TerrainGround::kFilter;
  if (mode == TerrainGround::kClassified) {
    for (std::size_t i = 0; i < cloud.size(); ++i) {
      if (cloud.classification[i] == asprs::kGround) keep.push_back(i);
    }
    report.ground_source = "classification";
  } else if (mode == TerrainGround::kFilter) {
    const auto labels = preprocess::ground_filter(cloud, o.ground_filter, progress);
    for (std::size_t i = 0; i < cloud.size(); ++i) {
      if (labels.ground[i]) keep.push_back(i);
    }
    report.ground_source = "ground filter";
  } else {
    keep.resize(cloud.size());
    for (std::size_t i = 0; i < keep.size(); ++i) keep[i] = i;
    report.ground_source = "all points";
  }
  PointCloud ground;
  ground.origin = cloud.origin;
  ground.points.resize(keep.size());
  for (std::size_t k = 0; k < keep.size(); ++k) ground.points[k] = cloud.points[keep[k]];
  if (cloud.has_colors()) {
    ground.colors.resize(keep.size());
    for (std::size_t k = 0; k < keep.size(); ++k) ground.colors[k] = cloud.colors[keep[k]];
  }
  return ground;
}

double median_spacing(const PointCloud& ground) {
  // The tree holds every point, the queries are a spread-out sample: a few thousand judge the
  // median as well as all of them, and thinning the tree instead would inflate the spacing.
  const KdTree tree(ground.points);
  const std::size_t stride = std::max<std::size_t>(1, ground.size() / 20000);
  std::vector<float> spacing;
  spacing.reserve(ground.size() / stride + 1);
  std::uint32_t index[5];
  float d2[5];
  for (std::size_t i = 0; i < ground.size(); i += stride) {
    const std::size_t found = tree.knn(ground.points[i], 5, index, d2);
    double s = 0.0;
    for (std::size_t j = 1; j < found; ++j) s += std::sqrt(d2[j]);
    if (found > 1) spacing.push_back(static_cast<float>(s / static_cast<double>(found - 1)));
  }
  if (spacing.empty()) return 0.0;
  std::nth_element(spacing.begin(), spacing.begin() + spacing.size() / 2, spacing.end());
  return spacing[spacing.size() / 2];
}

}  // namespace

TriangleMesh terrain_mesh(const PointCloud& cloud, const TerrainOptions& options, TerrainReport& report,
                          const ProgressCallback& progress, PointCloud* ground_out) {
  const auto started = std::chrono::steady_clock::now();
  check(options);
  cloud.check_consistent();
  if (cloud.empty()) throw std::invalid_argument("the cloud is empty: no terrain to mesh");
  report = {};
  PointCloud ground = select_ground(cloud, options, report, progress);
  report.ground_points = ground.size();
  if (ground.size() < 3) {
    throw std::invalid_argument("only " + std::to_string(ground.size()) + " ground points (" + report.ground_source +
                                "); a terrain needs at least 3");
  }
  const Bounds b = ground.bounds();
  const Eigen::Vector3d lo = b.min - ground.origin, hi = b.max - ground.origin;
  double res = options.resolution_m;
  // The ground's own sampling sets the default grid and how far the data support the surface
  // at the survey's edge (not needed when every gap is filled on a given grid).
  const double spacing =
      options.resolution_m <= 0 || options.max_gap_m >= 0 ? median_spacing(ground) : 0.0;
  if (res <= 0) {
    res = 2.0 * spacing;
    if (!(res > 0)) res = std::max(hi.x() - lo.x(), hi.y() - lo.y()) / 100.0;
    if (!(res > 0)) throw std::invalid_argument("the ground points all lie on one vertical line: no terrain to mesh");
  }
  const double cells = (std::floor((hi.x() - lo.x()) / res) + 1) * (std::floor((hi.y() - lo.y()) / res) + 1);
  if (cells > kMaxCells) {
    const double fits = res * std::sqrt(cells / kMaxCells) * 1.01;
    throw std::invalid_argument("a " + std::to_string(res) + " m terrain grid over this site has " +
                                std::to_string(static_cast<long long>(cells)) +
                                " cells (limit 20 million, about 1.8 GB); use a resolution of at least " + std::to_string(fits) + " m");
  }
  const std::size_t W = static_cast<std::size_t>(std::floor((hi.x() - lo.x()) / res)) + 1;
  const std::size_t H = static_cast<std::size_t>(std::floor((hi.y() - lo.y()) / res)) + 1;
  report.resolution_m = res;
  report.width = W;
  report.height = H;
  const std::size_t N = W * H;

  if (W < 2 || H < 2) {
    throw std::invalid_argument("the ground points span a single row of " + std::to_string(res) +
                                " m cells; use a finer resolution");
  }
  // The heights at the nodes (cell centres) are fitted by least squares to every point through
  // bilinear interpolation, as in scattered-data gridding (D'Errico's gridfit; Briggs 1974):
  // the data term sum_p (sum_k w_pk z_k - z_p)^2 with the point's four bilinear weights w_pk.
  // Bilinear interpolation reproduces planes, so a slope is fitted without bias wherever in its
  // cells the scanner happened to sample. Its normal equations couple each node with its eight
  // neighbours: a 3 x 3 stencil per node, plus the right-hand side.
  std::vector<std::array<double, 9>> stencil(N);
  std::vector<double> rhs(N, 0.0);
  // The mean height of the points nearest each node: the solver's first guess (the stencil's
  // own weighted mean can divide by nearly zero where the weights extrapolate).
  std::vector<double> guess_sum(N, 0.0);
  std::vector<std::uint32_t> guess_count(N, 0);
  for (const auto& p : ground.points) {
    double u = (p.x() - lo.x()) / res - 0.5, v = (p.y() - lo.y()) / res - 0.5;
    const double cu = std::clamp(std::floor(u), 0.0, static_cast<double>(W - 2));
    const double cv = std::clamp(std::floor(v), 0.0, static_cast<double>(H - 2));
    // Beyond the outer nodes (the outer half cell) the weights extrapolate linearly, which keeps
    // planes exact there too.
    u -= cu;
    v -= cv;
    const std::size_t c = static_cast<std::size_t>(cu), r = static_cast<std::size_t>(cv);
    const std::size_t node[4] = {r * W + c, r * W + c + 1, (r + 1) * W + c, (r + 1) * W + c + 1};
    const int dr[4] = {0, 0, 1, 1}, dc[4] = {0, 1, 0, 1};
    const double w[4] = {(1 - u) * (1 - v), u * (1 - v), (1 - u) * v, u * v};
    const std::size_t nearest = node[(v >= 0.5 ? 2 : 0) + (u >= 0.5 ? 1 : 0)];
    guess_sum[nearest] += p.z();
    ++guess_count[nearest];
    for (int j = 0; j < 4; ++j) {
      rhs[node[j]] += w[j] * p.z();
      for (int k = 0; k < 4; ++k) {
        stencil[node[j]][static_cast<std::size_t>((dr[k] - dr[j] + 1) * 3 + (dc[k] - dc[j] + 1))] += w[j] * w[k];
      }
    }
  }
  // A node with data in its support: its own diagonal is positive.
  auto has_data = [&](std::size_t i) { return stencil[i][4] > 1e-12; };

  // Chamfer distance (3-4 weights, Borgefors 1986) in cells to the nearest data cell, carrying
  // that cell's height along as the gap's first guess.
  const double gap_cells = options.max_gap_m < 0 ? std::numeric_limits<double>::infinity()
                           : options.max_gap_m == 0 ? 5.0
                                                    : options.max_gap_m / res;
  std::vector<float> distance(N, std::numeric_limits<float>::infinity());
  std::vector<double> z(N, 0.0);
  for (std::size_t i = 0; i < N; ++i) {
    if (guess_count[i] > 0) {
      distance[i] = 0.0f;
      z[i] = guess_sum[i] / guess_count[i];
    }
  }
  // Nodes the data touch without being any point's nearest take their guess from a neighbour
  // through the distance transform; they are data nodes all the same.
  auto relax = [&](std::size_t i, std::size_t j, float step) {
    if (distance[j] + step < distance[i]) {
      distance[i] = distance[j] + step;
      z[i] = z[j];
    }
  };
  for (std::size_t r = 0; r < H; ++r) {
    for (std::size_t c = 0; c < W; ++c) {
      const std::size_t i = r * W + c;
      if (c > 0) relax(i, i - 1, 1.0f);
      if (r > 0) {
        relax(i, i - W, 1.0f);
        if (c > 0) relax(i, i - W - 1, 4.0f / 3.0f);
        if (c + 1 < W) relax(i, i - W + 1, 4.0f / 3.0f);
      }
    }
  }
  for (std::size_t r = H; r-- > 0;) {
    for (std::size_t c = W; c-- > 0;) {
      const std::size_t i = r * W + c;
      if (c + 1 < W) relax(i, i + 1, 1.0f);
      if (r + 1 < H) {
        relax(i, i + W, 1.0f);
        if (c + 1 < W) relax(i, i + W + 1, 4.0f / 3.0f);
        if (c > 0) relax(i, i + W - 1, 4.0f / 3.0f);
      }
    }
  }
  // Gaps open to the grid's edge are not holes in the ground but the land beyond the survey:
  // there the surface stops where the data stop supporting it (two point spacings, the reach
  // mesh quality counts as supported; at least one cell), so the mesh grows no skirt. Holes the
  // data surround (under a canopy, over a pond) are filled up to the gap limit.
  const double support_cells = std::max(1.0, spacing > 0 ? 2.0 * spacing / res : 1.0);
  std::vector<std::uint8_t> outside(N, 0);
  if (options.max_gap_m >= 0) {
    std::vector<std::size_t> stack;
    auto seed = [&](std::size_t i) {
      if (!outside[i] && distance[i] > support_cells) {
        outside[i] = 1;
        stack.push_back(i);
      }
    };
    for (std::size_t c = 0; c < W; ++c) seed(c), seed((H - 1) * W + c);
    for (std::size_t r = 0; r < H; ++r) seed(r * W), seed(r * W + W - 1);
    while (!stack.empty()) {
      const std::size_t i = stack.back();
      stack.pop_back();
      const std::size_t r = i / W, c = i % W;
      if (c > 0) seed(i - 1);
      if (c + 1 < W) seed(i + 1);
      if (r > 0) seed(i - W);
      if (r + 1 < H) seed(i + W);
    }
  }
  std::vector<std::uint8_t> valid(N, 0);
  for (std::size_t i = 0; i < N; ++i) {
    valid[i] = has_data(i) || (distance[i] <= gap_cells && !outside[i]) ? 1 : 0;
    if (has_data(i)) {
      ++report.data_cells;
    } else if (valid[i]) {
      ++report.filled_cells;
    } else {
      ++report.empty_cells;
    }
  }

  // Data term plus membrane, by four-colour Gauss-Seidel with over-relaxation (the colours of
  // (row, column) parity never touch through the 3 x 3 stencil, so each colour runs in
  // parallel): a node solves (A_jj + lambda k) z_j = b_j - sum A_jk z_k + lambda sum(neighbours).
  // Gap nodes (no data) take the mean of their neighbours: Laplace's equation, which keeps
  // planes. A small membrane floor keeps nodes that the data barely touch determined.
  const double lambda = options.smoothing + 1e-4;
  const double omega = 1.5;
  const double tolerance = 1e-4 * res;
  const int max_iterations = 5000;
  int iteration = 0;
  bool converged = false;
  const std::ptrdiff_t SW = static_cast<std::ptrdiff_t>(W);
  while (!converged && iteration < max_iterations) {
    ++iteration;
    double change = 0.0;
    for (int colour = 0; colour < 4; ++colour) {
      const std::size_t row_parity = static_cast<std::size_t>(colour / 2), col_parity = static_cast<std::size_t>(colour % 2);
      const std::size_t rows = (H + 1 - row_parity) / 2;
      std::vector<double> row_change(rows, 0.0);
      parallel_for(rows, 8, [&](std::size_t begin, std::size_t end) {
        for (std::size_t rr = begin; rr < end; ++rr) {
          const std::size_t r = 2 * rr + row_parity;
          double worst = 0.0;
          for (std::size_t c = col_parity; c < W; c += 2) {
            const std::size_t i = r * W + c;
            if (!valid[i]) continue;
            double membrane = 0.0;
            int k = 0;
            if (c > 0 && valid[i - 1]) membrane += z[i - 1], ++k;
            if (c + 1 < W && valid[i + 1]) membrane += z[i + 1], ++k;
            if (r > 0 && valid[i - W]) membrane += z[i - W], ++k;
            if (r + 1 < H && valid[i + W]) membrane += z[i + W], ++k;
            double numerator = 0.0, denominator = 0.0;
            if (has_data(i)) {
              numerator = rhs[i];
              for (std::ptrdiff_t a = -1; a <= 1; ++a) {
                for (std::ptrdiff_t d = -1; d <= 1; ++d) {
                  const double m = stencil[i][static_cast<std::size_t>((a + 1) * 3 + (d + 1))];
                  if ((a == 0 && d == 0) || m == 0.0) continue;
                  numerator -= m * z[static_cast<std::size_t>(static_cast<std::ptrdiff_t>(i) + a * SW + d)];
                }
              }
              denominator = stencil[i][4];
              numerator += lambda * membrane;
              denominator += lambda * k;
            } else {
              numerator = membrane;
              denominator = k;
            }
            if (denominator <= 0) continue;
            const double step = omega * (numerator / denominator - z[i]);
            z[i] += step;
            worst = std::max(worst, std::abs(step));
          }
          row_change[rr] = worst;
        }
      });
      if (!row_change.empty()) change = std::max(change, *std::max_element(row_change.begin(), row_change.end()));
    }
    converged = change < tolerance;
  }
  report.solver_iterations = iteration;
  report.solver_converged = converged;

  TriangleMesh mesh;
  mesh.origin = ground.origin;
  std::vector<std::uint32_t> vertex(N, std::numeric_limits<std::uint32_t>::max());
  for (std::size_t r = 0; r < H; ++r) {
    for (std::size_t c = 0; c < W; ++c) {
      const std::size_t i = r * W + c;
      if (!valid[i]) continue;
      vertex[i] = static_cast<std::uint32_t>(mesh.vertices.size());
      mesh.vertices.emplace_back(static_cast<float>(lo.x() + (static_cast<double>(c) + 0.5) * res),
                                 static_cast<float>(lo.y() + (static_cast<double>(r) + 0.5) * res),
                                 static_cast<float>(z[i]));
    }
  }
  for (std::size_t r = 0; r + 1 < H; ++r) {
    for (std::size_t c = 0; c + 1 < W; ++c) {
      const std::size_t a = r * W + c, b2 = a + 1, d = a + W, e = a + W + 1;  // a b2 below, d e above
      const bool va = valid[a], vb = valid[b2], vd = valid[d], ve = valid[e];
      const int n = va + vb + vd + ve;
      if (n < 3) continue;
      // Counter-clockwise seen from above, so normals point up.
      if (n == 4) {
        if (std::abs(z[a] - z[e]) <= std::abs(z[b2] - z[d])) {
          mesh.triangles.push_back({vertex[a], vertex[b2], vertex[e]});
          mesh.triangles.push_back({vertex[a], vertex[e], vertex[d]});
        } else {
          mesh.triangles.push_back({vertex[a], vertex[b2], vertex[d]});
          mesh.triangles.push_back({vertex[b2], vertex[e], vertex[d]});
        }
      } else if (!va) {
        mesh.triangles.push_back({vertex[b2], vertex[e], vertex[d]});
      } else if (!vb) {
        mesh.triangles.push_back({vertex[a], vertex[e], vertex[d]});
      } else if (!vd) {
        mesh.triangles.push_back({vertex[a], vertex[b2], vertex[e]});
      } else {
        mesh.triangles.push_back({vertex[a], vertex[b2], vertex[d]});
      }
    }
  }
  if (mesh.triangles.empty()) {
    throw std::invalid_argument("the ground points cover no two adjacent cells of a " + std::to_string(res) +
                                " m grid; use a coarser resolution");
  }
  // Two filled regions that meet only at a corner share a vertex between two fans: split it so
  // that the terrain is manifold (Blender's tools and our quality test both expect it).
  report.split_vertices = split_nonmanifold_vertices(mesh);
  colour_from_cloud(mesh, ground, options.colour_neighbours, ground.has_colors());
  report.elapsed_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - started).count();
  if (ground_out != nullptr) *ground_out = std::move(ground);
  return mesh;
}

}  // namespace verdant::surface
