#include "vitrine/twin/truth_stats.h"

#include <gtest/gtest.h>

namespace vitrine::twin {
namespace {

FrameObservation Seen(const std::string& cls, cv::Rect2f box, int twin_id) {
  FrameObservation fo;
  fo.observation.object_class = cls;
  fo.box = box;
  fo.twin_id = twin_id;
  return fo;
}

TEST(TruthStats, ModelBoxesArePairedWithItemsByIou) {
  const std::vector<TruthBox> truth = {{7, "person", {10, 10, 20, 40}, 800}, {8, "person", {12, 12, 20, 40}, 800}, {9, "chair", {100, 100, 30, 30}, 900}};
  std::vector<FrameObservation> obs = {Seen("person", {12, 13, 20, 40}, 0), Seen("person", {11, 11, 20, 40}, 0), Seen("chair", {300, 10, 30, 30}, 0),
                                       Seen("chair", {10, 10, 20, 40}, 0)};
  AssignTruthByIou(obs, truth);
  EXPECT_EQ(obs[0].truth_id, 8);  // the best overlap first, each item once
  EXPECT_EQ(obs[1].truth_id, 7);
  EXPECT_EQ(obs[2].truth_id, 0);  // overlaps nothing
  EXPECT_EQ(obs[3].truth_id, 0);  // a chair box on a person
}

TEST(TruthStats, CountsIdentitySwitchesAndTheTwinsError) {
  TwinState state;
  TruthTracking tracking;
  Frame frame;
  frame.world = {WorldItem{5, "person", {1, 1}}, WorldItem{6, "person", {4, 1}}};
  frame.truth = {{5, "person", {10, 10, 20, 40}, 800}, {6, "person", {60, 10, 20, 40}, 800}};
  // Three frames; on the last the people cross and the twin (nearest first) swaps who is who.
  const std::vector<std::vector<Observation>> positions = {
      {{"person", {1.1, 1}}, {"person", {4, 1}}}, {{"person", {1.1, 1}}, {"person", {4, 1}}}, {{"person", {2.9, 1}}, {"person", {1.2, 1}}}};
  for (int f = 0; f < 3; ++f) {
    FrameReport r;
    std::vector<int> ids;
    state.Update(positions[f], f, &ids);
    for (int i = 0; i < 2; ++i) {
      FrameObservation fo = Seen("person", i == 0 ? frame.truth[0].box : frame.truth[1].box, ids[i]);
      fo.observation = positions[f][i];
      r.observations.push_back(fo);
    }
    AssignTruthByIou(r.observations, frame.truth);
    tracking.Add(r, frame, state);
  }
  const auto rows = tracking.Rows();
  ASSERT_EQ(rows.size(), 1u);
  EXPECT_EQ(rows[0].object_class, "person");
  EXPECT_EQ(rows[0].items, 2);
  EXPECT_EQ(rows[0].visible, 6);
  EXPECT_EQ(rows[0].paired, 6);
  EXPECT_EQ(rows[0].switches, 2);  // both items changed twin id on the last frame
  EXPECT_EQ(tracking.total_switches(), 2);
  EXPECT_GT(rows[0].mean_error_m, 0.0);
  EXPECT_NE(FormatTruthTrackingTable(rows).find("| person | 2 | 6 | 6 |"), std::string::npos);
}

}  // namespace
}  // namespace vitrine::twin
