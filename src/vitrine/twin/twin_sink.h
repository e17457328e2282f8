#pragma once
// Sinks for twin changes: JSON lines (one change per line) kept in memory and
// written atomically, so a replay leaves either the whole log or nothing.
#include <opencv2/core.hpp>
#include <string>

#include "vitrine/twin/twin_state.h"

namespace vitrine::twin {

// {"t": .., "change": "moved", "id": .., "class": .., "mobility": .., "x": .., "y": .., "yaw_deg": ..|null}
std::string ChangeToJson(const TwinChange& change);

class JsonLinesSink final : public TwinSink {
 public:
  void Publish(const std::vector<TwinChange>& changes, double time) override;
  const std::string& text() const { return text_; }
  int count() const { return count_; }
  void Write(const fs::path& path) const;

 private:
  std::string text_;
  int count_ = 0;
};

// Occupant-seconds per cell as a colour image (row 0 = lowest Y at the bottom), with legend.
cv::Mat RenderOccupancy(const OccupancyGrid& grid, int pixels_per_cell = 8);

}  // namespace vitrine::twin
