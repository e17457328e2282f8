#include "vitrine/eval/detection_eval.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <numeric>
#include <optional>
#include <set>

#include "vitrine/core/error.h"

namespace vitrine::eval {

namespace {

constexpr int kNumIou = 10;
constexpr int kNumRec = 101;
constexpr int kNumArea = 4;

// numpy.linspace(.5, .95, 10) and linspace(0, 1, 101) bit for bit (i * step + start,
// last = stop), so recall thresholds compare against tp / npig exactly as in Python.
std::array<double, kNumIou> IouThresholds() {
  std::array<double, kNumIou> t{};
  const double step = (0.95 - 0.5) / 9.0;
  for (int i = 0; i < kNumIou; ++i) t[i] = i * step + 0.5;
  t[kNumIou - 1] = 0.95;
  return t;
}

std::array<double, kNumRec> RecallThresholds() {
  std::array<double, kNumRec> r{};
  const double step = 1.0 / 100.0;
  for (int i = 0; i < kNumRec; ++i) r[i] = i * step;
  r[kNumRec - 1] = 1.0;
  return r;
}

constexpr double kAreaRanges[kNumArea][2] = {{0, 1e10}, {0, 32.0 * 32.0}, {32.0 * 32.0, 96.0 * 96.0}, {96.0 * 96.0, 1e10}};

struct EvalImg {
  std::vector<double> dt_scores;
  std::vector<std::array<int64_t, kNumIou>> dtm;   // per detection: matched gt id per IoU threshold (0 = none)
  std::vector<std::array<bool, kNumIou>> dt_ig;
  std::vector<bool> gt_ig;
};

using Key = std::pair<int64_t, int>;  // image id, category id

// Stable sort by descending score (numpy argsort(-score, kind="mergesort")).
std::vector<int> SortByScore(const std::vector<const CocoAnnotation*>& dts) {
  std::vector<int> order(dts.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return dts[a]->score > dts[b]->score; });
  return order;
}

double SafeDiv(double a, double b) { return b > 0 ? a / b : 0.0; }

}  // namespace

void DetectionEvalOptions::Check() const {
  ProblemList p("detection evaluation options");
  p.Require(score_threshold >= 0 && score_threshold <= 1, fmt::format("--score must be in [0, 1], got {}", score_threshold));
  p.Require(match_iou > 0 && match_iou <= 1, fmt::format("--iou must be in (0, 1], got {}", match_iou));
  p.Require(max_dets[0] > 0 && max_dets[0] <= max_dets[1] && max_dets[1] <= max_dets[2],
            "max_dets must be positive and increasing");
  p.ThrowIfAny();
}

const std::array<const char*, 12>& CocoStatNames() {
  static const std::array<const char*, 12> kNames = {"AP", "AP50", "AP75", "APs", "APm", "APl",
                                                     "AR1", "AR10", "AR100", "ARs", "ARm", "ARl"};
  return kNames;
}

double BoxIou(const std::array<double, 4>& d, const std::array<double, 4>& g, bool crowd) {
  double w = std::min(d[0] + d[2], g[0] + g[2]) - std::max(d[0], g[0]);
  if (w <= 0) return 0;
  double h = std::min(d[1] + d[3], g[1] + g[3]) - std::max(d[1], g[1]);
  if (h <= 0) return 0;
  double inter = w * h;
  double u = crowd ? d[2] * d[3] : d[2] * d[3] + g[2] * g[3] - inter;
  return inter / u;
}

