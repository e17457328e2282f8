#include "vitrine/server/twin_stream.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <atomic>
#include <deque>
#include <map>
#include <mutex>
#include <utility>

#include "vitrine/core/error.h"

namespace vitrine::server {

namespace {

using Text = std::shared_ptr<const std::string>;

// One update as the hub keeps it: the state text is shared by the snapshot map, the history and the
// subscribers' coalescing buffers.
struct Update {
  std::string id;
  Text state;  // null for a removal
};

struct Batch {
  uint64_t seq = 0;
  std::vector<Update> updates;
  Text text;  // the delta message
};
using BatchPtr = std::shared_ptr<const Batch>;

std::string Quote(const std::string& s) { return nlohmann::json(s).dump(); }

void AppendUpdates(std::string& out, const std::vector<const Update*>& updates) {
  out += "\"updates\":[";
  bool first = true;
  for (const Update* u : updates) {
    if (!first) out += ',';
    first = false;
    out += "{\"id\":";
    out += Quote(u->id);
    if (u->state) {
      out += ",\"state\":";
      out += *u->state;
    } else {
      out += ",\"removed\":true";
    }
    out += '}';
  }
  out += ']';
}

Text DeltaText(uint64_t seq, uint64_t base, bool coalesced, const std::vector<const Update*>& updates) {
  std::string out;
  out.reserve(64 + updates.size() * 96);
  out += "{\"type\":\"delta\",\"seq\":";
  out += std::to_string(seq);
  out += ",\"base\":";
  out += std::to_string(base);
  if (coalesced) out += ",\"coalesced\":true";
  out += ',';
  AppendUpdates(out, updates);
  out += '}';
  return std::make_shared<const std::string>(std::move(out));
}

bool IsJsonObjectText(const std::string& text) {
  const auto first = text.find_first_not_of(" \t\r\n");
  if (first == std::string::npos || text[first] != '{') return false;
  return nlohmann::json::accept(text);
}

}  // namespace

void StreamOptions::Check() const {
  ProblemList problems("stream options");
  problems.Require(history >= 1, "history must be at least 1 batch");
  problems.Require(client_buffer >= 1, "client_buffer must be at least 1 message");
  problems.Require(max_message_bytes >= 2, "max_message_bytes must be at least 2");
  problems.ThrowIfAny();
}

// ---------------------------------------------------------------------------------------------------

struct HubCounters {
  std::atomic<uint64_t> messages{0};
  std::atomic<uint64_t> coalesced{0};
  std::atomic<uint64_t> dropped{0};
};

struct StreamSubscription::Impl {
  struct Message {
    Text text;
    uint64_t seq = 0;
    BatchPtr batch;  // set for a delta (so it can be folded), null for a snapshot/resume
  };

  Impl(std::shared_ptr<HubCounters> c, size_t buffer, std::function<void()> ready)
      : counters(std::move(c)), capacity(buffer), on_ready(std::move(ready)) {}

  // Adds a delta; returns whether the owner must be told (it was waiting for a message).
  bool Push(const BatchPtr& batch) {
    std::lock_guard lock(mu);
    if (closed) return false;
    if (coalescing) {
      Fold(*batch);
      counters->dropped.fetch_add(1, std::memory_order_relaxed);
    } else if (queue.size() >= capacity) {
      StartCoalescing();
      Fold(*batch);
      counters->dropped.fetch_add(1, std::memory_order_relaxed);
    } else {
      queue.push_back({batch->text, batch->seq, batch});
      tail_seq = batch->seq;
    }
    const bool notify = waiting;
    waiting = false;
    return notify;
  }

  // Called with mu held: folds every queued delta into `pending` (snapshot/resume messages stay).
  void StartCoalescing() {
    coalescing = true;
    pending.clear();
    pending_base = tail_seq;  // when nothing is folded: the delta applies after the queued messages
    bool have_base = false;
    std::deque<Message> kept;
    uint64_t folded = 0;
    for (Message& m : queue) {
      if (!m.batch) {
        kept.push_back(std::move(m));
        continue;
      }
      if (!have_base) {
        pending_base = m.seq - 1;
        have_base = true;
      }
      Fold(*m.batch);
      ++folded;
    }
    queue = std::move(kept);
    counters->dropped.fetch_add(folded, std::memory_order_relaxed);
  }

  // Called with mu held.
  void Fold(const Batch& batch) {
    for (const Update& u : batch.updates) {
      auto [it, inserted] = pending.try_emplace(u.id, u);
      if (!inserted) {
        it->second = u;
        counters->coalesced.fetch_add(1, std::memory_order_relaxed);
      }
    }
    pending_seq = batch.seq;
  }

