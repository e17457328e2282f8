#include "vitrine/calib/stereo_calibrator.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <cmath>
#include <nlohmann/json.hpp>
#include <opencv2/calib3d.hpp>
#include <optional>

#include "vitrine/core/error.h"
#include "vitrine/core/image_io.h"
#include "vitrine/core/parallel.h"
#include "vitrine/core/progress.h"

namespace vitrine::calib {

std::vector<StereoImagePair> PairsFromLists(const std::vector<fs::path>& left, const std::vector<fs::path>& right) {
  if (left.size() != right.size()) {
    throw InputError("--left/--right", fmt::format("{} left images but {} right images", left.size(), right.size()));
  }
  std::vector<StereoImagePair> pairs;
  for (std::size_t i = 0; i < left.size(); ++i) {
    pairs.push_back({left[i].filename().string() + " | " + right[i].filename().string(), [l = left[i], r = right[i]] {
                       StereoFrame f{ReadImage(l, -1), ReadImage(r, -1)};
                       if (f.left.size() != f.right.size()) {
                         throw InputError(r.string(), fmt::format("size {}x{} differs from its left image {} ({}x{})",
                                                                  f.right.cols, f.right.rows, l.string(), f.left.cols,
                                                                  f.left.rows));
                       }
                       return f;
                     }});
  }
  return pairs;
}

std::vector<StereoImagePair> PairsFromComposites(const std::vector<fs::path>& frames, const CompositeOptions& options) {
  options.Check();
  std::vector<StereoImagePair> pairs;
  for (const auto& path : frames) {
    pairs.push_back({path.filename().string(), [path, options] {
                       StereoFrame f = SplitComposite(ReadImage(path, -1), options, path.string());
                       if (f.left.size() != f.right.size()) {
                         throw InputError(path.string(), "the two views of the composite frame differ in size");
                       }
                       return f;
                     }});
  }
  return pairs;
}

void StereoCalibrationOptions::Check() const {
  board.Check();
  detection.Check();
  ProblemList p("calibration options");
  p.Require(min_views >= 3, fmt::format("--min-views must be at least 3, got {}", min_views));
  p.Require(rectify_alpha == -1 || (rectify_alpha >= 0 && rectify_alpha <= 1),
            fmt::format("--alpha must be -1 or in [0, 1], got {}", rectify_alpha));
  p.Require(warn_rms_px > 0 && warn_epipolar_px > 0, "warning thresholds must be positive");
  p.Require(threads >= 0 && threads <= 1024, fmt::format("--threads must be in [0, 1024] (0: all cores), got {}", threads));
  p.Require(std::isfinite(max_view_rms_px) && max_view_rms_px >= 0,
            fmt::format("--max-view-rms must be >= 0 (0: keep every pair), got {}", max_view_rms_px));
  p.ThrowIfAny();
}

std::pair<cv::Rect, cv::Rect> ComputeRectification(StereoCalibration& c, double alpha) {
  cv::Rect roi1, roi2;
  cv::stereoRectify(c.K1, c.D1, c.K2, c.D2, c.image_size, c.R, c.T, c.R1, c.R2, c.P1, c.P2, c.Q,
                    cv::CALIB_ZERO_DISPARITY, alpha, c.image_size, &roi1, &roi2);
  return {roi1, roi2};
}

std::pair<double, double> RectifiedEpipolarError(const StereoCalibration& c,
                                                 const std::vector<std::vector<cv::Point2f>>& left,
                                                 const std::vector<std::vector<cv::Point2f>>& right) {
  double sum = 0, max = 0;
  std::size_t n = 0;
  for (std::size_t v = 0; v < left.size(); ++v) {
    std::vector<cv::Point2f> l, r;
    cv::undistortPoints(left[v], l, c.K1, c.D1, c.R1, c.P1);
    cv::undistortPoints(right[v], r, c.K2, c.D2, c.R2, c.P2);
    for (std::size_t k = 0; k < l.size(); ++k) {
      const double e = std::abs(l[k].y - r[k].y);
      sum += e;
      max = std::max(max, e);
      ++n;
    }
  }
  return {n ? sum / static_cast<double>(n) : 0.0, max};
}

StereoCalibrationReport CalibrateStereo(const std::vector<StereoImagePair>& pairs, const StereoCalibrationOptions& options) {
  options.Check();
  if (pairs.empty()) throw InputError("calibration images", "no image pairs given");

  struct Detection {
    cv::Size size;
    std::optional<std::vector<cv::Point2f>> left, right;
  };
  std::vector<Detection> detections(pairs.size());
  {
    Progress progress("finding chessboards", pairs.size());
    // One pair per task: findChessboardCorners dominates and is independent per image.
    ParallelFor(static_cast<int>(pairs.size()), options.threads, [&](int begin, int end) {
      for (int i = begin; i < end; ++i) {
        StereoFrame frame = pairs[i].load();
        detections[i].size = frame.left.size();
        detections[i].left = DetectChessboard(frame.left, options.board, options.detection);
        detections[i].right = DetectChessboard(frame.right, options.board, options.detection);
        progress.Advance();
      }
    });
  }

  StereoCalibrationReport report;
  const cv::Size size = detections.front().size;
  std::vector<std::vector<cv::Point2f>> left_points, right_points;
  std::vector<int> used_index;
  for (std::size_t i = 0; i < pairs.size(); ++i) {
    FrameReport f;
    f.name = pairs[i].name;
    if (detections[i].size != size) {
      throw InputError(pairs[i].name, fmt::format("image size {}x{} differs from the first pair's {}x{}",
                                                  detections[i].size.width, detections[i].size.height, size.width,
                                                  size.height));
    }
    if (!detections[i].left && !detections[i].right) {
      f.skip_reason = "board not found in either view";
    } else if (!detections[i].left) {
      f.skip_reason = "board not found in the left view";
    } else if (!detections[i].right) {
      f.skip_reason = "board not found in the right view";
    } else {
      f.used = true;
      used_index.push_back(static_cast<int>(report.frames.size()));
      left_points.push_back(*detections[i].left);
      right_points.push_back(*detections[i].right);
    }
    report.frames.push_back(f);
  }
  report.used_views = static_cast<int>(left_points.size());
  if (report.used_views < options.min_views) {
    throw InputError("calibration images",
                     fmt::format("board {}x{} found in both views of only {} of {} pairs; at least {} are needed",
                                 options.board.inner_corners.width, options.board.inner_corners.height,
                                 report.used_views, pairs.size(), options.min_views));
  }
  spdlog::info("board found in both views of {} / {} pairs", report.used_views, pairs.size());

  const std::vector<std::vector<cv::Point3f>> object_points(left_points.size(), options.board.ObjectPoints());
  StereoCalibration& c = report.calibration;
  c.image_size = size;
  const int model_flags = options.rational_model ? cv::CALIB_RATIONAL_MODEL : 0;
  std::vector<cv::Mat> rvecs, tvecs;
  const cv::TermCriteria criteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 100, 1e-7);
  report.mono_rms_left_px =
      cv::calibrateCamera(object_points, left_points, size, c.K1, c.D1, rvecs, tvecs, model_flags, criteria);
  report.mono_rms_right_px =
      cv::calibrateCamera(object_points, right_points, size, c.K2, c.D2, rvecs, tvecs, model_flags, criteria);
  cv::Mat per_view;
  const int stereo_flags = model_flags | (options.fix_intrinsic ? cv::CALIB_FIX_INTRINSIC : cv::CALIB_USE_INTRINSIC_GUESS);
  std::vector<std::vector<cv::Point3f>> stereo_objects = object_points;
  std::vector<std::vector<cv::Point2f>> stereo_left = left_points, stereo_right = right_points;
  std::vector<int> stereo_index = used_index;
  for (int round = 0;; ++round) {
    report.stereo_rms_px = cv::stereoCalibrate(stereo_objects, stereo_left, stereo_right, c.K1, c.D1, c.K2, c.D2, size, c.R,
                                               c.T, c.E, c.F, per_view, stereo_flags, criteria);
    for (std::size_t v = 0; v < stereo_index.size(); ++v) {
      report.frames[stereo_index[v]].rms_left_px = per_view.at<double>(static_cast<int>(v), 0);
      report.frames[stereo_index[v]].rms_right_px = per_view.at<double>(static_cast<int>(v), 1);
    }
    if (options.max_view_rms_px <= 0 || round == 3) break;
    // Drop the pairs above the threshold, worst first, keeping at least min_views.
    std::vector<int> order(stereo_index.size());
    for (std::size_t v = 0; v < order.size(); ++v) order[v] = static_cast<int>(v);
    auto worst = [&](int v) { return std::max(per_view.at<double>(v, 0), per_view.at<double>(v, 1)); };
    std::sort(order.begin(), order.end(), [&](int a, int b) { return worst(a) > worst(b); });
    std::vector<bool> drop(order.size(), false);
    int kept = static_cast<int>(order.size()), dropped = 0;
    for (int v : order) {
      if (worst(v) <= options.max_view_rms_px || kept <= options.min_views) break;
      drop[v] = true;
      --kept, ++dropped;
      FrameReport& f = report.frames[stereo_index[v]];
      f.used = false;
      f.skip_reason = fmt::format("stereo reprojection RMS {:.2f} px above {:.2f} px (halves not exposed together?)", worst(v), options.max_view_rms_px);
    }
    if (dropped == 0) break;
    std::vector<std::vector<cv::Point3f>> o2;
    std::vector<std::vector<cv::Point2f>> l2, r2;
    std::vector<int> i2;
    for (std::size_t v = 0; v < drop.size(); ++v) {
      if (drop[v]) continue;
      o2.push_back(stereo_objects[v]);
      l2.push_back(stereo_left[v]);
      r2.push_back(stereo_right[v]);
      i2.push_back(stereo_index[v]);
    }
    spdlog::info("dropped {} pair(s) with stereo RMS above {:.2f} px; recalibrating on {}", dropped, options.max_view_rms_px, kept);
    stereo_objects = std::move(o2), stereo_left = std::move(l2), stereo_right = std::move(r2), stereo_index = std::move(i2);
  }
  report.used_views = static_cast<int>(stereo_index.size());
  left_points = stereo_left;
  right_points = stereo_right;
  c.rms_px = report.stereo_rms_px;
  c.T = c.T.reshape(1, 3);
  std::tie(report.valid_roi_left, report.valid_roi_right) = ComputeRectification(c, options.rectify_alpha);
  std::tie(report.epipolar_mean_px, report.epipolar_max_px) = RectifiedEpipolarError(c, left_points, right_points);
  report.baseline = -c.BaselineX();
  report.focal_px = c.RectifiedFocal();

