#include "vitrine/twin/twin_run.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <nlohmann/json.hpp>

#include "vitrine/core/error.h"
#include "vitrine/core/image_io.h"
#include "vitrine/core/progress.h"
#include "vitrine/detect/model_description.h"
#include "vitrine/detect/models.h"
#include "vitrine/eval/detection_coco.h"
#include "vitrine/mapping/mapping_model.h"
#include "vitrine/pose/plane_camera_io.h"
#include "vitrine/twin/office_world.h"
#include "vitrine/twin/twin_pipeline.h"
#include "vitrine/twin/truth_stats.h"
#include "vitrine/twin/twin_sink.h"

namespace vitrine::twin {

void TwinRunOptions::Check() const {
  ProblemList problems("twin run options");
  problems.Require(!source.empty(), "a source is needed (synth, camera[:N], a video, or images)");
  problems.Require(detector == "auto" || detector == "model" || detector == "truth", "--detector must be auto, model or truth");
  if (conf) problems.Require(*conf >= 0 && *conf <= 1, fmt::format("--conf must be in [0, 1], got {}", *conf));
  problems.Require(input_size >= 0, fmt::format("--input-size must be >= 0, got {}", input_size));
  problems.Require(tracker == "lk" || tracker == "none", fmt::format("--tracker must be lk or none, got '{}'", tracker));
  problems.Require(annotate_every >= 0, fmt::format("--annotate-every must be >= 0, got {}", annotate_every));
  problems.Require(video.stride >= 1, fmt::format("--stride must be >= 1, got {}", video.stride));
  problems.Require(video.max_frames >= 0, fmt::format("--max-frames must be >= 0, got {}", video.max_frames));
  problems.Require(std::isfinite(video.fps) && video.fps >= 0, fmt::format("--fps must be >= 0, got {}", video.fps));
  if (periods) {
    for (const double p : *periods) problems.Require(std::isfinite(p) && p > 0, fmt::format("--periods must be > 0, got {}", p));
  }
  problems.ThrowIfAny();
  schedule.Check();
}

TwinRunSummary RunTwin(const TwinRunOptions& options) {
  options.Check();
  auto source = OpenFrameSource(options.source, options.video, options.synth);
  const bool synthetic = source->has_truth();
  const std::string det_mode = options.detector == "auto" ? (synthetic ? "truth" : "model") : options.detector;
  if (det_mode == "truth" && !synthetic) throw OptionsError("detector \"truth\" needs the synthetic source (only it has exact boxes)");

  TwinPipelineOptions po;
  po.schedule = options.schedule;
  po.schedule.track = options.tracker == "lk";
  TwinOptions to = options.twin;
  // The given class config, else the shipped one (the defaults plus the score thresholds fitted per model).
  po.classes = detect::LoadClassConfigOrDefault(options.class_config);
  if (!options.class_config.empty()) to.mobility = MobilityConfig::FromClassConfig(po.classes);
  if (options.periods) {
    for (int i = 0; i < 3; ++i) to.mobility.period_s[i] = (*options.periods)[i];
  }
  std::unique_ptr<BoxDetector> boxes;
  if (det_mode == "model") {
    detect::DetectorOptions d = detect::ResolveModel(options.model, options.model_weights, options.model_onnx);
    if (options.input_size > 0) d.input_size = {options.input_size, options.input_size};
    const std::vector<eval::CocoCategory> model_classes = detect::ModelClasses(d);
    if (options.conf) {
      d.conf_threshold = *options.conf;
    } else {
      detect::ApplyFittedThresholds(d, po.classes);
    }
    d.keep_classes = po.classes.ClassIndices(model_classes);
    // Boxes below the detector's lowest per-class threshold never reach the twin; the detector applies the rest.
    po.min_score = d.class_thresholds.empty() ? d.conf_threshold
                                              : *std::min_element(d.class_thresholds.begin(), d.class_thresholds.end());
    boxes = std::make_unique<ModelBoxDetector>(std::make_unique<detect::Detector>(d), po.classes, po.min_score);
  } else {
    boxes = std::make_unique<TruthBoxDetector>(po.classes);
  }
  std::optional<FloorMapper> mapper;
  if (!options.mapping.empty()) mapper.emplace(std::shared_ptr<const mapping::MappingModel>(mapping::LoadMappingModel(options.mapping)));
  else if (!options.plane_camera.empty()) mapper.emplace(pose::ReadPlaneCamera(options.plane_camera));
  else if (source->floor_camera()) mapper.emplace(*source->floor_camera());
  else throw OptionsError("give --mapping MODEL.json or --plane-camera CAMERA.json: how image points map to the floor plan");

  // Floor-plan extent: the synthetic room, else grown from what is seen.
  Eigen::Vector2d lo(0, 0), hi(6, 6);
  if (synthetic) hi = OfficeWorld(options.synth.world).RoomSize();
  to.grid_origin = lo;
  to.grid_cell = 0.2;
  to.grid_cols = static_cast<int>(std::ceil((hi.x() - lo.x()) / to.grid_cell));
  to.grid_rows = static_cast<int>(std::ceil((hi.y() - lo.y()) / to.grid_cell));
  TwinState state(to);
  // Changes go to the JSON lines log (kept only when there is an output folder) and to `publish`.
  class RunSink final : public TwinSink {
   public:
    RunSink(bool keep, TwinSink* next) : keep_(keep), next_(next) {}
    void Publish(const std::vector<TwinChange>& changes, double time) override {
      count_ += static_cast<int>(changes.size());
      if (keep_) log_.Publish(changes, time);
      if (next_) next_->Publish(changes, time);
    }
    int count() const { return count_; }
    void Write(const fs::path& path) const { log_.Write(path); }

   private:
    bool keep_;
    TwinSink* next_;
    JsonLinesSink log_;
    int count_ = 0;
  } sink(!options.output.empty(), options.publish);
  state.SetSink(&sink);
  TwinPipeline pipeline(std::move(boxes), *mapper, state, po);
  const std::string schedule = fmt::format("{} every {} frame(s), {}", po.schedule.async ? "detector thread offered" : "detect",
                                           po.schedule.detect_every, po.schedule.track ? "optical-flow tracker between" : "no tracker");
  spdlog::info("twin run: {} | detector: {} | {} | floor: {}", source->Describe(),
               det_mode == "truth" ? "exact boxes from the renderer" : "model", schedule, mapper->Describe());

  const fs::path dir = options.output;
  if (!dir.empty()) {
    EnsureDirectory(dir);
    if (options.annotate_every > 0) EnsureDirectory(dir / "frames");
  }
  const std::size_t expected = synthetic ? static_cast<std::size_t>(options.synth.duration_s / options.synth.frame_interval_s) + 1 : 0;
  Progress progress("twin", expected);
  int frames = 0, observations = 0;
  double detect_ms = 0, track_ms = 0, yaw_ms = 0, map_ms = 0, update_ms = 0, total_s = 0;
  TruthTracking truth_tracking;
  std::map<std::string, int> changes;
  FrameReport last;
  cv::Mat last_image;
  std::vector<WorldItem> last_world;
  while (!(options.should_stop && options.should_stop())) {
    std::optional<Frame> frame = source->Next();
    if (!frame) break;
    const auto t1 = std::chrono::steady_clock::now();
    FrameReport r = pipeline.Process(*frame);
    total_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - t1).count();
    frames++;
    observations += static_cast<int>(r.observations.size());
    if (r.detected_on >= 0 || !po.schedule.async) detect_ms += r.detect_ms;  // async: the worker's time per applied result
    track_ms += r.track_ms, yaw_ms += r.yaw_ms, map_ms += r.map_ms, update_ms += r.update_ms;
    if (synthetic) {
      AssignTruthByIou(r.observations, frame->truth);
      truth_tracking.Add(r, *frame, state);
    }
    for (const auto& c : r.changes) changes[fmt::format("{}:{}", ChangeKindName(c.kind), MobilityName(c.object.mobility))]++;
    if (!dir.empty() && options.annotate_every > 0 && frame->index % options.annotate_every == 0)
      WriteImage(dir / "frames" / fmt::format("frame_{:06d}.jpg", frame->index), DrawTwinFrame(frame->image, r, state));
    last = std::move(r);
    last_image = frame->image;
    last_world = frame->world;
    progress.Advance();
  }
  progress.Finish();
  if (frames == 0) throw InputError(options.source, "no frames");

