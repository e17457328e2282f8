// Shared parts of the sequence readers: names, option checks, TUM-style lists, timestamp
// association, frame windows, image reading and the frame-by-frame file sequence.
#include "vitrine/slam/sequence.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <tuple>

#include "vitrine/calib/rectifier.h"
#include "vitrine/core/enum_names.h"
#include "vitrine/core/error.h"
#include "vitrine/core/image_io.h"
#include "vitrine/slam/sequence_internal.h"

namespace vitrine::slam {
namespace {

constexpr std::array<EnumName<SensorMode>, 2> kModeNames{{{SensorMode::kRgbd, "rgbd"}, {SensorMode::kStereo, "stereo"}}};
constexpr std::array<EnumName<DatasetKind>, 5> kKindNames{{{DatasetKind::kTum, "tum"},
                                                           {DatasetKind::kEuroc, "euroc"},
                                                           {DatasetKind::kKitti, "kitti"},
                                                           {DatasetKind::kSynth, "synth"},
                                                           {DatasetKind::kComposite, "composite"}}};

std::string TypeText(const cv::Mat& m) {
  static constexpr std::array<const char*, 8> kDepths{"8-bit", "8-bit signed", "16-bit", "16-bit signed",
                                                      "32-bit integer", "32-bit float", "64-bit float", "16-bit float"};
  return fmt::format("{} {}-channel", kDepths[static_cast<std::size_t>(m.depth())], m.channels());
}

}  // namespace

SensorMode ParseSensorMode(const std::string& name) { return ParseEnum(kModeNames, name, "--mode"); }
DatasetKind ParseDatasetKind(const std::string& name) { return ParseEnum(kKindNames, name, "--dataset"); }
std::string ToString(SensorMode mode) { return EnumToString(kModeNames, mode); }
std::string ToString(DatasetKind kind) { return EnumToString(kKindNames, kind); }

void SequenceOptions::Check() const {
  ProblemList p("sequence options");
  const std::string dataset = ToString(kind);
  p.Require(!path.empty(), fmt::format("--dataset {} needs the dataset PATH", dataset));
  const bool stereo_only = kind == DatasetKind::kKitti || kind == DatasetKind::kEuroc || kind == DatasetKind::kComposite;
  p.Require(!(stereo_only && mode != SensorMode::kStereo),
            fmt::format("--mode {}: --dataset {} is stereo only (use --mode stereo)", ToString(mode), dataset));
  p.Require(!(kind == DatasetKind::kTum && mode != SensorMode::kRgbd),
            fmt::format("--mode {}: --dataset tum is RGB-D only (use --mode rgbd)", ToString(mode)));
  p.Require(associations.empty() || kind == DatasetKind::kTum,
            fmt::format("--associations is for --dataset tum only, not --dataset {}", dataset));
  p.Require(calibration.empty() || kind == DatasetKind::kTum || kind == DatasetKind::kComposite,
            fmt::format("--calib is for --dataset tum or composite; --dataset {} reads its own calibration", dataset));
  p.Require(!(kind == DatasetKind::kComposite && calibration.empty()),
            "--calib: --dataset composite needs the stereo calibration YAML of the camera");
  p.Require(intrinsics.empty() || kind == DatasetKind::kTum,
            fmt::format("--intrinsics is for --dataset tum only; --dataset {} reads its own calibration", dataset));
  p.Require(intrinsics.empty() || calibration.empty(), "--intrinsics and --calib both give the camera: use one of them");
  if (!intrinsics.empty()) {
    const std::size_t n = intrinsics.size();
    p.Require(n == 4 || n == 8 || n == 9,
              fmt::format("--intrinsics takes fx,fy,cx,cy[,k1,k2,p1,p2[,k3]] (4, 8 or 9 numbers), got {}", n));
    p.Require(std::all_of(intrinsics.begin(), intrinsics.end(), [](double v) { return std::isfinite(v); }),
              "--intrinsics: every number must be finite");
    p.Require(n < 2 || (intrinsics[0] > 0 && intrinsics[1] > 0),
              fmt::format("--intrinsics: the focal lengths fx, fy must be positive, got {}, {}", intrinsics[0],
                          n > 1 ? intrinsics[1] : 0.0));
  }
  p.Require(std::isfinite(depth_scale) && depth_scale > 0, fmt::format("--depth-scale must be > 0, got {}", depth_scale));
  p.Require(std::isfinite(max_association_dt) && max_association_dt > 0 && max_association_dt < 1,
            fmt::format("--max-association-dt must be in (0, 1) s, got {}", max_association_dt));
  p.Require(first_frame >= 0, fmt::format("--first-frame must be >= 0, got {}", first_frame));
  p.Require(max_frames >= 0, fmt::format("--max-frames must be >= 0 (0: all), got {}", max_frames));
  p.ThrowIfAny();
  if (kind == DatasetKind::kComposite) composite.Check();
}

namespace {
class CallbackSequence : public Sequence {
 public:
  CallbackSequence(SequenceInfo info, std::function<std::optional<InputFrame>()> next)
      : info_(std::move(info)), next_(std::move(next)) {}
  const SequenceInfo& info() const override { return info_; }
  std::optional<InputFrame> Next() override { return next_(); }

