#include "vitrine/pose/yaw_evaluation.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <numbers>
#include <numeric>
#include <opencv2/imgproc.hpp>

#include "vitrine/core/error.h"
#include "vitrine/core/parallel.h"

namespace vitrine::pose {

YawEvaluation EvaluateYawSynthetic(int n, const YawSceneOptions& scenes, const YawOptions& options, int threads) {
  if (n < 1 || n > 1'000'000) throw OptionsError(fmt::format("--synthetic must be in [1, 10^6] scenes, got {}", n));
  if (threads < 0 || threads > 1024) throw OptionsError(fmt::format("--threads must be in [0, 1024], got {}", threads));
  scenes.Check();
  options.Check();
  YawEvaluation ev;
  ev.rows.resize(n);
  ParallelFor(n, ResolveThreadCount(threads), [&](int begin, int end) {
    for (int i = begin; i < end; ++i) {
      const YawScene s = RenderYawScene(scenes, i);
      const YawResult r = EstimateYaw(s.image, s.box, options, &s.geometry);
      YawEvalRow& row = ev.rows[i];
      row.index = i;
      row.object_class = s.object_class;
      row.true_yaw_deg = s.yaw_deg;
      row.ok = r.ok;
      row.estimated_yaw_deg = r.yaw_deg;
      row.confidence = r.confidence;
      row.error_deg = r.ok ? AngleDifferenceDeg(r.yaw_deg, s.yaw_deg) : 180.0;
    }
  });
  ev.summary = SummarizeYaw(ev.rows);
  return ev;
}

std::vector<YawEvalSummary> SummarizeYaw(const std::vector<YawEvalRow>& rows) {
  std::map<std::string, std::vector<const YawEvalRow*>> groups;
  for (const auto& r : rows) {
    groups[r.object_class].push_back(&r);
    groups["~all"].push_back(&r);
  }
  std::vector<YawEvalSummary> out;
  for (auto& [name, members] : groups) {
    YawEvalSummary s;
    s.group = name == "~all" ? "all" : name;
    s.count = static_cast<int>(members.size());
    std::vector<double> err;
    double ss_res = 0, mean_true = 0;
    int ok = 0, within = 0;
    for (const auto* r : members) {
      if (!r->ok) {
        ++s.failures;
        continue;
      }
      err.push_back(r->error_deg);
      ss_res += r->error_deg * r->error_deg;
      mean_true += r->true_yaw_deg;
      ++ok;
      within += r->error_deg <= 2.0;
    }
    s.within_2deg = s.count ? static_cast<double>(within) / s.count : 0;
    if (ok > 0) {
      mean_true /= ok;
      double ss_tot = 0;
      for (const auto* r : members)
        if (r->ok) ss_tot += (r->true_yaw_deg - mean_true) * (r->true_yaw_deg - mean_true);
      std::sort(err.begin(), err.end());
      s.mean = std::accumulate(err.begin(), err.end(), 0.0) / ok;
      s.median = ok % 2 ? err[ok / 2] : 0.5 * (err[ok / 2 - 1] + err[ok / 2]);
      s.max = err.back();
      s.r2 = ss_tot > 0 ? 1 - ss_res / ss_tot : std::numeric_limits<double>::quiet_NaN();
    } else {
      s.mean = s.median = s.max = s.r2 = std::numeric_limits<double>::quiet_NaN();
    }
    out.push_back(s);
  }
  return out;
}

std::string FormatYawTable(const std::vector<YawEvalSummary>& summary) {
  std::string out = "| objects | scenes | failures | mean [deg] | median [deg] | max [deg] | R^2 | <= 2 deg |\n|---|---:|---:|---:|---:|---:|---:|---:|\n";
  for (const auto& s : summary) {
    out += fmt::format("| {} | {} | {} | {:.2f} | {:.2f} | {:.2f} | {:.5f} | {:.1f} % |\n", s.group, s.count, s.failures, s.mean, s.median, s.max, s.r2, 100 * s.within_2deg);
  }
  return out;
}

cv::Mat RenderErrorHistogram(const std::vector<YawEvalRow>& rows, double bin_deg, double max_deg) {
  const int bins = std::max(1, static_cast<int>(std::ceil(max_deg / bin_deg)));
  std::vector<int> count(bins + 1, 0);  // last bin: >= max_deg
  for (const auto& r : rows) {
    if (!r.ok) continue;
    count[std::min(bins, static_cast<int>(r.error_deg / bin_deg))]++;
  }
  const int w = 640, h = 320, left = 50, bottom = 40, top = 30;
  cv::Mat img(h, w, CV_8UC3, cv::Scalar(255, 255, 255));
  const int peak = std::max(1, *std::max_element(count.begin(), count.end()));
  const double bw = static_cast<double>(w - left - 10) / (bins + 1);
  for (int i = 0; i <= bins; ++i) {
    const int bh = static_cast<int>((h - bottom - top) * static_cast<double>(count[i]) / peak);
    const cv::Point p0(left + static_cast<int>(i * bw) + 1, h - bottom - bh), p1(left + static_cast<int>((i + 1) * bw) - 1, h - bottom);
    cv::rectangle(img, p0, p1, i == bins ? cv::Scalar(60, 60, 220) : cv::Scalar(200, 130, 40), cv::FILLED);
  }
  cv::line(img, {left, h - bottom}, {w - 10, h - bottom}, cv::Scalar(0, 0, 0));
  for (double t = 0; t <= max_deg + 1e-9; t += 1.0) {
    const int x = left + static_cast<int>(t / bin_deg * bw);
    cv::line(img, {x, h - bottom}, {x, h - bottom + 5}, cv::Scalar(0, 0, 0));
    cv::putText(img, fmt::format("{:g}", t), {x - 5, h - bottom + 20}, cv::FONT_HERSHEY_SIMPLEX, 0.4, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  }
  cv::putText(img, fmt::format("yaw error [deg], bins of {:g} deg (red: >= {:g}); peak {} scenes", bin_deg, max_deg, peak), {left, 20}, cv::FONT_HERSHEY_SIMPLEX, 0.45,
              cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  return img;
}

cv::Mat RenderYawExample(const YawScene& scene, const YawResult& result) {
  cv::Mat left = scene.image.clone();
  cv::rectangle(left, cv::Rect(scene.box), cv::Scalar(0, 255, 255), 2);
  cv::putText(left, fmt::format("{}: true yaw {:.1f}, est {:.1f} (err {:.2f})", scene.object_class, scene.yaw_deg, result.yaw_deg, AngleDifferenceDeg(scene.yaw_deg, result.yaw_deg)),
              {8, 22}, cv::FONT_HERSHEY_SIMPLEX, 0.55, cv::Scalar(0, 0, 0), 3, cv::LINE_AA);
  cv::putText(left, fmt::format("{}: true yaw {:.1f}, est {:.1f} (err {:.2f})", scene.object_class, scene.yaw_deg, result.yaw_deg, AngleDifferenceDeg(scene.yaw_deg, result.yaw_deg)),
              {8, 22}, cv::FONT_HERSHEY_SIMPLEX, 0.55, cv::Scalar(255, 255, 255), 1, cv::LINE_AA);
  cv::Mat right = RenderYawResult(result);
  const double s = static_cast<double>(left.rows) / right.rows;
  if (s < 1 || right.cols * s > left.cols) {
    const double k = std::min(s, 1.0 * left.cols / right.cols);
    cv::resize(right, right, cv::Size(), k, k);
  }
  cv::Mat canvas(left.rows, left.cols + right.cols, CV_8UC3, cv::Scalar(255, 255, 255));
  left.copyTo(canvas(cv::Rect(0, 0, left.cols, left.rows)));
  right.copyTo(canvas(cv::Rect(left.cols, 0, right.cols, right.rows)));
  return canvas;
}

}  // namespace vitrine::pose
