#include "vitrine/twin/truth_stats.h"

#include <fmt/format.h>

#include <algorithm>

#include "vitrine/detect/classes.h"
#include "vitrine/twin/box_tracker.h"

namespace vitrine::twin {
namespace {

// Truth boxes carry the world's class names; observations COCO names (the same, or a Darknet spelling).
std::string CocoName(const std::string& name) {
  const eval::CocoCategory* c = detect::FindCocoCategory(name);
  return c ? c->name : name;
}

}  // namespace

void AssignTruthByIou(std::vector<FrameObservation>& observations, const std::vector<TruthBox>& truth, double min_iou) {
  struct Pair {
    double iou;
    int obs, item;
  };
  std::vector<Pair> pairs;
  for (int o = 0; o < static_cast<int>(observations.size()); ++o) {
    observations[o].truth_id = 0;
    for (int t = 0; t < static_cast<int>(truth.size()); ++t) {
      if (CocoName(truth[t].object_class) != observations[o].observation.object_class) continue;
      const double iou = BoxIou(observations[o].box, truth[t].box);
      if (iou >= min_iou) pairs.push_back({iou, o, t});
    }
  }
  std::sort(pairs.begin(), pairs.end(), [](const Pair& a, const Pair& b) { return a.iou != b.iou ? a.iou > b.iou : (a.obs != b.obs ? a.obs < b.obs : a.item < b.item); });
  std::vector<bool> item_used(truth.size(), false);
  for (const Pair& p : pairs) {
    if (observations[p.obs].truth_id != 0 || item_used[p.item]) continue;
    item_used[p.item] = true;
    observations[p.obs].truth_id = truth[p.item].item_id;
  }
}

void TruthTracking::Add(const FrameReport& report, const Frame& frame, const TwinState& state) {
  for (const auto& b : frame.truth) {
    Item& it = items_[b.item_id];
    it.object_class = CocoName(b.object_class);
    it.visible++;
  }
  for (const auto& fo : report.observations) {
    if (fo.truth_id == 0 || fo.twin_id == 0) continue;
    const auto w = std::find_if(frame.world.begin(), frame.world.end(), [&](const WorldItem& i) { return i.id == fo.truth_id; });
    const TwinObject* o = state.Find(fo.twin_id);
    if (w == frame.world.end() || !o) continue;
    Item& it = items_[fo.truth_id];
    it.object_class = fo.observation.object_class;
    if (it.last_twin_id != 0 && it.last_twin_id != fo.twin_id) it.switches++;
    it.last_twin_id = fo.twin_id;
    it.paired++;
    it.error_sum += (o->position - w->position).norm();
  }
}

std::vector<TruthTrackingRow> TruthTracking::Rows() const {
  std::map<std::string, TruthTrackingRow> by_class;
  std::map<std::string, double> error_sum;
  for (const auto& [id, it] : items_) {
    TruthTrackingRow& r = by_class[it.object_class];
    r.object_class = it.object_class;
    if (it.paired > 0) r.items++;
    r.paired += it.paired;
    r.visible += it.visible;
    r.switches += it.switches;
    error_sum[it.object_class] += it.error_sum;
  }
  std::vector<TruthTrackingRow> rows;
  for (auto& [cls, r] : by_class) {
    if (r.paired > 0) r.mean_error_m = error_sum[cls] / r.paired;
    rows.push_back(r);
  }
  return rows;
}

int TruthTracking::total_switches() const {
  int n = 0;
  for (const auto& [id, it] : items_) n += it.switches;
  return n;
}

std::string FormatTruthTrackingTable(const std::vector<TruthTrackingRow>& rows) {
  std::string t = "| class | items followed | item-frames in view | paired with the twin | mean error [m] | identity switches |\n"
                  "|---|---:|---:|---:|---:|---:|\n";
  for (const auto& r : rows)
    t += fmt::format("| {} | {} | {} | {} | {:.3f} | {} |\n", r.object_class, r.items, r.visible, r.paired, r.mean_error_m, r.switches);
  return t;
}

}  // namespace vitrine::twin
