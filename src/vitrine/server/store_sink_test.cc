#include "vitrine/server/store_sink.h"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "vitrine/testing/test_utils.h"
#include "vitrine/twin/office_simulation.h"

namespace vitrine::server {
namespace {

twin::TwinChange Change(twin::TwinChange::Kind kind, int id, double x, double t) {
  twin::TwinChange c;
  c.kind = kind;
  c.time = t;
  c.object.id = id;
  c.object.object_class = "chair";
  c.object.position = {x, 1.0};
  c.object.first_seen = 0;
  c.object.last_seen = t;
  return c;
}

TEST(StoreSink, WritesTheStoreThenTheStream) {
  vitrine::testing::TempDir dir;
  Store store(dir / "s.db");
  auto hub = std::make_shared<StreamHub>();
  StoreSink sink(store, hub, "cam0", 1000);
  using K = twin::TwinChange::Kind;
  sink.Publish({Change(K::kAdded, 1, 0.5, 1), Change(K::kAdded, 2, 2.0, 1)}, 1);
  sink.Publish({Change(K::kMoved, 1, 0.9, 2), Change(K::kRemoved, 2, 2.0, 2)}, 2);
  sink.Publish({}, 3);  // nothing: no empty transaction, no stream batch
  EXPECT_EQ(hub->sequence(), 2u);
  const auto objects = store.ListTwinObjects();
  ASSERT_EQ(objects.size(), 1u);
  EXPECT_EQ(objects[0].id, "twin/1");
  EXPECT_DOUBLE_EQ(objects[0].x, 0.9);
  EXPECT_DOUBLE_EQ(objects[0].last_seen, 1002);
  EXPECT_EQ(objects[0].source, "cam0");
  EXPECT_FALSE(objects[0].yaw_deg.has_value());  // NaN yaw: unknown
  EXPECT_EQ(store.PoseHistory(0, 1e9).size(), 3u);  // two adds and one move; removals have no pose
  const auto snapshot = nlohmann::json::parse(hub->SnapshotJson());
  ASSERT_TRUE(snapshot["objects"].contains("twin/1"));
  EXPECT_FALSE(snapshot["objects"].contains("twin/2"));
  EXPECT_DOUBLE_EQ(snapshot["objects"]["twin/1"]["x"].get<double>(), 0.9);
}

TEST(StoreSink, TheSimulatedOfficeFillsStoreAndStreamAlike) {
  vitrine::testing::TempDir dir;
  Store store(dir / "s.db");
  auto hub = std::make_shared<StreamHub>();
  StoreSink sink(store, hub, "synth");
  twin::TwinState state;
  state.SetSink(&sink);
  twin::OfficeSimulationOptions sim;
  sim.duration_s = 60;
  twin::RunOfficeSimulation(sim, state);
  const auto objects = store.ListTwinObjects();
  ASSERT_FALSE(objects.empty());
  const auto snapshot = nlohmann::json::parse(hub->SnapshotJson());
  EXPECT_EQ(snapshot["objects"].size(), objects.size());
  for (const auto& o : objects) EXPECT_TRUE(snapshot["objects"].contains(o.id)) << o.id;
  EXPECT_GT(store.PoseSampleCount(), static_cast<int64_t>(objects.size()));
}

}  // namespace
}  // namespace vitrine::server
