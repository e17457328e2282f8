#pragma once
// How well the twin follows the synthetic office over a run (not only at its last
// frame): each frame's observations are paired with the world's items by IoU with the
// frame's exact boxes, then per class the twin object an item is paired with is
// compared with the item (position error while it is observed) and its identity is
// followed (an identity switch: the item's twin id differs from the one before).
#include <map>
#include <string>
#include <vector>

#include "vitrine/twin/twin_pipeline.h"

namespace vitrine::twin {

// Sets each observation's truth_id to the item of the same class whose exact box it
// overlaps most (IoU >= `min_iou`, greedy, each item once); 0 where none.
void AssignTruthByIou(std::vector<FrameObservation>& observations, const std::vector<TruthBox>& truth, double min_iou = 0.3);

struct TruthTrackingRow {
  std::string object_class;
  int items = 0;           // world items paired at least once
  int paired = 0;          // observation-frames paired with an item and a twin object
  int visible = 0;         // item-frames with an exact box (the item was in view)
  int switches = 0;        // identity switches over all items
  double mean_error_m = 0; // twin object vs. item, over the paired observation-frames
};

class TruthTracking {
 public:
  // After TwinPipeline::Process on a synthetic frame (observations with truth ids).
  void Add(const FrameReport& report, const Frame& frame, const TwinState& state);
  std::vector<TruthTrackingRow> Rows() const;
  int total_switches() const;

 private:
  struct Item {
    std::string object_class;
    int last_twin_id = 0;
    int switches = 0, paired = 0, visible = 0;
    double error_sum = 0;
  };
  std::map<int, Item> items_;
};

std::string FormatTruthTrackingTable(const std::vector<TruthTrackingRow>& rows);

}  // namespace vitrine::twin
