// BoundedQueue and Mailbox: the hand-over between the SLAM threads. The blocking checks
// give the other thread time to run (a pause) and then look at what it could not have done
// yet; a slow machine can only make them pass for the wrong reason, never fail wrongly.
#include "vitrine/core/bounded_queue.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <memory>
#include <optional>
#include <thread>
#include <vector>

namespace vitrine {
namespace {

// Long enough for a runnable thread to reach its blocking call on a loaded machine.
void Pause() { std::this_thread::sleep_for(std::chrono::milliseconds(50)); }

TEST(BoundedQueue, FifoAndCapacity) {
  BoundedQueue<int> q(3);
  EXPECT_EQ(q.capacity(), 3u);
  EXPECT_EQ(BoundedQueue<int>(0).capacity(), 1u);  // at least one slot
  for (int i = 0; i < 3; ++i) EXPECT_TRUE(q.Push(i));
  EXPECT_EQ(q.size(), 3u);
  for (int i = 0; i < 3; ++i) EXPECT_EQ(q.Pop(), i);
  EXPECT_EQ(q.size(), 0u);
}

TEST(BoundedQueue, PushWaitsWhileFullUntilAPop) {
  BoundedQueue<int> q(2);
  ASSERT_TRUE(q.Push(1));
  ASSERT_TRUE(q.Push(2));
  std::atomic<bool> pushed{false};
  std::thread producer([&] {
    EXPECT_TRUE(q.Push(3));
    pushed = true;
  });
  Pause();
  EXPECT_FALSE(pushed) << "Push returned although the queue was full";
  EXPECT_EQ(q.size(), 2u);
  EXPECT_EQ(q.Pop(), 1);  // frees a slot: the producer goes on
  producer.join();
  EXPECT_TRUE(pushed);
  EXPECT_EQ(q.Pop(), 2);
  EXPECT_EQ(q.Pop(), 3);
}

TEST(BoundedQueue, CloseWakesABlockedPushWhichReturnsFalse) {
  BoundedQueue<int> q(1);
  ASSERT_TRUE(q.Push(1));
  std::atomic<int> result{-1};
  std::thread producer([&] { result = q.Push(2) ? 1 : 0; });
  Pause();
  EXPECT_EQ(result, -1) << "Push returned although the queue was full";
  q.Close();
  producer.join();
  EXPECT_EQ(result, 0);
  // What was queued before Close is still delivered; the refused item is not.
  EXPECT_EQ(q.Pop(), 1);
  EXPECT_EQ(q.Pop(), std::nullopt);
  EXPECT_FALSE(q.Push(3));
  EXPECT_EQ(q.size(), 0u);
}

TEST(BoundedQueue, CloseWakesABlockedPopWithNothing) {
  BoundedQueue<int> q(2);
  std::atomic<bool> returned{false};
  std::optional<int> popped = 42;
  std::thread consumer([&] {
    popped = q.Pop();
    returned = true;
  });
  Pause();
  EXPECT_FALSE(returned) << "Pop returned from an empty open queue";
  q.Close();
  consumer.join();
  EXPECT_TRUE(returned);
  EXPECT_EQ(popped, std::nullopt);
}

TEST(BoundedQueue, PopDrainsAfterCloseThenGivesNothing) {
  BoundedQueue<std::unique_ptr<int>> q(4);  // move-only items
  ASSERT_TRUE(q.Push(std::make_unique<int>(7)));
  ASSERT_TRUE(q.Push(std::make_unique<int>(8)));
  q.Close();
  auto a = q.Pop();
  ASSERT_TRUE(a.has_value());
  EXPECT_EQ(**a, 7);
  auto b = q.Pop();
  ASSERT_TRUE(b.has_value());
  EXPECT_EQ(**b, 8);
  EXPECT_FALSE(q.Pop().has_value());
  EXPECT_FALSE(q.Pop().has_value());  // stays closed
}

TEST(BoundedQueue, WaitEmptyReturnsOnceEverythingWasPopped) {
  BoundedQueue<int> q(4);
  for (int i = 0; i < 4; ++i) ASSERT_TRUE(q.Push(i));
  std::atomic<bool> release{false};
  std::vector<int> got;
  std::thread consumer([&] {
    while (!release) std::this_thread::yield();
    for (int i = 0; i < 4; ++i) got.push_back(*q.Pop());
  });
  std::atomic<bool> empty_seen{false};
  std::thread waiter([&] {
    q.WaitEmpty();
    empty_seen = true;
  });
  Pause();
  EXPECT_FALSE(empty_seen) << "WaitEmpty returned with four items queued";
  release = true;
  consumer.join();
  waiter.join();
  EXPECT_TRUE(empty_seen);
  EXPECT_EQ(got, (std::vector<int>{0, 1, 2, 3}));
  q.WaitEmpty();  // already empty: returns at once
}

TEST(BoundedQueue, OneProducerOneConsumerKeepOrderThroughASmallQueue) {
  BoundedQueue<int> q(2);
  constexpr int kItems = 5000;
  std::vector<int> got;
  got.reserve(kItems);
  std::thread consumer([&] {
    while (auto v = q.Pop()) got.push_back(*v);
  });
  for (int i = 0; i < kItems; ++i) ASSERT_TRUE(q.Push(i));
  q.Close();
  consumer.join();
  ASSERT_EQ(got.size(), static_cast<std::size_t>(kItems));
  for (int i = 0; i < kItems; ++i) ASSERT_EQ(got[static_cast<std::size_t>(i)], i);
}

TEST(Mailbox, KeepsOnlyTheNewest) {
  Mailbox<int> box;
  EXPECT_EQ(box.Take(), std::nullopt);
  box.Put(1);
  box.Put(2);
  box.Put(3);
  EXPECT_EQ(box.Take(), 3);
  EXPECT_EQ(box.Take(), std::nullopt);  // taken once
  box.Put(4);
  EXPECT_EQ(box.Take(), 4);
}

TEST(Mailbox, SharedSnapshotsAreHandedOverNotCopied) {
  Mailbox<std::shared_ptr<const std::vector<int>>> box;
  auto snapshot = std::make_shared<const std::vector<int>>(std::vector<int>{1, 2, 3});
  box.Put(snapshot);
  auto taken = box.Take();
  ASSERT_TRUE(taken.has_value());
  EXPECT_EQ(taken->get(), snapshot.get());
}

TEST(Mailbox, WaitTakeWaitsForAPutAndCloseWakesIt) {
  Mailbox<int> box;
  std::atomic<bool> returned{false};
  std::optional<int> got;
  std::thread reader([&] {
    got = box.WaitTake();
    returned = true;
  });
  Pause();
  EXPECT_FALSE(returned) << "WaitTake returned with nothing put";
  box.Put(5);
  reader.join();
  EXPECT_EQ(got, 5);

  // A newer value replaces an older one that nobody took; WaitTake gets the newest at once.
  box.Put(6);
  box.Put(7);
  EXPECT_EQ(box.WaitTake(), 7);

  returned = false;
  got = 0;
  std::thread closed_reader([&] {
    got = box.WaitTake();
    returned = true;
  });
  Pause();
  EXPECT_FALSE(returned);
  box.Close();
  closed_reader.join();
  EXPECT_EQ(got, std::nullopt);
}

TEST(Mailbox, PutAfterCloseDoesNothing) {
  // bounded_queue.h: "after [Close] Push/Put do nothing".
  Mailbox<int> box;
  box.Put(1);
  box.Close();
  EXPECT_EQ(box.WaitTake(), 1);  // what was put before Close is still there
  box.Put(2);
  EXPECT_EQ(box.Take(), std::nullopt);
  EXPECT_EQ(box.WaitTake(), std::nullopt);
}

}  // namespace
}  // namespace vitrine