namespace {

// Precision/recall/F1 and confusion at a score threshold: per image and class,
// detections by descending score take the unmatched non-crowd GT of highest
// IoU >= match_iou. Crowd regions are left out (their detections count as FP).
void ThresholdedFigures(const CocoDataset& gt, const std::map<Key, std::vector<const CocoAnnotation*>>& gts,
                        const std::map<Key, std::vector<const CocoAnnotation*>>& dts, const std::vector<int>& cats,
                        const std::vector<int64_t>& img_ids, const DetectionEvalOptions& opt, DetectionEvalResult& out) {
  const int K = static_cast<int>(cats.size());
  std::map<int, int> cat_index;
  for (int k = 0; k < K; ++k) cat_index[cats[k]] = k;
  out.confusion.assign(K + 1, std::vector<int>(K + 1, 0));
  std::vector<double> iou_sum(K, 0.0);
  for (int64_t img : img_ids) {
    // Per image: all candidate GT / detections of the evaluated classes.
    std::vector<const CocoAnnotation*> img_gt, img_dt;
    std::vector<int> gt_k, dt_k;
    for (int k = 0; k < K; ++k) {
      if (auto it = gts.find({img, cats[k]}); it != gts.end())
        for (const auto* g : it->second)
          if (!g->iscrowd) {
            img_gt.push_back(g);
            gt_k.push_back(k);
          }
      if (auto it = dts.find({img, cats[k]}); it != dts.end())
        for (const auto* d : it->second)
          if (d->score >= opt.score_threshold) {
            img_dt.push_back(d);
            dt_k.push_back(k);
          }
    }
    std::vector<int> order = SortByScore(img_dt);
    std::vector<bool> gt_used(img_gt.size(), false), gt_confused(img_gt.size(), false);
    std::vector<bool> dt_matched(img_dt.size(), false);
    for (int di : order) {
      int best = -1;
      double best_iou = opt.match_iou;
      for (size_t gi = 0; gi < img_gt.size(); ++gi) {
        if (gt_used[gi] || gt_k[gi] != dt_k[di]) continue;
        double iou = BoxIou(img_dt[di]->bbox, img_gt[gi]->bbox);
        if (iou >= best_iou && (best < 0 || iou > best_iou)) {
          best = static_cast<int>(gi);
          best_iou = iou;
        }
      }
      if (best >= 0) {
        gt_used[best] = true;
        dt_matched[di] = true;
        out.per_class[dt_k[di]].counts.tp++;
        iou_sum[dt_k[di]] += best_iou;
        out.confusion[dt_k[di]][dt_k[di]]++;
      }
    }
    // Unmatched detections: a class confusion when they cover a missed GT of another class.
    for (int di : order) {
      out.per_class[dt_k[di]].counts.num_dets++;
      if (dt_matched[di]) continue;
      out.per_class[dt_k[di]].counts.fp++;
      int best = -1;
      double best_iou = opt.match_iou;
      for (size_t gi = 0; gi < img_gt.size(); ++gi) {
        if (gt_used[gi] || gt_confused[gi] || gt_k[gi] == dt_k[di]) continue;
        double iou = BoxIou(img_dt[di]->bbox, img_gt[gi]->bbox);
        if (iou >= best_iou && (best < 0 || iou > best_iou)) {
          best = static_cast<int>(gi);
          best_iou = iou;
        }
      }
      if (best >= 0) {
        gt_confused[best] = true;
        out.confusion[gt_k[best]][dt_k[di]]++;
      } else {
        out.confusion[K][dt_k[di]]++;
      }
    }
    for (size_t gi = 0; gi < img_gt.size(); ++gi) {
      out.per_class[gt_k[gi]].counts.num_gt++;
      if (!gt_used[gi]) {
        out.per_class[gt_k[gi]].counts.fn++;
        if (!gt_confused[gi]) out.confusion[gt_k[gi]][K]++;
      }
    }
  }
  auto finish = [](DetectionCounts& c, double iou_total) {
    c.precision = SafeDiv(c.tp, c.tp + c.fp);
    c.recall = SafeDiv(c.tp, c.num_gt);
    c.f1 = SafeDiv(2.0 * c.precision * c.recall, c.precision + c.recall);
    c.mean_iou = SafeDiv(iou_total, c.tp);
  };
  double total_iou = 0;
  for (int k = 0; k < K; ++k) {
    DetectionCounts& c = out.per_class[k].counts;
    finish(c, iou_sum[k]);
    out.overall.num_gt += c.num_gt;
    out.overall.num_dets += c.num_dets;
    out.overall.tp += c.tp;
    out.overall.fp += c.fp;
    out.overall.fn += c.fn;
    total_iou += iou_sum[k];
  }
  finish(out.overall, total_iou);
  for (int k = 0; k < K; ++k) {
    const CocoCategory* c = gt.FindCategory(cats[k]);
    out.confusion_labels.push_back(c ? c->name : std::to_string(cats[k]));
  }
  out.confusion_labels.push_back("background");
}

}  // namespace

