#pragma once
// The twin's way into the server: a twin::TwinSink that writes every batch of changes into the store
// (objects + pose history, one durable transaction) and then publishes it on the live stream.
#include <memory>
#include <string>

#include "vitrine/server/store.h"
#include "vitrine/server/twin_stream.h"
#include "vitrine/twin/twin_state.h"

namespace vitrine::server {

class StoreSink final : public twin::TwinSink {
 public:
  // `source`: the camera or source name stored with each object; `time_offset`: added to the twin's
  // clock for the stored times (e.g. the unix time the run started, so history is in wall time).
  StoreSink(Store& store, std::shared_ptr<StreamHub> hub, std::string source, double time_offset = 0);
  void Publish(const std::vector<twin::TwinChange>& changes, double time) override;
  int64_t changes() const { return changes_; }

 private:
  Store& store_;
  std::shared_ptr<StreamHub> hub_;
  std::string source_;
  double time_offset_;
  int64_t changes_ = 0;
};

// "twin/<id>": the id objects of the twin have in the store, the REST API and the stream.
std::string TwinObjectId(int twin_id);
TwinObjectRow ToRow(const twin::TwinObject& object, const std::string& source, double time_offset);

}  // namespace vitrine::server
