#include "vitrine/twin/twin_state.h"

#include <gtest/gtest.h>

#include <cmath>

#include "vitrine/core/error.h"
#include "vitrine/testing/test_utils.h"

namespace vitrine::twin {
namespace {

Observation Obs(const std::string& c, double x, double y, double yaw = std::numeric_limits<double>::quiet_NaN()) { return {c, {x, y}, yaw, 1.0}; }

int Count(const std::vector<TwinChange>& changes, TwinChange::Kind k, const std::string& cls) {
  int n = 0;
  for (const auto& c : changes) n += c.kind == k && c.object.object_class == cls;
  return n;
}

class RecordingSink : public TwinSink {
 public:
  void Publish(const std::vector<TwinChange>& changes, double time) override {
    calls.push_back(time);
    total += static_cast<int>(changes.size());
  }
  std::vector<double> calls;
  int total = 0;
};

TEST(MobilitySchedule, DefaultClassesAndPeriods) {
  MobilityConfig c;
  EXPECT_EQ(c.MobilityOf("person"), Mobility::kMovable);
  EXPECT_EQ(c.MobilityOf("chair"), Mobility::kMovable);
  EXPECT_EQ(c.MobilityOf("keyboard"), Mobility::kPartiallyMovable);
  EXPECT_EQ(c.MobilityOf("tv"), Mobility::kPartiallyMovable);
  EXPECT_EQ(c.MobilityOf("dining table"), Mobility::kImmovable);
  EXPECT_EQ(c.MobilityOf("refrigerator"), Mobility::kImmovable);
  EXPECT_EQ(c.MobilityOf("unicorn"), Mobility::kMovable);
  EXPECT_EQ(c.Period(Mobility::kMovable), 0);
  EXPECT_EQ(c.Period(Mobility::kPartiallyMovable), 300);
  EXPECT_EQ(c.Period(Mobility::kImmovable), 86400);
}

TEST(MobilitySchedule, WhichObjectsUpdateWhen) {
  TwinState twin;
  // t = 0: everything is due (first update of every class).
  auto ch = twin.Update({Obs("person", 0, 0), Obs("keyboard", 1, 1), Obs("dining table", 2, 2)}, 0);
  EXPECT_EQ(ch.size(), 3u);
  // Every frame moves the person; the keyboard moved too but is not due until t = 300.
  for (double t : {1.0, 2.0, 150.0, 299.0}) {
    ch = twin.Update({Obs("person", t / 1000, 0), Obs("keyboard", 1.5, 1), Obs("dining table", 2, 2)}, t);
    EXPECT_TRUE(twin.IsDue(Mobility::kMovable, t + 0.04));
    EXPECT_EQ(Count(ch, TwinChange::Kind::kMoved, "keyboard"), 0) << t;
  }
  EXPECT_FALSE(twin.IsDue(Mobility::kPartiallyMovable, 299.9));
  EXPECT_TRUE(twin.IsDue(Mobility::kPartiallyMovable, 300));
  EXPECT_DOUBLE_EQ(twin.NextDue(Mobility::kPartiallyMovable), 300);
  ch = twin.Update({Obs("person", 0.6, 0), Obs("keyboard", 1.5, 1), Obs("dining table", 2.5, 2)}, 300);
  EXPECT_EQ(Count(ch, TwinChange::Kind::kMoved, "keyboard"), 1);
  EXPECT_EQ(Count(ch, TwinChange::Kind::kMoved, "dining table"), 0);  // not due before 24 h
  EXPECT_EQ(Count(ch, TwinChange::Kind::kMoved, "person"), 1);
  // The next keyboard update is 300 s after the last one.
  EXPECT_DOUBLE_EQ(twin.NextDue(Mobility::kPartiallyMovable), 600);
  EXPECT_FALSE(twin.IsDue(Mobility::kImmovable, 86399));
  ch = twin.Update({Obs("dining table", 2.5, 2)}, 86400);
  EXPECT_EQ(Count(ch, TwinChange::Kind::kMoved, "dining table"), 1);
}

TEST(MobilitySchedule, ConfigurablePeriodsAndClasses) {
  testing::TempDir tmp;
  WriteFileAtomically(tmp / "m.json", R"({"periods_s": {"partially_movable": 10, "immovable": 60}, "classes": {"keyboard": "immovable", "plant": "immovable"}})");
  TwinOptions o;
  o.mobility = LoadMobilityConfig(tmp / "m.json");
  EXPECT_EQ(o.mobility.MobilityOf("plant"), Mobility::kImmovable);
  EXPECT_EQ(o.mobility.MobilityOf("person"), Mobility::kMovable);  // defaults kept
  TwinState twin(o);
  twin.Update({Obs("laptop", 0, 0), Obs("keyboard", 1, 0)}, 0);
  auto ch = twin.Update({Obs("laptop", 0.5, 0), Obs("keyboard", 1.5, 0)}, 10);
  EXPECT_EQ(Count(ch, TwinChange::Kind::kMoved, "laptop"), 1);
  EXPECT_EQ(Count(ch, TwinChange::Kind::kMoved, "keyboard"), 0);
  ch = twin.Update({Obs("laptop", 0.5, 0), Obs("keyboard", 1.5, 0)}, 60);
  EXPECT_EQ(Count(ch, TwinChange::Kind::kMoved, "keyboard"), 1);

  WriteFileAtomically(tmp / "bad1.json", R"({"periods_s": {"sometimes": 3}})");
  WriteFileAtomically(tmp / "bad2.json", R"({"periods_s": {"movable": -1}})");
  WriteFileAtomically(tmp / "bad3.json", R"({"classes": {"chair": 4}})");
  WriteFileAtomically(tmp / "bad4.json", "[1,");
  for (const char* f : {"bad1.json", "bad2.json", "bad3.json", "bad4.json"}) {
    try {
      LoadMobilityConfig(tmp / f);
      ADD_FAILURE() << f;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(f), std::string::npos);
    }
  }
}

TEST(TwinState, TracksIdsAddsAndRemovesWithSink) {
  TwinOptions o;
  o.max_missed = 2;
  o.smoothing = 1.0;
  TwinState twin(o);
  RecordingSink sink;
  twin.SetSink(&sink);
  twin.Update({Obs("person", 0, 0), Obs("person", 3, 0)}, 0);
  ASSERT_EQ(twin.objects().size(), 2u);
  const int id_a = twin.objects()[0].id, id_b = twin.objects()[1].id;
  // Small motion keeps ids (nearest association), order of observations does not matter.
  auto ch = twin.Update({Obs("person", 3.2, 0), Obs("person", 0.2, 0.1)}, 1);
  EXPECT_EQ(twin.Find(id_a)->position, Eigen::Vector2d(0.2, 0.1));
  EXPECT_EQ(twin.Find(id_b)->position, Eigen::Vector2d(3.2, 0));
  EXPECT_EQ(Count(ch, TwinChange::Kind::kMoved, "person"), 2);
  // Sub-threshold jitter is not a change.
  ch = twin.Update({Obs("person", 3.21, 0), Obs("person", 0.2, 0.11)}, 2);
  EXPECT_TRUE(ch.empty());
  // b leaves: removed after max_missed + 1 frames without it.
  for (double t : {3.0, 4.0}) EXPECT_TRUE(twin.Update({Obs("person", 0.2, 0.1)}, t).empty());
  ch = twin.Update({Obs("person", 0.2, 0.1)}, 5);
  ASSERT_EQ(ch.size(), 1u);
  EXPECT_EQ(ch[0].kind, TwinChange::Kind::kRemoved);
  EXPECT_EQ(ch[0].object.id, id_b);
  EXPECT_EQ(twin.Find(id_b), nullptr);
  EXPECT_EQ(sink.calls, (std::vector<double>{0, 1, 5}));
  EXPECT_EQ(sink.total, 5);
  EXPECT_THROW(twin.Update({}, 4), std::invalid_argument);
}

TEST(TwinState, ReturnsWhichObjectEachObservationUpdated) {
  TwinState twin;
  std::vector<int> ids;
  twin.Update({Obs("person", 0, 0), Obs("person", 3, 0), Obs("dining table", 1, 1)}, 0, &ids);
  ASSERT_EQ(ids.size(), 3u);
  const int a = ids[0], b = ids[1];
  EXPECT_NE(a, b);
  EXPECT_NE(ids[2], 0);
  // Reordered observations map to the same objects; an unmatched one starts a new object,
  // and one without a position is ignored (0).
  twin.Update({Obs("person", 3.1, 0), Obs("person", 0.1, 0), Obs("person", 9, 9), Obs("person", NAN, 0)}, 1, &ids);
  ASSERT_EQ(ids.size(), 4u);
  EXPECT_EQ(ids[0], b);
  EXPECT_EQ(ids[1], a);
  ASSERT_NE(twin.Find(ids[2]), nullptr);
  EXPECT_EQ(twin.Find(ids[2])->position, Eigen::Vector2d(9, 9));
  EXPECT_EQ(ids[3], 0);
  // A class that is not due (immovable: once a day) is not associated.
  twin.Update({Obs("dining table", 1, 1), Obs("person", 0.1, 0)}, 3, &ids);
  EXPECT_EQ(ids[0], 0);
  EXPECT_EQ(ids[1], a);
}

TEST(TwinState, OccupancyAndAssetUse) {
  TwinOptions o;
  o.grid_origin = {0, 0};
  o.grid_cell = 1.0;
  o.grid_cols = o.grid_rows = 4;
  o.smoothing = 1.0;
  o.max_missed = 0;  // a person who jumps beyond the match distance is a new track; drop the old one at once
  TwinState twin(o);
  // A desk at (2.5, 2.5); a person sits at it for 10 s, then walks away for 10 s.
  twin.Update({Obs("dining table", 2.5, 2.5), Obs("person", 2.5, 2.0)}, 0);
  for (int t = 1; t <= 10; ++t) twin.Update({Obs("person", 2.5, 2.0)}, t);
  for (int t = 11; t <= 20; ++t) twin.Update({Obs("person", 0.5, 0.5)}, t);
  const TwinObject* desk = nullptr;
  for (const auto& ob : twin.objects())
    if (ob.object_class == "dining table") desk = &ob;
  ASSERT_NE(desk, nullptr);
  EXPECT_DOUBLE_EQ(desk->observed_s, 20);
  EXPECT_DOUBLE_EQ(desk->in_use_s, 11);  // seconds 0..11 (the move is seen at t = 11)
  EXPECT_DOUBLE_EQ(twin.occupancy().At(2, 2), 11);
  EXPECT_DOUBLE_EQ(twin.occupancy().At(0, 0), 9);
  EXPECT_DOUBLE_EQ(twin.elapsed_s(), 20);
  const std::string json = twin.ToJson();
  EXPECT_NE(json.find("\"utilisation\""), std::string::npos);
  EXPECT_NE(json.find("\"next_due\""), std::string::npos);
}

TEST(TwinState, RejectsBadOptions) {
  TwinOptions o;
  o.match_distance = 0;
  EXPECT_THROW(TwinState{o}, OptionsError);
  o = {};
  o.mobility.period_s[1] = -5;
  EXPECT_THROW(TwinState{o}, OptionsError);
  EXPECT_THROW(ParseMobility("sometimes"), OptionsError);
}

}  // namespace
}  // namespace vitrine::twin

