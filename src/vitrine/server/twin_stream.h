#pragma once
// The live twin stream: a thread-safe hub that numbers batches of object updates, keeps the latest state
// of every object (the snapshot) and a bounded history of deltas, and fans them out to subscribers (the
// WebSocket sessions) through bounded per-subscriber buffers. A subscriber that falls behind does not
// grow an unbounded queue: its buffered deltas are folded into one message holding the latest state of
// each changed object (coalescing), which brings it to the same state as the deltas would have.
// No network headers here; ws_session.h binds a subscription to a Beast WebSocket.
//
// Messages (JSON text, built once per batch and shared by every subscriber):
//   {"type":"snapshot","seq":N,"objects":{"twin/17":{...},...}}
//   {"type":"delta","seq":N,"base":B,"updates":[{"id":"twin/17","state":{...}},{"id":"twin/3","removed":true}]}
//       apply to a view at sequence B to get the view at N; B = N-1 for a plain delta, B < N-1 for a
//       coalesced one (then "coalesced":true is present too).
//   {"type":"resume","since":S,"seq":N}   first message of a resumed subscription (deltas after S follow).
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace vitrine::server {

// One object's new state, or its removal.
struct StreamUpdate {
  std::string object_id;  // stable id, e.g. "twin/17" or "exhibit/3"
  std::string json;       // the object's full state as a JSON object text ("" for a removal)
  bool removed = false;
};

struct StreamOptions {
  size_t history = 4096;               // batches kept for ?since= resume
  size_t client_buffer = 256;          // messages buffered per subscriber before coalescing
  size_t max_message_bytes = 1 << 20;  // largest state text one update may carry
  void Check() const;                  // throws OptionsError
};

class StreamHub;

// One subscriber's bounded buffer. Created by StreamHub::Subscribe; the hub pushes into it from the
// publisher's thread, the owner takes messages from its own thread. Never blocks the publisher beyond
// a short lock; `on_ready` is called (from the publisher's thread, without locks held) when a message
// becomes available after Take() had returned nothing, so the owner should only post work from it.
class StreamSubscription {
 public:
  ~StreamSubscription();  // unsubscribes
  StreamSubscription(const StreamSubscription&) = delete;
  StreamSubscription& operator=(const StreamSubscription&) = delete;

  // The next message to send, or nullopt when there is none (then on_ready fires on the next push).
  std::optional<std::shared_ptr<const std::string>> Take();
  // Stops delivery (idempotent); on_ready is not called after this returns.
  void Close();
  // The sequence number of the last message taken (what the client has applied).
  uint64_t delivered_seq() const;

  struct Impl;

 private:
  friend class StreamHub;
  explicit StreamSubscription(std::shared_ptr<Impl> impl);
  std::shared_ptr<Impl> impl_;
};

class StreamHub {  // thread-safe; publishers and sessions on any thread
 public:
  explicit StreamHub(StreamOptions options = {});
  ~StreamHub();
  StreamHub(const StreamHub&) = delete;
  StreamHub& operator=(const StreamHub&) = delete;

  // Applies a batch and fans it out; returns the sequence number of this batch (1, 2, ...). An empty
  // batch publishes nothing and returns the current sequence. Throws InputError (input "stream update")
  // for an empty id, a state that is not a JSON object, or a state over max_message_bytes; nothing of a
  // refused batch is applied.
  uint64_t Publish(std::vector<StreamUpdate> updates);
  uint64_t sequence() const;
  // {"type":"snapshot","seq":N,"objects":{id: state...}} (ids in sorted order).
  std::string SnapshotJson() const;

  // Subscribes. Without `since` (or when `since` is older than the history or ahead of the current
  // sequence) the first message is a snapshot; with a `since` the history covers, it is a "resume"
  // message followed by the deltas after `since`. Atomic with Publish: no batch is missed or doubled.
  std::unique_ptr<StreamSubscription> Subscribe(std::optional<uint64_t> since, std::function<void()> on_ready);

  struct Counters {
    uint64_t messages = 0;   // messages taken by subscribers (snapshots, resumes, deltas)
    uint64_t coalesced = 0;  // object updates overwritten in a slow subscriber's buffer (never sent)
    uint64_t dropped = 0;    // delta messages not sent as themselves (folded into a coalesced delta)
    size_t clients = 0;      // current subscribers
  };
  Counters counters() const;
  const StreamOptions& options() const { return options_; }

  struct State;

 private:
  StreamOptions options_;
  std::shared_ptr<State> state_;
};

}  // namespace vitrine::server
