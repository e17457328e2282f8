#pragma once
// Shared by the cloud benches: a TUM RGB-D folder as the benches use it, with the
// camera read from the folder's own meta.json instead of constants in each bench,
// so the same figures can be produced on any of the TUM sequences in shared/data
// (fr3/long_office_household, fr1/rpy).
//
// meta.json (see shared/data/slam/README.md) has a "calibration" object with fx, fy,
// cx, cy, width, height and depth_scale; fr1 also lists radial-tangential distortion,
// which the benches ignore (Open3D's pinhole integration ignores it too, so both sides
// see the same rays).
#include <fmt/format.h>

#include <algorithm>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "vitrine/cloud/rgbd_frames.h"
#include "vitrine/core/camera.h"
#include "vitrine/core/error.h"
#include "vitrine/core/trajectory_io.h"

namespace vitrine::bench {

struct TumSequence {
  std::string dir, name;
  PinholeCamera camera;
  double depth_scale = 5000.0;  // PNG units per metre
  bool distorted = false;       // meta.json lists non-zero distortion (ignored here)
  std::vector<cloud::RgbdFrame> frames;  // with ground-truth poses, first `max_frames`
};

inline TumSequence LoadTumSequence(const std::string& dir, int max_frames) {
  TumSequence seq;
  seq.dir = dir;
  seq.name = fs::path(dir).filename().string();
  if (seq.name.empty()) seq.name = fs::path(dir).parent_path().filename().string();
  const std::string meta_path = dir + "/meta.json";
  std::ifstream in(meta_path);
  if (!in) throw InputError(meta_path, "cannot open (the benches read the camera from the sequence's meta.json)");
  nlohmann::json meta;
  try {
    in >> meta;
  } catch (const std::exception& e) {
    throw InputError(meta_path, fmt::format("not valid JSON: {}", e.what()));
  }
  if (!meta.contains("calibration") || !meta["calibration"].is_object()) {
    throw InputError(meta_path, "has no \"calibration\" object");
  }
  const auto& cal = meta["calibration"];
  auto number = [&](const char* key) {
    if (!cal.contains(key) || !cal[key].is_number()) {
      throw InputError(meta_path, fmt::format("calibration.{} is missing or not a number", key));
    }
    return cal[key].get<double>();
  };
  seq.camera.fx = number("fx");
  seq.camera.fy = number("fy");
  seq.camera.cx = number("cx");
  seq.camera.cy = number("cy");
  seq.camera.width = static_cast<int>(number("width"));
  seq.camera.height = static_cast<int>(number("height"));
  seq.camera.Check(meta_path);
  seq.depth_scale = number("depth_scale");
  for (const char* key : {"distortion", "distortion_k1_k2_p1_p2_k3"}) {
    if (cal.contains(key) && cal[key].is_array()) {
      for (const auto& v : cal[key]) seq.distorted |= v.is_number() && v.get<double>() != 0.0;
    }
  }
  const Trajectory gt = ReadTumTrajectory(dir + "/groundtruth.txt");
  seq.frames = cloud::ListRgbdFrames(dir + "/depth", dir + "/rgb", &gt);
  if (max_frames > 0 && static_cast<int>(seq.frames.size()) > max_frames) seq.frames.resize(max_frames);
  return seq;
}

inline std::string Describe(const TumSequence& seq) {
  return fmt::format("{}: {} frames, fx {} fy {} cx {} cy {}{}", seq.name, seq.frames.size(), seq.camera.fx, seq.camera.fy,
                     seq.camera.cx, seq.camera.cy, seq.distorted ? " (distortion in meta.json ignored)" : "");
}

}  // namespace vitrine::bench
