#include "vitrine/detect/box_fusion.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <numeric>

#include "vitrine/core/error.h"

namespace vitrine::detect {

void FusionOptions::Check() const {
  ProblemList p("box fusion options");
  p.Require(iou_threshold > 0 && iou_threshold <= 1, fmt::format("--fusion-iou must be in (0, 1], got {}", iou_threshold));
  p.Require(nms_threshold >= 0 && nms_threshold <= 1, fmt::format("--nms must be in [0, 1], got {}", nms_threshold));
  for (float w : weights) p.Require(std::isfinite(w) && w > 0, fmt::format("--weights must be > 0, got {}", w));
  p.ThrowIfAny();
}

std::vector<Candidate> FuseBoxes(const std::vector<std::vector<Candidate>>& per_source, const FusionOptions& o) {
  o.Check();
  const size_t S = per_source.size();
  if (!o.weights.empty() && o.weights.size() != S)
    throw OptionsError(fmt::format("{} fusion weights for {} sources", o.weights.size(), S));
  std::vector<float> w = o.weights.empty() ? std::vector<float>(S, 1.0f) : o.weights;
  const double wsum = std::accumulate(w.begin(), w.end(), 0.0);
  struct Entry {
    Candidate c;
    size_t source;
  };
  std::vector<Entry> pool;
  for (size_t s = 0; s < S; ++s) {
    const auto& src = per_source[s];
    if (o.nms_threshold > 0) {
      for (int k : ClassWiseNms(src, o.nms_threshold, 0)) pool.push_back({src[k], s});
    } else {
      for (const Candidate& c : src) pool.push_back({c, s});
    }
  }
  std::stable_sort(pool.begin(), pool.end(), [&](const Entry& a, const Entry& b) { return a.c.score * w[a.source] > b.c.score * w[b.source]; });
  struct Cluster {
    Candidate fused;
    double bw = 0, x0 = 0, y0 = 0, x1 = 0, y1 = 0, score = 0;
    std::vector<bool> has;
  };
  std::vector<Cluster> clusters;
  for (const Entry& e : pool) {
    const Candidate& c = e.c;
    int best = -1;
    double best_iou = o.iou_threshold;
    for (size_t j = 0; j < clusters.size(); ++j) {
      const Cluster& cl = clusters[j];
      if (cl.fused.class_index != c.class_index || cl.has[e.source]) continue;
      const cv::Rect2f& a = cl.fused.box;
      const double inter = (a & c.box).area();
      const double iou = inter / (a.area() + c.box.area() - inter);
      if (iou >= best_iou) best = static_cast<int>(j), best_iou = iou;
    }
    if (best < 0) {
      Cluster fresh;
      fresh.fused = c;
      fresh.has.assign(S, false);
      clusters.push_back(std::move(fresh));
      best = static_cast<int>(clusters.size()) - 1;
    }
    Cluster& cl = clusters[best];
    cl.has[e.source] = true;
    const double bw = std::max(1e-6, static_cast<double>(c.score) * w[e.source]);
    cl.bw += bw;
    cl.score += static_cast<double>(c.score) * w[e.source];
    cl.x0 += bw * c.box.x, cl.y0 += bw * c.box.y;
    cl.x1 += bw * (c.box.x + c.box.width), cl.y1 += bw * (c.box.y + c.box.height);
    cl.fused.box = cv::Rect2f(static_cast<float>(cl.x0 / cl.bw), static_cast<float>(cl.y0 / cl.bw),
                              static_cast<float>((cl.x1 - cl.x0) / cl.bw), static_cast<float>((cl.y1 - cl.y0) / cl.bw));
  }
  std::vector<Candidate> out;
  for (Cluster& cl : clusters) {
    cl.fused.score = static_cast<float>(cl.score / wsum);
    cl.fused.batch_index = static_cast<int>(std::count(cl.has.begin(), cl.has.end(), true));
    out.push_back(cl.fused);
  }
  return out;
}

std::vector<eval::CocoAnnotation> FuseResults(const std::vector<std::vector<eval::CocoAnnotation>>& results,
                                              const FusionOptions& o) {
  // Per image: candidates per source, classes by category id.
  std::map<int64_t, std::vector<std::vector<Candidate>>> by_image;
  for (size_t s = 0; s < results.size(); ++s)
    for (const auto& a : results[s]) {
      auto& v = by_image[a.image_id];
      v.resize(results.size());
      v[s].push_back({cv::Rect2f(static_cast<float>(a.bbox[0]), static_cast<float>(a.bbox[1]), static_cast<float>(a.bbox[2]),
                                 static_cast<float>(a.bbox[3])),
                      a.category_id, static_cast<float>(a.score), 0});
    }
  std::vector<eval::CocoAnnotation> out;
  for (auto& [image, sources] : by_image) {
    sources.resize(results.size());
    auto fused = FuseBoxes(sources, o);
    std::stable_sort(fused.begin(), fused.end(), [](const Candidate& a, const Candidate& b) { return a.score > b.score; });
    for (const Candidate& c : fused) {
      eval::CocoAnnotation a;
      a.id = static_cast<int64_t>(out.size()) + 1;
      a.image_id = image;
      a.category_id = c.class_index;
      a.bbox = {c.box.x, c.box.y, c.box.width, c.box.height};
      a.area = static_cast<double>(c.box.width) * c.box.height;
      a.score = c.score;
      out.push_back(a);
    }
  }
  return out;
}

}  // namespace vitrine::detect