  // Warnings for rigs and results that look wrong.
  if (report.baseline <= 0) {
    report.warnings.push_back(fmt::format(
        "negative baseline ({:.4g}): the right camera is to the LEFT of the left one; the left and right "
        "images look swapped (swap them, e.g. with --swap)",
        report.baseline));
  }
  const double tx = std::abs(c.T.at<double>(0));
  if (std::hypot(c.T.at<double>(1), c.T.at<double>(2)) > 0.2 * tx) {
    report.warnings.push_back("T has a large vertical/forward component: the cameras are not side by side; check the "
                              "layout (top/bottom composite?) and that both images come from the same rig");
  }
  if (report.stereo_rms_px > options.warn_rms_px) {
    report.warnings.push_back(fmt::format("stereo RMS {:.3f} px exceeds {:.2f} px (unsynchronised views, motion blur "
                                          "or a bent board?); compare with the mono RMS {:.3f} / {:.3f} px",
                                          report.stereo_rms_px, options.warn_rms_px, report.mono_rms_left_px,
                                          report.mono_rms_right_px));
  }
  if (report.epipolar_mean_px > options.warn_epipolar_px) {
    report.warnings.push_back(fmt::format("rectified epipolar error {:.3f} px (mean) exceeds {:.2f} px: rows will not "
                                          "align well enough for stereo matching",
                                          report.epipolar_mean_px, options.warn_epipolar_px));
  }
  if (report.used_views < 10) {
    report.warnings.push_back(fmt::format("only {} usable views: 10-20 views covering the field of view give steadier "
                                          "intrinsics", report.used_views));
  }
  for (const auto& w : report.warnings) spdlog::warn("{}", w);
  return report;
}

