#include "vitrine/detect/anchor_free_decode.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <cmath>

#include "vitrine/core/error.h"

namespace vitrine::detect {

namespace {

int CeilDiv(int a, int b) { return (a + b - 1) / b; }

// Best class of a score row; NaN scores never win.
int BestClass(const float* cls, int n, float* score) {
  int best = -1;
  float s = 0;
  for (int c = 0; c < n; ++c)
    if (cls[c] > s) s = cls[c], best = c;
  *score = s;
  return best;
}

// Expected value of the softmax distribution over `bins` logits.
float Integral(const float* logits, int bins) {
  float mx = logits[0];
  for (int i = 1; i < bins; ++i) mx = std::max(mx, logits[i]);
  double sum = 0, acc = 0;
  for (int i = 0; i < bins; ++i) {
    const double e = std::exp(static_cast<double>(logits[i] - mx));
    sum += e;
    acc += e * i;
  }
  return static_cast<float>(acc / sum);
}

void CheckStrides(const std::vector<int>& strides, const std::string& what) {
  if (strides.empty()) throw InputError(what, "no strides given for the anchor-free head");
  for (int s : strides)
    if (s <= 0 || s > 1024) throw InputError(what, fmt::format("stride {} is not in [1, 1024]", s));
}

}  // namespace

int GridCells(cv::Size input, int stride) { return CeilDiv(input.width, stride) * CeilDiv(input.height, stride); }

std::vector<Candidate> DecodePicoDet(const std::vector<cv::Mat>& outs, cv::Size in, const std::vector<int>& strides,
                                     int reg_max, float conf, int nc, int batch_size, int bi, const std::string& what) {
  CheckStrides(strides, what);
  if (reg_max < 1 || reg_max > 64) throw InputError(what, fmt::format("reg_max {} is not in [1, 64]", reg_max));
  if (bi < 0 || bi >= batch_size) throw OptionsError("batch index out of range");
  const int bins = reg_max + 1, dist_ch = 4 * bins;
  if (outs.size() != 2 * strides.size())
    throw InputError(what, fmt::format("a PicoDet head has 2 outputs per stride ({} for strides {}), the model has {}",
                                       2 * strides.size(), fmt::join(strides, ","), outs.size()));
  std::vector<Candidate> cands;
  for (int s : strides) {
    const int gw = CeilDiv(in.width, s), gh = CeilDiv(in.height, s), n = gw * gh;
    // Class tensor: [B, n, nc]; distance tensor: [B, n, 4 * bins]. When nc == 4 * bins the
    // first of the two in output order is the class tensor (the export's order).
    const cv::Mat* cls = nullptr;
    const cv::Mat* dist = nullptr;
    for (const cv::Mat& m : outs) {
      if (m.dims != 3 || m.size[1] != n || m.size[0] != batch_size) continue;
      if (m.type() != CV_32F) throw InputError(what, "expected float32 outputs");
      if (m.size[2] == nc && !cls) cls = &m;
      else if (m.size[2] == dist_ch && !dist) dist = &m;
    }
    if (!cls || !dist) {
      std::string shapes;
      for (const cv::Mat& m : outs) shapes += (shapes.empty() ? "" : " ") + TensorShape(m);
      throw InputError(what, fmt::format("outputs {} do not fit a PicoDet head at input {}x{}: stride {} needs [{}, {}, {}] "
                                         "class scores and [{}, {}, {}] distances",
                                         shapes, in.width, in.height, s, batch_size, n, nc, batch_size, n, dist_ch));
    }
    const float* cp = cls->ptr<float>() + static_cast<size_t>(bi) * n * nc;
    const float* dp = dist->ptr<float>() + static_cast<size_t>(bi) * n * dist_ch;
    for (int i = 0; i < n; ++i) {
      float score = 0;
      const int best = BestClass(cp + static_cast<size_t>(i) * nc, nc, &score);
      if (best < 0 || !(score >= conf) || !std::isfinite(score)) continue;
      const float* d = dp + static_cast<size_t>(i) * dist_ch;
      const float px = ((i % gw) + 0.5f) * s, py = ((i / gw) + 0.5f) * s;
      const float l = Integral(d, bins) * s, t = Integral(d + bins, bins) * s;
      const float r = Integral(d + 2 * bins, bins) * s, b = Integral(d + 3 * bins, bins) * s;
      if (!std::isfinite(l + t + r + b)) continue;
      const float x0 = std::clamp(px - l, 0.f, static_cast<float>(in.width));
      const float y0 = std::clamp(py - t, 0.f, static_cast<float>(in.height));
      const float x1 = std::clamp(px + r, 0.f, static_cast<float>(in.width));
      const float y1 = std::clamp(py + b, 0.f, static_cast<float>(in.height));
      if (x1 <= x0 || y1 <= y0) continue;
      cands.push_back({cv::Rect2f(x0, y0, x1 - x0, y1 - y0), best, score, bi});
    }
  }
  return cands;
}

std::vector<Candidate> DecodeYoloX(const cv::Mat& out, cv::Size in, const std::vector<int>& strides, float conf, int nc,
                                   int batch_size, int bi, const std::string& what) {
  CheckStrides(strides, what);
  if (bi < 0 || bi >= batch_size) throw OptionsError("batch index out of range");
  int total = 0;
  for (int s : strides) total += GridCells(in, s);
  if (out.type() != CV_32F) throw InputError(what, "expected a float32 output");
  if (out.dims != 3 || out.size[0] != batch_size || out.size[1] != total || out.size[2] != 5 + nc)
    throw InputError(what, fmt::format("output {} does not fit a YOLOX head at input {}x{}: expected [{}, {}, {}] "
                                       "(strides {}, {} classes)",
                                       TensorShape(out), in.width, in.height, batch_size, total, 5 + nc, fmt::join(strides, ","), nc));
  const int cols = 5 + nc;
  const float* base = out.ptr<float>() + static_cast<size_t>(bi) * total * cols;
  std::vector<Candidate> cands;
  int row = 0;
  for (int s : strides) {
    const int gw = CeilDiv(in.width, s), n = GridCells(in, s);
    for (int i = 0; i < n; ++i, ++row) {
      const float* o = base + static_cast<size_t>(row) * cols;
      const float obj = o[4];
      if (!(obj >= conf)) continue;  // score = obj * cls <= obj
      float cls = 0;
      const int best = BestClass(o + 5, nc, &cls);
      const float score = obj * cls;
      if (best < 0 || !(score >= conf) || !std::isfinite(score)) continue;
      const float cx = (o[0] + (i % gw)) * s, cy = (o[1] + (i / gw)) * s;
      const float w = std::exp(std::min(o[2], 20.f)) * s, h = std::exp(std::min(o[3], 20.f)) * s;
      if (!std::isfinite(cx + cy + w + h)) continue;
      const float x0 = std::clamp(cx - w / 2, 0.f, static_cast<float>(in.width));
      const float y0 = std::clamp(cy - h / 2, 0.f, static_cast<float>(in.height));
      const float x1 = std::clamp(cx + w / 2, 0.f, static_cast<float>(in.width));
      const float y1 = std::clamp(cy + h / 2, 0.f, static_cast<float>(in.height));
      if (x1 <= x0 || y1 <= y0) continue;
      cands.push_back({cv::Rect2f(x0, y0, x1 - x0, y1 - y0), best, score, bi});
    }
  }
  return cands;
}

}  // namespace vitrine::detect
