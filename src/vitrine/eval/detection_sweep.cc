#include "vitrine/eval/detection_sweep.h"

#include <fmt/format.h>

#include <algorithm>
#include <numeric>
#include <random>
#include <set>
#include <unordered_set>

#include "vitrine/core/error.h"
#include "vitrine/eval/detection_eval.h"

namespace vitrine::eval {

namespace {

class ImageFilter {
 public:
  explicit ImageFilter(const std::vector<int64_t>& images) : all_(images.empty()), set_(images.begin(), images.end()) {}
  bool operator()(int64_t id) const { return all_ || set_.count(id) > 0; }

 private:
  bool all_;
  std::unordered_set<int64_t> set_;
};

std::vector<float> DefaultGrid() {
  std::vector<float> g;
  for (int i = 5; i <= 95; ++i) g.push_back(i / 100.0f);
  return g;
}

}  // namespace

MatchTable MatchDetections(const CocoDataset& gt, const std::vector<CocoAnnotation>& dets, const std::vector<int>& cat_ids,
                           double match_iou, const std::string& detections_name) {
  if (!(match_iou > 0 && match_iou <= 1)) throw OptionsError(fmt::format("--iou must be in (0, 1], got {}", match_iou));
  MatchTable t;
  std::set<int> cats(cat_ids.begin(), cat_ids.end());
  if (cats.empty())
    for (const auto& c : gt.categories) cats.insert(c.id);
  t.category_ids.assign(cats.begin(), cats.end());
  std::map<int, int> index;
  for (size_t k = 0; k < t.category_ids.size(); ++k) {
    index[t.category_ids[k]] = static_cast<int>(k);
    const CocoCategory* c = gt.FindCategory(t.category_ids[k]);
    t.names.push_back(c ? c->name : std::to_string(t.category_ids[k]));
  }
  const int K = static_cast<int>(t.category_ids.size());
  for (const auto& im : gt.images) {
    t.image_ids.push_back(im.id);
    t.gt_counts[im.id].assign(K, 0);
  }
  // Per image and class: GT boxes and detections.
  std::map<std::pair<int64_t, int>, std::vector<const CocoAnnotation*>> gts, dts;
  for (const auto& a : gt.annotations)
    if (auto it = index.find(a.category_id); it != index.end() && !a.iscrowd) {
      gts[{a.image_id, it->second}].push_back(&a);
      if (auto c = t.gt_counts.find(a.image_id); c != t.gt_counts.end()) c->second[it->second]++;
    }
  for (size_t i = 0; i < dets.size(); ++i) {
    const CocoAnnotation& d = dets[i];
    if (!t.gt_counts.count(d.image_id))
      throw InputError(detections_name, fmt::format("[{}]: image_id {} is not in the ground truth", i, d.image_id));
    if (auto it = index.find(d.category_id); it != index.end()) dts[{d.image_id, it->second}].push_back(&d);
  }
  for (auto& [key, list] : dts) {
    std::stable_sort(list.begin(), list.end(), [](const CocoAnnotation* a, const CocoAnnotation* b) { return a->score > b->score; });
    const auto git = gts.find(key);
    const std::vector<const CocoAnnotation*> none;
    const auto& g = git == gts.end() ? none : git->second;
    std::vector<bool> used(g.size(), false);
    for (const CocoAnnotation* d : list) {
      int best = -1;
      double best_iou = match_iou;
      for (size_t gi = 0; gi < g.size(); ++gi) {
        if (used[gi]) continue;
        const double iou = BoxIou(d->bbox, g[gi]->bbox);
        if (iou >= best_iou && (best < 0 || iou > best_iou)) best = static_cast<int>(gi), best_iou = iou;
      }
      if (best >= 0) used[best] = true;
      t.detections.push_back({key.first, key.second, static_cast<float>(d->score), best >= 0});
    }
  }
  return t;
}

std::vector<OperatingCounts> CountAt(const MatchTable& t, const std::vector<float>& thr, const std::vector<int64_t>& images) {
  const size_t K = t.category_ids.size();
  if (thr.size() != K) throw OptionsError(fmt::format("{} thresholds for {} classes", thr.size(), K));
  const ImageFilter use(images);
  std::vector<OperatingCounts> c(K);
  std::vector<int> gt(K, 0);
  for (const auto& [img, counts] : t.gt_counts)
    if (use(img))
      for (size_t k = 0; k < K; ++k) gt[k] += counts[k];
  for (const MatchedDetection& d : t.detections) {
    if (d.score < thr[d.class_index] || !use(d.image_id)) continue;
    (d.true_positive ? c[d.class_index].tp : c[d.class_index].fp)++;
  }
  for (size_t k = 0; k < K; ++k) c[k].fn = gt[k] - c[k].tp;
  return c;
}

OperatingCounts Total(const std::vector<OperatingCounts>& per_class) {
  OperatingCounts total;
  for (const auto& c : per_class) total += c;
  return total;
}

std::vector<SweepRow> SweepThresholds(const MatchTable& t, const std::vector<float>& thresholds, const std::vector<int64_t>& images) {
  std::vector<SweepRow> rows;
  for (float th : thresholds) {
    SweepRow r;
    r.threshold = th;
    r.per_class = CountAt(t, std::vector<float>(t.category_ids.size(), th), images);
    r.overall = Total(r.per_class);
    rows.push_back(std::move(r));
  }
  return rows;
}

std::vector<float> FitThresholds(const MatchTable& t, const FitOptions& o, const std::vector<int64_t>& images) {
  const std::vector<float> grid = o.grid.empty() ? DefaultGrid() : o.grid;
  const size_t K = t.category_ids.size();
  // Best global threshold (ties: the lower one, which keeps recall).
  float best_global = grid.front();
  double best_f1 = -1;
  for (float th : grid) {
    const double f1 = Total(CountAt(t, std::vector<float>(K, th), images)).f1();
    if (f1 > best_f1 + 1e-12) best_f1 = f1, best_global = th;
  }
  std::vector<float> thr(K, best_global);
  if (!o.per_class) return thr;
  // Support per class on the fitting images.
  const ImageFilter use(images);
  std::vector<int> support(K, 0);
  for (const auto& [img, counts] : t.gt_counts)
    if (use(img))
      for (size_t k = 0; k < K; ++k) support[k] += counts[k];
  // Coordinate ascent on the overall F1: the other classes' counts stay fixed while one class moves.
  std::vector<OperatingCounts> counts = CountAt(t, thr, images);
  for (int pass = 0; pass < o.passes; ++pass) {
    bool changed = false;
    for (size_t k = 0; k < K; ++k) {
      if (support[k] < o.min_support) continue;
      OperatingCounts others = Total(counts);
      others.tp -= counts[k].tp, others.fp -= counts[k].fp, others.fn -= counts[k].fn;
      float best = thr[k];
      OperatingCounts best_c = counts[k];
      double best_total = (OperatingCounts(others) += counts[k]).f1();
      for (float th : grid) {
        std::vector<float> trial = thr;
        trial[k] = th;
        const OperatingCounts ck = CountAt(t, trial, images)[k];
        const double f1 = (OperatingCounts(others) += ck).f1();
        if (f1 > best_total + 1e-12) best_total = f1, best = th, best_c = ck;
      }
      if (best != thr[k]) changed = true;
      thr[k] = best;
      counts[k] = best_c;
    }
    if (!changed) break;
  }
  return thr;
}

CrossValidation CrossValidateThresholds(const MatchTable& t, const FitOptions& o, int folds, uint32_t seed) {
  const int n = static_cast<int>(t.image_ids.size());
  if (folds < 2 || folds > n)
    throw OptionsError(fmt::format("--folds must be in [2, {}] (the number of images), got {}", n, folds));
  std::vector<int64_t> ids = t.image_ids;
  std::sort(ids.begin(), ids.end());
  std::mt19937 rng(seed);
  std::shuffle(ids.begin(), ids.end(), rng);
  CrossValidation cv;
  cv.folds = folds;
  cv.per_class.assign(t.category_ids.size(), {});
  for (int f = 0; f < folds; ++f) {
    std::vector<int64_t> train, test;
    for (int i = 0; i < n; ++i) (i % folds == f ? test : train).push_back(ids[i]);
    const std::vector<float> thr = FitThresholds(t, o, train);
    const std::vector<OperatingCounts> held = CountAt(t, thr, test);
    for (size_t k = 0; k < held.size(); ++k) cv.per_class[k] += held[k];
    cv.pooled += Total(held);
    cv.fold_f1.push_back(Total(held).f1());
    cv.fold_thresholds.push_back(thr);
  }
  return cv;
}

std::string FormatSweep(const MatchTable& t, const std::vector<SweepRow>& rows) {
  std::string s = "| score >= | precision | recall | F1 | TP | FP | FN |\n|---:|---:|---:|---:|---:|---:|---:|\n";
  for (const SweepRow& r : rows)
    s += fmt::format("| {:.2f} | {:.3f} | {:.3f} | {:.3f} | {} | {} | {} |\n", r.threshold, r.overall.precision(),
                     r.overall.recall(), r.overall.f1(), r.overall.tp, r.overall.fp, r.overall.fn);
  if (rows.empty()) return s;
  s += "\n| class | GT | best F1 | at score >= | precision | recall |\n|---|---:|---:|---:|---:|---:|\n";
  for (size_t k = 0; k < t.category_ids.size(); ++k) {
    size_t best = 0;
    for (size_t i = 1; i < rows.size(); ++i)
      if (rows[i].per_class[k].f1() > rows[best].per_class[k].f1() + 1e-12) best = i;
    const OperatingCounts& c = rows[best].per_class[k];
    s += fmt::format("| {} | {} | {:.3f} | {:.2f} | {:.3f} | {:.3f} |\n", t.names[k], c.tp + c.fn, c.f1(),
                     rows[best].threshold, c.precision(), c.recall());
  }
  return s;
}

std::string FormatThresholds(const MatchTable& t, const std::vector<float>& thr, const OperatingCounts& on_fit) {
  std::string s = "| class | threshold |\n|---|---:|\n";
  for (size_t k = 0; k < t.category_ids.size(); ++k) s += fmt::format("| {} | {:.2f} |\n", t.names[k], thr[k]);
  s += fmt::format("\nOn the images they were fitted on (optimistic): P {:.3f}  R {:.3f}  F1 {:.3f}\n", on_fit.precision(),
                   on_fit.recall(), on_fit.f1());
  return s;
}

std::string FormatCrossValidation(const MatchTable& t, const CrossValidation& g, const CrossValidation& pc) {
  std::string s = fmt::format(
      "{}-fold cross-validation over images (thresholds fitted on the other folds, scored on the held-out one):\n\n"
      "| thresholds | precision | recall | F1 | TP | FP | FN | F1 per fold |\n|---|---:|---:|---:|---:|---:|---:|---|\n",
      g.folds);
  auto row = [&](const char* name, const CrossValidation& cv) {
    std::string folds;
    for (double f : cv.fold_f1) folds += fmt::format("{}{:.2f}", folds.empty() ? "" : " ", f);
    s += fmt::format("| {} | {:.3f} | {:.3f} | {:.3f} | {} | {} | {} | {} |\n", name, cv.pooled.precision(),
                     cv.pooled.recall(), cv.pooled.f1(), cv.pooled.tp, cv.pooled.fp, cv.pooled.fn, folds);
  };
  row("one for all classes", g);
  row("per class", pc);
  s += "\n| class | F1 (one threshold) | F1 (per class) |\n|---|---:|---:|\n";
  for (size_t k = 0; k < t.category_ids.size(); ++k)
    s += fmt::format("| {} | {:.3f} | {:.3f} |\n", t.names[k], g.per_class[k].f1(), pc.per_class[k].f1());
  return s;
}

}  // namespace vitrine::eval