 private:
  SequenceInfo info_;
  std::function<std::optional<InputFrame>()> next_;
};
}  // namespace

std::unique_ptr<Sequence> MakeSequence(SequenceInfo info, std::function<std::optional<InputFrame>()> next) {
  return std::make_unique<CallbackSequence>(std::move(info), std::move(next));
}

std::unique_ptr<Sequence> OpenSequence(const SequenceOptions& options) {
  options.Check();
  switch (options.kind) {
    case DatasetKind::kTum: return detail::OpenTum(options);
    case DatasetKind::kSynth: return detail::OpenSynth(options);
    case DatasetKind::kKitti: return detail::OpenKitti(options);
    case DatasetKind::kEuroc: return detail::OpenEuroc(options);
    case DatasetKind::kComposite: return detail::OpenComposite(options);
  }
  throw OptionsError("--dataset: unknown dataset kind");
}

namespace detail {
namespace {

// "1305031233.525708" -> double; the whole token must be a finite number.
bool ParseTimestamp(const std::string& token, double& value) {
  std::size_t used = 0;
  try {
    value = std::stod(token, &used);
  } catch (const std::exception&) {
    return false;
  }
  return used == token.size() && std::isfinite(value);
}

// Calls `row(tokens, line_number)` for every data line (blank and '#' lines skipped).
template <typename Row>
void ForEachDataLine(const fs::path& path, Row&& row) {
  std::istringstream in(ReadFile(path));
  int line_number = 0;
  for (std::string line; std::getline(in, line);) {
    ++line_number;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    const std::size_t start = line.find_first_not_of(" \t");
    if (start == std::string::npos || line[start] == '#') continue;
    std::istringstream tokens(line);
    std::vector<std::string> t;
    for (std::string s; tokens >> s;) t.push_back(s);
    row(t, line_number);
  }
}

void RequireIncreasing(double t, double previous, bool first, const fs::path& path, int line) {
  if (!first && !(t > previous)) {
    throw InputError(path.string(), fmt::format("line {}: timestamp {:.6f} is not after the previous one ({:.6f}): "
                                                "timestamps out of order", line, t, previous));
  }
}

}  // namespace

std::vector<StampedFile> ReadStampedList(const fs::path& path) {
  RequireReadableFile(path);
  std::vector<StampedFile> list;
  ForEachDataLine(path, [&](const std::vector<std::string>& t, int line) {
    StampedFile e;
    if (t.size() < 2 || !ParseTimestamp(t[0], e.timestamp)) {
      throw InputError(path.string(), fmt::format("line {}: expected 'timestamp filename'", line));
    }
    RequireIncreasing(e.timestamp, list.empty() ? 0 : list.back().timestamp, list.empty(), path, line);
    e.file = t[1];
    list.push_back(std::move(e));
  });
  if (list.empty()) throw InputError(path.string(), "lists no frames");
  return list;
}

std::vector<AssociatedPair> ReadAssociations(const fs::path& path) {
  RequireReadableFile(path);
  std::vector<AssociatedPair> list;
  ForEachDataLine(path, [&](const std::vector<std::string>& t, int line) {
    AssociatedPair e;
    if (t.size() < 4 || !ParseTimestamp(t[0], e.first.timestamp) || !ParseTimestamp(t[2], e.second.timestamp)) {
      throw InputError(path.string(), fmt::format("line {}: expected 'timestamp rgb_file timestamp depth_file'", line));
    }
    RequireIncreasing(e.first.timestamp, list.empty() ? 0 : list.back().first.timestamp, list.empty(), path, line);
    e.first.file = t[1];
    e.second.file = t[3];
    list.push_back(std::move(e));
  });
  if (list.empty()) throw InputError(path.string(), "lists no frames");
  return list;
}

std::vector<std::pair<std::size_t, std::size_t>> AssociateByTime(const std::vector<double>& a, const std::vector<double>& b,
                                                                  double max_dt) {
  // Candidates within max_dt (a sliding window over the sorted b), then greedy by difference.
  std::vector<std::tuple<double, std::size_t, std::size_t>> candidates;
  std::size_t lo = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    while (lo < b.size() && b[lo] <= a[i] - max_dt) ++lo;
    for (std::size_t j = lo; j < b.size() && b[j] < a[i] + max_dt; ++j) {
      const double d = std::abs(a[i] - b[j]);
      if (d < max_dt) candidates.emplace_back(d, i, j);
    }
  }
  std::sort(candidates.begin(), candidates.end());
  std::vector<char> used_a(a.size(), 0), used_b(b.size(), 0);
  std::vector<std::pair<std::size_t, std::size_t>> matches;
  for (const auto& [d, i, j] : candidates) {
    if (used_a[i] || used_b[j]) continue;
    used_a[i] = used_b[j] = 1;
    matches.emplace_back(i, j);
  }
  std::sort(matches.begin(), matches.end());
  return matches;
}

int DropMissingFrames(std::vector<FrameFiles>& frames, const std::string& what) {
  const auto present = [](const fs::path& p) {
    std::error_code ec;
    return p.empty() || fs::is_regular_file(p, ec);
  };
  const std::size_t before = frames.size();
  std::string first_missing;
  std::erase_if(frames, [&](const FrameFiles& f) {
    for (const fs::path* p : {&f.image, &f.right, &f.depth, &f.mask}) {
      if (!present(*p)) {
        if (first_missing.empty()) first_missing = p->string();
        return true;
      }
    }
    return false;
  });
  const int missing = static_cast<int>(before - frames.size());
  if (missing > 0) {
    spdlog::warn("{}: {} of {} listed frames are not on disk and are skipped (first: {})", what, missing, before, first_missing);
  }
  return missing;
}

void ApplyFrameWindow(std::vector<FrameFiles>& frames, const SequenceOptions& options, int missing) {
  const std::size_t available = frames.size();
  const auto first = std::min(frames.size(), static_cast<std::size_t>(options.first_frame));
  frames.erase(frames.begin(), frames.begin() + static_cast<std::ptrdiff_t>(first));
  if (options.max_frames > 0 && frames.size() > static_cast<std::size_t>(options.max_frames)) frames.resize(options.max_frames);
  if (frames.empty()) {
    throw InputError(options.path.string(),
                     available == 0 ? fmt::format("no frames on disk ({} listed frames are missing)", missing)
                                    : fmt::format("no frames left after --first-frame {} ({} frames)", options.first_frame, available));
  }
}

cv::Mat ReadFrameImage(const fs::path& path) {
  cv::Mat m = ReadImage(path, cv::IMREAD_UNCHANGED);
  if (m.depth() != CV_8U || (m.channels() != 1 && m.channels() != 3 && m.channels() != 4)) {
    throw InputError(path.string(), fmt::format("image of the wrong type: {} (expected 8-bit grey or colour)", TypeText(m)));
  }
  if (m.channels() == 4) cv::cvtColor(m, m, cv::COLOR_BGRA2BGR);
  return m;
}

cv::Mat ReadDepthImage(const fs::path& path, double depth_scale) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  cv::Mat raw = ext == ".pfm" ? ReadPfm(path) : ReadImage(path, cv::IMREAD_UNCHANGED);
  cv::Mat depth;
  if (raw.type() == CV_16UC1) {
    raw.convertTo(depth, CV_32F, 1.0 / depth_scale);
  } else if (raw.type() == CV_32FC1) {
    depth = raw;
    cv::patchNaNs(depth, 0);
    cv::Mat infinite = cv::abs(depth) == std::numeric_limits<float>::infinity();
    depth.setTo(0, infinite);
  } else {
    throw InputError(path.string(), fmt::format("depth of the wrong type: {} (expected a 16-bit single-channel PNG, "
                                                "metres = value / {:g}, or a float PFM in metres)", TypeText(raw), depth_scale));
  }
  return depth;
}