  std::optional<Text> Take() {
    std::lock_guard lock(mu);
    if (closed) return std::nullopt;
    if (!queue.empty()) {
      Message m = std::move(queue.front());
      queue.pop_front();
      delivered = m.seq;
      counters->messages.fetch_add(1, std::memory_order_relaxed);
      return m.text;
    }
    if (coalescing) {
      std::vector<const Update*> updates;
      updates.reserve(pending.size());
      for (const auto& [id, u] : pending) updates.push_back(&u);
      Text text = DeltaText(pending_seq, pending_base, true, updates);
      pending.clear();
      coalescing = false;
      delivered = pending_seq;
      tail_seq = pending_seq;
      counters->messages.fetch_add(1, std::memory_order_relaxed);
      return text;
    }
    waiting = true;
    return std::nullopt;
  }

  void Notify() {
    std::lock_guard lock(callback_mu);
    if (on_ready) on_ready();
  }

  void Close() {
    {
      std::lock_guard lock(mu);
      closed = true;
      queue.clear();
      pending.clear();
    }
    std::lock_guard lock(callback_mu);
    on_ready = nullptr;
  }

  std::shared_ptr<HubCounters> counters;
  std::weak_ptr<StreamHub::State> hub;
  const size_t capacity;

  std::mutex mu;
  std::deque<Message> queue;
  bool coalescing = false;
  std::map<std::string, Update> pending;  // latest update per object while coalescing
  uint64_t pending_base = 0;              // the sequence the coalesced delta applies to
  uint64_t pending_seq = 0;               // the sequence it brings the client to
  uint64_t tail_seq = 0;                  // the sequence after every queued message
  uint64_t delivered = 0;
  bool waiting = false;  // Take() found nothing: the next Push must call on_ready
  bool closed = false;

  std::mutex callback_mu;  // held while on_ready runs, so Close() waits for a running call
  std::function<void()> on_ready;
};

struct StreamHub::State {
  std::mutex publish_mu;  // serialises publishers so batches reach subscribers in sequence order
  mutable std::mutex mu;  // guards everything below
  uint64_t seq = 0;
  std::map<std::string, Text> objects;
  std::deque<BatchPtr> history;
  mutable Text snapshot;  // cached SnapshotJson for snapshot_seq
  mutable uint64_t snapshot_seq = 0;
  // Copy-on-write list of subscribers: Publish takes the pointer under mu and fans out without it.
  std::shared_ptr<const std::vector<std::shared_ptr<StreamSubscription::Impl>>> subscribers =
      std::make_shared<const std::vector<std::shared_ptr<StreamSubscription::Impl>>>();
  std::shared_ptr<HubCounters> counters = std::make_shared<HubCounters>();

  // Called with mu held.
  Text Snapshot() const {
    if (snapshot && snapshot_seq == seq) return snapshot;
    std::string out;
    size_t bytes = 64;
    for (const auto& [id, state] : objects) bytes += id.size() + state->size() + 8;
    out.reserve(bytes);
    out += "{\"type\":\"snapshot\",\"seq\":";
    out += std::to_string(seq);
    out += ",\"objects\":{";
    bool first = true;
    for (const auto& [id, state] : objects) {
      if (!first) out += ',';
      first = false;
      out += Quote(id);
      out += ':';
      out += *state;
    }
    out += "}}";
    snapshot = std::make_shared<const std::string>(std::move(out));
    snapshot_seq = seq;
    return snapshot;
  }

