#pragma once
// The sparse SLAM map as a versioned binary file (`map.vslam`): keyframes (pose, features,
// point ids), map points and the camera / feature settings they were made with, for
// relocalising in a known room. Keyframe images are not stored (loaded keyframes have
// images == nullptr); covisibility is recomputed on load.
//
// Layout (little-endian throughout):
//   offset 0   char[8]  "VSLAMMAP"
//          8   uint32   format version (kMapFormatVersion)
//         12   uint32   reserved, 0
//         16   uint64   payload length P
//         24   P bytes  sections, each: char[4] tag, uint64 length L, L bytes
//                         "INFO" camera, sensor mode, feature pyramid, description, next ids
//                         "KFRM" keyframes (features, pose, point id per keypoint)
//                         "MPNT" map points (position, descriptor, observations, ...)
//                       (v1 readers skip sections with other tags)
//     24 + P   uint64   FNV-1a 64 of bytes [0, 24 + P)
// Every count is checked against the bytes left before anything is allocated, and the map is
// checked for consistency (ids increasing and below the next ids, observations both ways,
// finite values, rotations) before anything big is built. Limits against hostile files: at
// most 10,000 keyframes (each loaded keyframe's search grid takes ~75 KB) and at most 20
// million covisible keyframe pairs.
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "vitrine/core/camera.h"
#include "vitrine/core/file_util.h"
#include "vitrine/slam/features.h"
#include "vitrine/slam/map.h"
#include "vitrine/slam/sequence.h"

namespace vitrine::slam {

inline constexpr std::uint32_t kMapFormatVersion = 1;

struct MapFileInfo {
  std::uint32_t version = kMapFormatVersion;  // on read: the file's version
  SensorMode mode = SensorMode::kRgbd;
  PinholeCamera camera;             // the camera the features were measured in (rectified left / RGB)
  std::vector<double> distortion;   // RGB-D: k1 k2 p1 p2 [k3] (keypoints raw, pixels undistorted)
  double baseline = 0;              // metres: stereo rig baseline, or RGB-D virtual baseline of right_u
  double scale_factor = 1.2;        // feature pyramid (FeatureOptions)
  int levels = 8;
  std::string description;          // free text, e.g. the sequence's description line
};

// The settings of a run, for WriteMap: `virtual_baseline` is used for RGB-D
// (TrackerOptions::rgbd_virtual_baseline), the sequence's baseline for stereo.
MapFileInfo MakeMapFileInfo(const SequenceInfo& sequence, const FeatureOptions& features, double virtual_baseline);

struct LoadedMap {
  MapFileInfo info;
  Map map;  // keyframes with images == nullptr, features with their grid built, covisibility recomputed
};

// Writes `map` atomically (core's WriteAtomically: an open OutputTransaction defers the rename).
// Keyframes and points are written in id order (the same map gives the same bytes). Bad map
// points are left out; observations and keypoint links that do not hold both ways, and
// first / reference keyframes that are no longer in the map, are dropped (written as none).
// Throws InputError naming `path` when it cannot be written (an existing file is kept), and
// std::invalid_argument for a map whose features are inconsistent (a bug).
void WriteMap(const fs::path& path, const Map& map, const MapFileInfo& info);
// The file's bytes (what WriteMap writes).
std::string SerializeMap(const Map& map, const MapFileInfo& info);

// Reads a map file. Throws InputError naming the file and the problem: not a Vitrine map,
// a newer format version, truncated (with the byte offset), checksum mismatch, counts beyond
// the bytes left, references to missing keyframes / points / keypoints, non-finite values.
LoadedMap ReadMap(const fs::path& path);
// The same from bytes in memory; `name` names the input in errors.
LoadedMap ParseMap(std::string_view data, const std::string& name);

// Rewrites the payload length and the checksum of a map file image to fit its size, so that
// an edited or mutated file reaches the section parser (tests, fuzzing). Data under 32 bytes
// is left as it is.
void ResealMapBytes(std::string& data);

}  // namespace vitrine::slam
