#include "vitrine/stereo/disparity_filters.h"

#include <algorithm>
#include <cmath>
#include <utility>
#include <vector>

#include "vitrine/core/error.h"
#include "vitrine/core/parallel.h"

namespace vitrine::stereo {
namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();
inline bool Valid(float d) { return std::isfinite(d); }

void RequireGuide(const cv::Mat1f& disparity, const cv::Mat& gray, const char* what) {
  if (gray.type() != CV_8UC1 || gray.size() != disparity.size())
    throw InputError(what, "guide image must be 8-bit grey with the disparity map's size");
}

}  // namespace

int RemoveSmallSegments(cv::Mat1f& disparity, int min_size, float similarity) {
  if (min_size <= 1) return 0;
  const int w = disparity.cols, h = disparity.rows;
  std::vector<uint8_t> visited(static_cast<size_t>(w) * h, 0);
  std::vector<int> segment, stack;
  int removed = 0;
  for (int start = 0; start < w * h; ++start) {
    if (visited[start] || !Valid(disparity(start / w, start % w))) continue;
    segment.clear();
    stack.assign(1, start);
    visited[start] = 1;
    while (!stack.empty()) {
      const int p = stack.back();
      stack.pop_back();
      segment.push_back(p);
      const int y = p / w, x = p % w;
      const float d = disparity(y, x);
      const int nb[4][2] = {{x - 1, y}, {x + 1, y}, {x, y - 1}, {x, y + 1}};
      for (const auto& n : nb) {
        if (n[0] < 0 || n[1] < 0 || n[0] >= w || n[1] >= h) continue;
        const int q = n[1] * w + n[0];
        if (visited[q]) continue;
        const float e = disparity(n[1], n[0]);
        if (Valid(e) && std::abs(e - d) <= similarity) {
          visited[q] = 1;
          stack.push_back(q);
        }
      }
    }
    if (static_cast<int>(segment.size()) < min_size) {
      for (int p : segment) disparity(p / w, p % w) = kInf;
      removed += static_cast<int>(segment.size());
    }
  }
  return removed;
}

int LeftRightCheck(cv::Mat1f& left, cv::Mat1f& right, float threshold) {
  if (left.size() != right.size()) throw InputError("left/right check", "left and right maps differ in size");
  const cv::Mat1f l0 = left.clone(), r0 = right.clone();
  const int w = left.cols;
  int removed = 0;
  for (int v = 0; v < left.rows; ++v) {
    for (int u = 0; u < w; ++u) {
      const float d = l0(v, u);
      if (Valid(d)) {
        const int ur = static_cast<int>(std::floor(u - d + 0.5f));
        if (ur < 0 || ur >= w || !Valid(r0(v, ur)) || std::abs(r0(v, ur) - d) > threshold) {
          left(v, u) = kInf;
          ++removed;
        }
      }
      const float e = r0(v, u);
      if (Valid(e)) {
        const int ul = static_cast<int>(std::floor(u + e + 0.5f));
        if (ul < 0 || ul >= w || !Valid(l0(v, ul)) || std::abs(l0(v, ul) - e) > threshold) {
          right(v, u) = kInf;
          ++removed;
        }
      }
    }
  }
  return removed;
}