  const BoxScheduler& sched = pipeline.scheduler();
  const double fps = total_s > 0 ? frames / total_s : 0;
  std::string text = fmt::format("{} frames, {} observations, {} changes published; per frame: perception + update {:.1f} ms = {:.1f} FPS "
                                 "({}detect {:.1f}, track {:.2f}, yaw {:.1f}, map {:.2f}, update {:.2f})\n",
                                 frames, observations, sink.count(), 1000 * total_s / frames, fps, po.schedule.async ? "on this thread; " : "",
                                 po.schedule.async ? 0.0 : detect_ms / frames, track_ms / frames, yaw_ms / frames, map_ms / frames, update_ms / frames);
  text += fmt::format("Schedule: {}; detector {} {} times, {} detections applied", schedule, po.schedule.async ? "offered a frame" : "ran",
                      sched.detector_runs(), sched.detections_applied());
  if (po.schedule.async && sched.detections_applied() > 0) text += fmt::format(" ({:.1f} ms each on the detector thread)", detect_ms / sched.detections_applied());
  text += "\n\n";
  text += "| mobility | period [s] | added | moved | removed |\n|---|---:|---:|---:|---:|\n";
  for (Mobility m : {Mobility::kMovable, Mobility::kPartiallyMovable, Mobility::kImmovable}) {
    auto get = [&](const char* kind) {
      const auto it = changes.find(fmt::format("{}:{}", kind, MobilityName(m)));
      return it == changes.end() ? 0 : it->second;
    };
    text += fmt::format("| {} | {:g} | {} | {} | {} |\n", MobilityName(m), to.mobility.Period(m), get("added"), get("moved"), get("removed"));
  }
  if (synthetic) {
    text += "\nTwin vs. the simulated office at the last frame:\n\n" + FormatAccuracyTable(EvaluateAgainstWorld(state, last_world));
    text += "\nOver the run (observations paired with items by IoU with the exact boxes; error of the twin object while observed):\n\n" +
            FormatTruthTrackingTable(truth_tracking.Rows());
  }
  TwinRunSummary summary{frames, observations, sink.count(), sched.detector_runs(), sched.detections_applied(), fps, truth_tracking.total_switches(), text};
  if (dir.empty()) return summary;
  sink.Write(dir / "changes.jsonl");
  WriteFileAtomically(dir / "twin.json", state.ToJson() + "\n");
  WriteFileAtomically(dir / "summary.md", text);
  WriteImage(dir / "last_frame.png", last_image);
  if (mapper->has_geometry()) pose::WritePlaneCamera(dir / "floor_camera.json", mapper->geometry());
  nlohmann::json seen = nlohmann::json::array();
  for (const auto& fo : last.observations) {
    const auto& o = fo.observation;
    nlohmann::json j = {{"class", o.object_class}, {"box", {fo.box.x, fo.box.y, fo.box.width, fo.box.height}}, {"score", fo.score},
                        {"x", o.position.x()}, {"y", o.position.y()}, {"yaw_deg", fo.yaw_ok ? nlohmann::json(o.yaw_deg) : nlohmann::json()}};
    for (const auto& w : last_world) {
      if (fo.truth_id != 0 && w.id == fo.truth_id)
        j["truth"] = {{"id", w.id}, {"x", w.position.x()}, {"y", w.position.y()}, {"yaw_deg", std::isfinite(w.yaw_deg) ? nlohmann::json(w.yaw_deg) : nlohmann::json()}};
    }
    seen.push_back(j);
  }
  WriteFileAtomically(dir / "last_observations.json", seen.dump(1) + "\n");
  WriteImage(dir / "annotated.png", DrawTwinFrame(last_image, last, state));
  if (!synthetic) {
    for (const auto& o : state.objects()) lo = lo.cwiseMin(o.position - Eigen::Vector2d::Constant(0.5)), hi = hi.cwiseMax(o.position + Eigen::Vector2d::Constant(0.5));
  }
  WriteImage(dir / "floor_plan.png", RenderFloorPlan(state, lo, hi, 80, synthetic ? &last_world : nullptr));
  WriteImage(dir / "occupancy.png", RenderOccupancy(state.occupancy(), 16));
  spdlog::info("wrote {}/changes.jsonl, twin.json, summary.md, last_frame.png, annotated.png, floor_plan.png, occupancy.png", dir.string());
  return summary;
}

}  // namespace vitrine::twin
