#include "vitrine/slam/map_io.h"

#include <fmt/format.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <stdexcept>
#include <unordered_set>

#include "vitrine/core/error.h"

namespace vitrine::slam {

namespace {

constexpr char kMagic[8] = {'V', 'S', 'L', 'A', 'M', 'M', 'A', 'P'};
constexpr std::size_t kHeaderBytes = 24, kChecksumBytes = 8;
constexpr std::size_t kSectionHeaderBytes = 12;  // tag + length
constexpr char kInfoTag[4] = {'I', 'N', 'F', 'O'};
constexpr char kKeyframesTag[4] = {'K', 'F', 'R', 'M'};
constexpr char kPointsTag[4] = {'M', 'P', 'N', 'T'};

// Fixed sizes (bytes) of the records, for bounding counts by the bytes left.
constexpr std::size_t kPoseBytes = 12 * 8;
constexpr std::size_t kKeyframeFixedBytes = 4 + 4 + 8 + kPoseBytes + 4 + 4 + 4 * 8 + 4;  // ..., keypoint count
constexpr std::size_t kKeypointBytes = 5 * 4 + 4 + 4  // cv::KeyPoint: x y size angle response, octave, class_id
                                       + 2 * 8         // undistorted pixel
                                       + 32            // descriptor
                                       + 4 + 4         // depth, right_u
                                       + 4;            // map point id
constexpr std::size_t kPointFixedBytes = 4 + 3 * 8 + 32 + 3 * 8 + 2 * 8 + 4 * 4 + 4;  // ..., observation count
constexpr std::size_t kObservationBytes = 4 + 4;

// Sanity bounds that keep hostile files from overflowing conversions or the load's work.
constexpr double kMaxPixel = 1e6;             // |pixel coordinates| and undistorted bounds
constexpr int kMaxImageSide = 1 << 16;
constexpr std::size_t kMaxDistortion = 14;    // OpenCV's longest distortion model
constexpr int kMaxLevels = 32;
// Each keyframe's search grid takes about 75 KB (FrameFeatures::BuildGrid) whatever its
// keypoints, and the covisibility graph (recomputed on load) up to one entry per keyframe pair:
// bounds on both keep a small hostile file from taking gigabytes.
constexpr std::size_t kMaxKeyframes = 10000;
constexpr double kMaxCovisibilityPairs = 2e7;  // min(sum over points of obs * (obs - 1), K * (K - 1))

std::uint64_t Fnv1a64(std::string_view data) {
  std::uint64_t h = 0xcbf29ce484222325ull;
  for (unsigned char c : data) {
    h ^= c;
    h *= 0x100000001b3ull;
  }
  return h;
}

// ---------------------------------------------------------------- writing

class Writer {
 public:
  void Raw(const void* data, std::size_t n) { out_.append(static_cast<const char*>(data), n); }
  void U8(std::uint8_t v) { out_.push_back(static_cast<char>(v)); }
  void U32(std::uint32_t v) {
    for (int i = 0; i < 4; ++i) out_.push_back(static_cast<char>((v >> (8 * i)) & 0xff));
  }
  void U64(std::uint64_t v) {
    for (int i = 0; i < 8; ++i) out_.push_back(static_cast<char>((v >> (8 * i)) & 0xff));
  }
  void I32(int v) { U32(static_cast<std::uint32_t>(v)); }
  void F32(float v) { U32(std::bit_cast<std::uint32_t>(v)); }
  void F64(double v) { U64(std::bit_cast<std::uint64_t>(v)); }
  void Count(std::size_t n, const char* what) {
    if (n > std::numeric_limits<std::uint32_t>::max()) throw std::invalid_argument(fmt::format("map file: too many {}", what));
    U32(static_cast<std::uint32_t>(n));
  }
  void String(const std::string& s) {
    Count(s.size(), "characters");
    Raw(s.data(), s.size());
  }
  void Pose(const Eigen::Isometry3d& pose) {
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) F64(pose.linear()(r, c));
    }
    for (int r = 0; r < 3; ++r) F64(pose.translation()(r));
  }
  // Starts a section; returns the offset of its length field for EndSection.
  std::size_t BeginSection(const char (&tag)[4]) {
    Raw(tag, 4);
    const std::size_t at = out_.size();
    U64(0);
    return at;
  }
  void EndSection(std::size_t length_at) { Patch64(length_at, out_.size() - length_at - 8); }
  void Patch64(std::size_t at, std::uint64_t v) {
    for (int i = 0; i < 8; ++i) out_[at + i] = static_cast<char>((v >> (8 * i)) & 0xff);
  }
  std::size_t size() const { return out_.size(); }
  std::string& bytes() { return out_; }

