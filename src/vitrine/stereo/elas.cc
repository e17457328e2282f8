#include "vitrine/stereo/elas.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "vitrine/core/error.h"
#include "vitrine/core/parallel.h"

namespace vitrine::stereo {

std::vector<cv::Vec3f> ComputePlanes(const std::vector<SupportPoint>& p, const std::vector<Triangle>& triangles) {
  std::vector<cv::Vec3f> planes;
  planes.reserve(triangles.size());
  for (const auto& t : triangles) {
    const SupportPoint &a = p[t[0]], &b = p[t[1]], &c = p[t[2]];
    // Solve [u v 1] * [pa pb pc]^T = d for the 3 vertices (Cramer's rule, doubles).
    const double det = double(a.u) * (b.v - c.v) - double(a.v) * (b.u - c.u) + (double(b.u) * c.v - double(c.u) * b.v);
    if (std::abs(det) < 1e-12) {
      planes.emplace_back(0.f, 0.f, (a.d + b.d + c.d) / 3.f);
      continue;
    }
    const double pa = (double(a.d) * (b.v - c.v) - double(a.v) * (b.d - c.d) + (double(b.d) * c.v - double(c.d) * b.v)) / det;
    const double pb = (double(a.u) * (b.d - c.d) - double(a.d) * (b.u - c.u) + (double(b.u) * c.d - double(c.u) * b.d)) / det;
    const double pc = a.d - pa * a.u - pb * a.v;
    planes.emplace_back(static_cast<float>(pa), static_cast<float>(pb), static_cast<float>(pc));
  }
  return planes;
}

cv::Mat1i RasterizeTriangles(const std::vector<SupportPoint>& p, const std::vector<Triangle>& triangles, cv::Size size) {
  cv::Mat1i id(size, -1);
  for (int ti = 0; ti < static_cast<int>(triangles.size()); ++ti) {
    const auto& t = triangles[ti];
    const double x[3] = {double(p[t[0]].u), double(p[t[1]].u), double(p[t[2]].u)};
    const double y[3] = {double(p[t[0]].v), double(p[t[1]].v), double(p[t[2]].v)};
    const int y0 = std::max(0, static_cast<int>(std::ceil(std::min({y[0], y[1], y[2]}))));
    const int y1 = std::min(size.height - 1, static_cast<int>(std::floor(std::max({y[0], y[1], y[2]}))));
    for (int v = y0; v <= y1; ++v) {
      double xl = std::numeric_limits<double>::infinity(), xr = -xl;
      for (int e = 0; e < 3; ++e) {
        const int f = (e + 1) % 3;
        const double ya = y[e], yb = y[f];
        if ((v < std::min(ya, yb)) || (v > std::max(ya, yb))) continue;
        if (ya == yb) {
          xl = std::min({xl, x[e], x[f]});
          xr = std::max({xr, x[e], x[f]});
        } else {
          const double xi = x[e] + (v - ya) * (x[f] - x[e]) / (yb - ya);
          xl = std::min(xl, xi);
          xr = std::max(xr, xi);
        }
      }
      const int u0 = std::max(0, static_cast<int>(std::ceil(xl - 1e-9)));
      const int u1 = std::min(size.width - 1, static_cast<int>(std::floor(xr + 1e-9)));
      int* row = id[v];
      for (int u = u0; u <= u1; ++u) row[u] = ti;
    }
  }
  return id;
}

PlanePrior BuildPlanePrior(const std::vector<SupportPoint>& points, const std::vector<Triangle>& triangles, cv::Size size) {
  PlanePrior prior;
  prior.planes = ComputePlanes(points, triangles);
  prior.triangle = RasterizeTriangles(points, triangles, size);
  return prior;
}

CandidateGrid BuildCandidateGrid(const std::vector<SupportPoint>& points, cv::Size size, int cell_size, int radius,
                                 int disp_min, int disp_max) {
  CandidateGrid grid;
  grid.cell_size = std::max(1, cell_size);
  grid.cols = (size.width + grid.cell_size - 1) / grid.cell_size;
  grid.rows = (size.height + grid.cell_size - 1) / grid.cell_size;
  const int range = disp_max - disp_min + 1;
  // Bitmap of disparities per cell, then dilated over the 8 neighbours.
  std::vector<uint8_t> own(static_cast<size_t>(grid.cols) * grid.rows * range, 0);
  for (const auto& p : points) {
    if (p.u < 0 || p.v < 0 || p.u >= size.width || p.v >= size.height) continue;
    const int cell = (p.v / grid.cell_size) * grid.cols + p.u / grid.cell_size;
    const int d = static_cast<int>(std::lround(p.d));
    for (int k = std::max(disp_min, d - radius); k <= std::min(disp_max, d + radius); ++k)
      own[static_cast<size_t>(cell) * range + (k - disp_min)] = 1;
  }
  grid.cells.resize(static_cast<size_t>(grid.cols) * grid.rows);
  std::vector<uint8_t> merged(range);
  for (int i = 0; i < grid.rows; ++i)
    for (int j = 0; j < grid.cols; ++j) {
      std::fill(merged.begin(), merged.end(), 0);
      for (int ii = std::max(0, i - 1); ii <= std::min(grid.rows - 1, i + 1); ++ii)
        for (int jj = std::max(0, j - 1); jj <= std::min(grid.cols - 1, j + 1); ++jj) {
          const uint8_t* src = &own[(static_cast<size_t>(ii) * grid.cols + jj) * range];
          for (int k = 0; k < range; ++k) merged[k] |= src[k];
        }
      auto& list = grid.cells[i * grid.cols + j];
      for (int k = 0; k < range; ++k)
        if (merged[k]) list.push_back(static_cast<int16_t>(k + disp_min));
    }
  return grid;
}

CandidateGrid FullRangeCandidateGrid(cv::Size size, int cell_size, int disp_min, int disp_max) {
  CandidateGrid grid;
  grid.cell_size = std::max(1, cell_size);
  grid.cols = (size.width + grid.cell_size - 1) / grid.cell_size;
  grid.rows = (size.height + grid.cell_size - 1) / grid.cell_size;
  std::vector<int16_t> all;
  for (int d = disp_min; d <= disp_max; ++d) all.push_back(static_cast<int16_t>(d));
  grid.cells.assign(static_cast<size_t>(grid.cols) * grid.rows, all);
  return grid;
}

void DenseMatchOptions::Check() const {
  ProblemList p("dense matching options");
  p.Require(disp_min >= 0 && disp_max > disp_min, "need 0 <= disp_min < disp_max");
  p.Require(match_texture >= 0, "match_texture must be >= 0");
  p.Require(beta > 0, "beta must be > 0");
  p.Require(gamma > 0, "gamma must be > 0");
  p.Require(sigma > 0, "sigma must be > 0");
  p.Require(plane_radius >= 0, "plane_radius must be >= 0");
  p.ThrowIfAny();
}

cv::Mat1f DenseMatch(const DescriptorImage& ref, const DescriptorImage& other, bool ref_is_left, const PlanePrior& prior,
                     const CandidateGrid& grid, const DenseMatchOptions& o, int threads) {
  o.Check();
  const int w = ref.width(), h = ref.height();
  if (other.width() != w || other.height() != h) throw InputError("dense matching", "descriptor images differ in size");
  if (prior.triangle.rows != h || prior.triangle.cols != w) throw InputError("dense matching", "prior has a wrong size");
  // Prior energy in SAD units, tabulated at 1/16 px of |d - mu|.
  constexpr int kSub = 16;
  const int table_size = kSub * (o.plane_radius + 8) + 1;
  std::vector<int32_t> table(table_size);
  const double norm = std::log(o.gamma + 1.0);
  for (int i = 0; i < table_size; ++i) {
    const double x = double(i) / kSub;
    table[i] = static_cast<int32_t>(std::lround((norm - std::log(o.gamma + std::exp(-x * x / (2 * o.sigma * o.sigma)))) / o.beta));
  }
  const int32_t far_prior = static_cast<int32_t>(std::lround((norm - std::log(o.gamma)) / o.beta));
  auto prior_energy = [&](int d, float mu) -> int32_t {
    const float x = std::abs(d - mu) * kSub;
    return x < table_size - 1 ? table[static_cast<int>(x)] : far_prior;
  };
  const int dir = ref_is_left ? -1 : 1;  // other pixel = u + dir * d
  cv::Mat1f out(h, w, std::numeric_limits<float>::infinity());
  ParallelFor(h, threads, [&](int begin, int end) {
    std::vector<int32_t> sad(o.disp_max - o.disp_min + 2);
    for (int v = begin; v < end; ++v) {
      const int* tri = prior.triangle[v];
      float* dst = out[v];
      for (int u = 0; u < w; ++u) {
        const uint8_t* f = ref.at(u, v);
        if (ref.Texture(u, v) < o.match_texture) continue;
        const int hi_lim = std::min(o.disp_max, ref_is_left ? u : w - 1 - u);
        if (hi_lim < o.disp_min) continue;
        const uint8_t* row_other = other.at(0, v);
        auto sad_at = [&](int d) { return DescriptorSadInline(f, row_other + static_cast<ptrdiff_t>(u + dir * d) * kDescriptorBytes); };
        int32_t best_e = std::numeric_limits<int32_t>::max();
        int best_d = -1;
        int lo = 1, hi = 0;  // plane window, empty by default
        float mu = std::numeric_limits<float>::quiet_NaN();
        const int t = tri[u];
        if (t >= 0) {
          const cv::Vec3f& pl = prior.planes[t];
          mu = pl[0] * u + pl[1] * v + pl[2];
          const int c = static_cast<int>(std::lround(mu));
          lo = std::max(o.disp_min, c - o.plane_radius);
          hi = std::min(hi_lim, c + o.plane_radius);
          if (lo <= hi) {
            DescriptorSadRun(f, row_other + static_cast<ptrdiff_t>(u + dir * lo) * kDescriptorBytes, dir, hi - lo + 1,
                             sad.data());
            for (int d = lo; d <= hi; ++d) {
              const int32_t e = sad[d - lo] + prior_energy(d, mu);
              if (e < best_e) best_e = e, best_d = d;
            }
          }
        }
        const bool has_plane = t >= 0;
        for (int16_t dc : grid.At(u, v)) {
          const int d = dc;
          if (d > hi_lim) break;
          if (d >= lo && d <= hi) continue;
          const int32_t e = sad_at(d) + (has_plane ? prior_energy(d, mu) : 0);
          if (e < best_e) best_e = e, best_d = d;
        }
        if (best_d < 0) continue;
        float result = static_cast<float>(best_d);
        if (o.subpixel && best_d > o.disp_min && best_d < hi_lim) {
          auto energy = [&](int d) { return sad_at(d) + (has_plane ? prior_energy(d, mu) : 0); };
          const int32_t em = energy(best_d - 1), ep = energy(best_d + 1);
          const int32_t denom = std::max(em, ep) - best_e;
          // V-shaped fit (suits SAD costs); only at a strict local minimum.
          if (denom > 0 && em >= best_e && ep >= best_e)
            result += 0.5f * static_cast<float>(em - ep) / static_cast<float>(denom);
        }
        dst[u] = result;
      }
    }
  }, 4);
  return out;
}

}  // namespace vitrine::stereo
