#include "vitrine/eval/trajectory_report.h"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>

#include "vitrine/core/error.h"

namespace vitrine::eval {
namespace {

nlohmann::json StatsJson(const ErrorStats& s) {
  return {{"count", s.count}, {"rmse", s.rmse}, {"mean", s.mean}, {"median", s.median}, {"std", s.std},
          {"min", s.min},     {"max", s.max},   {"sse", s.sse}};
}

std::string StatsRow(const std::string& label, const ErrorStats& s, const std::string& unit, int decimals) {
  auto f = [&](double v) { return fmt::format("{:.{}f}", v, decimals); };
  return fmt::format("{:<16} {:>7} {:>10} {:>10} {:>10} {:>10} {:>10} {:>10}  {}\n", label, s.count, f(s.rmse), f(s.mean),
                     f(s.median), f(s.std), f(s.min), f(s.max), unit);
}

// 1, 2 or 5 times a power of ten, near `target`.
double NiceLength(double target) {
  if (!(target > 0)) return 1;
  const double p = std::pow(10.0, std::floor(std::log10(target)));
  for (double m : {5.0, 2.0, 1.0}) {
    if (m * p <= target) return m * p;
  }
  return p;
}

std::string LengthLabel(double metres) {
  if (metres >= 1) return fmt::format("{:g} m", metres);
  if (metres >= 0.01) return fmt::format("{:g} cm", metres * 100);
  return fmt::format("{:g} mm", metres * 1000);
}

void Text(cv::Mat& img, const std::string& s, cv::Point at, double scale = 0.5, cv::Scalar colour = {0, 0, 0}) {
  cv::putText(img, s, at, cv::FONT_HERSHEY_SIMPLEX, scale, colour, 1, cv::LINE_AA);
}

}  // namespace

std::string FormatTrajectoryEvalTable(const TrajectoryEvalResult& r) {
  const TrajectoryEvalOptions& o = r.options;
  std::string out;
  out += fmt::format("ground truth  {}  ({} poses)\n", r.gt_name, r.gt_poses);
  out += fmt::format("estimate      {}  ({} poses)\n", r.est_name, r.est_poses);
  out += fmt::format("pairs         {} (max dt {} s, offset {} s), ground-truth path {:.3f} m\n", r.association.size(),
                     o.max_dt, o.offset, r.gt_path_length);
  out += fmt::format("alignment     {}", TrajectoryAlignmentName(o.align));
  if (o.align != TrajectoryAlignment::kNone) {
    const Eigen::AngleAxisd aa(r.alignment.rotation);
    out += fmt::format("  (rotation {:.3f} deg, translation {:.4f} m", aa.angle() * 180 / M_PI,
                       r.alignment.translation.norm());
    if (o.align == TrajectoryAlignment::kSim3) out += fmt::format(", scale {:.6f}", r.alignment.scale);
    out += ")";
  }
  out += "\n\n";
  out += fmt::format("{:<16} {:>7} {:>10} {:>10} {:>10} {:>10} {:>10} {:>10}\n", "metric", "pairs", "rmse", "mean",
                     "median", "std", "min", "max");
  out += StatsRow("ATE", r.ate, "m", 6);
  const std::string delta = fmt::format("{:g} {}{}", o.rpe_delta, RpeUnitName(o.rpe_unit), o.rpe_all_pairs ? ", all" : "");
  out += StatsRow("RPE trans", r.rpe_trans, fmt::format("m (delta {})", delta), 6);
  out += StatsRow("RPE rot", r.rpe_rot_deg, fmt::format("deg (delta {})", delta), 6);
  return out;
}

std::string TrajectoryEvalJson(const TrajectoryEvalResult& r) {
  const TrajectoryEvalOptions& o = r.options;
  nlohmann::json alignment = {{"method", TrajectoryAlignmentName(o.align)}, {"scale", r.alignment.scale}};
  nlohmann::json rot = nlohmann::json::array();
  for (int i = 0; i < 3; ++i) rot.push_back({r.alignment.rotation(i, 0), r.alignment.rotation(i, 1), r.alignment.rotation(i, 2)});
  alignment["rotation"] = rot;
  alignment["translation"] = {r.alignment.translation.x(), r.alignment.translation.y(), r.alignment.translation.z()};
  nlohmann::json j = {
      {"ground_truth", {{"file", r.gt_name}, {"poses", r.gt_poses}}},
      {"estimate", {{"file", r.est_name}, {"poses", r.est_poses}}},
      {"association", {{"pairs", r.association.size()}, {"max_dt_s", o.max_dt}, {"offset_s", o.offset}}},
      {"ground_truth_path_m", r.gt_path_length},
      {"alignment", alignment},
      {"ate_m", StatsJson(r.ate)},
      {"rpe",
       {{"delta", o.rpe_delta},
        {"unit", RpeUnitName(o.rpe_unit)},
        {"all_pairs", o.rpe_all_pairs},
        {"pairs", r.rpe_pairs.size()},
        {"translation_m", StatsJson(r.rpe_trans)},
        {"rotation_deg", StatsJson(r.rpe_rot_deg)}}},
  };
  return j.dump(2) + "\n";
}

cv::Mat RenderTrajectoryPlot(const TrajectoryEvalResult& r, const TrajectoryPlotOptions& options) {
  if (r.gt.empty() || r.est.size() != r.gt.size()) throw Error("RenderTrajectoryPlot: no evaluated pairs");
  if (options.width < 300 || options.height < 250) throw Error("RenderTrajectoryPlot: image too small");
  const std::size_t n = r.gt.size();
  std::vector<Eigen::Vector3d> g(n), e(n);
  for (std::size_t k = 0; k < n; ++k) {
    g[k] = r.gt[k].translation();
    e[k] = r.est[k].topRightCorner<3, 1>();
  }
  // The plane of the two axes with the largest ground-truth spread.
  Eigen::Vector3d lo = g[0], hi = g[0];
  for (const auto& p : g) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  const Eigen::Vector3d spread = hi - lo;
  int drop = 0;
  for (int a = 1; a < 3; ++a) {
    if (spread[a] < spread[drop]) drop = a;
  }
  const int ax = drop == 0 ? 1 : 0, ay = drop == 2 ? 1 : 2;
  const std::array<const char*, 3> names = {"x", "y", "z"};

  double umin = 1e300, umax = -1e300, vmin = 1e300, vmax = -1e300;
  for (const auto* set : {&g, &e}) {
    for (const auto& p : *set) {
      umin = std::min(umin, p[ax]);
      umax = std::max(umax, p[ax]);
      vmin = std::min(vmin, p[ay]);
      vmax = std::max(vmax, p[ay]);
    }
  }
  const double span = std::max({umax - umin, vmax - vmin, 1e-6});
  const int left = 60, right = 120, top = 50, bottom = 70;
  const int pw = options.width - left - right, ph = options.height - top - bottom;
  const double s = std::min(pw / std::max(umax - umin, span * 1e-3), ph / std::max(vmax - vmin, span * 1e-3)) * 0.95;
  const double cu = 0.5 * (umin + umax), cv_ = 0.5 * (vmin + vmax);
  auto px = [&](const Eigen::Vector3d& p) {
    return cv::Point(static_cast<int>(std::lround(left + pw / 2.0 + (p[ax] - cu) * s)),
                     static_cast<int>(std::lround(top + ph / 2.0 - (p[ay] - cv_) * s)));
  };

  cv::Mat img(options.height, options.width, CV_8UC3, cv::Scalar(255, 255, 255));
  cv::rectangle(img, cv::Rect(left, top, pw, ph), cv::Scalar(200, 200, 200), 1);

  // Error colours: JET over [min, max] of the ATE.
  const double emin = r.ate.min, emax = r.ate.max > r.ate.min ? r.ate.max : r.ate.min + 1e-9;
  cv::Mat ramp(256, 1, CV_8U);
  for (int k = 0; k < 256; ++k) ramp.at<uchar>(k) = static_cast<uchar>(k);
  cv::Mat lut;
  cv::applyColorMap(ramp, lut, cv::COLORMAP_JET);
  auto colour = [&](double err) {
    const int k = std::clamp(static_cast<int>(std::lround(255.0 * (err - emin) / (emax - emin))), 0, 255);
    const cv::Vec3b c = lut.at<cv::Vec3b>(k);
    return cv::Scalar(c[0], c[1], c[2]);
  };

  for (std::size_t k = 1; k < n; ++k) cv::line(img, px(g[k - 1]), px(g[k]), cv::Scalar(110, 110, 110), 2, cv::LINE_AA);
  for (std::size_t k = 1; k < n; ++k) {
    cv::line(img, px(e[k - 1]), px(e[k]), colour(0.5 * (r.ate_errors[k - 1] + r.ate_errors[k])), 2, cv::LINE_AA);
  }
  if (n == 1) cv::circle(img, px(e[0]), 3, colour(r.ate_errors[0]), cv::FILLED, cv::LINE_AA);
  cv::circle(img, px(g[0]), 5, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  Text(img, "start", px(g[0]) + cv::Point(7, -7), 0.4);

  // Title and axes.
  Text(img,
       fmt::format("ATE RMSE {:.4f} m, {} pairs, align {}{}", r.ate.rmse, n, TrajectoryAlignmentName(r.options.align),
                   r.options.align == TrajectoryAlignment::kSim3 ? fmt::format(" (scale {:.4f})", r.alignment.scale)
                                                                 : std::string()),
       {left, 30}, 0.6);
  Text(img, fmt::format("{} [m] ->", names[static_cast<std::size_t>(ax)]), {left + pw - 70, top + ph + 20}, 0.45);
  Text(img, fmt::format("^ {} [m]", names[static_cast<std::size_t>(ay)]), {5, top + 15}, 0.45);

  // Legend (top left, inside the frame).
  cv::rectangle(img, cv::Rect(left + 8, top + 8, 270, 48), cv::Scalar(255, 255, 255), cv::FILLED);
  cv::rectangle(img, cv::Rect(left + 8, top + 8, 270, 48), cv::Scalar(180, 180, 180), 1);
  cv::line(img, {left + 16, top + 24}, {left + 46, top + 24}, cv::Scalar(110, 110, 110), 2, cv::LINE_AA);
  Text(img, "ground truth", {left + 54, top + 28}, 0.45);
  for (int k = 0; k < 30; ++k) {
    cv::line(img, {left + 16 + k, top + 44}, {left + 17 + k, top + 44}, colour(emin + (emax - emin) * k / 29.0), 2);
  }
  Text(img, "estimate (aligned), colour = ATE", {left + 54, top + 48}, 0.45);

  // Scale bar (below the frame, left).
  const double bar_m = NiceLength(0.2 * pw / s);
  const int bar_px = static_cast<int>(std::lround(bar_m * s));
  const int by = top + ph + 40;
  cv::line(img, {left, by}, {left + bar_px, by}, cv::Scalar(0, 0, 0), 2);
  cv::line(img, {left, by - 5}, {left, by + 5}, cv::Scalar(0, 0, 0), 2);
  cv::line(img, {left + bar_px, by - 5}, {left + bar_px, by + 5}, cv::Scalar(0, 0, 0), 2);
  Text(img, LengthLabel(bar_m), {left + bar_px + 8, by + 5}, 0.45);

  // Colour bar (right): max at the top.
  const int cbx = left + pw + 20, cbw = 18;
  for (int y = 0; y < ph; ++y) {
    const double err = emax - (emax - emin) * y / std::max(1, ph - 1);
    cv::line(img, {cbx, top + y}, {cbx + cbw, top + y}, colour(err), 1);
  }
  cv::rectangle(img, cv::Rect(cbx, top, cbw, ph), cv::Scalar(0, 0, 0), 1);
  for (int k = 0; k <= 4; ++k) {
    const int y = top + (ph - 1) * k / 4;
    const double err = emax - (emax - emin) * k / 4.0;
    cv::line(img, {cbx + cbw, y}, {cbx + cbw + 4, y}, cv::Scalar(0, 0, 0), 1);
    Text(img, fmt::format("{:.3g}", err), {cbx + cbw + 7, y + 5}, 0.4);
  }
  Text(img, "ATE [m]", {cbx - 10, top - 8}, 0.45);
  return img;
}

}  // namespace vitrine::eval