#include "vitrine/twin/office_simulation.h"

namespace vitrine::twin {
namespace {

TEST(OfficeSimulation, ScheduleCountsAndStableFurniture) {
  OfficeSimulationOptions so;
  so.duration_s = 1800;
  so.frame_interval_s = 2;
  TwinState twin;
  const auto r = RunOfficeSimulation(so, twin);
  EXPECT_EQ(r.frames, 901);
  EXPECT_EQ(r.scheduled_updates[0], 901);  // movable: every frame
  EXPECT_EQ(r.scheduled_updates[1], 7);    // partially movable: t = 0, 300, ..., 1800
  EXPECT_EQ(r.scheduled_updates[2], 1);    // immovable: once in 24 h
  int desks = 0;
  for (const auto& ob : twin.objects()) desks += ob.object_class == "dining table";
  EXPECT_EQ(desks, 4);
  EXPECT_EQ(r.changes.count("removed:immovable"), 0u);
  EXPECT_GT(r.changes.at("moved:movable"), 100);
  // Somebody sat at some desk for a while.
  double used = 0;
  for (const auto& ob : twin.objects())
    if (ob.object_class == "dining table") used += ob.in_use_s;
  EXPECT_GT(used, 300);
}

}  // namespace
}  // namespace vitrine::twin

