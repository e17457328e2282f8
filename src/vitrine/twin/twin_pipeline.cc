#include "vitrine/twin/twin_pipeline.h"

#include <fmt/format.h>

#include <chrono>
#include <cmath>
#include <algorithm>
#include <limits>
#include <map>
#include <opencv2/imgproc.hpp>

#include "vitrine/core/error.h"

namespace vitrine::twin {
namespace {

double MsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

cv::Scalar MobilityColor(Mobility m) {
  switch (m) {
    case Mobility::kMovable: return {40, 40, 230};             // red
    case Mobility::kPartiallyMovable: return {0, 170, 255};    // orange
    case Mobility::kImmovable: return {200, 120, 30};          // blue
  }
  return {128, 128, 128};
}

void Label(cv::Mat& img, const std::string& text, cv::Point at, const cv::Scalar& color, double scale = 0.42) {
  int base = 0;
  const cv::Size sz = cv::getTextSize(text, cv::FONT_HERSHEY_SIMPLEX, scale, 1, &base);
  at.x = std::clamp(at.x, 0, std::max(0, img.cols - sz.width - 2));
  at.y = std::clamp(at.y, sz.height + 2, img.rows - 2);
  cv::rectangle(img, cv::Rect(at.x, at.y - sz.height - 2, sz.width + 2, sz.height + base + 2), color, cv::FILLED);
  cv::putText(img, text, {at.x + 1, at.y - 1}, cv::FONT_HERSHEY_SIMPLEX, scale, {255, 255, 255}, 1, cv::LINE_AA);
}

}  // namespace

std::map<std::string, Placement> DefaultPlacements() {
  using A = Placement::Anchor;
  return {
      {"person", {A::kBottomCenter, 0.0, 0.15, false}},
      {"chair", {A::kBottomCenter, 0.0, 0.25, false}},
      {"dining table", {A::kBottomCenter, 0.0, 0.4, false}},
      {"couch", {A::kBottomCenter, 0.0, 0.45, false}},
      {"refrigerator", {A::kBottomCenter, 0.0, 0.35, false}},
      {"tv", {A::kBottomCenter, 0.75, 0.1, true, pose::YawOptions::Shape::kTall}},
      {"laptop", {A::kBottomCenter, 0.75, 0.11, true, pose::YawOptions::Shape::kAuto}},  // open or closed
      {"keyboard", {A::kCenter, 0.75, 0.0, true, pose::YawOptions::Shape::kFlat}},
      {"mouse", {A::kCenter, 0.75, 0.0, true, pose::YawOptions::Shape::kFlat}},
  };
}

FloorMapper::FloorMapper(std::shared_ptr<const mapping::MappingModel> model) : model_(std::move(model)) {
  if (!model_ || !model_->fitted()) throw std::invalid_argument("FloorMapper: the mapping model is not fitted");
}

FloorMapper::FloorMapper(const pose::PlaneCamera& floor_camera) : geometry_(floor_camera), has_geometry_(true) {
  geometry_.camera.Check("floor camera");
}

Eigen::Vector2d FloorMapper::Map(const cv::Rect2f& box, const Placement& p) const {
  const double u = box.x + box.width / 2.0;
  const double v = p.anchor == Placement::Anchor::kCenter ? box.y + box.height / 2.0 : box.y + box.height;
  if (model_) return model_->Predict({u, v});
  // Ray through the pixel, cut with the support plane.
  const auto& c = geometry_.camera;
  const Eigen::Vector3d origin = geometry_.plane_from_camera.translation();
  const Eigen::Vector3d dir = geometry_.plane_from_camera.linear() * Eigen::Vector3d((u - c.cx) / c.fx, (v - c.cy) / c.fy, 1.0);
  const double t = (p.support_height - origin.z()) / dir.z();
  if (!(t > 0) || !std::isfinite(t)) return Eigen::Vector2d::Constant(std::numeric_limits<double>::quiet_NaN());
  Eigen::Vector2d xy = (origin + t * dir).head<2>();
  const Eigen::Vector2d away = xy - origin.head<2>();
  if (p.footprint_radius > 0 && away.norm() > 1e-9) xy += p.footprint_radius * away.normalized();
  return xy;
}

std::string FloorMapper::Describe() const {
  if (model_) return fmt::format("mapping model '{}'", model_->Name());
  const Eigen::Vector3d o = geometry_.plane_from_camera.translation();
  return fmt::format("camera geometry (camera at {:.2f}, {:.2f}, {:.2f} m)", o.x(), o.y(), o.z());
}

void TwinPipelineOptions::Check() const {
  classes.Check();
  schedule.Check();
  yaw.Check();
  ProblemList p("twin pipeline options");
  p.Require(min_score >= 0 && min_score <= 1, "min score in [0, 1]");
  p.Require(min_box_pixels >= 1, "min box pixels must be >= 1");
  for (const auto& [name, pl] : placements) {
    p.Require(std::isfinite(pl.support_height) && pl.support_height >= 0 && pl.support_height < 10, fmt::format("placement '{}': support height in [0, 10) m", name));
    p.Require(pl.footprint_radius >= 0 && pl.footprint_radius < 5, fmt::format("placement '{}': footprint radius in [0, 5) m", name));
  }
  p.ThrowIfAny();
}

namespace {

std::unique_ptr<BoxDetector> BoxesFor(detect::Detector* detector, const TwinPipelineOptions& o) {
  if (detector) return std::make_unique<ModelBoxDetector>(*detector, o.classes, o.min_score);
  return std::make_unique<TruthBoxDetector>(o.classes);
}

std::vector<std::string> ClassNames(const detect::ClassConfig& c) {
  std::vector<std::string> names;
  for (const auto& k : c.classes) names.push_back(k.name);
  return names;
}

}  // namespace

TwinPipeline::TwinPipeline(detect::Detector* detector, FloorMapper mapper, TwinState& state, const TwinPipelineOptions& options)
    : TwinPipeline((options.Check(), BoxesFor(detector, options)), std::move(mapper), state, options) {}

TwinPipeline::TwinPipeline(std::unique_ptr<BoxDetector> boxes, FloorMapper mapper, TwinState& state, const TwinPipelineOptions& options)
    : mapper_(std::move(mapper)), state_(state), options_(options) {
  options_.Check();
  scheduler_ = std::make_unique<BoxScheduler>(std::move(boxes), options_.schedule, ClassNames(options_.classes), state_.options().mobility);
}

TwinPipeline::~TwinPipeline() = default;

FrameReport TwinPipeline::Process(const Frame& frame) {
  if (frame.image.empty()) throw InputError(frame.name, "empty frame");
  FrameReport report;
  report.index = frame.index;
  report.time_s = frame.time_s;

  // 1. Boxes with COCO class names: detected on this frame, arrived from the detector
  // thread, or carried by the tracker (the schedule decides).
  const ScheduledBoxes sched = scheduler_->Next(frame, state_);
  report.detector_run = sched.detector_run;
  report.detected_on = sched.detected_on;
  report.detect_ms = sched.detect_ms;
  report.track_ms = sched.track_ms;

  // 2.-3. Yaw and floor position per box; yaw only for fresh detections of classes the
  // schedule updates now (GrabCut is the costly part).
  for (const ScheduledBox& sb : sched.boxes) {
    const DetectedBox& b = sb.box;
    if (b.box.width < options_.min_box_pixels || b.box.height < options_.min_box_pixels) continue;
    const auto pit = options_.placements.find(b.object_class);
    const Placement placement = pit == options_.placements.end() ? Placement{} : pit->second;
    FrameObservation fo;
    fo.box = b.box;
    fo.score = b.score;
    fo.truth_id = b.truth_id;
    fo.track_id = sb.track_id;
    fo.detected = sb.detected;
    fo.observation.object_class = b.object_class;
    fo.observation.confidence = b.score;
    auto t1 = std::chrono::steady_clock::now();
    fo.observation.position = mapper_.Map(b.box, placement);
    report.map_ms += MsSince(t1);
    if (!fo.observation.position.allFinite()) continue;  // above the horizon: not on the floor
    const Mobility m = state_.options().mobility.MobilityOf(b.object_class);
    if (placement.estimate_yaw && sb.detected && sched.covered[static_cast<int>(m)] && state_.IsDue(m, frame.time_s)) {
      auto t2 = std::chrono::steady_clock::now();
      // Rectify to the plane the object lies on (desk top), so its outline keeps its true shape.
      pose::PlaneCamera support;
      if (mapper_.has_geometry()) {
        support = mapper_.geometry();
        support.plane_from_camera.pretranslate(Eigen::Vector3d(0, 0, -placement.support_height));
      }
      pose::YawOptions yo = options_.yaw;
      yo.shape = placement.yaw_shape;
      const pose::YawResult y = pose::EstimateYaw(frame.image, cv::Rect2d(b.box), yo, mapper_.has_geometry() ? &support : nullptr);
      report.yaw_ms += MsSince(t2);
      if (y.ok) {
        fo.yaw_ok = true;
        fo.observation.yaw_deg = y.yaw_deg;
      }
    }
    report.observations.push_back(fo);
  }

  // 4. Twin update (publishes to the state's sink).
  auto t3 = std::chrono::steady_clock::now();
  std::vector<Observation> obs;
  obs.reserve(report.observations.size());
  for (const auto& fo : report.observations) obs.push_back(fo.observation);
  std::vector<int> ids;
  report.changes = state_.Update(obs, frame.time_s, &ids, &sched.covered);
  for (std::size_t i = 0; i < ids.size(); ++i) report.observations[i].twin_id = ids[i];
  report.update_ms = MsSince(t3);
  return report;
}

std::vector<ClassAccuracy> EvaluateAgainstWorld(const TwinState& state, const std::vector<WorldItem>& world, double max_distance) {
  std::map<std::string, ClassAccuracy> by_class;
  for (const auto& w : world) by_class[w.object_class].truth++;
  for (const auto& o : state.objects()) by_class[o.object_class].twin++;
  std::vector<ClassAccuracy> rows;
  for (auto& [cls, row] : by_class) {
    row.object_class = cls;
    struct Pair {
      double d;
      std::size_t w, o;
    };
    std::vector<Pair> pairs;
    for (std::size_t i = 0; i < world.size(); ++i) {
      if (world[i].object_class != cls) continue;
      for (std::size_t j = 0; j < state.objects().size(); ++j) {
        if (state.objects()[j].object_class != cls) continue;
        const double d = (world[i].position - state.objects()[j].position).norm();
        if (d <= max_distance) pairs.push_back({d, i, j});
      }
    }
    std::sort(pairs.begin(), pairs.end(), [](const Pair& a, const Pair& b) { return a.d < b.d || (a.d == b.d && (a.w < b.w || (a.w == b.w && a.o < b.o))); });
    std::vector<bool> used_w(world.size()), used_o(state.objects().size());
    double sum = 0, yaw_sum = 0;
    int yaw_n = 0;
    for (const Pair& p : pairs) {
      if (used_w[p.w] || used_o[p.o]) continue;
      used_w[p.w] = used_o[p.o] = true;
      row.matched++;
      sum += p.d;
      row.max_error_m = std::max(row.max_error_m, p.d);
      const double ty = world[p.w].yaw_deg, oy = state.objects()[p.o].yaw_deg;
      if (std::isfinite(ty) && std::isfinite(oy)) yaw_sum += pose::AngleDifferenceDeg(ty, oy), yaw_n++;
    }
    if (row.matched) row.mean_error_m = sum / row.matched;
    if (yaw_n) row.mean_yaw_error_deg = yaw_sum / yaw_n;
    rows.push_back(row);
  }
  return rows;
}

std::string FormatAccuracyTable(const std::vector<ClassAccuracy>& rows) {
  std::string t = "| class | true | in twin | matched | mean error [m] | max error [m] | mean yaw error [deg] |\n|---|---:|---:|---:|---:|---:|---:|\n";
  for (const auto& r : rows) {
    t += fmt::format("| {} | {} | {} | {} | {:.3f} | {:.3f} | {} |\n", r.object_class, r.truth, r.twin, r.matched, r.mean_error_m, r.max_error_m,
                     std::isfinite(r.mean_yaw_error_deg) ? fmt::format("{:.2f}", r.mean_yaw_error_deg) : std::string("-"));
  }
  return t;
}

cv::Mat DrawTwinFrame(const cv::Mat& image, const FrameReport& report, const TwinState& state) {
  cv::Mat out = image.clone();
  for (const auto& fo : report.observations) {
    const Observation& o = fo.observation;
    const cv::Scalar color = MobilityColor(state.options().mobility.MobilityOf(o.object_class));
    cv::rectangle(out, fo.box, color, 2, cv::LINE_AA);
    std::string text = fo.twin_id != 0 ? fmt::format("{} #{}", o.object_class, fo.twin_id) : o.object_class;
    if (fo.yaw_ok) text += fmt::format(" {:.0f}deg", o.yaw_deg);
    Label(out, text, {static_cast<int>(fo.box.x), static_cast<int>(fo.box.y) - 1}, color, 0.38);
  }
  Label(out, fmt::format("t = {:.0f} s   {} observations   {} twin objects", report.time_s, report.observations.size(), state.objects().size()),
        {4, out.rows - 4}, {60, 60, 60}, 0.45);
  return out;
}

cv::Mat RenderFloorPlan(const TwinState& state, const Eigen::Vector2d& min, const Eigen::Vector2d& max, int ppm, const std::vector<WorldItem>* truth) {
  if (!(max.x() > min.x() && max.y() > min.y()) || ppm < 10 || ppm > 1000) throw std::invalid_argument("RenderFloorPlan: bad extent or scale");
  const int margin = 30;
  const int w = static_cast<int>((max.x() - min.x()) * ppm) + 2 * margin, h = static_cast<int>((max.y() - min.y()) * ppm) + 2 * margin;
  cv::Mat img(h, w, CV_8UC3, cv::Scalar(250, 250, 250));
  auto px = [&](const Eigen::Vector2d& p) {  // +Y up in the picture
    return cv::Point(static_cast<int>(std::lround(margin + (p.x() - min.x()) * ppm)), static_cast<int>(std::lround(h - margin - (p.y() - min.y()) * ppm)));
  };
  for (double x = std::ceil(min.x()); x <= max.x(); x += 1) cv::line(img, px({x, min.y()}), px({x, max.y()}), {225, 225, 225}, 1);
  for (double y = std::ceil(min.y()); y <= max.y(); y += 1) cv::line(img, px({min.x(), y}), px({max.x(), y}), {225, 225, 225}, 1);
  cv::rectangle(img, px(min), px(max), {150, 150, 150}, 1);
  if (truth) {
    for (const auto& t : *truth) {
      const cv::Point p = px(t.position);
      cv::drawMarker(img, p, {150, 150, 150}, cv::MARKER_CROSS, 10, 1);
    }
  }
  for (const auto& o : state.objects()) {
    const cv::Point p = px(o.position);
    const cv::Scalar color = MobilityColor(o.mobility);
    cv::circle(img, p, 6, color, cv::FILLED, cv::LINE_AA);
    if (std::isfinite(o.yaw_deg)) {
      const double a = o.yaw_deg * M_PI / 180.0;
      cv::arrowedLine(img, p, px(o.position + 0.3 * Eigen::Vector2d(std::cos(a), std::sin(a))), color, 2, cv::LINE_AA, 0, 0.3);
    }
    cv::putText(img, fmt::format("{} #{}", o.object_class, o.id), {p.x + 8, p.y - 6}, cv::FONT_HERSHEY_SIMPLEX, 0.38, {40, 40, 40}, 1, cv::LINE_AA);
  }
  Label(img, "movable", {margin, 18}, MobilityColor(Mobility::kMovable));
  Label(img, "partially movable", {margin + 70, 18}, MobilityColor(Mobility::kPartiallyMovable));
  Label(img, "immovable", {margin + 205, 18}, MobilityColor(Mobility::kImmovable));
  if (truth) Label(img, "+ ground truth", {margin + 290, 18}, {150, 150, 150});
  return img;
}

}  // namespace vitrine::twin