void FitCameraToFirstFrame(SequenceInfo& info, const FrameFiles& first, const std::string& calibration_name) {
  const cv::Mat image = ReadFrameImage(first.image);
  if (info.camera.width > 0 && info.camera.height > 0) {
    if (image.cols != info.camera.width || image.rows != info.camera.height) {
      throw InputError(calibration_name, fmt::format("is for {} images but {} is {}: the calibration does not fit the images",
                                                     SizeText(info.camera.width, info.camera.height), first.image.string(),
                                                     SizeText(image.cols, image.rows)));
    }
  } else {
    info.camera.width = image.cols;
    info.camera.height = image.rows;
  }
}

Eigen::Isometry3d IsometryFromCv(const cv::Mat& R, const cv::Mat& t) {
  Eigen::Isometry3d out = Eigen::Isometry3d::Identity();
  const cv::Mat_<double> r(R);
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) out.linear()(i, j) = r(i, j);
  }
  if (!t.empty()) {
    const cv::Mat_<double> v(t.reshape(1, 3));
    out.translation() = Eigen::Vector3d(v(0), v(1), v(2));
  }
  return out;
}

std::string SizeText(int width, int height) { return fmt::format("{}x{}", width, height); }

std::string FolderName(const fs::path& path) {
  fs::path p = path.lexically_normal();
  if (p.filename().empty()) p = p.parent_path();
  if (p.filename() == "." || p.filename().empty()) p = fs::absolute(p).lexically_normal();
  if (p.filename().empty()) p = p.parent_path();
  return p.filename().string();
}