namespace vitrine::twin {
namespace {

// The twin's schedule and the detector's classes of interest come from one configuration.
TEST(MobilitySchedule, DefaultsAndYamlComeFromTheDetectorClassConfig) {
  const detect::ClassConfig classes = detect::DefaultClassConfig();
  const MobilityConfig defaults;
  ASSERT_EQ(defaults.class_mobility.size(), classes.classes.size());
  for (const auto& k : classes.classes) EXPECT_EQ(defaults.MobilityOf(k.name), k.mobility) << k.name;
  EXPECT_DOUBLE_EQ(defaults.Period(Mobility::kPartiallyMovable), 300);
  EXPECT_DOUBLE_EQ(defaults.Period(Mobility::kImmovable), 86400);

  testing::TempDir tmp;
  WriteFileAtomically(tmp / "c.yaml",
                      "classes:\n  - { name: keyboard, mobility: immovable }\n  - { name: person, mobility: movable }\n"
                      "update_period_s: { movable: 0, partially_movable: 30, immovable: 600 }\n");
  const MobilityConfig loaded = LoadMobilityConfig(tmp / "c.yaml");
  EXPECT_EQ(loaded.MobilityOf("keyboard"), Mobility::kImmovable);
  EXPECT_EQ(loaded.class_mobility.size(), 2u);
  EXPECT_DOUBLE_EQ(loaded.Period(Mobility::kImmovable), 600);
}

}  // namespace
}  // namespace vitrine::twin

