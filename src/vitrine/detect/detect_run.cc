#include "vitrine/detect/detect_run.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <map>
#include <opencv2/videoio.hpp>

#include "vitrine/core/error.h"
#include "vitrine/core/file_util.h"
#include "vitrine/core/image_io.h"
#include "vitrine/core/progress.h"

namespace vitrine::detect {

bool IsVideoFile(const std::filesystem::path& path) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), ::tolower);
  return ext == ".mp4" || ext == ".avi" || ext == ".mkv" || ext == ".mov" || ext == ".webm" || ext == ".m4v";
}

void DetectRunOptions::Check() const {
  ProblemList p("detect options");
  p.Require(!inputs.empty(), "no input images");
  p.Require(!output.empty(), "no output file (-o)");
  p.Require(batch >= 1 && batch <= 64, fmt::format("--batch must be in [1, 64], got {}", batch));
  p.Require(video_stride >= 1, fmt::format("--video-stride must be >= 1, got {}", video_stride));
  p.ThrowIfAny();
  detector.Check();
}

namespace {

int64_t ImageIdFor(const std::filesystem::path& file, int index, const std::map<std::string, int64_t>& by_name) {
  if (!by_name.empty()) {
    auto it = by_name.find(file.filename().string());
    if (it == by_name.end())
      throw InputError(file.string(), "not listed in the ground truth's images (needed for its image id)");
    return it->second;
  }
  const std::string stem = file.stem().string();
  if (!stem.empty() && stem.size() < 18 && std::all_of(stem.begin(), stem.end(), ::isdigit)) return std::stoll(stem);
  return index + 1;
}

}  // namespace

DetectRunSummary RunDetection(const DetectRunOptions& opt) {
  opt.Check();
  const auto t0 = std::chrono::steady_clock::now();
  std::map<std::string, int64_t> by_name;
  if (!opt.ground_truth.empty())
    for (const auto& im : eval::ReadCocoDataset(opt.ground_truth).images) by_name[fs::path(im.file_name).filename().string()] = im.id;

  Detector detector(opt.detector);
  {
    // One forward pass holds every view of every image of a batch: bound its blob.
    const int views = 1 + (opt.detector.flip_tta ? 1 : 0) + (opt.detector.tiles >= 2 ? opt.detector.tiles * opt.detector.tiles : 0);
    const double pixels = static_cast<double>(opt.batch) * views * detector.input_size().area();
    if (pixels > kMaxForwardPixels)
      throw OptionsError(fmt::format("--batch {} x {} view(s) per image (--flip, --tiles) at input {}x{} is a {:.0f} Mpixel "
                                     "forward pass; the limit is {:.0f} Mpixel: lower --batch, --tiles or --input-size",
                                     opt.batch, views, detector.input_size().width, detector.input_size().height,
                                     pixels / 1e6, kMaxForwardPixels / 1e6));
  }
  if (!opt.annotated_dir.empty()) EnsureDirectory(opt.annotated_dir);
  std::vector<eval::CocoAnnotation> results;
  DetectRunSummary summary;

  auto emit = [&](const std::vector<cv::Mat>& frames, const std::vector<int64_t>& ids,
                  const std::vector<std::string>& names) {
    auto dets = detector.DetectBatch(frames);
    for (size_t i = 0; i < frames.size(); ++i) {
      for (const Detection& d : dets[i]) {
        eval::CocoAnnotation a;
        a.image_id = ids[i];
        a.category_id = d.category_id;
        a.bbox = {d.box.x, d.box.y, d.box.width, d.box.height};
        a.score = d.score;
        a.area = d.box.area();
        results.push_back(a);
      }
      summary.detections += static_cast<int>(dets[i].size());
      if (!opt.annotated_dir.empty())
        WriteImage(opt.annotated_dir / names[i], DrawDetections(frames[i], dets[i], detector.classes()));
    }
    summary.images += static_cast<int>(frames.size());
  };

  if (opt.inputs.size() == 1 && IsVideoFile(opt.inputs[0])) {
    const std::string path = opt.inputs[0];
    RequireReadableFile(path);
    cv::VideoCapture cap(path);
    if (!cap.isOpened()) throw InputError(path, "cannot open the video");
    const auto frames_total = static_cast<std::size_t>(std::max(0.0, cap.get(cv::CAP_PROP_FRAME_COUNT)));
    Progress progress("detect", frames_total);
    std::vector<cv::Mat> frames;
    std::vector<int64_t> ids;
    std::vector<std::string> names;
    cv::Mat frame;
    for (int64_t index = 0; cap.read(frame); ++index) {
      progress.Advance();
      if (index % opt.video_stride != 0) continue;
      frames.push_back(frame.clone());
      ids.push_back(index + 1);
      names.push_back(fmt::format("frame_{:06d}.jpg", index));
      if (static_cast<int>(frames.size()) == opt.batch) {
        emit(frames, ids, names);
        frames.clear(), ids.clear(), names.clear();
      }
    }
    if (!frames.empty()) emit(frames, ids, names);
    if (summary.images == 0) throw InputError(path, "no frame could be read");
  } else {
    auto files = ExpandFileList(opt.inputs);
    Progress progress("detect", files.size());
    for (size_t start = 0; start < files.size(); start += opt.batch) {
      std::vector<cv::Mat> frames;
      std::vector<int64_t> ids;
      std::vector<std::string> names;
      for (size_t i = start; i < std::min(files.size(), start + opt.batch); ++i) {
        cv::Mat img = ReadImage(files[i], 1 /* cv::IMREAD_COLOR */);
        frames.push_back(img);
        ids.push_back(ImageIdFor(files[i], static_cast<int>(i), by_name));
        names.push_back(files[i].filename().string());
      }
      emit(frames, ids, names);
      progress.Advance(frames.size());
    }
  }
  eval::WriteCocoResults(opt.output, results);
  summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return summary;
}

}  // namespace vitrine::detect