  void Remove(const StreamSubscription::Impl* impl) {
    std::lock_guard lock(mu);
    auto next = std::make_shared<std::vector<std::shared_ptr<StreamSubscription::Impl>>>();
    next->reserve(subscribers->size());
    for (const auto& s : *subscribers)
      if (s.get() != impl) next->push_back(s);
    subscribers = std::move(next);
  }
};

// ---------------------------------------------------------------------------------------------------

StreamSubscription::StreamSubscription(std::shared_ptr<Impl> impl) : impl_(std::move(impl)) {}

StreamSubscription::~StreamSubscription() {
  impl_->Close();
  if (auto hub = impl_->hub.lock()) hub->Remove(impl_.get());
}

std::optional<std::shared_ptr<const std::string>> StreamSubscription::Take() { return impl_->Take(); }

void StreamSubscription::Close() { impl_->Close(); }

uint64_t StreamSubscription::delivered_seq() const {
  std::lock_guard lock(impl_->mu);
  return impl_->delivered;
}

// ---------------------------------------------------------------------------------------------------

StreamHub::StreamHub(StreamOptions options) : options_(std::move(options)), state_(std::make_shared<State>()) {
  options_.Check();
}

StreamHub::~StreamHub() = default;

uint64_t StreamHub::Publish(std::vector<StreamUpdate> updates) {
  // Validate and convert outside every lock.
  auto batch = std::make_shared<Batch>();
  batch->updates.reserve(updates.size());
  for (size_t i = 0; i < updates.size(); ++i) {
    StreamUpdate& u = updates[i];
    const std::string where = "update " + std::to_string(i) + (u.object_id.empty() ? "" : " (" + u.object_id + ")");
    if (u.object_id.empty()) throw InputError("stream update", where + ": empty object id");
    if (u.object_id.size() > 256) throw InputError("stream update", where + ": object id longer than 256 bytes");
    Update out;
    out.id = std::move(u.object_id);
    if (!u.removed) {
      if (u.json.size() > options_.max_message_bytes)
        throw InputError("stream update", where + ": state of " + std::to_string(u.json.size()) +
                                              " bytes exceeds the limit of " +
                                              std::to_string(options_.max_message_bytes));
      if (!IsJsonObjectText(u.json)) throw InputError("stream update", where + ": state is not a JSON object");
      out.state = std::make_shared<const std::string>(std::move(u.json));
    }
    batch->updates.push_back(std::move(out));
  }
  State& s = *state_;
  std::lock_guard publish_lock(s.publish_mu);
  if (batch->updates.empty()) {
    std::lock_guard lock(s.mu);
    return s.seq;
  }
  std::shared_ptr<const std::vector<std::shared_ptr<StreamSubscription::Impl>>> subscribers;
  {
    std::lock_guard lock(s.mu);
    batch->seq = s.seq + 1;
    std::vector<const Update*> view;
    view.reserve(batch->updates.size());
    for (const Update& u : batch->updates) view.push_back(&u);
    batch->text = DeltaText(batch->seq, batch->seq - 1, false, view);
    s.seq = batch->seq;
    for (const Update& u : batch->updates) {
      if (u.state)
        s.objects[u.id] = u.state;
      else
        s.objects.erase(u.id);
    }
    s.history.push_back(batch);
    while (s.history.size() > options_.history) s.history.pop_front();
    subscribers = s.subscribers;
  }
  const BatchPtr shared = batch;
  for (const auto& sub : *subscribers)
    if (sub->Push(shared)) sub->Notify();
  return shared->seq;
}

uint64_t StreamHub::sequence() const {
  std::lock_guard lock(state_->mu);
  return state_->seq;
}

std::string StreamHub::SnapshotJson() const {
  std::lock_guard lock(state_->mu);
  return *state_->Snapshot();
}

std::unique_ptr<StreamSubscription> StreamHub::Subscribe(std::optional<uint64_t> since,
                                                         std::function<void()> on_ready) {
  State& s = *state_;
  auto impl = std::make_shared<StreamSubscription::Impl>(s.counters, options_.client_buffer, std::move(on_ready));
  {
    std::lock_guard lock(s.mu);
    // History covers `since` when every batch after it is still kept (or there is none after it).
    const uint64_t oldest = s.history.empty() ? s.seq + 1 : s.history.front()->seq;
    const bool resumable = since && *since <= s.seq && *since + 1 >= oldest;
    {
      std::lock_guard sub_lock(impl->mu);
      if (resumable) {
        auto text = std::make_shared<const std::string>("{\"type\":\"resume\",\"since\":" + std::to_string(*since) +
                                                        ",\"seq\":" + std::to_string(s.seq) + "}");
        impl->queue.push_back({std::move(text), *since, nullptr});
        impl->tail_seq = *since;
      } else {
        impl->queue.push_back({s.Snapshot(), s.seq, nullptr});
        impl->tail_seq = s.seq;
      }
    }
    if (resumable) {
      for (const BatchPtr& b : s.history)
        if (b->seq > *since) impl->Push(b);
    }
    impl->hub = state_;
    auto next = std::make_shared<std::vector<std::shared_ptr<StreamSubscription::Impl>>>(*s.subscribers);
    next->push_back(impl);
    s.subscribers = std::move(next);
  }
  return std::unique_ptr<StreamSubscription>(new StreamSubscription(impl));
}

StreamHub::Counters StreamHub::counters() const {
  Counters c;
  c.messages = state_->counters->messages.load(std::memory_order_relaxed);
  c.coalesced = state_->counters->coalesced.load(std::memory_order_relaxed);
  c.dropped = state_->counters->dropped.load(std::memory_order_relaxed);
  std::lock_guard lock(state_->mu);
  c.clients = state_->subscribers->size();
  return c;
}

}  // namespace vitrine::server
