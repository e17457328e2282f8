#pragma once
// Thread hand-over of immutable messages: a bounded FIFO (Push waits while it is full) and a
// one-slot mailbox (Put replaces what was not taken yet; WaitTake waits for a Put). Close() wakes every waiter; after
// it Push/Put do nothing and Pop drains what is left, then returns nullopt.
#include <condition_variable>
#include <cstddef>
#include <deque>
#include <mutex>
#include <optional>

namespace vitrine {

template <typename T>
class BoundedQueue {
 public:
  explicit BoundedQueue(std::size_t capacity) : capacity_(capacity < 1 ? 1 : capacity) {}

  // Waits while full; returns false when the queue is closed.
  bool Push(T value) {
    std::unique_lock lock(mutex_);
    not_full_.wait(lock, [&] { return closed_ || items_.size() < capacity_; });
    if (closed_) return false;
    items_.push_back(std::move(value));
    not_empty_.notify_one();
    return true;
  }
  // Waits for an item; nullopt once closed and drained.
  std::optional<T> Pop() {
    std::unique_lock lock(mutex_);
    not_empty_.wait(lock, [&] { return closed_ || !items_.empty(); });
    if (items_.empty()) return std::nullopt;
    T value = std::move(items_.front());
    items_.pop_front();
    not_full_.notify_one();
    if (items_.empty()) drained_.notify_all();
    return value;
  }
  // Waits until every pushed item was popped (or the queue is closed).
  void WaitEmpty() {
    std::unique_lock lock(mutex_);
    drained_.wait(lock, [&] { return closed_ || items_.empty(); });
  }
  void Close() {
    std::lock_guard lock(mutex_);
    closed_ = true;
    not_empty_.notify_all();
    not_full_.notify_all();
    drained_.notify_all();
  }
  std::size_t size() const {
    std::lock_guard lock(mutex_);
    return items_.size();
  }
  std::size_t capacity() const { return capacity_; }

 private:
  const std::size_t capacity_;
  mutable std::mutex mutex_;
  std::condition_variable not_empty_, not_full_, drained_;
  std::deque<T> items_;
  bool closed_ = false;
};

template <typename T>
class Mailbox {
 public:
  void Put(T value) {
    std::lock_guard lock(mutex_);
    if (closed_) return;
    value_ = std::move(value);
    changed_.notify_all();
  }
  // What was put since the last Take, if anything (does not wait).
  std::optional<T> Take() {
    std::lock_guard lock(mutex_);
    std::optional<T> out = std::move(value_);
    value_.reset();
    return out;
  }
  // Waits until something is put (or Close); nullopt when closed with nothing put.
  std::optional<T> WaitTake() {
    std::unique_lock lock(mutex_);
    changed_.wait(lock, [&] { return closed_ || value_.has_value(); });
    std::optional<T> out = std::move(value_);
    value_.reset();
    return out;
  }
  void Close() {
    std::lock_guard lock(mutex_);
    closed_ = true;
    changed_.notify_all();
  }

 private:
  std::mutex mutex_;
  std::condition_variable changed_;
  std::optional<T> value_;
  bool closed_ = false;
};

}  // namespace vitrine
