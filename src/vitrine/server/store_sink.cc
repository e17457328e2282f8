#include "vitrine/server/store_sink.h"

#include <cmath>

#include "vitrine/server/api_json.h"

namespace vitrine::server {

std::string TwinObjectId(int twin_id) { return "twin/" + std::to_string(twin_id); }

TwinObjectRow ToRow(const twin::TwinObject& o, const std::string& source, double time_offset) {
  TwinObjectRow r;
  r.id = TwinObjectId(o.id);
  r.object_class = o.object_class;
  r.mobility = twin::MobilityName(o.mobility);
  r.x = o.position.x();
  r.y = o.position.y();
  if (std::isfinite(o.yaw_deg)) r.yaw_deg = o.yaw_deg;
  r.first_seen = o.first_seen + time_offset;
  r.last_seen = o.last_seen + time_offset;
  r.source = source;
  return r;
}

StoreSink::StoreSink(Store& store, std::shared_ptr<StreamHub> hub, std::string source, double time_offset)
    : store_(store), hub_(std::move(hub)), source_(std::move(source)), time_offset_(time_offset) {}

void StoreSink::Publish(const std::vector<twin::TwinChange>& changes, double time) {
  if (changes.empty()) return;
  std::vector<TwinObjectRow> upserts;
  std::vector<std::string> removals;
  std::vector<PoseSample> poses;
  std::vector<StreamUpdate> updates;
  for (const twin::TwinChange& c : changes) {
    const TwinObjectRow row = ToRow(c.object, source_, time_offset_);
    if (c.kind == twin::TwinChange::Kind::kRemoved) {
      removals.push_back(row.id);
      updates.push_back({row.id, "", true});
    } else {
      poses.push_back({row.id, c.time + time_offset_, row.x, row.y, row.yaw_deg});
      updates.push_back({row.id, TwinObjectToJson(row), false});
      upserts.push_back(row);
    }
  }
  // Durable first: what the stream shows is in the store.
  store_.ApplyTwinChanges(upserts, removals, poses);
  if (hub_) hub_->Publish(std::move(updates));
  changes_ += static_cast<int64_t>(changes.size());
}

}  // namespace vitrine::server