void AdaptiveMeanFilter(cv::Mat1f& disparity, const cv::Mat& gray, int radius, double sigma_intensity, float max_diff,
                        int threads) {
  RequireGuide(disparity, gray, "adaptive mean filter");
  if (radius <= 0) return;
  float lut[256];
  for (int i = 0; i < 256; ++i) lut[i] = static_cast<float>(std::exp(-i / std::max(1e-6, sigma_intensity)));
  const int w = disparity.cols, h = disparity.rows;
  // Pass 1: horizontal, pass 2: vertical on the result.
  for (int pass = 0; pass < 2; ++pass) {
    const cv::Mat1f src = disparity.clone();
    const int dx = pass == 0 ? 1 : 0, dy = 1 - dx;
    ParallelFor(h, threads, [&](int begin, int end) {
      for (int v = begin; v < end; ++v) {
        const uint8_t* g = gray.ptr<uint8_t>(v);
        for (int u = 0; u < w; ++u) {
          const float d = src(v, u);
          if (!Valid(d)) continue;
          float sum = d, wsum = 1;
          for (int k = -radius; k <= radius; ++k) {
            if (k == 0) continue;
            const int x = u + k * dx, y = v + k * dy;
            if (x < 0 || y < 0 || x >= w || y >= h) continue;
            const float e = src(y, x);
            if (!Valid(e) || std::abs(e - d) > max_diff) continue;
            const float wt = lut[std::abs(int(gray.at<uint8_t>(y, x)) - int(g[u]))];
            sum += wt * e;
            wsum += wt;
          }
          disparity(v, u) = sum / wsum;
        }
      }
    }, 4);
  }
}

void MedianFilterValid(cv::Mat1f& disparity, int radius, int threads) {
  if (radius <= 0) return;
  const cv::Mat1f src = disparity.clone();
  const int w = src.cols, h = src.rows;
  ParallelFor(h, threads, [&](int begin, int end) {
    std::vector<float> vals;
    for (int v = begin; v < end; ++v)
      for (int u = 0; u < w; ++u) {
        if (!Valid(src(v, u))) continue;
        vals.clear();
        for (int y = std::max(0, v - radius); y <= std::min(h - 1, v + radius); ++y)
          for (int x = std::max(0, u - radius); x <= std::min(w - 1, u + radius); ++x)
            if (Valid(src(y, x))) vals.push_back(src(y, x));
        auto mid = vals.begin() + vals.size() / 2;
        std::nth_element(vals.begin(), mid, vals.end());
        disparity(v, u) = *mid;
      }
  }, 4);
}

void EdgePreservingSmooth(cv::Mat1f& disparity, const cv::Mat& gray, int radius, double sigma, int threads) {
  RequireGuide(disparity, gray, "edge-preserving smoothing");
  if (radius <= 0) return;
  float lut[256];
  for (int i = 0; i < 256; ++i) lut[i] = static_cast<float>(std::exp(-(i * i) / (2 * sigma * sigma)));
  const cv::Mat1f src = disparity.clone();
  const int w = src.cols, h = src.rows;
  ParallelFor(h, threads, [&](int begin, int end) {
    std::vector<std::pair<float, float>> vals;
    for (int v = begin; v < end; ++v) {
      const uint8_t* g = gray.ptr<uint8_t>(v);
      for (int u = 0; u < w; ++u) {
        if (!Valid(src(v, u))) continue;
        // Where the window is flat (within 1 px) the weighted median cannot move the value
        // by more than that: skip (most pixels), keep the work for edges and outliers.
        float lo = src(v, u), hi = lo;
        for (int y = std::max(0, v - radius); y <= std::min(h - 1, v + radius); ++y)
          for (int x = std::max(0, u - radius); x <= std::min(w - 1, u + radius); ++x)
            if (Valid(src(y, x))) lo = std::min(lo, src(y, x)), hi = std::max(hi, src(y, x));
        if (hi - lo < 1.f) continue;
        vals.clear();
        float total = 0;
        for (int y = std::max(0, v - radius); y <= std::min(h - 1, v + radius); ++y) {
          const uint8_t* gy = gray.ptr<uint8_t>(y);
          for (int x = std::max(0, u - radius); x <= std::min(w - 1, u + radius); ++x) {
            const float e = src(y, x);
            if (!Valid(e)) continue;
            const float wt = lut[std::abs(int(gy[x]) - int(g[u]))];
            vals.emplace_back(e, wt);
            total += wt;
          }
        }
        std::sort(vals.begin(), vals.end());
        float acc = 0;
        for (const auto& [e, wt] : vals) {
          acc += wt;
          if (acc >= 0.5f * total) {
            disparity(v, u) = e;
            break;
          }
        }
      }
    }
  }, 4);
}

}  // namespace vitrine::stereo
