#pragma once
// The twin's update loop as one call (what `vitrine twin run` does, and what a server
// hosting a live twin will run): frames from a source -> detections -> yaw -> floor
// positions -> TwinState, with the published changes, a summary and the output files.
#include <array>
#include <functional>
#include <optional>
#include <string>

#include "vitrine/core/file_util.h"
#include "vitrine/twin/box_scheduler.h"
#include "vitrine/twin/frame_source.h"
#include "vitrine/twin/twin_state.h"

namespace vitrine::twin {

struct TwinRunOptions {
  std::string source;  // synth | camera | camera:N | a video file | an image folder or glob
  VideoSourceOptions video;
  SyntheticOfficeOptions synth;
  // auto | model | truth (truth: the synthetic office's exact boxes; auto: truth for synth, else model).
  std::string detector = "auto";
  // The model (empty: the shipped Yolo-Fastest): Darknet cfg + weights, or an ONNX YOLO export.
  // The model (detect::ResolveModel): a description or a Darknet cfg (+ weights), or an ONNX file; empty: the
  // shipped default.
  std::string model, model_weights, model_onnx;
  int input_size = 0;  // network input side (0: the model's)
  // Score threshold for every class; unset: the thresholds fitted for the model in the class config, else the model's.
  std::optional<float> conf;
  // When to detect (--detect-every N, --detect-async) and what carries boxes in between.
  DetectScheduleOptions schedule;
  std::string tracker = "lk";  // lk (optical flow) | none
  // How image points map to the floor (one of them, unless the source knows its camera).
  std::string mapping;       // a mapping model JSON (`vitrine mapping fit`)
  std::string plane_camera;  // the camera w.r.t. the floor (JSON, pose/plane_camera_io.h)
  std::string class_config;  // classes, mobility and periods (YAML/JSON); empty: the defaults
  std::optional<std::array<double, 3>> periods;  // movable, partially movable, immovable (s)
  TwinOptions twin;
  int annotate_every = 0;  // write every n-th annotated frame to output/frames/ (0: none)
  fs::path output;         // folder for the files (empty: none; changes are then not kept in memory)
  // Also receives every change as it happens (e.g. the server's store + stream sink); not owned.
  TwinSink* publish = nullptr;
  // Checked before each frame: true ends the run early (a server stopping). Empty: run to the source's end.
  std::function<bool()> should_stop;
  void Check() const;
};

struct TwinRunSummary {
  int frames = 0, observations = 0;
  int changes_published = 0;
  int detector_runs = 0, detections_applied = 0;
  double fps = 0;             // frames / time in the loop (perception + update; the source not counted)
  int identity_switches = 0;  // synth: over all items (truth_stats.h)
  std::string text;  // timings, changes per mobility class (and accuracy for synth), as Markdown
};

// Throws OptionsError / InputError for bad options, sources or models (naming them).
TwinRunSummary RunTwin(const TwinRunOptions& options);

}  // namespace vitrine::twin