 private:
  std::string out_;
};

std::uint8_t ModeCode(SensorMode mode) { return mode == SensorMode::kStereo ? 1 : 0; }

void CheckFeatures(const Keyframe& kf) {
  if (!kf.features) throw std::invalid_argument(fmt::format("map file: keyframe {} has no features", kf.id));
  const FrameFeatures& f = *kf.features;
  const std::size_t n = f.size();
  const bool descriptors_ok = n == 0 ? (f.descriptors.empty() || (f.descriptors.cols == 32 && f.descriptors.type() == CV_8U))
                                     : (f.descriptors.rows == static_cast<int>(n) && f.descriptors.cols == 32 &&
                                        f.descriptors.type() == CV_8U);
  if (!descriptors_ok || f.pixels.size() != n || f.depth.size() != n || f.right_u.size() != n || kf.points.size() != n) {
    throw std::invalid_argument(fmt::format("map file: keyframe {} has inconsistent feature arrays", kf.id));
  }
}

}  // namespace

MapFileInfo MakeMapFileInfo(const SequenceInfo& sequence, const FeatureOptions& features, double virtual_baseline) {
  MapFileInfo info;
  info.mode = sequence.mode;
  info.camera = sequence.camera;
  info.distortion = sequence.distortion;
  info.baseline = sequence.mode == SensorMode::kStereo ? sequence.baseline : virtual_baseline;
  info.scale_factor = features.scale_factor;
  info.levels = features.levels;
  info.description = sequence.description;
  return info;
}