DetectionEvalResult EvaluateDetections(const CocoDataset& gt, const std::vector<CocoAnnotation>& detections,
                                       const DetectionEvalOptions& opt) {
  opt.Check();
  const auto iou_thrs = IouThresholds();
  const auto rec_thrs = RecallThresholds();

  std::set<int64_t> img_set;
  for (const auto& im : gt.images) img_set.insert(im.id);
  for (size_t i = 0; i < detections.size(); ++i)
    if (!img_set.count(detections[i].image_id))
      throw InputError(opt.detections_name, fmt::format("[{}]: image_id {} is not in the ground truth {}", i,
                                                        detections[i].image_id, opt.ground_truth_name));
  std::vector<int64_t> img_ids(img_set.begin(), img_set.end());

  std::set<int> cat_set;
  if (opt.category_ids.empty()) {
    for (const auto& c : gt.categories) cat_set.insert(c.id);
    if (gt.categories.empty())
      for (const auto& a : gt.annotations) cat_set.insert(a.category_id);
  } else {
    cat_set.insert(opt.category_ids.begin(), opt.category_ids.end());
  }
  std::vector<int> cats(cat_set.begin(), cat_set.end());

  // _prepare: per (image, category) in file order; ignore = iscrowd.
  std::map<Key, std::vector<const CocoAnnotation*>> gts, dts;
  for (const auto& a : gt.annotations)
    if (cat_set.count(a.category_id)) gts[{a.image_id, a.category_id}].push_back(&a);
  for (const auto& d : detections)
    if (cat_set.count(d.category_id)) dts[{d.image_id, d.category_id}].push_back(&d);

  const int T = kNumIou, R = kNumRec, K = static_cast<int>(cats.size()), A = kNumArea, M = 3;
  const int I = static_cast<int>(img_ids.size());
  const int max_det = opt.max_dets[M - 1];
  static const std::vector<const CocoAnnotation*> kEmpty;

  // evaluateImg for every (category, area, image); nullopt when neither GT nor detections.
  std::vector<std::optional<EvalImg>> evals(static_cast<size_t>(K) * A * I);
  for (int k = 0; k < K; ++k) {
    for (int i = 0; i < I; ++i) {
      auto git = gts.find({img_ids[i], cats[k]});
      auto dit = dts.find({img_ids[i], cats[k]});
      const auto& g_all = git == gts.end() ? kEmpty : git->second;
      const auto& d_all = dit == dts.end() ? kEmpty : dit->second;
      if (g_all.empty() && d_all.empty()) continue;
      std::vector<int> d_order = SortByScore(d_all);
      if (static_cast<int>(d_order.size()) > max_det) d_order.resize(max_det);
      const int D = static_cast<int>(d_order.size());
      const int G = static_cast<int>(g_all.size());
      // computeIoU: rows = sorted detections, columns = GT in file order.
      std::vector<double> ious(static_cast<size_t>(D) * G);
      for (int d = 0; d < D; ++d)
        for (int g = 0; g < G; ++g) ious[d * G + g] = BoxIou(d_all[d_order[d]]->bbox, g_all[g]->bbox, g_all[g]->iscrowd);
      for (int a = 0; a < A; ++a) {
        const double lo = kAreaRanges[a][0], hi = kAreaRanges[a][1];
        std::vector<int> g_ignore(G);
        for (int g = 0; g < G; ++g)
          g_ignore[g] = (g_all[g]->iscrowd || g_all[g]->area < lo || g_all[g]->area > hi) ? 1 : 0;
        std::vector<int> g_order(G);
        std::iota(g_order.begin(), g_order.end(), 0);
        std::stable_sort(g_order.begin(), g_order.end(), [&](int x, int y) { return g_ignore[x] < g_ignore[y]; });
        EvalImg e;
        e.gt_ig.resize(G);
        for (int g = 0; g < G; ++g) e.gt_ig[g] = g_ignore[g_order[g]] != 0;
        e.dt_scores.resize(D);
        e.dtm.assign(D, {});
        e.dt_ig.assign(D, {});
        for (int d = 0; d < D; ++d) e.dt_scores[d] = d_all[d_order[d]]->score;
        std::vector<int64_t> gtm(static_cast<size_t>(T) * G, 0);
        if (D > 0 && G > 0) {
          for (int t = 0; t < T; ++t) {
            for (int d = 0; d < D; ++d) {
              double iou = std::min(iou_thrs[t], 1 - 1e-10);
              int m = -1;
              for (int gi = 0; gi < G; ++gi) {
                const CocoAnnotation* g = g_all[g_order[gi]];
                if (gtm[t * G + gi] > 0 && !g->iscrowd) continue;
                if (m > -1 && !e.gt_ig[m] && e.gt_ig[gi]) break;
                double v = ious[d * G + g_order[gi]];
                if (v < iou) continue;
                iou = v;
                m = gi;
              }
              if (m == -1) continue;
              e.dt_ig[d][t] = e.gt_ig[m];
              e.dtm[d][t] = g_all[g_order[m]]->id;
              gtm[t * G + m] = d_all[d_order[d]]->id;
            }
          }
        }
        for (int d = 0; d < D; ++d) {
          const double area = d_all[d_order[d]]->area;
          const bool out_of_range = area < lo || area > hi;
          for (int t = 0; t < T; ++t) e.dt_ig[d][t] = e.dt_ig[d][t] || (e.dtm[d][t] == 0 && out_of_range);
        }
        evals[(static_cast<size_t>(k) * A + a) * I + i] = std::move(e);
      }
    }
  }

  // accumulate: precision[T][R][K][A][M], recall[T][K][A][M], -1 = undefined.
  std::vector<double> precision(static_cast<size_t>(T) * R * K * A * M, -1.0);
  std::vector<double> recall(static_cast<size_t>(T) * K * A * M, -1.0);
  auto P = [&](int t, int r, int k, int a, int m) -> double& { return precision[(((t * R + r) * K + k) * A + a) * M + m]; };
  auto Rc = [&](int t, int k, int a, int m) -> double& { return recall[((t * K + k) * A + a) * M + m]; };
  const double eps = std::numeric_limits<double>::epsilon();  // np.spacing(1)
  for (int k = 0; k < K; ++k) {
    for (int a = 0; a < A; ++a) {
      for (int m = 0; m < M; ++m) {
        const int md = opt.max_dets[m];
        std::vector<const EvalImg*> E;
        for (int i = 0; i < I; ++i)
          if (const auto& e = evals[(static_cast<size_t>(k) * A + a) * I + i]; e) E.push_back(&*e);
        if (E.empty()) continue;
        struct Det {
          double score;
          const EvalImg* e;
          int d;
        };
        std::vector<Det> all;
        int npig = 0;
        for (const EvalImg* e : E) {
          int n = std::min<int>(md, static_cast<int>(e->dt_scores.size()));
          for (int d = 0; d < n; ++d) all.push_back({e->dt_scores[d], e, d});
          for (bool ig : e->gt_ig) npig += ig ? 0 : 1;
        }
        if (npig == 0) continue;
        std::stable_sort(all.begin(), all.end(), [](const Det& x, const Det& y) { return x.score > y.score; });
        const int nd = static_cast<int>(all.size());
        for (int t = 0; t < T; ++t) {
          std::vector<double> rc(nd), pr(nd);
          double tp = 0, fp = 0;
          for (int j = 0; j < nd; ++j) {
            const bool matched = all[j].e->dtm[all[j].d][t] != 0;
            const bool ignored = all[j].e->dt_ig[all[j].d][t];
            if (matched && !ignored) tp += 1;
            if (!matched && !ignored) fp += 1;
            rc[j] = tp / npig;
            pr[j] = tp / (fp + tp + eps);
          }
          Rc(t, k, a, m) = nd ? rc[nd - 1] : 0.0;
          for (int j = nd - 1; j > 0; --j)
            if (pr[j] > pr[j - 1]) pr[j - 1] = pr[j];
          for (int r = 0; r < R; ++r) {
            // searchsorted(rc, thr, side="left"): first j with rc[j] >= thr; beyond the end -> 0.
            int j = static_cast<int>(std::lower_bound(rc.begin(), rc.end(), rec_thrs[r]) - rc.begin());
            P(t, r, k, a, m) = j < nd ? pr[j] : 0.0;
          }
        }
      }
    }
  }

  DetectionEvalResult out;
  out.score_threshold = opt.score_threshold;
  out.match_iou = opt.match_iou;
  // summarize: mean over the defined entries of the selected slice.
  auto summarize = [&](bool ap, int t_sel, int a, int m, int k_sel = -1) {
    double sum = 0;
    long n = 0;
    for (int t = 0; t < T; ++t) {
      if (t_sel >= 0 && t != t_sel) continue;
      for (int k = 0; k < K; ++k) {
        if (k_sel >= 0 && k != k_sel) continue;
        if (ap) {
          for (int r = 0; r < R; ++r)
            if (double v = P(t, r, k, a, m); v > -1) sum += v, ++n;
        } else if (double v = Rc(t, k, a, m); v > -1) {
          sum += v, ++n;
        }
      }
    }
    return n ? sum / n : -1.0;
  };
  const int t50 = 0, t75 = 5;
  out.stats = {summarize(true, -1, 0, 2),  summarize(true, t50, 0, 2),  summarize(true, t75, 0, 2),
               summarize(true, -1, 1, 2),  summarize(true, -1, 2, 2),   summarize(true, -1, 3, 2),
               summarize(false, -1, 0, 0), summarize(false, -1, 0, 1), summarize(false, -1, 0, 2),
               summarize(false, -1, 1, 2), summarize(false, -1, 2, 2), summarize(false, -1, 3, 2)};
  for (int k = 0; k < K; ++k) {
    DetectionClassResult c;
    c.category_id = cats[k];
    const CocoCategory* cat = gt.FindCategory(cats[k]);
    c.name = cat ? cat->name : std::to_string(cats[k]);
    c.ap = summarize(true, -1, 0, 2, k);
    c.ap50 = summarize(true, t50, 0, 2, k);
    c.ap75 = summarize(true, t75, 0, 2, k);
    out.per_class.push_back(std::move(c));
  }
  ThresholdedFigures(gt, gts, dts, cats, img_ids, opt, out);
  return out;
}