namespace {

class FileSequence final : public Sequence {
 public:
  FileSequence(SequenceInfo info, std::vector<FrameFiles> frames, FileSequenceOptions options)
      : info_(std::move(info)), frames_(std::move(frames)), options_(std::move(options)) {}
  const SequenceInfo& info() const override { return info_; }

  std::optional<InputFrame> Next() override {
    if (next_ >= frames_.size()) return std::nullopt;
    const FrameFiles& f = frames_[next_];
    InputFrame out;
    out.index = static_cast<int>(next_++);
    out.timestamp = f.timestamp;
    out.name = f.image.filename().string();
    out.image = ReadFrameImage(f.image);
    RequireCameraSize(out.image, f.image);
    if (!f.right.empty()) {
      out.right = ReadFrameImage(f.right);
      if (out.right.size() != out.image.size() || out.right.type() != out.image.type()) {
        throw InputError(f.right.string(), fmt::format("right image is {} {} but the left image {} is {} {}",
                                                       SizeText(out.right.cols, out.right.rows), TypeText(out.right),
                                                       f.image.filename().string(), SizeText(out.image.cols, out.image.rows),
                                                       TypeText(out.image)));
      }
    }
    if (options_.rectifier) {
      calib::StereoFrame rectified = options_.rectifier->Rectify(out.image, out.right, f.image.string());
      out.image = std::move(rectified.left);
      out.right = std::move(rectified.right);
    }
    if (!f.depth.empty()) {
      out.depth = ReadDepthImage(f.depth, options_.depth_scale);
      if (out.depth.size() != out.image.size()) {
        throw InputError(f.depth.string(), fmt::format("depth is {} but the image {} is {}", SizeText(out.depth.cols, out.depth.rows),
                                                       f.image.filename().string(), SizeText(out.image.cols, out.image.rows)));
      }
    }
    if (!f.mask.empty()) {
      const cv::Mat mask = ReadImage(f.mask, cv::IMREAD_UNCHANGED);
      if (mask.type() != CV_8UC1 || mask.size() != out.image.size()) {
        throw InputError(f.mask.string(), fmt::format("mask must be 8-bit single-channel and {}, found {} {}",
                                                      SizeText(out.image.cols, out.image.rows), TypeText(mask),
                                                      SizeText(mask.cols, mask.rows)));
      }
      if (options_.mask_marks_person) {
        cv::compare(mask, 0, out.mask, cv::CMP_EQ);  // 255 where no person
      } else {
        cv::compare(mask, 0, out.mask, cv::CMP_NE);
      }
    }
    return out;
  }

 private:
  void RequireCameraSize(const cv::Mat& image, const fs::path& file) const {
    if (image.cols != info_.camera.width || image.rows != info_.camera.height) {
      throw InputError(file.string(), fmt::format("image is {} but the camera (first frame / calibration) is {}",
                                                  SizeText(image.cols, image.rows), SizeText(info_.camera.width, info_.camera.height)));
    }
  }

  SequenceInfo info_;
  std::vector<FrameFiles> frames_;
  FileSequenceOptions options_;
  std::size_t next_ = 0;
};

}  // namespace

std::unique_ptr<Sequence> MakeFileSequence(SequenceInfo info, std::vector<FrameFiles> frames, FileSequenceOptions options) {
  info.frame_count = static_cast<int>(frames.size());
  return std::make_unique<FileSequence>(std::move(info), std::move(frames), std::move(options));
}

}  // namespace detail
}  // namespace vitrine::slam