std::string SerializeMap(const Map& map, const MapFileInfo& info) {
  std::vector<const Keyframe*> keyframes;
  for (const auto& [id, kf] : map.keyframes()) {
    if (id != kf.id || id < 0) throw std::invalid_argument(fmt::format("map file: keyframe key {} holds id {}", id, kf.id));
    CheckFeatures(kf);
    keyframes.push_back(&kf);
  }
  std::sort(keyframes.begin(), keyframes.end(), [](const Keyframe* a, const Keyframe* b) { return a->id < b->id; });
  std::vector<const MapPoint*> points;
  for (const auto& [id, mp] : map.points()) {
    if (id != mp.id || id < 0) throw std::invalid_argument(fmt::format("map file: point key {} holds id {}", id, mp.id));
    if (!mp.bad) points.push_back(&mp);
  }
  std::sort(points.begin(), points.end(), [](const MapPoint* a, const MapPoint* b) { return a->id < b->id; });

  // Links kept: keyframe slot <-> point observation, only where both sides agree.
  auto find_keyframe = [&](int id) -> const Keyframe* {
    auto it = map.keyframes().find(id);
    return it == map.keyframes().end() ? nullptr : &it->second;
  };
  auto slot_links = [&](const Keyframe& kf, std::size_t keypoint) {
    const int p = kf.points[keypoint];
    if (p < 0) return -1;
    auto it = map.points().find(p);
    if (it == map.points().end() || it->second.bad) return -1;
    auto obs = it->second.observations.find(kf.id);
    return obs != it->second.observations.end() && obs->second == static_cast<int>(keypoint) ? p : -1;
  };
  auto observation_holds = [&](const MapPoint& mp, int kf_id, int keypoint) {
    const Keyframe* kf = find_keyframe(kf_id);
    return kf && keypoint >= 0 && keypoint < static_cast<int>(kf->points.size()) && kf->points[keypoint] == mp.id;
  };
  auto keyframe_or_none = [&](int id) { return find_keyframe(id) ? id : -1; };

  Writer w;
  w.Raw(kMagic, 8);
  w.U32(kMapFormatVersion);
  w.U32(0);
  w.U64(0);  // payload length, patched below

  std::size_t section = w.BeginSection(kInfoTag);
  w.U8(ModeCode(info.mode));
  w.F64(info.camera.fx), w.F64(info.camera.fy), w.F64(info.camera.cx), w.F64(info.camera.cy);
  w.I32(info.camera.width), w.I32(info.camera.height);
  w.Count(info.distortion.size(), "distortion coefficients");
  for (double d : info.distortion) w.F64(d);
  w.F64(info.baseline);
  w.F64(info.scale_factor);
  w.I32(info.levels);
  w.String(info.description);
  w.I32(map.next_keyframe()), w.I32(map.next_point());
  w.EndSection(section);

  section = w.BeginSection(kKeyframesTag);
  w.Count(keyframes.size(), "keyframes");
  for (const Keyframe* kf : keyframes) {
    const FrameFeatures& f = *kf->features;
    w.I32(kf->id), w.I32(kf->frame_index), w.F64(kf->timestamp);
    w.Pose(kf->camera_from_world);
    w.I32(f.width), w.I32(f.height);
    w.F64(f.min_u), w.F64(f.max_u), w.F64(f.min_v), w.F64(f.max_v);
    w.Count(f.size(), "keypoints");
    for (const cv::KeyPoint& k : f.keypoints) {
      w.F32(k.pt.x), w.F32(k.pt.y), w.F32(k.size), w.F32(k.angle), w.F32(k.response);
      w.I32(k.octave), w.I32(k.class_id);
    }
    for (const Eigen::Vector2d& p : f.pixels) w.F64(p.x()), w.F64(p.y());
    for (std::size_t i = 0; i < f.size(); ++i) w.Raw(f.descriptors.ptr(static_cast<int>(i)), 32);
    for (float d : f.depth) w.F32(d);
    for (float u : f.right_u) w.F32(u);
    for (std::size_t i = 0; i < f.size(); ++i) w.I32(slot_links(*kf, i));
  }
  w.EndSection(section);

  section = w.BeginSection(kPointsTag);
  w.Count(points.size(), "map points");
  for (const MapPoint* mp : points) {
    w.I32(mp->id);
    for (int i = 0; i < 3; ++i) w.F64(mp->position(i));
    w.Raw(mp->descriptor.data(), 32);
    for (int i = 0; i < 3; ++i) w.F64(mp->normal(i));
    w.F64(mp->min_distance), w.F64(mp->max_distance);
    w.I32(keyframe_or_none(mp->first_keyframe)), w.I32(keyframe_or_none(mp->reference_keyframe));
    w.I32(mp->visible), w.I32(mp->found);
    std::vector<std::pair<int, int>> observations;
    for (const auto& [kf_id, keypoint] : mp->observations) {
      if (observation_holds(*mp, kf_id, keypoint)) observations.emplace_back(kf_id, keypoint);
    }
    w.Count(observations.size(), "observations");
    for (const auto& [kf_id, keypoint] : observations) w.I32(kf_id), w.I32(keypoint);
  }
  w.EndSection(section);

  w.Patch64(16, w.size() - kHeaderBytes);
  w.U64(Fnv1a64(w.bytes()));
  return std::move(w.bytes());
}

void WriteMap(const fs::path& path, const Map& map, const MapFileInfo& info) {
  const std::string bytes = SerializeMap(map, info);
  WriteFileAtomically(path, bytes);
}

void ResealMapBytes(std::string& data) {
  if (data.size() < kHeaderBytes + kChecksumBytes) return;
  const std::uint64_t payload = data.size() - kHeaderBytes - kChecksumBytes;
  for (int i = 0; i < 8; ++i) data[16 + i] = static_cast<char>((payload >> (8 * i)) & 0xff);
  const std::uint64_t sum = Fnv1a64(std::string_view(data).substr(0, data.size() - kChecksumBytes));
  for (int i = 0; i < 8; ++i) data[data.size() - 8 + i] = static_cast<char>((sum >> (8 * i)) & 0xff);
}

// ---------------------------------------------------------------- reading

namespace {

// A bounded view of one section; every read is checked against the bytes left, and errors
// give the absolute byte offset.
class Reader {
 public:
  Reader(std::string_view data, std::size_t base, const std::string& name, std::string section)
      : data_(data), base_(base), name_(name), section_(std::move(section)) {}

  std::size_t offset() const { return base_ + pos_; }
  std::size_t left() const { return data_.size() - pos_; }

  [[noreturn]] void Fail(std::string_view problem) const { FailAt(offset(), problem); }
  [[noreturn]] void FailAt(std::size_t at, std::string_view problem) const {
    throw InputError(name_, fmt::format("section {} at byte {}: {}", section_, at, problem));
  }

