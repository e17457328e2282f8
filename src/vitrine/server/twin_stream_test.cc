#include "vitrine/server/twin_stream.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <atomic>
#include <map>
#include <thread>

#include "vitrine/core/error.h"

namespace vitrine::server {
namespace {

using nlohmann::json;

StreamUpdate Set(const std::string& id, int value) {
  return {id, "{\"v\":" + std::to_string(value) + "}", false};
}
StreamUpdate Remove(const std::string& id) { return {id, "", true}; }

// A client's view of the twin, built only from the messages it receives (what a browser does).
struct View {
  uint64_t seq = 0;
  bool have = false;
  std::map<std::string, json> objects;
  int snapshots = 0, deltas = 0, coalesced = 0, resumes = 0;

  void Apply(const std::string& text) {
    const json m = json::parse(text);
    const std::string type = m.at("type");
    if (type == "snapshot") {
      objects.clear();
      for (const auto& [id, state] : m.at("objects").items()) objects[id] = state;
      seq = m.at("seq");
      have = true;
      ++snapshots;
    } else if (type == "resume") {
      if (have) ASSERT_EQ(m.at("since").get<uint64_t>(), seq);
      seq = m.at("since");
      have = true;  // (a resume from 0 starts from the empty twin)
      ++resumes;
    } else if (type == "delta") {
      ASSERT_TRUE(have);
      ASSERT_EQ(m.at("base").get<uint64_t>(), seq) << text;
      ASSERT_GT(m.at("seq").get<uint64_t>(), seq);
      if (m.contains("coalesced")) {
        ++coalesced;
      } else {
        ASSERT_EQ(m.at("seq").get<uint64_t>(), seq + 1);
      }
      for (const auto& u : m.at("updates")) {
        if (u.contains("removed"))
          objects.erase(u.at("id").get<std::string>());
        else
          objects[u.at("id").get<std::string>()] = u.at("state");
      }
      seq = m.at("seq");
      ++deltas;
    } else {
      FAIL() << "unexpected message " << text;
    }
  }
  // Takes every message available.
  void Drain(StreamSubscription& sub) {
    while (auto m = sub.Take()) Apply(**m);
  }
};

std::map<std::string, json> SnapshotObjects(const StreamHub& hub) {
  std::map<std::string, json> out;
  const json snapshot = json::parse(hub.SnapshotJson());  // (kept alive: items() refers into it)
  for (const auto& [id, state] : snapshot.at("objects").items()) out[id] = state;
  return out;
}

TEST(StreamHub, SequenceNumbersIncreaseByBatchAndSnapshotHasLatestState) {
  StreamHub hub;
  EXPECT_EQ(hub.sequence(), 0u);
  EXPECT_EQ(hub.Publish({Set("a", 1), Set("b", 1)}), 1u);
  EXPECT_EQ(hub.Publish({Set("a", 2)}), 2u);
  EXPECT_EQ(hub.Publish({}), 2u);  // empty batch: nothing published
  EXPECT_EQ(hub.Publish({Remove("b"), Set("c", 7)}), 3u);
  const json snap = json::parse(hub.SnapshotJson());
  EXPECT_EQ(snap.at("type"), "snapshot");
  EXPECT_EQ(snap.at("seq"), 3);
  EXPECT_EQ(snap.at("objects"), json::parse(R"({"a":{"v":2},"c":{"v":7}})"));
}

TEST(StreamHub, RefusesBadUpdatesWithoutApplyingAnyOfTheBatch) {
  StreamOptions options;
  options.max_message_bytes = 32;
  StreamHub hub(options);
  hub.Publish({Set("a", 1)});
  EXPECT_THROW(hub.Publish({Set("a", 2), {"", "{}", false}}), InputError);
  EXPECT_THROW(hub.Publish({Set("a", 2), {"b", "[1,2]", false}}), InputError);
  EXPECT_THROW(hub.Publish({Set("a", 2), {"b", "{\"x\":", false}}), InputError);
  EXPECT_THROW(hub.Publish({{"b", "{\"x\":\"" + std::string(40, 'y') + "\"}", false}}), InputError);
  EXPECT_EQ(hub.sequence(), 1u);
  EXPECT_EQ(SnapshotObjects(hub).at("a"), json::parse(R"({"v":1})"));
  StreamOptions bad;
  bad.client_buffer = 0;
  EXPECT_THROW(bad.Check(), OptionsError);
}

TEST(StreamHub, SubscriberGetsSnapshotThenDeltasInOrder) {
  StreamHub hub;
  hub.Publish({Set("a", 1)});
  int ready = 0;
  auto sub = hub.Subscribe(std::nullopt, [&] { ++ready; });
  View view;
  view.Drain(*sub);
  EXPECT_EQ(view.snapshots, 1);
  EXPECT_EQ(view.seq, 1u);
  EXPECT_EQ(ready, 0);  // nothing was awaited yet
  for (int i = 2; i <= 10; ++i) hub.Publish({Set("a", i), Set("o" + std::to_string(i), i)});
  EXPECT_EQ(ready, 1);  // told once, when the first delta arrived after Take() came back empty
  view.Drain(*sub);
  EXPECT_EQ(view.deltas, 9);
  EXPECT_EQ(view.coalesced, 0);
  EXPECT_EQ(view.seq, 10u);
  EXPECT_EQ(sub->delivered_seq(), 10u);
  EXPECT_EQ(view.objects, SnapshotObjects(hub));
  EXPECT_EQ(hub.counters().clients, 1u);
  EXPECT_EQ(hub.counters().messages, 10u);
  sub.reset();
  EXPECT_EQ(hub.counters().clients, 0u);
}

TEST(StreamHub, ResumeReplaysOnlyTheMissedDeltas) {
  StreamHub hub;
  View view;
  {
    auto sub = hub.Subscribe(std::nullopt, [] {});
    hub.Publish({Set("a", 1)});
    hub.Publish({Set("b", 1)});
    view.Drain(*sub);
  }
  ASSERT_EQ(view.seq, 2u);
  hub.Publish({Set("a", 2)});
  hub.Publish({Remove("b")});
  hub.Publish({Set("c", 3)});
  auto sub = hub.Subscribe(view.seq, [] {});
  view.Drain(*sub);
  EXPECT_EQ(view.snapshots, 1);  // only the first connection's
  EXPECT_EQ(view.resumes, 1);
  EXPECT_EQ(view.seq, 5u);
  EXPECT_EQ(view.objects, SnapshotObjects(hub));
  // Resuming at the current sequence: a resume message and nothing else.
  auto current = hub.Subscribe(5, [] {});
  const auto first = current->Take();
  ASSERT_TRUE(first);
  EXPECT_EQ(json::parse(**first).at("type"), "resume");
  EXPECT_FALSE(current->Take());
}

TEST(StreamHub, TooOldOrFutureResumeGetsAFreshSnapshot) {
  StreamOptions options;
  options.history = 3;
  StreamHub hub(options);
  for (int i = 1; i <= 10; ++i) hub.Publish({Set("a", i)});
  for (uint64_t since : {0ull, 1ull, 6ull, 11ull, 1000ull}) {  // history keeps 8..10, so 7..10 resume
    auto sub = hub.Subscribe(since, [] {});
    const auto first = sub->Take();
    ASSERT_TRUE(first);
    EXPECT_EQ(json::parse(**first).at("type"), "snapshot") << "since=" << since;
  }
  for (uint64_t since : {7ull, 9ull, 10ull}) {
    auto sub = hub.Subscribe(since, [] {});
    const auto first = sub->Take();
    ASSERT_TRUE(first);
    EXPECT_EQ(json::parse(**first).at("type"), "resume") << "since=" << since;
  }
}

TEST(StreamHub, SlowSubscriberIsCoalescedToTheLatestStateAndCounted) {
  StreamOptions options;
  options.client_buffer = 4;
  StreamHub hub(options);
  hub.Publish({Set("a", 0), Set("b", 0)});
  auto slow = hub.Subscribe(std::nullopt, [] {});
  auto fast = hub.Subscribe(std::nullopt, [] {});
  View slow_view, fast_view;
  slow_view.Drain(*slow);
  fast_view.Drain(*fast);
  // 100 batches: "a" changes in each, "b" in every tenth, "x<i>" objects appear and some go away.
  for (int i = 1; i <= 100; ++i) {
    std::vector<StreamUpdate> batch{Set("a", i)};
    if (i % 10 == 0) batch.push_back(Set("b", i));
    if (i % 7 == 0) batch.push_back(Set("x" + std::to_string(i), i));
    if (i % 14 == 0) batch.push_back(Remove("x" + std::to_string(i - 7)));
    hub.Publish(std::move(batch));
    fast_view.Drain(*fast);  // the fast subscriber keeps up
  }
  slow_view.Drain(*slow);
  EXPECT_EQ(fast_view.deltas, 100);
  EXPECT_EQ(fast_view.coalesced, 0);
  EXPECT_EQ(slow_view.coalesced, 1);  // the whole backlog became one delta
  EXPECT_LE(slow_view.deltas, 1);
  EXPECT_EQ(slow_view.seq, 101u);
  EXPECT_EQ(slow_view.objects, SnapshotObjects(hub));
  EXPECT_EQ(fast_view.objects, SnapshotObjects(hub));
  const auto c = hub.counters();
  EXPECT_EQ(c.dropped, 100u);  // every delta the slow one did not get as itself
  // Overwritten updates: 100 of "a" and 10 of "b" minus the one final state each; x's appear once and
  // the removed ones once more (their removal overwrites their state).
  EXPECT_EQ(c.coalesced, 99u + 9u + 7u);
  EXPECT_EQ(c.messages, 2u + 100u + 1u);  // 2 snapshots, 100 fast deltas, 1 coalesced
}

TEST(StreamHub, SubscriberThatCatchesUpLeavesCoalescingAndGetsPlainDeltasAgain) {
  StreamOptions options;
  options.client_buffer = 2;
  StreamHub hub(options);
  auto sub = hub.Subscribe(std::nullopt, [] {});
  View view;
  view.Drain(*sub);
  for (int i = 1; i <= 5; ++i) hub.Publish({Set("a", i)});
  view.Drain(*sub);
  EXPECT_EQ(view.coalesced, 1);
  hub.Publish({Set("a", 6)});
  view.Drain(*sub);
  EXPECT_EQ(view.coalesced, 1);
  EXPECT_EQ(view.deltas, 2);
  EXPECT_EQ(view.objects.at("a"), json::parse(R"({"v":6})"));
}

TEST(StreamHub, ConcurrentPublishersAndSubscribersSeeEveryBatchInOrder) {
  StreamOptions options;
  options.client_buffer = 8;
  StreamHub hub(options);
  std::atomic<bool> stop{false};
  constexpr int kPerThread = 500;
  std::vector<std::thread> publishers;
  for (int t = 0; t < 2; ++t)
    publishers.emplace_back([&hub, t] {
      for (int i = 0; i < kPerThread; ++i) hub.Publish({Set("t" + std::to_string(t), i), Set("shared", i)});
    });
  // Subscribers that join at random moments and read continuously; every view must end equal to the hub.
  std::vector<std::thread> readers;
  std::vector<View> views(3);
  for (int r = 0; r < 3; ++r)
    readers.emplace_back([&, r] {
      std::optional<uint64_t> since;
      if (r == 2) since = 0;  // resume from the very start if the history still covers it
      auto sub = hub.Subscribe(since, [] {});
      while (!stop.load()) views[r].Drain(*sub);
      views[r].Drain(*sub);
    });
  for (auto& p : publishers) p.join();
  stop = true;
  for (auto& r : readers) r.join();
  EXPECT_EQ(hub.sequence(), 2u * kPerThread);
  for (const View& v : views) {
    EXPECT_EQ(v.seq, hub.sequence());
    EXPECT_EQ(v.objects, SnapshotObjects(hub));
  }
}

}  // namespace
}  // namespace vitrine::server