namespace vitrine::twin {
namespace {

TEST(TwinState, ClassesNotObservedOnAFrameStayDue) {
  TwinState s;  // movable every frame, partially movable every 300 s, immovable every 24 h
  const std::array<bool, 3> movable_only{true, false, false}, all{true, true, true};
  // A tracked frame: only the people are current; the desk waits for a detection.
  s.Update({Obs("person", 1, 1), Obs("dining table", 3, 3)}, 0, nullptr, &movable_only);
  ASSERT_EQ(s.objects().size(), 1u);
  EXPECT_EQ(s.objects()[0].object_class, "person");
  EXPECT_TRUE(s.IsDue(Mobility::kImmovable, 0.1));
  EXPECT_TRUE(s.IsDue(Mobility::kPartiallyMovable, 0.1));
  std::vector<int> ids;
  s.Update({Obs("person", 1.1, 1), Obs("dining table", 3, 3)}, 0.1, &ids, &all);
  EXPECT_EQ(s.objects().size(), 2u);
  EXPECT_NE(ids[1], 0);
  EXPECT_FALSE(s.IsDue(Mobility::kImmovable, 0.2));
  EXPECT_FALSE(s.IsDue(Mobility::kPartiallyMovable, 0.2));  // updated (with no keyboards) at 0.1 s
}

}  // namespace
}  // namespace vitrine::twin
