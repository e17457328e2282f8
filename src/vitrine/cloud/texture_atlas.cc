#include "vitrine/cloud/texture_atlas.h"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <bit>
#include <climits>
#include <cmath>
#include <limits>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "vitrine/core/error.h"
#include "vitrine/core/parallel.h"
#include "vitrine/core/progress.h"

namespace vitrine::cloud {
namespace {

constexpr int kMaxCandidates = 6;  // best views kept per triangle for the smoothing
constexpr double kNear = 1e-3;     // metres: vertices closer to the camera plane are not projected
// Fallback patch: 2x2 texels with the corners A, B, C at texel centres. Bilinear sampling inside
// the triangle reads only these, so no padding: only distant mip levels mix neighbouring patches.
constexpr int kPatch = 2;
constexpr float kInf = std::numeric_limits<float>::infinity();

struct Candidate {
  int view = -1;
  float score = 0;
  Eigen::Vector3f rgb{0, 0, 0};  // mean colour of the triangle's visibility samples in the view
};

// The best views of a triangle, by score (descending; equal scores keep the earlier view first).
struct Candidates {
  std::array<Candidate, kMaxCandidates> c;
  int count = 0;
  void Add(int view, float score, const Eigen::Vector3f& rgb) {
    int pos = count;
    while (pos > 0 && c[pos - 1].score < score) --pos;
    if (pos >= kMaxCandidates) return;
    for (int k = std::min(count, kMaxCandidates - 1); k > pos; --k) c[k] = c[k - 1];
    c[pos] = {view, score, rgb};
    count = std::min(count + 1, kMaxCandidates);
  }
};

// camera_from_world and intrinsics of one view, in float (visibility) and double (UVs).
struct ViewGeometry {
  Eigen::Matrix3d r;
  Eigen::Vector3d t;
  double fx, fy, cx, cy;
  int w, h;
  explicit ViewGeometry(const TextureView& v)
      : r(v.world_from_camera.linear().transpose()),
        t(-r * v.world_from_camera.translation()),
        fx(v.camera.fx), fy(v.camera.fy), cx(v.camera.cx), cy(v.camera.cy), w(v.camera.width), h(v.camera.height) {}
  Eigen::Vector3d Cam(const Eigen::Vector3f& p) const { return r * p.cast<double>() + t; }
  Eigen::Vector2d Pix(const Eigen::Vector3d& q) const { return {fx * q.x() / q.z() + cx, fy * q.y() / q.z() + cy}; }
  bool Inside(const Eigen::Vector2d& p) const { return p.x() >= 0 && p.y() >= 0 && p.x() <= w - 1 && p.y() <= h - 1; }
};

void CheckViews(const std::vector<TextureView>& views) {
  if (views.empty()) throw InputError("texture views", "none given: need at least one posed colour frame");
  for (std::size_t i = 0; i < views.size(); ++i) {
    const TextureView& v = views[i];
    const std::string name = fmt::format("texture view {}", i);
    const PinholeCamera& c = v.camera;
    if (v.color.empty()) throw InputError(name, "colour image is empty");
    if (v.color.type() != CV_8UC3) throw InputError(name, "colour image must be 8-bit BGR (3 channels)");
    if (!(c.fx > 0 && c.fy > 0 && std::isfinite(c.fx) && std::isfinite(c.fy) && std::isfinite(c.cx) &&
          std::isfinite(c.cy) && c.width > 0 && c.height > 0)) {
      throw InputError(name, "camera needs finite positive focal lengths and a size");
    }
    if (v.color.cols != c.width || v.color.rows != c.height) {
      throw InputError(name, fmt::format("colour image is {}x{} but the camera is {}x{}", v.color.cols, v.color.rows,
                                         c.width, c.height));
    }
    if (!v.depth.empty() && (v.depth.type() != CV_32FC1 || v.depth.size() != v.color.size())) {
      throw InputError(name, fmt::format("depth must be CV_32F metres of the colour image's size {}x{} (got {}x{}, "
                                         "type {})", c.width, c.height, v.depth.cols, v.depth.rows, v.depth.type()));
    }
    if (!v.mask.empty() && (v.mask.type() != CV_8UC1 || v.mask.size() != v.color.size())) {
      throw InputError(name, fmt::format("mask must be 8-bit, one channel, {}x{}", c.width, c.height));
    }
    if (!v.world_from_camera.matrix().allFinite()) throw InputError(name, "pose (world_from_camera) is not finite");
    const Eigen::Matrix3d r = v.world_from_camera.linear();
    if ((r.transpose() * r - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() > 1e-4 || r.determinant() <= 0) {
      throw InputError(name, "pose rotation is not a rotation (orthonormal, determinant +1)");
    }
  }
}

// Nearest surface of the mesh per pixel (z along the optical axis, +inf where none).
// Rows are cut into bands rasterised in parallel: min() makes the result order-independent.
cv::Mat RenderZBuffer(const std::vector<Eigen::Vector3f>& cam, const TriangleMesh& mesh, const ViewGeometry& g,
                      int threads) {
  cv::Mat z(g.h, g.w, CV_32F, cv::Scalar(kInf));
  std::vector<Eigen::Vector3f> scr(cam.size());  // pixel x, y and 1/z (z <= near: 1/z = 0 marks "skip")
  for (std::size_t i = 0; i < cam.size(); ++i) {
    const Eigen::Vector3f& q = cam[i];
    scr[i] = q.z() > kNear ? Eigen::Vector3f(static_cast<float>(g.fx * q.x() / q.z() + g.cx),
                                             static_cast<float>(g.fy * q.y() / q.z() + g.cy), 1.0f / q.z())
                           : Eigen::Vector3f(0, 0, 0);
  }
  const int bands = std::min(g.h, 4 * ResolveThreadCount(threads));
  ParallelFor(bands, threads, [&](int b0, int b1) {
    const int row0 = g.h * b0 / bands, row1 = g.h * b1 / bands;  // [row0, row1)
    for (const auto& t : mesh.triangles) {
      const Eigen::Vector3f &a = scr[t[0]], &b = scr[t[1]], &c = scr[t[2]];
      if (a.z() == 0 || b.z() == 0 || c.z() == 0) continue;  // crosses the camera plane: no clipping
      const int y0 = std::max(row0, static_cast<int>(std::ceil(std::min({a.y(), b.y(), c.y()}))));
      const int y1 = std::min(row1 - 1, static_cast<int>(std::floor(std::max({a.y(), b.y(), c.y()}))));
      if (y0 > y1) continue;
      const int x0 = std::max(0, static_cast<int>(std::ceil(std::min({a.x(), b.x(), c.x()}))));
      const int x1 = std::min(g.w - 1, static_cast<int>(std::floor(std::max({a.x(), b.x(), c.x()}))));
      if (x0 > x1) continue;
      const float area = (b.x() - a.x()) * (c.y() - a.y()) - (b.y() - a.y()) * (c.x() - a.x());
      if (std::abs(area) < 1e-12f) continue;
      const float eps = -1e-4f;  // pixel centres on a shared edge belong to both triangles (no cracks)
      for (int y = y0; y <= y1; ++y) {
        float* row = z.ptr<float>(y);
        for (int x = x0; x <= x1; ++x) {
          const float w0 = ((b.x() - x) * (c.y() - y) - (b.y() - y) * (c.x() - x)) / area;
          const float w1 = ((c.x() - x) * (a.y() - y) - (c.y() - y) * (a.x() - x)) / area;
          const float w2 = 1.0f - w0 - w1;
          if (w0 < eps || w1 < eps || w2 < eps) continue;
          const float depth = 1.0f / (w0 * a.z() + w1 * b.z() + w2 * c.z());
          row[x] = std::min(row[x], depth);
        }
      }
    }
  }, 1);
  return z;
}

// Min filter: an occluder covers its neighbourhood too (colour/depth misregistration at edges).
cv::Mat Widen(const cv::Mat& m, int radius) {
  if (radius <= 0 || m.empty()) return m;
  cv::Mat out;
  cv::erode(m, out, cv::getStructuringElement(cv::MORPH_RECT, cv::Size(2 * radius + 1, 2 * radius + 1)));
  return out;
}

// Scores of every triangle that view `vi` sees fully, added to `cands`.
void ScoreView(const TriangleMesh& mesh, const TextureView& view, int vi, const TextureAtlasOptions& o,
               std::vector<Candidates>& cands) {
  const ViewGeometry g(view);
  std::vector<Eigen::Vector3f> cam(mesh.vertices.size());
  ParallelFor(static_cast<int>(cam.size()), o.threads, [&](int b, int e) {
    for (int i = b; i < e; ++i) cam[i] = g.Cam(mesh.vertices[i]).cast<float>();
  }, 4096);
  const cv::Mat zbuf = Widen(RenderZBuffer(cam, mesh, g, o.threads), o.occlusion_margin_px);
  cv::Mat depth;
  if (!view.depth.empty()) {
    depth = view.depth.clone();
    depth.forEach<float>([](float& d, const int*) {
      if (!(d > 0) || !std::isfinite(d)) d = kInf;
    });
    depth = Widen(depth, o.occlusion_margin_px);
  }
  const cv::Mat mask = Widen(view.mask, o.occlusion_margin_px);
  const float min_cos = static_cast<float>(o.min_cos);
  const int n = static_cast<int>(mesh.triangles.size());
  ParallelFor(n, o.threads, [&](int b, int e) {
    for (int ti = b; ti < e; ++ti) {
      const auto& t = mesh.triangles[ti];
      const Eigen::Vector3f &a = cam[t[0]], &bq = cam[t[1]], &c = cam[t[2]];
      if (a.z() <= kNear || bq.z() <= kNear || c.z() <= kNear) continue;
      const Eigen::Vector2d pa = g.Pix(a.cast<double>()), pb = g.Pix(bq.cast<double>()), pc = g.Pix(c.cast<double>());
      if (!g.Inside(pa) || !g.Inside(pb) || !g.Inside(pc)) continue;
      const Eigen::Vector3f normal = (bq - a).cross(c - a);  // outward for counter-clockwise triangles
      const Eigen::Vector3f centroid = (a + bq + c) / 3.0f;
      const float nn = normal.norm(), cn = centroid.norm();
      if (!(nn > 0) || !(cn > 0)) continue;
      const float cos_angle = -normal.dot(centroid) / (nn * cn);
      if (!(cos_angle >= min_cos)) continue;
      const double area_px = 0.5 * std::abs((pb - pa).x() * (pc - pa).y() - (pb - pa).y() * (pc - pa).x());
      if (!(area_px > 0)) continue;
      // Visibility samples on a barycentric grid (pulled towards the centroid) plus the centroid.
      const double edge = std::max({(pb - pa).norm(), (pc - pb).norm(), (pa - pc).norm()});
      const int sub = std::clamp(static_cast<int>(std::ceil(edge / o.sample_spacing_px)), 1, 32);
      int samples = 0, occluded = 0;
      Eigen::Vector3f rgb_sum(0, 0, 0);  // colour of the unoccluded samples
      // The widened maps hold the surface's own depth up to `margin` pixels away: on an oblique
      // surface that is closer by about margin * (z / f) * tan(angle), which must not count.
      const float tan_angle = std::sqrt(std::max(0.0f, 1.0f - cos_angle * cos_angle)) / cos_angle;
      const float slope = static_cast<float>(o.occlusion_margin_px / std::min(g.fx, g.fy)) * tan_angle;
      auto test = [&](float w0, float w1) {
        const float w2 = 1.0f - w0 - w1;
        const Eigen::Vector3f p = w0 * a + w1 * bq + w2 * c;
        const int x = std::clamp(static_cast<int>(std::lround(g.fx * p.x() / p.z() + g.cx)), 0, g.w - 1);
        const int y = std::clamp(static_cast<int>(std::lround(g.fy * p.y() / p.z() + g.cy)), 0, g.h - 1);
        const float limit =
            p.z() - static_cast<float>(o.depth_tolerance + o.relative_depth_tolerance * p.z()) - slope * p.z();
        ++samples;
        if (zbuf.at<float>(y, x) < limit || (!depth.empty() && depth.at<float>(y, x) < limit) ||
            (!mask.empty() && mask.at<std::uint8_t>(y, x) == 0)) {
          ++occluded;
        } else {
          const cv::Vec3b& bgr = view.color.at<cv::Vec3b>(y, x);
          rgb_sum += Eigen::Vector3f(bgr[2], bgr[1], bgr[0]);
        }
      };
      const float third = 1.0f / 3.0f, shrink = 0.9f;
      for (int i = 0; i <= sub; ++i) {
        for (int j = 0; i + j <= sub; ++j) {
          const float w0 = static_cast<float>(i) / sub, w1 = static_cast<float>(j) / sub;
          test(third + shrink * (w0 - third), third + shrink * (w1 - third));
        }
      }
      test(third, third);
      if (occluded > samples / 10) continue;  // allow a few noisy depth samples on large triangles
      cands[ti].Add(vi, static_cast<float>(area_px * cos_angle), rgb_sum / static_cast<float>(samples - occluded));
    }
  }, 256);
}

// Triangles sharing an edge (CSR). Deterministic: edges are sorted by (vertex pair, triangle).
struct Adjacency {
  std::vector<std::uint32_t> offsets, neighbours;
  template <typename F>
  void ForEach(std::size_t t, F&& f) const {
    for (std::uint32_t k = offsets[t]; k < offsets[t + 1]; ++k) f(neighbours[k]);
  }
};

Adjacency EdgeAdjacency(const TriangleMesh& mesh) {
  const std::size_t n = mesh.triangles.size();
  std::vector<std::pair<std::uint64_t, std::uint32_t>> edges;
  edges.reserve(3 * n);
  for (std::size_t t = 0; t < n; ++t) {
    const auto& tri = mesh.triangles[t];
    for (int k = 0; k < 3; ++k) {
      const std::uint64_t a = tri[k], b = tri[(k + 1) % 3];
      if (a == b) continue;
      edges.emplace_back(std::min(a, b) << 32 | std::max(a, b), static_cast<std::uint32_t>(t));
    }
  }
  std::sort(edges.begin(), edges.end());
  Adjacency adj;
  adj.offsets.assign(n + 1, 0);
  auto for_pairs = [&](auto&& f) {
    for (std::size_t g0 = 0, g1; g0 < edges.size(); g0 = g1) {
      for (g1 = g0 + 1; g1 < edges.size() && edges[g1].first == edges[g0].first; ++g1) {
      }
      for (std::size_t i = g0; i < g1; ++i) {
        for (std::size_t j = g0; j < g1; ++j) {
          if (edges[i].second != edges[j].second) f(edges[i].second, edges[j].second);
        }
      }
    }
  };
  for_pairs([&](std::uint32_t a, std::uint32_t) { ++adj.offsets[a + 1]; });
  for (std::size_t t = 0; t < n; ++t) adj.offsets[t + 1] += adj.offsets[t];
  adj.neighbours.resize(adj.offsets[n]);
  std::vector<std::uint32_t> fill(adj.offsets.begin(), adj.offsets.end() - 1);
  for_pairs([&](std::uint32_t a, std::uint32_t b) { adj.neighbours[fill[a]++] = b; });
  return adj;
}

// Iterated conditional modes over the candidate views (sequential: deterministic, and
// each pass sees the changes already made).
std::vector<int> SmoothLabels(const std::vector<Candidates>& cands, const Adjacency& adj, const TextureAtlasOptions& o) {
  std::vector<int> label(cands.size(), -1);
  for (std::size_t t = 0; t < cands.size(); ++t) {
    if (cands[t].count > 0) label[t] = cands[t].c[0].view;
  }
  if (o.smoothing <= 0) return label;
  for (int pass = 0; pass < o.smoothing_passes; ++pass) {
    std::size_t changed = 0;
    for (std::size_t t = 0; t < cands.size(); ++t) {
      const Candidates& cd = cands[t];
      if (cd.count < 2) continue;
      auto energy = [&](int k) {
        double e = 1.0 - static_cast<double>(cd.c[k].score) / cd.c[0].score;
        adj.ForEach(t, [&](std::uint32_t nb) { e += label[nb] != cd.c[k].view ? o.smoothing : 0.0; });
        return e;
      };
      int best = 0;
      for (int k = 0; k < cd.count; ++k) {
        if (cd.c[k].view == label[t]) best = k;
      }
      double best_e = energy(best);
      for (int k = 0; k < cd.count; ++k) {
        const double e = energy(k);
        if (e < best_e - 1e-9) {
          best_e = e;
          best = k;
        }
      }
      if (cd.c[best].view != label[t]) {
        label[t] = cd.c[best].view;
        ++changed;
      }
    }
    if (changed == 0) break;
  }
  return label;
}

struct Chart {
  int view = -1;
  std::uint32_t first = 0, end = 0;                // range in the chart triangle order
  double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;  // projected bounds (pixel centres)
  int sx0 = 0, sy0 = 0, sw = 0, sh = 0;            // source rectangle (with padding)
  int w = 0, h = 0;                                // atlas rectangle
  int ax = 0, ay = 0;                              // its place in the atlas
  double kx = 1, ky = 1;                           // atlas texels per source pixel
};

void SizeChart(Chart& c, double scale, int padding) {
  const int m = static_cast<int>(std::ceil(padding / scale - 1e-9));
  c.sx0 = static_cast<int>(std::floor(c.x0)) - m;
  c.sy0 = static_cast<int>(std::floor(c.y0)) - m;
  c.sw = static_cast<int>(std::ceil(c.x1)) + m - c.sx0 + 1;
  c.sh = static_cast<int>(std::ceil(c.y1)) + m - c.sy0 + 1;
  c.w = std::max(1, static_cast<int>(std::lround(c.sw * scale)));
  c.h = std::max(1, static_cast<int>(std::lround(c.sh * scale)));
  c.kx = static_cast<double>(c.w) / c.sw;
  c.ky = static_cast<double>(c.h) / c.sh;
}

// Skyline bottom-left packing into `width` columns; false when a rectangle does not fit
// under `max_height`. Larger rectangles first (height, then width, then index: deterministic).
bool PackSkyline(const std::vector<cv::Size>& sizes, int width, int max_height, std::vector<cv::Point>* pos,
                 cv::Size* used) {
  std::vector<std::size_t> order(sizes.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
    if (sizes[a].height != sizes[b].height) return sizes[a].height > sizes[b].height;
    if (sizes[a].width != sizes[b].width) return sizes[a].width > sizes[b].width;
    return a < b;
  });
  struct Segment {
    int x, y, w;
  };
  std::vector<Segment> sky{{0, 0, width}};
  pos->assign(sizes.size(), {0, 0});
  *used = {0, 0};
  for (std::size_t i : order) {
    const int rw = sizes[i].width, rh = sizes[i].height;
    if (rw > width || rh > max_height) return false;
    int best_y = INT_MAX, best_x = INT_MAX;
    std::size_t best_k = 0;
    for (std::size_t k = 0; k < sky.size() && sky[k].x + rw <= width; ++k) {
      int y = 0;
      for (std::size_t j = k; j < sky.size() && sky[j].x < sky[k].x + rw; ++j) y = std::max(y, sky[j].y);
      if (y + rh <= max_height && y < best_y) {
        best_y = y;
        best_x = sky[k].x;
        best_k = k;
      }
    }
    if (best_y == INT_MAX) return false;
    (*pos)[i] = {best_x, best_y};
    used->width = std::max(used->width, best_x + rw);
    used->height = std::max(used->height, best_y + rh);
    const int end = best_x + rw;
    std::size_t k = best_k;
    while (k < sky.size() && sky[k].x < end) {
      const int seg_end = sky[k].x + sky[k].w;
      if (seg_end <= end) {
        sky.erase(sky.begin() + static_cast<std::ptrdiff_t>(k));
      } else {
        sky[k].w = seg_end - end;
        sky[k].x = end;
        break;
      }
    }
    sky.insert(sky.begin() + static_cast<std::ptrdiff_t>(best_k), Segment{best_x, best_y + rh, rw});
    // Merge neighbours of equal height (fewer, wider segments).
    for (std::size_t j = 0; j + 1 < sky.size();) {
      if (sky[j].y == sky[j + 1].y) {
        sky[j].w += sky[j + 1].w;
        sky.erase(sky.begin() + static_cast<std::ptrdiff_t>(j + 1));
      } else {
        ++j;
      }
    }
  }
  return true;
}

int RoundUp4(int v) { return (v + 3) & ~3; }

cv::Vec3b ToBgr(const Eigen::Vector3f& rgb) {
  auto c = [](float v) { return static_cast<std::uint8_t>(std::clamp(std::lround(v), 0L, 255L)); };
  return {c(rgb.z()), c(rgb.y()), c(rgb.x())};
}

}  // namespace

void TextureAtlasOptions::Check() const {
  ProblemList p("texture atlas options");
  p.Require(max_atlas_size >= 64 && max_atlas_size <= 32768, "max_atlas_size must be in [64, 32768]");
  p.Require(!power_of_two || (max_atlas_size & (max_atlas_size - 1)) == 0, "power_of_two needs a power-of-two max_atlas_size");
  p.Require(padding >= 1 && padding <= 64, "padding must be in [1, 64] texels");
  p.Require(texel_scale > 0 && texel_scale <= 16 && std::isfinite(texel_scale), "texel_scale must be in (0, 16]");
  p.Require(min_cos > 0 && min_cos <= 1, "min_cos must be in (0, 1]");
  p.Require(depth_tolerance > 0 && std::isfinite(depth_tolerance), "depth_tolerance must be > 0");
  p.Require(relative_depth_tolerance >= 0 && relative_depth_tolerance < 1, "relative_depth_tolerance must be in [0, 1)");
  p.Require(occlusion_margin_px >= 0 && occlusion_margin_px <= 16, "occlusion_margin_px must be in [0, 16]");
  p.Require(sample_spacing_px >= 0.5 && std::isfinite(sample_spacing_px), "sample_spacing_px must be >= 0.5");
  p.Require(smoothing >= 0 && std::isfinite(smoothing), "smoothing must be >= 0");
  p.Require(smoothing_passes >= 0 && smoothing_passes <= 100, "smoothing_passes must be in [0, 100]");
  p.Require(exposure_gain_sigma > 0 && std::isfinite(exposure_gain_sigma), "exposure_gain_sigma must be > 0");
  p.ThrowIfAny();
}

void TexturedMesh::Check(const std::string& what) const {
  mesh.Check(what);
  if (mesh.triangles.empty()) throw InputError(what, "no triangles");
  if (uvs.size() != mesh.vertices.size()) {
    throw InputError(what, fmt::format("{} texture coordinates for {} vertices", uvs.size(), mesh.vertices.size()));
  }
  for (const auto& uv : uvs) {
    if (!uv.allFinite()) throw InputError(what, "non-finite texture coordinate");
  }
  if (atlas.empty() || atlas.type() != CV_8UC3) throw InputError(what, "texture atlas must be a non-empty 8-bit BGR image");
  if (!source_vertices.empty() && source_vertices.size() != mesh.vertices.size()) {
    throw InputError(what, "source_vertices must be empty or one per vertex");
  }
  if (!triangle_views.empty() && triangle_views.size() != mesh.triangles.size()) {
    throw InputError(what, "triangle_views must be empty or one per triangle");
  }
}

std::vector<std::uint32_t> TexturedMesh::MergedVertexIndex(std::vector<std::uint32_t>* first) const {
  const std::size_t n = mesh.vertices.size();
  std::vector<std::uint32_t> index(n);
  first->clear();
  if (source_vertices.size() != n) {
    for (std::size_t i = 0; i < n; ++i) index[i] = static_cast<std::uint32_t>(i);
    first->assign(index.begin(), index.end());
    return index;
  }
  const std::uint32_t max_source = n ? *std::max_element(source_vertices.begin(), source_vertices.end()) : 0;
  std::vector<std::uint32_t> slot(static_cast<std::size_t>(max_source) + 1, UINT32_MAX);
  for (std::size_t i = 0; i < n; ++i) {
    std::uint32_t& s = slot[source_vertices[i]];
    if (s == UINT32_MAX) {
      s = static_cast<std::uint32_t>(first->size());
      first->push_back(static_cast<std::uint32_t>(i));
    }
    index[i] = s;
  }
  return index;
}

Eigen::Vector3f SampleTexture(const cv::Mat& bgr, const Eigen::Vector2f& uv) {
  const float x = uv.x() * bgr.cols - 0.5f, y = uv.y() * bgr.rows - 0.5f;
  const float fx0 = std::floor(x), fy0 = std::floor(y);
  const float ax = x - fx0, ay = y - fy0;
  auto clampi = [](float v, int hi) { return std::clamp(static_cast<int>(v), 0, hi); };
  const int x0 = clampi(fx0, bgr.cols - 1), x1 = clampi(fx0 + 1, bgr.cols - 1);
  const int y0 = clampi(fy0, bgr.rows - 1), y1 = clampi(fy0 + 1, bgr.rows - 1);
  auto px = [&](int yy, int xx) {
    const cv::Vec3b& p = bgr.at<cv::Vec3b>(yy, xx);
    return Eigen::Vector3f(p[2], p[1], p[0]);
  };
  return (1 - ay) * ((1 - ax) * px(y0, x0) + ax * px(y0, x1)) + ay * ((1 - ax) * px(y1, x0) + ax * px(y1, x1));
}

std::vector<std::uint8_t> EncodeAtlasPng(const cv::Mat& atlas) {
  if (atlas.empty() || atlas.type() != CV_8UC3) throw InputError("texture atlas", "must be a non-empty 8-bit BGR image");
  std::vector<std::uint8_t> png;
  // Level 6: the atlas is written once and downloaded often.
  if (!cv::imencode(".png", atlas, png, {cv::IMWRITE_PNG_COMPRESSION, 6})) {
    throw InputError("texture atlas", "PNG encoding failed");
  }
  return png;
}

fs::path AtlasImagePath(const fs::path& mesh_path) {
  return mesh_path.parent_path() / (mesh_path.stem().string() + "_texture.png");
}

namespace {

// Exposure levelling (gain compensation, as for panoramas: Brown & Lowe 2007): per view
// and channel a gain g_v such that a triangle seen by views i and j looks alike,
// g_i I_i = g_j I_j, with a weak prior g = 1 that keeps the overall exposure. Least squares
// over every pair of candidate views of every triangle, iteratively reweighted (Huber)
// so that pairs disagreeing for other reasons (specular highlights, misregistration,
// occluders missed) do not drag the gains. Pairs are weighted by the smaller score's
// share (small, grazing views say less).
std::vector<Eigen::Vector3d> ExposureGains(const std::vector<Candidates>& cands, int views, double sigma_gain,
                                           double huber_grey) {
  std::vector<Eigen::Vector3d> gains(views, Eigen::Vector3d::Ones());
  if (views < 2) return gains;
  constexpr double kSigmaNoise = 10;  // grey levels
  for (int ch = 0; ch < 3; ++ch) {
    Eigen::VectorXd g = Eigen::VectorXd::Ones(views);
    for (int iteration = 0; iteration < 4; ++iteration) {
      Eigen::MatrixXd A = Eigen::MatrixXd::Zero(views, views);
      Eigen::VectorXd b = Eigen::VectorXd::Zero(views);
      for (const Candidates& c : cands) {  // every pair of views of every triangle
        for (int k = 0; k < c.count; ++k) {
          for (int l = k + 1; l < c.count; ++l) {
            const int i = c.c[k].view, j = c.c[l].view;
            const double ai = c.c[k].rgb[ch], aj = c.c[l].rgb[ch];
            const double share = std::min(c.c[k].score, c.c[l].score) / std::max(1e-9f, std::max(c.c[k].score, c.c[l].score));
            const double r = std::abs(g[i] * ai - g[j] * aj);
            const double w = share * (r > huber_grey ? huber_grey / r : 1.0) / (kSigmaNoise * kSigmaNoise);
            A(i, i) += w * ai * ai;
            A(j, j) += w * aj * aj;
            A(i, j) -= w * ai * aj;
            A(j, i) -= w * ai * aj;
          }
        }
      }
      // The prior weighs about as much as one pair: it fixes the overall level (the data
      // only say how views relate) and the gains of views that share nothing with others.
      for (int v = 0; v < views; ++v) {
        const double w = 1.0 / (sigma_gain * sigma_gain);
        A(v, v) += w;
        b[v] += w;
      }
      g = A.ldlt().solve(b);
    }
    // The data fix only ratios: the overall level is set so that the gains' geometric
    // mean is 1 (the views' average exposure is kept; the prior alone would favour
    // darker results).
    double log_sum = 0;
    for (int v = 0; v < views; ++v) {
      if (!(std::isfinite(g[v]) && g[v] > 0)) g[v] = 1.0;
      log_sum += std::log(g[v]);
    }
    const double level = std::exp(-log_sum / views);
    for (int v = 0; v < views; ++v) gains[v][ch] = g[v] * level;
  }
  return gains;
}

}  // namespace

TexturedMesh BuildTextureAtlas(const TriangleMesh& mesh, const std::vector<TextureView>& views,
                               const TextureAtlasOptions& options) {
  const TextureAtlasOptions& o = options;
  o.Check();
  if (mesh.triangles.empty()) throw InputError("mesh", "no triangles: nothing to texture");
  mesh.Check("mesh");
  CheckViews(views);
  const std::size_t nt = mesh.triangles.size();
  if (nt > 0x7FFFFFFFull) throw InputError("mesh", "too many triangles");

  // 1. Candidate views per triangle.
  std::vector<Candidates> cands(nt);
  {
    Progress progress("texture atlas: visibility", views.size());
    for (std::size_t v = 0; v < views.size(); ++v) {
      ScoreView(mesh, views[v], static_cast<int>(v), o, cands);
      progress.Advance();
    }
  }

  // 2. Smoothed labels, 3. charts = edge-connected triangles with the same view.
  const Adjacency adj = EdgeAdjacency(mesh);
  const std::vector<int> label = SmoothLabels(cands, adj, o);
  std::vector<int> chart_of(nt, -1);
  std::vector<std::uint32_t> order;  // triangles chart by chart
  order.reserve(nt);
  std::vector<Chart> charts;
  for (std::size_t t = 0; t < nt; ++t) {
    if (label[t] < 0 || chart_of[t] >= 0) continue;
    Chart c;
    c.view = label[t];
    c.first = static_cast<std::uint32_t>(order.size());
    const int id = static_cast<int>(charts.size());
    chart_of[t] = id;
    order.push_back(static_cast<std::uint32_t>(t));
    for (std::size_t i = c.first; i < order.size(); ++i) {
      adj.ForEach(order[i], [&](std::uint32_t nb) {
        if (chart_of[nb] < 0 && label[nb] == c.view) {
          chart_of[nb] = id;
          order.push_back(nb);
        }
      });
    }
    c.end = static_cast<std::uint32_t>(order.size());
    charts.push_back(c);
  }
  std::vector<ViewGeometry> geometry;
  for (const auto& v : views) geometry.emplace_back(v);
  ParallelFor(static_cast<int>(charts.size()), o.threads, [&](int b, int e) {
    for (int ci = b; ci < e; ++ci) {
      Chart& c = charts[ci];
      const ViewGeometry& g = geometry[c.view];
      for (std::uint32_t i = c.first; i < c.end; ++i) {
        for (std::uint32_t v : mesh.triangles[order[i]]) {
          const Eigen::Vector2d p = g.Pix(g.Cam(mesh.vertices[v]));
          c.x0 = std::min(c.x0, p.x());
          c.y0 = std::min(c.y0, p.y());
          c.x1 = std::max(c.x1, p.x());
          c.y1 = std::max(c.y1, p.y());
        }
      }
    }
  });

  // 4. Fallback patches: one per untextured triangle (its vertex colours), or one shared
  // patch of fallback_color when the mesh has no colours.
  std::vector<std::uint32_t> fallback;  // untextured triangles in order
  for (std::size_t t = 0; t < nt; ++t) {
    if (label[t] < 0) fallback.push_back(static_cast<std::uint32_t>(t));
  }
  const bool vertex_colours = !mesh.colors.empty();
  const std::size_t cells = fallback.empty() ? 0 : (vertex_colours ? fallback.size() : 1);
  const int max_size = o.max_atlas_size;
  const std::size_t max_cols = static_cast<std::size_t>(max_size / kPatch);
  const std::size_t cols = cells ? std::min(max_cols, static_cast<std::size_t>(std::ceil(std::sqrt(double(cells))))) : 0;
  const std::size_t rows = cols ? (cells + cols - 1) / cols : 0;
  if (rows > max_cols) {
    throw InputError("mesh", fmt::format("{} triangles are seen by no view and their colour patches do not fit a {} "
                                         "atlas: raise max_atlas_size or add views", fallback.size(), max_size));
  }
  const cv::Size block(static_cast<int>(cols) * kPatch, static_cast<int>(rows) * kPatch);

  // 5. Size and pack the rectangles, scaling the charts down uniformly until they fit.
  double scale = o.texel_scale;
  std::vector<cv::Size> sizes;
  std::vector<cv::Point> pos;
  cv::Size used;
  const double capacity = static_cast<double>(max_size) * max_size;
  for (int attempt = 0;; ++attempt) {
    if (attempt > 60 || scale < 1e-4) {
      throw InputError("mesh", fmt::format("the {} charts do not fit a {}x{} atlas", charts.size(), max_size, max_size));
    }
    sizes.clear();
    double chart_area = 0;
    for (Chart& c : charts) {
      SizeChart(c, scale, o.padding);
      sizes.emplace_back(c.w, c.h);
      chart_area += static_cast<double>(c.w) * c.h;
    }
    const double block_area = static_cast<double>(block.area());
    if (cells) sizes.push_back(block);
    const double area = chart_area + block_area;
    if (area > capacity * 0.95 && chart_area > 0) {
      const double room = capacity * 0.9 - block_area;
      if (room <= 0) throw InputError("mesh", "the fallback colour patches fill the atlas: raise max_atlas_size");
      scale *= std::min(0.95, std::sqrt(room / chart_area));
      continue;
    }
    int max_w = 0;
    for (const auto& s : sizes) max_w = std::max(max_w, s.width);
    const int width = std::min(max_size, std::max(RoundUp4(max_w), RoundUp4(static_cast<int>(std::ceil(std::sqrt(area * 1.1))))));
    if (PackSkyline(sizes, width, max_size, &pos, &used)) break;
    if (width < max_size && PackSkyline(sizes, max_size, max_size, &pos, &used)) break;
    scale *= 0.93;
  }
  int aw = RoundUp4(std::max(used.width, 4)), ah = RoundUp4(std::max(used.height, 4));
  if (o.power_of_two) {
    aw = static_cast<int>(std::bit_ceil(static_cast<unsigned>(aw)));
    ah = static_cast<int>(std::bit_ceil(static_cast<unsigned>(ah)));
  }
  for (std::size_t c = 0; c < charts.size(); ++c) {
    charts[c].ax = pos[c].x;
    charts[c].ay = pos[c].y;
  }
  const cv::Point block_at = cells ? pos.back() : cv::Point(0, 0);

  // 6. Fill the atlas: each chart's rectangle from its frame (disjoint rectangles: parallel),
  // levelled by its view's gains.
  TexturedMesh out;
  out.stats.view_gains.assign(views.size(), {1.0, 1.0, 1.0});
  if (o.level_exposure) {
    const auto gains = ExposureGains(cands, static_cast<int>(views.size()), o.exposure_gain_sigma, 20.0);
    for (std::size_t v = 0; v < views.size(); ++v) out.stats.view_gains[v] = {gains[v].x(), gains[v].y(), gains[v].z()};
  }
  out.atlas = cv::Mat(ah, aw, CV_8UC3, cv::Scalar(0, 0, 0));
  ParallelFor(static_cast<int>(charts.size()), o.threads, [&](int b, int e) {
    for (int ci = b; ci < e; ++ci) {
      const Chart& c = charts[ci];
      const cv::Mat& img = views[c.view].color;
      const cv::Rect src(c.sx0, c.sy0, c.sw, c.sh);
      const cv::Rect inside = src & cv::Rect(0, 0, img.cols, img.rows);
      cv::Mat patch;
      if (inside == src) {
        patch = img(src);
      } else {  // padding beyond the image border: replicate its edge
        cv::copyMakeBorder(img(inside), patch, inside.y - src.y, src.br().y - inside.br().y, inside.x - src.x,
                           src.br().x - inside.br().x, cv::BORDER_REPLICATE);
      }
      const auto& gain = out.stats.view_gains[c.view];  // RGB
      if (gain != std::array<double, 3>{1.0, 1.0, 1.0}) {
        cv::Mat levelled;
        cv::multiply(patch, cv::Scalar(gain[2], gain[1], gain[0]), levelled);  // BGR, saturating
        patch = levelled;
      }
      cv::Mat dst = out.atlas(cv::Rect(c.ax, c.ay, c.w, c.h));
      if (c.w == c.sw && c.h == c.sh) {
        patch.copyTo(dst);
      } else {
        cv::Mat resized;
        cv::resize(patch, resized, dst.size(), 0, 0, c.w < c.sw ? cv::INTER_AREA : cv::INTER_LINEAR);
        resized.copyTo(dst);
      }
    }
  }, 4);
  auto vertex_rgb = [&](std::uint32_t v) {
    const Rgb& c = mesh.colors[v];
    return Eigen::Vector3f(c.r, c.g, c.b);
  };
  auto cell_origin = [&](std::size_t cell) {
    return cv::Point(block_at.x + static_cast<int>(cell % cols) * kPatch, block_at.y + static_cast<int>(cell / cols) * kPatch);
  };
  if (cells && vertex_colours) {
    // The triangle's linear colour at the 2x2 texel centres (the fourth one extrapolated).
    ParallelFor(static_cast<int>(fallback.size()), o.threads, [&](int b, int e) {
      for (int f = b; f < e; ++f) {
        const auto& t = mesh.triangles[fallback[f]];
        const Eigen::Vector3f ca = vertex_rgb(t[0]), cb = vertex_rgb(t[1]), cc = vertex_rgb(t[2]);
        const cv::Point p = cell_origin(f);
        for (int j = 0; j < kPatch; ++j) {
          for (int i = 0; i < kPatch; ++i) {
            out.atlas.at<cv::Vec3b>(p.y + j, p.x + i) = ToBgr(ca + static_cast<float>(i) * (cb - ca) + static_cast<float>(j) * (cc - ca));
          }
        }
      }
    }, 1024);
  } else if (cells) {
    const Rgb& g = o.fallback_color;
    out.atlas(cv::Rect(block_at.x, block_at.y, kPatch, kPatch)).setTo(cv::Scalar(g.b, g.g, g.r));
  }

  // 7. Output mesh: one vertex per (input vertex, chart), in order of first use.
  const std::size_t nv = mesh.vertices.size();
  std::vector<int> head(nv, -1);
  struct Node {
    std::int64_t group;
    std::uint32_t vertex;
    int next;
  };
  std::vector<Node> nodes;
  nodes.reserve(nv + nv / 2);
  std::vector<std::int64_t> fallback_cell(nt, -1);
  for (std::size_t f = 0; f < fallback.size(); ++f) fallback_cell[fallback[f]] = vertex_colours ? static_cast<std::int64_t>(f) : 0;
  TriangleMesh& om = out.mesh;
  om.triangles.resize(nt);
  const bool has_n = !mesh.normals.empty();
  out.triangle_views.assign(label.begin(), label.end());
  out.stats.triangles_per_view.assign(views.size(), 0);
  double area_all = 0, area_textured = 0;
  for (std::size_t t = 0; t < nt; ++t) {
    const auto& tri = mesh.triangles[t];
    const double area = 0.5 * static_cast<double>(
        (mesh.vertices[tri[1]] - mesh.vertices[tri[0]]).cross(mesh.vertices[tri[2]] - mesh.vertices[tri[0]]).norm());
    area_all += area;
    if (label[t] >= 0) {
      area_textured += area;
      ++out.stats.triangles_per_view[label[t]];
    }
    const std::int64_t group = chart_of[t] >= 0 ? chart_of[t] : static_cast<std::int64_t>(charts.size()) + fallback_cell[t];
    for (int k = 0; k < 3; ++k) {
      const std::uint32_t v = tri[k];
      int node = head[v];
      while (node >= 0 && nodes[node].group != group) node = nodes[node].next;
      if (node < 0) {
        const auto idx = static_cast<std::uint32_t>(om.vertices.size());
        om.vertices.push_back(mesh.vertices[v]);
        if (vertex_colours) om.colors.push_back(mesh.colors[v]);
        if (has_n) om.normals.push_back(mesh.normals[v]);
        out.source_vertices.push_back(v);
        Eigen::Vector2f uv;
        if (chart_of[t] >= 0) {
          const Chart& c = charts[chart_of[t]];
          const ViewGeometry& g = geometry[c.view];
          const Eigen::Vector2d p = g.Pix(g.Cam(mesh.vertices[v]));
          // Texel-edge coordinates: source pixel centre x maps to ax + (x + 0.5 - sx0) * kx.
          uv = Eigen::Vector2f(static_cast<float>((c.ax + (p.x() + 0.5 - c.sx0) * c.kx) / aw),
                               static_cast<float>((c.ay + (p.y() + 0.5 - c.sy0) * c.ky) / ah));
        } else if (vertex_colours) {
          const cv::Point p = cell_origin(static_cast<std::size_t>(fallback_cell[t]));
          const float du = k == 1 ? 1.0f : 0.0f, dv = k == 2 ? 1.0f : 0.0f;
          uv = Eigen::Vector2f((p.x + 0.5f + du) / aw, (p.y + 0.5f + dv) / ah);
        } else {
          uv = Eigen::Vector2f((block_at.x + 0.5f * kPatch) / aw, (block_at.y + 0.5f * kPatch) / ah);
        }
        out.uvs.push_back(uv);
        nodes.push_back({group, idx, head[v]});
        node = static_cast<int>(nodes.size()) - 1;
        head[v] = node;
      }
      om.triangles[t][k] = nodes[node].vertex;
    }
  }

  TextureAtlasStats& st = out.stats;
  st.charts = static_cast<int>(charts.size());
  st.fallback_triangles = fallback.size();
  st.textured_triangles = nt - fallback.size();
  st.textured_fraction = area_all > 0 ? area_textured / area_all : static_cast<double>(st.textured_triangles) / nt;
  st.texel_scale = scale;
  double rect_area = 0;
  for (const Chart& c : charts) rect_area += static_cast<double>(c.w) * c.h;
  st.atlas_fill = rect_area / (static_cast<double>(aw) * ah);
  return out;
}

}  // namespace vitrine::cloud