std::string FormatDetectionReport(const DetectionEvalResult& r) {
  static const char* kLines[12] = {
      " Average Precision  (AP) @[ IoU=0.50:0.95 | area=   all | maxDets=100 ]",
      " Average Precision  (AP) @[ IoU=0.50      | area=   all | maxDets=100 ]",
      " Average Precision  (AP) @[ IoU=0.75      | area=   all | maxDets=100 ]",
      " Average Precision  (AP) @[ IoU=0.50:0.95 | area= small | maxDets=100 ]",
      " Average Precision  (AP) @[ IoU=0.50:0.95 | area=medium | maxDets=100 ]",
      " Average Precision  (AP) @[ IoU=0.50:0.95 | area= large | maxDets=100 ]",
      " Average Recall     (AR) @[ IoU=0.50:0.95 | area=   all | maxDets=  1 ]",
      " Average Recall     (AR) @[ IoU=0.50:0.95 | area=   all | maxDets= 10 ]",
      " Average Recall     (AR) @[ IoU=0.50:0.95 | area=   all | maxDets=100 ]",
      " Average Recall     (AR) @[ IoU=0.50:0.95 | area= small | maxDets=100 ]",
      " Average Recall     (AR) @[ IoU=0.50:0.95 | area=medium | maxDets=100 ]",
      " Average Recall     (AR) @[ IoU=0.50:0.95 | area= large | maxDets=100 ]"};
  std::string s;
  for (int i = 0; i < 12; ++i) s += fmt::format("{} = {:.3f}\n", kLines[i], r.stats[i]);
  auto ap = [](double v) { return v < 0 ? std::string("   -  ") : fmt::format("{:6.3f}", v); };
  s += fmt::format("\nPer class (P/R/F1 at score >= {:.2f}, IoU >= {:.2f}):\n", r.score_threshold, r.match_iou);
  s += fmt::format("{:<16} {:>6} {:>6} {:>6} {:>5} {:>5} {:>4} {:>4} {:>4} {:>6} {:>6} {:>6} {:>6}\n", "class", "AP", "AP50",
                   "AP75", "GT", "dets", "TP", "FP", "FN", "prec", "recall", "F1", "mIoU");
  auto row = [&](const std::string& name, double a, double a50, double a75, const DetectionCounts& c) {
    return fmt::format("{:<16} {} {} {} {:>5} {:>5} {:>4} {:>4} {:>4} {:6.3f} {:6.3f} {:6.3f} {:6.3f}\n", name, ap(a),
                       ap(a50), ap(a75), c.num_gt, c.num_dets, c.tp, c.fp, c.fn, c.precision, c.recall, c.f1,
                       c.mean_iou);
  };
  for (const auto& c : r.per_class) s += row(c.name, c.ap, c.ap50, c.ap75, c.counts);
  s += row("all", r.stats[0], r.stats[1], r.stats[2], r.overall);
  s += "\nConfusion (rows: ground truth, columns: prediction; background = missed / false positive):\n";
  size_t w = 10;
  for (const auto& l : r.confusion_labels) w = std::max(w, l.size());
  s += fmt::format("{:<{}}", "", w + 1);
  for (const auto& l : r.confusion_labels) s += fmt::format(" {:>{}}", l.substr(0, 10), 10);
  s += "\n";
  for (size_t g = 0; g < r.confusion.size(); ++g) {
    s += fmt::format("{:<{}}", r.confusion_labels[g], w + 1);
    for (int v : r.confusion[g]) s += fmt::format(" {:>10}", v);
    s += "\n";
  }
  return s;
}

std::string DetectionReportToJson(const DetectionEvalResult& r) {
  using nlohmann::json;
  auto counts = [](const DetectionCounts& c) {
    return json{{"num_gt", c.num_gt}, {"num_dets", c.num_dets}, {"tp", c.tp},         {"fp", c.fp},
                {"fn", c.fn},         {"precision", c.precision}, {"recall", c.recall}, {"f1", c.f1},
                {"mean_iou", c.mean_iou}};
  };
  json j;
  j["stats"] = r.stats;
  json named = json::object();
  for (int i = 0; i < 12; ++i) named[CocoStatNames()[i]] = r.stats[i];
  j["stats_named"] = named;
  j["score_threshold"] = r.score_threshold;
  j["match_iou"] = r.match_iou;
  j["overall"] = counts(r.overall);
  json pc = json::array();
  for (const auto& c : r.per_class)
    pc.push_back({{"category_id", c.category_id}, {"name", c.name}, {"ap", c.ap}, {"ap50", c.ap50}, {"ap75", c.ap75},
                  {"counts", counts(c.counts)}});
  j["per_class"] = pc;
  j["confusion_labels"] = r.confusion_labels;
  j["confusion"] = r.confusion;
  return j.dump(1);
}

}  // namespace vitrine::eval