  void Need(std::size_t n, std::string_view what) const {
    if (n > left()) {
      Fail(fmt::format("{} needs {} bytes, only {} left in the section (truncated or corrupt)", what, n, left()));
    }
  }
  std::string_view Bytes(std::size_t n, std::string_view what) {
    Need(n, what);
    std::string_view s = data_.substr(pos_, n);
    pos_ += n;
    return s;
  }
  std::uint8_t U8(std::string_view what) { return static_cast<std::uint8_t>(Bytes(1, what)[0]); }
  std::uint32_t U32(std::string_view what) {
    const std::string_view b = Bytes(4, what);
    std::uint32_t v = 0;
    for (int i = 0; i < 4; ++i) v |= static_cast<std::uint32_t>(static_cast<unsigned char>(b[i])) << (8 * i);
    return v;
  }
  std::uint64_t U64(std::string_view what) {
    const std::string_view b = Bytes(8, what);
    std::uint64_t v = 0;
    for (int i = 0; i < 8; ++i) v |= static_cast<std::uint64_t>(static_cast<unsigned char>(b[i])) << (8 * i);
    return v;
  }
  int I32(std::string_view what) { return static_cast<int>(static_cast<std::int32_t>(U32(what))); }
  float F32(std::string_view what) { return std::bit_cast<float>(U32(what)); }
  double F64(std::string_view what) { return std::bit_cast<double>(U64(what)); }
  double Finite(std::string_view what) {
    const std::size_t at = offset();
    const double v = F64(what);
    if (!std::isfinite(v)) FailAt(at, fmt::format("{} is not finite", what));
    return v;
  }
  // A count of records of `bytes_each` bytes (at least) that must fit in what is left.
  std::size_t Count(std::size_t bytes_each, std::string_view what) {
    const std::size_t at = offset();
    const std::size_t n = U32(what);
    if (bytes_each > 0 && n > left() / bytes_each) {
      FailAt(at, fmt::format("{} {} need at least {} bytes, only {} left in the section", n, what,
                             static_cast<unsigned long long>(n) * bytes_each, left()));
    }
    return n;
  }
  Eigen::Isometry3d Pose(std::string_view what) {
    const std::size_t at = offset();
    Eigen::Matrix3d r;
    Eigen::Vector3d t;
    for (int i = 0; i < 3; ++i) {
      for (int c = 0; c < 3; ++c) r(i, c) = Finite(what);
    }
    for (int i = 0; i < 3; ++i) t(i) = Finite(what);
    const double orthonormal_error = (r.transpose() * r - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
    if (!(orthonormal_error < 1e-6) || r.determinant() < 0) FailAt(at, fmt::format("{} is not a rotation", what));
    Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
    pose.linear() = r;
    pose.translation() = t;
    return pose;
  }
  void ExpectEnd() const {
    if (left() != 0) Fail(fmt::format("{} bytes left over at the end of the section", left()));
  }

 private:
  std::string_view data_;
  std::size_t base_;
  std::size_t pos_ = 0;
  const std::string& name_;
  std::string section_;
};

std::uint64_t LoadU64(std::string_view b) {
  std::uint64_t v = 0;
  for (int i = 0; i < 8; ++i) v |= static_cast<std::uint64_t>(static_cast<unsigned char>(b[i])) << (8 * i);
  return v;
}
std::uint32_t LoadU32(std::string_view b) {
  std::uint32_t v = 0;
  for (int i = 0; i < 4; ++i) v |= static_cast<std::uint32_t>(static_cast<unsigned char>(b[i])) << (8 * i);
  return v;
}

std::string TagName(std::string_view tag) {
  std::string out;
  for (char c : tag) {
    const unsigned char u = static_cast<unsigned char>(c);
    out += u >= 0x20 && u < 0x7f ? std::string(1, c) : fmt::format("\\x{:02x}", u);
  }
  return out;
}

void ReadInfo(Reader& r, MapFileInfo& info, int& next_keyframe, int& next_point) {
  std::size_t at = r.offset();
  const std::uint8_t mode = r.U8("the sensor mode");
  if (mode > 1) r.FailAt(at, fmt::format("sensor mode {} is unknown (0 = rgbd, 1 = stereo)", mode));
  info.mode = mode == 1 ? SensorMode::kStereo : SensorMode::kRgbd;
  at = r.offset();
  PinholeCamera& c = info.camera;
  c.fx = r.Finite("the camera fx"), c.fy = r.Finite("the camera fy");
  c.cx = r.Finite("the camera cx"), c.cy = r.Finite("the camera cy");
  c.width = r.I32("the camera width"), c.height = r.I32("the camera height");
  if (!(c.fx > 0 && c.fy > 0)) r.FailAt(at, "the camera focal lengths must be positive");
  if (c.width < 1 || c.height < 1 || c.width > kMaxImageSide || c.height > kMaxImageSide) {
    r.FailAt(at, fmt::format("the camera image size {}x{} is out of range", c.width, c.height));
  }
  at = r.offset();
  const std::size_t distortion = r.Count(8, "distortion coefficients");
  if (distortion > kMaxDistortion) r.FailAt(at, fmt::format("{} distortion coefficients (at most {})", distortion, kMaxDistortion));
  info.distortion.resize(distortion);
  for (double& d : info.distortion) d = r.Finite("a distortion coefficient");
  at = r.offset();
  info.baseline = r.Finite("the baseline");
  if (info.baseline < 0) r.FailAt(at, "the baseline is negative");
  at = r.offset();
  info.scale_factor = r.Finite("the feature scale factor");
  info.levels = r.I32("the feature pyramid levels");
  if (!(info.scale_factor > 1 && info.scale_factor < 4) || info.levels < 1 || info.levels > kMaxLevels) {
    r.FailAt(at, fmt::format("feature pyramid {} levels x {} is out of range", info.levels, info.scale_factor));
  }
  const std::size_t chars = r.Count(1, "description characters");
  info.description = std::string(r.Bytes(chars, "the description"));
  at = r.offset();
  next_keyframe = r.I32("the next keyframe id");
  next_point = r.I32("the next point id");
  if (next_keyframe < 0 || next_point < 0) r.FailAt(at, "the next ids are negative");
  r.ExpectEnd();
}

// `features[i]` is keyframe i's (the grid is built once the whole map has been checked).
void ReadKeyframes(Reader& r, const MapFileInfo& info, std::vector<Keyframe>& out,
                   std::vector<std::shared_ptr<FrameFeatures>>& features) {
  const std::size_t at_count = r.offset();
  const std::size_t count = r.Count(kKeyframeFixedBytes, "keyframes");
  if (count > kMaxKeyframes) r.FailAt(at_count, fmt::format("{} keyframes (at most {})", count, kMaxKeyframes));
  out.reserve(count);
  features.reserve(count);
  int previous_id = -1;
  for (std::size_t k = 0; k < count; ++k) {
    const std::size_t at = r.offset();
    Keyframe kf;
    kf.id = r.I32("a keyframe id");
    if (kf.id <= previous_id) {
      r.FailAt(at, fmt::format("keyframe id {} is negative or not above the previous one ({})", kf.id, previous_id));
    }
    previous_id = kf.id;
    const std::string what = fmt::format("keyframe {}", kf.id);
    kf.frame_index = r.I32("a frame index");
    if (kf.frame_index < 0) r.FailAt(at, what + ": negative frame index");
    kf.timestamp = r.Finite(what + " timestamp");
    kf.camera_from_world = r.Pose(what + " pose");

    auto f = std::make_shared<FrameFeatures>();
    std::size_t field = r.offset();
    f->width = r.I32("an image width"), f->height = r.I32("an image height");
    if (f->width < 1 || f->height < 1 || f->width > kMaxImageSide || f->height > kMaxImageSide) {
      r.FailAt(field, fmt::format("{}: image size {}x{} is out of range", what, f->width, f->height));
    }
    field = r.offset();
    f->min_u = r.Finite(what + " bounds"), f->max_u = r.Finite(what + " bounds");
    f->min_v = r.Finite(what + " bounds"), f->max_v = r.Finite(what + " bounds");
    const auto in_range = [](double v) { return std::abs(v) <= kMaxPixel; };
    if (!in_range(f->min_u) || !in_range(f->max_u) || !in_range(f->min_v) || !in_range(f->max_v) ||
        !(f->max_u - f->min_u >= 1) || !(f->max_v - f->min_v >= 1)) {
      r.FailAt(field, what + ": undistorted bounds are empty or out of range");
    }
    field = r.offset();
    const std::size_t n = r.Count(kKeypointBytes, what + " keypoints");
    f->keypoints.resize(n);
    for (cv::KeyPoint& kp : f->keypoints) {
      field = r.offset();
      kp.pt.x = r.F32("a keypoint"), kp.pt.y = r.F32("a keypoint"), kp.size = r.F32("a keypoint");
      kp.angle = r.F32("a keypoint"), kp.response = r.F32("a keypoint");
      kp.octave = r.I32("a keypoint octave"), kp.class_id = r.I32("a keypoint class");
      if (!(std::abs(kp.pt.x) <= kMaxPixel && std::abs(kp.pt.y) <= kMaxPixel) || !std::isfinite(kp.size) ||
          !std::isfinite(kp.angle) || !std::isfinite(kp.response)) {
        r.FailAt(field, what + ": a keypoint is not finite or out of range");
      }
      if (kp.octave < 0 || kp.octave >= info.levels) {
        r.FailAt(field, fmt::format("{}: keypoint octave {} is outside the {} pyramid levels", what, kp.octave, info.levels));
      }
    }
    f->pixels.resize(n);
    for (Eigen::Vector2d& p : f->pixels) {
      field = r.offset();
      p.x() = r.F64("a pixel"), p.y() = r.F64("a pixel");
      if (!(std::abs(p.x()) <= kMaxPixel && std::abs(p.y()) <= kMaxPixel)) {
        r.FailAt(field, what + ": an undistorted pixel is not finite or out of range");
      }
    }
    if (n > 0) {
      f->descriptors.create(static_cast<int>(n), 32, CV_8U);
      const std::string_view bytes = r.Bytes(n * 32, what + " descriptors");
      for (std::size_t i = 0; i < n; ++i) std::memcpy(f->descriptors.ptr(static_cast<int>(i)), bytes.data() + 32 * i, 32);
    }
    f->depth.resize(n);
    for (float& d : f->depth) {
      field = r.offset();
      d = r.F32("a depth");
      if (!std::isfinite(d)) r.FailAt(field, what + ": a depth is not finite");
    }
    f->right_u.resize(n);
    for (float& u : f->right_u) {
      field = r.offset();
      u = r.F32("a right column");
      if (std::isinf(u)) r.FailAt(field, what + ": a right column is infinite");
    }
    kf.points.resize(n);
    for (int& p : kf.points) {
      field = r.offset();
      p = r.I32("a keypoint's map point");
      if (p < -1) r.FailAt(field, fmt::format("{}: map point id {} is invalid", what, p));
    }
    kf.features = f;
    features.push_back(std::move(f));
    out.push_back(std::move(kf));
  }
  r.ExpectEnd();
}

void ReadPoints(Reader& r, std::vector<MapPoint>& out, std::vector<std::size_t>& offsets) {
  const std::size_t count = r.Count(kPointFixedBytes, "map points");
  out.reserve(count);
  offsets.reserve(count);
  int previous_id = -1;
  for (std::size_t k = 0; k < count; ++k) {
    const std::size_t at = r.offset();
    MapPoint mp;
    mp.id = r.I32("a map point id");
    if (mp.id <= previous_id) {
      r.FailAt(at, fmt::format("map point id {} is negative or not above the previous one ({})", mp.id, previous_id));
    }
    previous_id = mp.id;
    const std::string what = fmt::format("map point {}", mp.id);
    for (int i = 0; i < 3; ++i) mp.position(i) = r.Finite(what + " position");
    const std::string_view descriptor = r.Bytes(32, what + " descriptor");
    std::memcpy(mp.descriptor.data(), descriptor.data(), 32);
    for (int i = 0; i < 3; ++i) mp.normal(i) = r.Finite(what + " normal");
    std::size_t field = r.offset();
    mp.min_distance = r.Finite(what + " distance range");
    mp.max_distance = r.Finite(what + " distance range");
    if (!(mp.min_distance >= 0 && mp.min_distance <= mp.max_distance)) r.FailAt(field, what + ": the distance range is invalid");
    field = r.offset();
    mp.first_keyframe = r.I32("a keyframe id"), mp.reference_keyframe = r.I32("a keyframe id");
    if (mp.first_keyframe < -1 || mp.reference_keyframe < -1) r.FailAt(field, what + ": invalid keyframe id");
    field = r.offset();
    mp.visible = r.I32("a visibility count"), mp.found = r.I32("a match count");
    if (mp.visible < 0 || mp.found < 0) r.FailAt(field, what + ": negative visible / found counts");
    const std::size_t observations = r.Count(kObservationBytes, what + " observations");
    int previous_kf = -1;
    for (std::size_t i = 0; i < observations; ++i) {
      field = r.offset();
      const int kf = r.I32("an observation"), keypoint = r.I32("an observation");
      if (kf <= previous_kf || keypoint < 0) {
        r.FailAt(field, fmt::format("{}: observation (keyframe {}, keypoint {}) is invalid or out of order", what, kf, keypoint));
      }
      previous_kf = kf;
      mp.observations.emplace_hint(mp.observations.end(), kf, keypoint);
    }
    offsets.push_back(at);
    out.push_back(std::move(mp));
  }
  r.ExpectEnd();
}

}  // namespace

LoadedMap ParseMap(std::string_view data, const std::string& name) {
  // Header: magic, version, reserved, payload length.
  if (data.empty()) throw InputError(name, "empty file (not a Vitrine map)");
  if (data.substr(0, 8) != std::string_view(kMagic, std::min<std::size_t>(data.size(), 8))) {
    throw InputError(name, "not a Vitrine map file (it does not start with \"VSLAMMAP\")");
  }
  if (data.size() < kHeaderBytes + kChecksumBytes) {
    throw InputError(name, fmt::format("truncated at byte {}: a map file has at least {} bytes (header and checksum)",
                                       data.size(), kHeaderBytes + kChecksumBytes));
  }
  LoadedMap loaded;
  MapFileInfo& info = loaded.info;
  info.version = LoadU32(data.substr(8, 4));
  if (info.version == 0) throw InputError(name, "map format version 0 is not valid");
  if (info.version > kMapFormatVersion) {
    throw InputError(name, fmt::format("map format version {}; this build reads up to {} (written by a newer Vitrine?)",
                                       info.version, kMapFormatVersion));
  }
  const std::uint32_t reserved = LoadU32(data.substr(12, 4));
  if (reserved != 0) throw InputError(name, fmt::format("header field at byte 12 is {}, expected 0", reserved));
  const std::uint64_t payload = LoadU64(data.substr(16, 8));
  const std::size_t available = data.size() - kHeaderBytes - kChecksumBytes;
  if (payload > available) {
    const unsigned long long expected =
        payload > std::numeric_limits<std::uint64_t>::max() - kHeaderBytes - kChecksumBytes
            ? std::numeric_limits<unsigned long long>::max()
            : static_cast<unsigned long long>(payload + kHeaderBytes + kChecksumBytes);
    throw InputError(name, fmt::format("truncated at byte {}: the header announces {} bytes", data.size(), expected));
  }
  if (payload < available) {
    throw InputError(name, fmt::format("{} unexpected bytes after the end of the map at byte {}", available - payload,
                                       kHeaderBytes + payload + kChecksumBytes));
  }
  const std::size_t end = kHeaderBytes + payload;
  const std::uint64_t stored = LoadU64(data.substr(end, 8)), computed = Fnv1a64(data.substr(0, end));
  if (stored != computed) {
    throw InputError(name, fmt::format("checksum mismatch (stored {:016x}, computed {:016x}): the file is corrupt", stored, computed));
  }

  // Sections.
  int next_keyframe = 0, next_point = 0;
  std::vector<Keyframe> keyframes;
  std::vector<std::shared_ptr<FrameFeatures>> features;
  std::vector<MapPoint> points;
  std::vector<std::size_t> point_offsets;
  bool have_info = false, have_keyframes = false, have_points = false;
  std::size_t pos = kHeaderBytes;
  while (pos < end) {
    if (end - pos < kSectionHeaderBytes) {
      throw InputError(name, fmt::format("truncated section header at byte {} ({} bytes left)", pos, end - pos));
    }
    const std::string_view tag = data.substr(pos, 4);
    const std::uint64_t length = LoadU64(data.substr(pos + 4, 8));
    const std::size_t body = pos + kSectionHeaderBytes;
    if (length > end - body) {
      throw InputError(name, fmt::format("section {} at byte {} announces {} bytes, only {} left", TagName(tag), pos, length, end - body));
    }
    Reader r(data.substr(body, length), body, name, TagName(tag));
    auto once = [&](bool& seen) {
      if (seen) throw InputError(name, fmt::format("section {} at byte {} appears twice", TagName(tag), pos));
      seen = true;
    };
    if (tag == std::string_view(kInfoTag, 4)) {
      once(have_info);
      ReadInfo(r, info, next_keyframe, next_point);
    } else if (tag == std::string_view(kKeyframesTag, 4)) {
      once(have_keyframes);
      if (!have_info) throw InputError(name, fmt::format("section KFRM at byte {} comes before INFO", pos));
      ReadKeyframes(r, info, keyframes, features);
    } else if (tag == std::string_view(kPointsTag, 4)) {
      once(have_points);
      ReadPoints(r, points, point_offsets);
    }  // other tags: sections of later minor additions, skipped
    pos = body + length;
  }
  if (!have_info || !have_keyframes || !have_points) {
    throw InputError(name, fmt::format("the map has no {} section", !have_info ? "INFO" : !have_keyframes ? "KFRM" : "MPNT"));
  }

  // Consistency: every link holds both ways, ids stay below the next ids.
  std::unordered_map<int, const Keyframe*> keyframe_of;
  for (const Keyframe& kf : keyframes) keyframe_of.emplace(kf.id, &kf);
  std::unordered_map<int, const MapPoint*> point_of;
  for (const MapPoint& mp : points) point_of.emplace(mp.id, &mp);
  if (!keyframes.empty() && keyframes.back().id >= next_keyframe) {
    throw InputError(name, fmt::format("keyframe id {} is not below the next keyframe id {}", keyframes.back().id, next_keyframe));
  }
  if (!points.empty() && points.back().id >= next_point) {
    throw InputError(name, fmt::format("map point id {} is not below the next point id {}", points.back().id, next_point));
  }
  double covisibility_pairs = 0;
  for (std::size_t i = 0; i < points.size(); ++i) {
    const MapPoint& mp = points[i];
    const auto fail = [&](const std::string& problem) {
      throw InputError(name, fmt::format("map point {} (at byte {}): {}", mp.id, point_offsets[i], problem));
    };
    for (const auto& [kf_id, keypoint] : mp.observations) {
      auto it = keyframe_of.find(kf_id);
      if (it == keyframe_of.end()) fail(fmt::format("observed by keyframe {}, which is not in the map", kf_id));
      const Keyframe& kf = *it->second;
      if (keypoint >= static_cast<int>(kf.points.size())) {
        fail(fmt::format("keypoint {} of keyframe {} is out of range ({} keypoints)", keypoint, kf_id, kf.points.size()));
      }
      if (kf.points[keypoint] != mp.id) {
        fail(fmt::format("keyframe {} keypoint {} refers to map point {} instead", kf_id, keypoint, kf.points[keypoint]));
      }
    }
    for (int kf_id : {mp.first_keyframe, mp.reference_keyframe}) {
      if (kf_id >= 0 && !keyframe_of.count(kf_id)) fail(fmt::format("keyframe {} is not in the map", kf_id));
    }
    const double o = static_cast<double>(mp.observations.size());
    covisibility_pairs += o * (o - 1);
  }
  for (const Keyframe& kf : keyframes) {
    for (std::size_t i = 0; i < kf.points.size(); ++i) {
      const int p = kf.points[i];
      if (p < 0) continue;
      auto it = point_of.find(p);
      if (it == point_of.end()) {
        throw InputError(name, fmt::format("keyframe {} keypoint {} refers to map point {}, which is not in the map", kf.id, i, p));
      }
      auto obs = it->second->observations.find(kf.id);
      if (obs == it->second->observations.end() || obs->second != static_cast<int>(i)) {
        throw InputError(name, fmt::format("keyframe {} keypoint {} refers to map point {}, which does not list that observation", kf.id, i, p));
      }
    }
  }
  const double k = static_cast<double>(keyframes.size());
  if (std::min(covisibility_pairs, k * (k - 1)) > kMaxCovisibilityPairs) {
    throw InputError(name, fmt::format("the covisibility graph would have over {:.0f} keyframe pairs (a limit against hostile files)",
                                       kMaxCovisibilityPairs));
  }

  for (const auto& f : features) f->BuildGrid();
  Map& map = loaded.map;
  map.SetNextIds(next_keyframe, next_point);
  for (Keyframe& kf : keyframes) {
    const int id = kf.id;
    map.keyframes().emplace(id, std::move(kf));
  }
  for (MapPoint& mp : points) {
    const int id = mp.id;
    map.points().emplace(id, std::move(mp));
  }
  for (const auto& [id, kf] : map.keyframes()) map.UpdateCovisibility(id);
  return loaded;
}

LoadedMap ReadMap(const fs::path& path) {
  const std::string data = ReadFile(path);
  return ParseMap(data, path.string());
}

}  // namespace vitrine::slam
