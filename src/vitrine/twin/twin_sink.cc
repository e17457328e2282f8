#include "vitrine/twin/twin_sink.h"

#include <cmath>
#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>

#include "vitrine/core/colormap.h"

namespace vitrine::twin {

std::string ChangeToJson(const TwinChange& c) {
  nlohmann::json j = {{"t", c.time},
                      {"change", ChangeKindName(c.kind)},
                      {"id", c.object.id},
                      {"class", c.object.object_class},
                      {"mobility", MobilityName(c.object.mobility)},
                      {"x", c.object.position.x()},
                      {"y", c.object.position.y()}};
  j["yaw_deg"] = std::isfinite(c.object.yaw_deg) ? nlohmann::json(c.object.yaw_deg) : nlohmann::json(nullptr);
  return j.dump();
}

void JsonLinesSink::Publish(const std::vector<TwinChange>& changes, double) {
  for (const auto& c : changes) {
    text_ += ChangeToJson(c);
    text_ += '\n';
    ++count_;
  }
}

void JsonLinesSink::Write(const fs::path& path) const { WriteFileAtomically(path, text_); }

cv::Mat RenderOccupancy(const OccupancyGrid& grid, int ppc) {
  cv::Mat field(grid.rows, grid.cols, CV_32F);
  for (int r = 0; r < grid.rows; ++r)
    for (int c = 0; c < grid.cols; ++c) field.at<float>(grid.rows - 1 - r, c) = static_cast<float>(grid.At(c, r));
  cv::Mat big;
  cv::resize(field, big, cv::Size(grid.cols * ppc, grid.rows * ppc), 0, 0, cv::INTER_NEAREST);
  ColormapOptions o;
  o.unit = "s";
  o.colormap = 11;  // cv::COLORMAP_HOT
  return ColorizeScalarField(big, o);
}

}  // namespace vitrine::twin