std::string StereoCalibrationReport::FormatText() const {
  std::string s;
  s += fmt::format("{:<40} {:>10} {:>10}  {}\n", "pair", "rms L px", "rms R px", "status");
  for (const auto& f : frames) {
    if (f.used) {
      s += fmt::format("{:<40} {:>10.3f} {:>10.3f}  used\n", f.name, f.rms_left_px, f.rms_right_px);
    } else {
      s += fmt::format("{:<40} {:>10} {:>10}  skipped: {}\n", f.name, "-", "-", f.skip_reason);
    }
  }
  const auto& c = calibration;
  s += fmt::format("\nviews used            {} of {}\n", used_views, frames.size());
  s += fmt::format("mono RMS              left {:.3f} px, right {:.3f} px\n", mono_rms_left_px, mono_rms_right_px);
  s += fmt::format("stereo RMS            {:.3f} px\n", stereo_rms_px);
  s += fmt::format("rectified epipolar    mean {:.3f} px, max {:.3f} px\n", epipolar_mean_px, epipolar_max_px);
  s += fmt::format("baseline              {:.5g} (board units; T = [{:.4g}, {:.4g}, {:.4g}])\n", baseline,
                   c.T.at<double>(0), c.T.at<double>(1), c.T.at<double>(2));
  s += fmt::format("focal (rectified)     {:.2f} px   (K1 fx {:.2f} fy {:.2f}, K2 fx {:.2f} fy {:.2f})\n", focal_px,
                   c.K1.at<double>(0, 0), c.K1.at<double>(1, 1), c.K2.at<double>(0, 0), c.K2.at<double>(1, 1));
  s += fmt::format("image size            {}x{}\n", c.image_size.width, c.image_size.height);
  for (const auto& w : warnings) s += "WARNING: " + w + "\n";
  return s;
}

std::string StereoCalibrationReport::ToJson() const {
  nlohmann::json j;
  j["views_used"] = used_views;
  j["views_total"] = frames.size();
  j["mono_rms_px"] = {{"left", mono_rms_left_px}, {"right", mono_rms_right_px}};
  j["stereo_rms_px"] = stereo_rms_px;
  j["epipolar_error_px"] = {{"mean", epipolar_mean_px}, {"max", epipolar_max_px}};
  j["baseline"] = baseline;
  j["focal_px"] = focal_px;
  j["warnings"] = warnings;
  for (const auto& f : frames) {
    nlohmann::json fj = {{"name", f.name}, {"used", f.used}};
    if (f.used) {
      fj["rms_left_px"] = f.rms_left_px;
      fj["rms_right_px"] = f.rms_right_px;
    } else {
      fj["skip_reason"] = f.skip_reason;
    }
    j["frames"].push_back(fj);
  }
  return j.dump(2);
}

}  // namespace vitrine::calib
