#include "vitrine/stereo/s_elas.h"

#include <algorithm>
#include <charconv>
#include <chrono>
#include <ctime>
#include <cmath>
#include <limits>
#include <variant>

#include <fmt/format.h>
#include <spdlog/spdlog.h>
#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>
#include <yaml-cpp/yaml.h>

#include "vitrine/core/error.h"
#include "vitrine/core/parallel.h"
#include "vitrine/core/yaml_input.h"
#include "vitrine/stereo/descriptor.h"
#include "vitrine/stereo/disparity_filters.h"

namespace vitrine::stereo {
namespace {

using ParamRef = std::variant<int*, double*, float*, bool*>;

// The one list of tunable parameters (names are what --set and YAML files use).
std::vector<std::pair<std::string, ParamRef>> Params(SElasOptions& o) {
  return {
      {"disp_min", &o.disp_min},
      {"disp_max", &o.disp_max},
      {"descriptor_scale", &o.descriptor_scale},
      {"support.step", &o.support.step},
      {"support.texture", &o.support.texture},
      {"support.uniqueness", &o.support.uniqueness},
      {"support.lr_threshold", &o.support.lr_threshold},
      {"support.incon_window", &o.support.incon_window},
      {"support.incon_threshold", &o.support.incon_threshold},
      {"support.incon_min_support", &o.support.incon_min_support},
      {"support.redun_max_dist", &o.support.redun_max_dist},
      {"support.redun_threshold", &o.support.redun_threshold},
      {"remove_redundant", &o.remove_redundant},
      {"add_corners", &o.add_corners},
      {"grid_size", &o.grid_size},
      {"candidate_radius", &o.candidate_radius},
      {"match_texture", &o.dense.match_texture},
      {"beta", &o.dense.beta},
      {"gamma", &o.dense.gamma},
      {"sigma", &o.dense.sigma},
      {"plane_radius", &o.dense.plane_radius},
      {"subpixel", &o.dense.subpixel},
      {"lr_threshold", &o.lr_threshold},
      {"speckle_size", &o.speckle_size},
      {"speckle_similarity", &o.speckle_similarity},
      {"ipol_gap_width", &o.ipol_gap_width},
      {"ipol_discontinuity", &o.ipol_discontinuity},
      {"adaptive_mean", &o.adaptive_mean},
      {"mean_radius", &o.mean_radius},
      {"mean_sigma", &o.mean_sigma},
      {"mean_max_diff", &o.mean_max_diff},
      {"median", &o.median},
      {"median_radius", &o.median_radius},
      {"msrcr", &o.msrcr},
      {"msrcr.alpha", &o.msrcr_options.alpha},
      {"msrcr.beta", &o.msrcr_options.beta},
      {"msrcr.low_clip", &o.msrcr_options.low_clip},
      {"msrcr.high_clip", &o.msrcr_options.high_clip},
      {"hole_fill", &o.hole_fill},
      {"hole.discontinuity_threshold", &o.hole.discontinuity_threshold},
      {"hole.max_run", &o.hole.max_run},
      {"hole.fill_borders", &o.hole.fill_borders},
      {"edge_smoothing", &o.edge_smoothing},
      {"smooth_radius", &o.smooth_radius},
      {"smooth_sigma", &o.smooth_sigma},
      {"check_rectification", &o.check_rectification},
      {"rectification_tolerance_px", &o.rectification_tolerance_px},
      {"compute_right", &o.compute_right},
      {"threads", &o.threads},
  };
}

template <class T>
T ParseNumber(std::string_view name, std::string_view text) {
  std::string s(text);
  try {
    size_t pos = 0;
    T value;
    if constexpr (std::is_same_v<T, int>) value = std::stoi(s, &pos);
    else value = static_cast<T>(std::stod(s, &pos));
    if (pos != s.size()) throw std::invalid_argument("trailing");
    if constexpr (!std::is_same_v<T, int>) {
      if (!std::isfinite(value)) throw std::out_of_range("not finite");
    }
    return value;
  } catch (const std::exception&) {
    throw OptionsError(fmt::format("parameter {}: '{}' is not a valid {}", name, text,
                                   std::is_same_v<T, int> ? "integer" : "number"));
  }
}

bool ParseBool(std::string_view name, std::string_view t) {
  if (t == "1" || t == "true" || t == "on" || t == "yes") return true;
  if (t == "0" || t == "false" || t == "off" || t == "no") return false;
  throw OptionsError(fmt::format("parameter {}: '{}' is not a boolean (true/false)", name, t));
}

double ThreadCpuMs() {
  timespec t;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return t.tv_sec * 1e3 + t.tv_nsec / 1e6;
}

class Timer {
 public:
  Timer(std::vector<std::pair<std::string, double>>& wall, std::vector<std::pair<std::string, double>>& cpu)
      : wall_(wall), cpu_(cpu), t0_(Clock::now()), c0_(ThreadCpuMs()) {}
  void Lap(const std::string& stage) {
    const auto t = Clock::now();
    const double c = ThreadCpuMs();
    wall_.emplace_back(stage, std::chrono::duration<double, std::milli>(t - t0_).count());
    cpu_.emplace_back(stage, c - c0_);
    t0_ = t;
    c0_ = c;
  }

 private:
  using Clock = std::chrono::steady_clock;
  std::vector<std::pair<std::string, double>>& wall_;
  std::vector<std::pair<std::string, double>>& cpu_;
  Clock::time_point t0_;
  double c0_;
};

cv::Mat ToGray8(const cv::Mat& image) {
  cv::Mat gray;
  if (image.channels() == 3) cv::cvtColor(image, gray, cv::COLOR_BGR2GRAY);
  else if (image.channels() == 4) cv::cvtColor(image, gray, cv::COLOR_BGRA2GRAY);
  else gray = image;
  return gray;
}

void RequireImage(const cv::Mat& image, const std::string& which) {
  if (image.empty()) throw InputError(which, "image is empty");
  if (image.depth() != CV_8U || (image.channels() != 1 && image.channels() != 3 && image.channels() != 4))
    throw InputError(which, "needs an 8-bit grey or colour image");
  if (image.cols < 16 || image.rows < 16) throw InputError(which, fmt::format("image too small ({}x{})", image.cols, image.rows));
}

struct ViewPrior {
  PlanePrior prior;
  CandidateGrid grid;
};

}  // namespace

void SElasOptions::Check() const {
  ProblemList p("S-ELAS options");
  p.Require(disp_min >= 0, "disp_min must be >= 0");
  p.Require(disp_max > disp_min, "disp_max must be > disp_min");
  p.Require(disp_max <= 1023, "disp_max must be <= 1023");
  p.Require(descriptor_scale > 0, "descriptor_scale must be > 0");
  p.Require(grid_size >= 1, "grid_size must be >= 1");
  p.Require(candidate_radius >= 0, "candidate_radius must be >= 0");
  p.Require(speckle_size >= 0, "speckle_size must be >= 0");
  p.Require(speckle_similarity >= 0, "speckle_similarity must be >= 0");
  p.Require(ipol_gap_width >= 0, "ipol_gap_width must be >= 0");
  p.Require(mean_radius >= 0 && mean_sigma > 0 && mean_max_diff >= 0, "adaptive mean: radius >= 0, sigma > 0, max_diff >= 0");
  p.Require(median_radius >= 0, "median_radius must be >= 0");
  p.Require(smooth_radius >= 0 && smooth_sigma > 0, "smoothing: radius >= 0, sigma > 0");
  p.Require(rectification_tolerance_px > 0, "rectification_tolerance_px must be > 0");
  p.Require(threads <= 1024, fmt::format("--threads must be <= 1024, got {}", threads));
  p.ThrowIfAny();
  SupportOptions s = support;
  s.disp_min = disp_min, s.disp_max = disp_max;
  s.Check();
  DenseMatchOptions d = dense;
  d.disp_min = disp_min, d.disp_max = disp_max;
  d.Check();
  hole.Check();
  if (msrcr) msrcr_options.Check();
}

void CheckSElasInputs(const cv::Mat& left, const cv::Mat& right, const SElasOptions& options, const std::string& left_name,
                      const std::string& right_name) {
  RequireImage(left, left_name);
  RequireImage(right, right_name);
  if (left.size() != right.size())
    throw InputError(right_name, fmt::format("size {}x{} differs from the left image's {}x{} ({})", right.cols, right.rows,
                                             left.cols, left.rows, left_name));
  if (left.total() > static_cast<std::size_t>(kMaxSElasPixels))
    throw InputError(left_name, fmt::format("{}x{} is beyond S-ELAS's limit of {} Mpixel", left.cols, left.rows,
                                            kMaxSElasPixels >> 20));
  if (std::min(options.disp_max, left.cols - 1) <= options.disp_min)
    throw InputError(left_name, fmt::format("too narrow ({} px) for disparities from {} (--min-disp)", left.cols,
                                            options.disp_min));
}

std::vector<std::string> SElasPresetNames() { return {"robotics", "dense", "middlebury"}; }

SElasOptions SElasPreset(std::string_view name) {
  SElasOptions o;
  if (name == "robotics") {
    // Sparse: only confident pixels; short gaps closed, long holes stay invalid.
    o.remove_redundant = true;  // 5x fewer triangles for a small accuracy cost
    o.candidate_radius = 0;     // as accurate here, fewer candidates to test
    o.hole_fill = true;
    o.hole.max_run = 8;
    o.hole.fill_borders = false;
    return o;
  }
  if (name == "dense" || name == "middlebury") {
    o.support.incon_min_support = 5;
    o.add_corners = true;
    o.dense.gamma = 5;
    o.speckle_size = 100;
    o.ipol_gap_width = 0;
    o.adaptive_mean = false;
    o.median = true;
    o.hole_fill = true;
    o.hole.max_run = 0;
    o.hole.fill_borders = true;
    o.edge_smoothing = true;
    return o;
  }
  throw OptionsError(fmt::format("unknown preset '{}' (robotics, dense, middlebury)", name));
}

std::vector<ParamInfo> ListParams(const SElasOptions& options) {
  SElasOptions copy = options;
  std::vector<ParamInfo> out;
  for (auto& [name, ref] : Params(copy)) {
    ParamInfo info{name, "", ""};
    std::visit([&](auto* p) {
      using T = std::remove_pointer_t<decltype(p)>;
      if constexpr (std::is_same_v<T, bool>) info.value = *p ? "true" : "false", info.type = "bool";
      else if constexpr (std::is_same_v<T, int>) info.value = std::to_string(*p), info.type = "int";
      else info.value = fmt::format("{}", *p), info.type = "float";
    }, ref);
    out.push_back(info);
  }
  return out;
}

void SetParam(SElasOptions& options, std::string_view name, std::string_view value) {
  for (auto& [n, ref] : Params(options)) {
    if (n != name) continue;
    std::visit([&](auto* p) {
      using T = std::remove_pointer_t<decltype(p)>;
      if constexpr (std::is_same_v<T, bool>) *p = ParseBool(name, value);
      else *p = ParseNumber<T>(name, value);
    }, ref);
    return;
  }
  throw OptionsError(fmt::format("unknown S-ELAS parameter '{}' (see `vitrine stereo --list-params`)", name));
}

void SetParamAssignment(SElasOptions& options, std::string_view assignment) {
  const size_t eq = assignment.find('=');
  if (eq == std::string_view::npos || eq == 0)
    throw OptionsError(fmt::format("'{}' is not of the form name=value", assignment));
  SetParam(options, assignment.substr(0, eq), assignment.substr(eq + 1));
}

namespace {

void ApplyParamsYaml(const YAML::Node& root, const std::string& name, SElasOptions& options) {
  const YAML::Node preset = root["preset"];
  if (preset.IsDefined() && !preset.IsNull()) {
    if (!YamlIsString(preset)) throw InputError(name, "preset must be a name (robotics, dense, middlebury)" + YamlLineSuffix(preset));
    const int threads = options.threads;
    options = SElasPreset(preset.Scalar());
    options.threads = threads;
  }
  for (const auto& kv : root) {
    if (!kv.first.IsScalar()) throw InputError(name, "parameter names must be plain names" + YamlLineSuffix(kv.first));
    const std::string key = kv.first.Scalar();
    if (key == "preset") continue;
    const YAML::Node& node = kv.second;
    // The value as text, numbers written as OpenCV's FileStorage read them (128.0 is the integer 128).
    std::string value;
    if (YamlIsString(node)) value = node.Scalar();
    else if (const auto i = YamlInteger(node); i && YamlIsPlainNumber(node)) value = std::to_string(*i);
    else if (YamlIsPlainNumber(node)) value = fmt::format("{}", *YamlNumber(node));
    else throw InputError(name, fmt::format("parameter {} must be a scalar{}", key, YamlLineSuffix(node)));
    try {
      SetParam(options, key, value);
    } catch (const OptionsError& e) {
      throw InputError(name, e.what());
    }
  }
}

}  // namespace

void LoadParamsYaml(const fs::path& path, SElasOptions& options) { ParseParamsYaml(ReadFile(path), path.string(), options); }

void ParseParamsYaml(const std::string& text, const std::string& name, SElasOptions& options) {
  const YAML::Node root = ParseUntrustedYaml(text, name);
  if (!root.IsMap()) throw InputError(name, "expected a map of name: value");
  try {
    ApplyParamsYaml(root, name, options);
  } catch (const YAML::Exception& e) {  // not expected (nodes are checked before use), but the file's fault
    throw InputError(name, fmt::format("not a valid YAML parameter file: {}", e.msg));
  } catch (const OptionsError& e) {  // an unknown preset or a bad value: the file's fault
    throw InputError(name, e.what());
  }
}

RectificationReport CheckRectification(const cv::Mat& left_gray, const cv::Mat& right_gray, double tolerance_px) {
  RectificationReport report;
  auto orb = cv::ORB::create(1500);
  std::vector<cv::KeyPoint> kl, kr;
  cv::Mat dl, dr;
  orb->detectAndCompute(left_gray, cv::noArray(), kl, dl);
  orb->detectAndCompute(right_gray, cv::noArray(), kr, dr);
  report.checked = true;
  if (kl.size() < 10 || kr.size() < 10) {
    report.message = "too few features to check rectification";
    return report;
  }
  cv::BFMatcher matcher(cv::NORM_HAMMING, true);
  std::vector<cv::DMatch> matches;
  matcher.match(dl, dr, matches);
  std::vector<double> dy;
  for (const auto& m : matches)
    if (m.distance < 50) dy.push_back(kr[m.trainIdx].pt.y - kl[m.queryIdx].pt.y);
  report.matches = static_cast<int>(dy.size());
  if (dy.size() < 20) {
    report.message = fmt::format("only {} reliable feature matches: rectification not checked", dy.size());
    return report;
  }
  std::sort(dy.begin(), dy.end());
  report.median_dy = dy[dy.size() / 2];
  const auto inliers = std::count_if(dy.begin(), dy.end(), [&](double y) { return std::abs(y) <= tolerance_px; });
  report.inlier_fraction = double(inliers) / dy.size();
  report.rectified = std::abs(report.median_dy) <= tolerance_px && report.inlier_fraction >= 0.5;
  report.message = report.rectified
                       ? fmt::format("rows aligned: median vertical offset {:.2f} px over {} matches", report.median_dy,
                                     report.matches)
                       : fmt::format("input does not look rectified: median vertical offset {:.2f} px, only {:.0f} % of "
                                     "{} feature matches within {:.1f} px of the same row (rectify first, e.g. --calib)",
                                     report.median_dy, 100 * report.inlier_fraction, report.matches, tolerance_px);
  return report;
}

double SElasResult::Density() const {
  if (left.empty()) return 0;
  int valid = 0;
  for (int v = 0; v < left.rows; ++v)
    for (int u = 0; u < left.cols; ++u) valid += std::isfinite(left(v, u));
  return double(valid) / left.total();
}

SElasResult ComputeSElas(const cv::Mat& left, const cv::Mat& right, const SElasOptions& options) {
  return SElasMatcher(options).Compute(left, right);
}

// Large per-frame buffers kept between calls (fresh multi-MB allocations cost page faults
// every frame).
struct SElasMatcher::Buffers {
  cv::Mat gray_l, gray_r;
  DescriptorImage desc_l, desc_r;
  PlanePrior prior_l, prior_r;
  cv::Mat1f disp_l, disp_r;
};

SElasMatcher::SElasMatcher(const SElasOptions& options) : options_(options), buffers_(std::make_unique<Buffers>()) {
  options_.Check();
}
SElasMatcher::SElasMatcher(const SElasMatcher& other) : options_(other.options_), buffers_(std::make_unique<Buffers>()) {}
SElasMatcher& SElasMatcher::operator=(const SElasMatcher& other) {
  if (this != &other) options_ = other.options_, buffers_ = std::make_unique<Buffers>();
  return *this;
}
SElasMatcher::SElasMatcher(SElasMatcher&&) noexcept = default;
SElasMatcher& SElasMatcher::operator=(SElasMatcher&&) noexcept = default;
SElasMatcher::~SElasMatcher() = default;

SElasResult SElasMatcher::Compute(const cv::Mat& left_in, const cv::Mat& right_in) {
  const SElasOptions& options = options_;
  CheckSElasInputs(left_in, right_in, options, "left image", "right image");
  const int threads = ResolveThreadCount(options.threads);
  const int w = left_in.cols, h = left_in.rows;
  const int dmin = options.disp_min, dmax = std::min(options.disp_max, w - 1);
  SElasResult result;
  Timer timer(result.stage_ms, result.stage_cpu_ms);

  cv::Mat left = left_in, right = right_in;
  if (options.msrcr) {
    cv::Mat l3 = left.channels() == 4 ? ToGray8(left) : left, r3 = right.channels() == 4 ? ToGray8(right) : right;
    left = Msrcr(l3, options.msrcr_options);
    right = Msrcr(r3, options.msrcr_options);
    timer.Lap("msrcr");
  }
  if (!buffers_) buffers_ = std::make_unique<Buffers>();  // (moved-from object reused)
  Buffers& buf = *buffers_;
  auto to_gray = [](const cv::Mat& image, cv::Mat& out) -> cv::Mat {
    if (image.channels() == 3) cv::cvtColor(image, out, cv::COLOR_BGR2GRAY);
    else if (image.channels() == 4) cv::cvtColor(image, out, cv::COLOR_BGRA2GRAY);
    else return image;
    return out;
  };
  const cv::Mat gl = to_gray(left, buf.gray_l), gr = to_gray(right, buf.gray_r);
  if (options.check_rectification) {
    result.rectification = CheckRectification(gl, gr, options.rectification_tolerance_px);
    if (!result.rectification.rectified) {
      spdlog::warn("{}", result.rectification.message);
      result.warnings.push_back(result.rectification.message);
    }
    timer.Lap("rectification check");
  }

  ComputeDescriptors(gl, buf.desc_l, threads, options.descriptor_scale);
  ComputeDescriptors(gr, buf.desc_r, threads, options.descriptor_scale);
  const DescriptorImage& desc_l = buf.desc_l;
  const DescriptorImage& desc_r = buf.desc_r;
  timer.Lap("descriptors");

  SupportOptions so = options.support;
  so.disp_min = dmin, so.disp_max = dmax;
  SupportGrid grid = MatchSupportGrid(desc_l, desc_r, so, threads);
  const int n_matched = grid.Count();
  const int n_incon = RemoveInconsistentSupports(grid, so);
  const int n_redun = options.remove_redundant ? RemoveRedundantSupports(grid, so) : 0;
  spdlog::debug("support points: {} matched, {} inconsistent, {} redundant removed", n_matched, n_incon, n_redun);
  result.supports = grid.ToPoints();
  timer.Lap("support points");

  const cv::Size size(w, h);
  const bool need_right = options.compute_right || options.lr_threshold >= 0;
  ViewPrior view_l, view_r;
  view_l.prior = std::move(buf.prior_l), view_r.prior = std::move(buf.prior_r);  // reuse their raster memory
  const int n_support = static_cast<int>(result.supports.size());
  if (n_support < 3) {
    // Fallback prior: a fronto-parallel plane at the supports' mean (if any) and the
    // whole disparity range as candidates.
    const std::string msg = fmt::format(
        "only {} support point(s) (low texture?): using a flat fallback prior over the whole disparity range", n_support);
    spdlog::warn("{}", msg);
    result.warnings.push_back(msg);
    for (ViewPrior* vp : {&view_l, &view_r}) {
      if (n_support > 0) {
        float mean = 0;
        for (const auto& p : result.supports) mean += p.d;
        vp->prior.planes = {cv::Vec3f(0, 0, mean / n_support)};
        vp->prior.triangle.create(size);
        vp->prior.triangle.setTo(0);
      } else {
        vp->prior.planes.clear();
        vp->prior.triangle.create(size);
        vp->prior.triangle.setTo(-1);
      }
      vp->grid = FullRangeCandidateGrid(size, options.grid_size, dmin, dmax);
    }
    timer.Lap("prior");
  } else {
    std::vector<SupportPoint> pts_l = result.supports;
    std::vector<SupportPoint> pts_r = ToRightView(result.supports, w);
    if (options.add_corners) {
      AddCornerSupports(pts_l, w, h);
      AddCornerSupports(pts_r, w, h);
    }
    auto triangulate = [](const std::vector<SupportPoint>& pts) {
      std::vector<cv::Point2f> xy;
      xy.reserve(pts.size());
      for (const auto& p : pts) xy.emplace_back(static_cast<float>(p.u), static_cast<float>(p.v));
      return DelaunayTriangulate(xy);
    };
    // The two views are independent: triangulate them concurrently.
    std::vector<Triangle> tri_r;
    ParallelFor(need_right ? 2 : 1, threads, [&](int begin, int end) {
      for (int i = begin; i < end; ++i) {
        if (i == 0) result.triangles = triangulate(pts_l);
        else tri_r = triangulate(pts_r);
      }
    });
    timer.Lap("delaunay");
    // The views are independent: build them concurrently.
    ParallelFor(need_right ? 2 : 1, threads, [&](int begin, int end) {
      for (int i = begin; i < end; ++i) {
        ViewPrior& vp = i == 0 ? view_l : view_r;
        const std::vector<SupportPoint>& pts = i == 0 ? pts_l : pts_r;
        BuildPlanePrior(pts, i == 0 ? result.triangles : tri_r, size, vp.prior);
        vp.grid = BuildCandidateGrid(pts, size, options.grid_size, options.candidate_radius, dmin, dmax);
      }
    });
    result.triangulated_points = std::move(pts_l);
    timer.Lap("prior");
  }

  DenseMatchOptions dm = options.dense;
  dm.disp_min = dmin, dm.disp_max = dmax;
  cv::Mat1f& disp_l = buf.disp_l;
  cv::Mat1f& disp_r = buf.disp_r;
  DenseMatch(desc_l, desc_r, true, view_l.prior, view_l.grid, dm, disp_l, threads);
  if (need_right) DenseMatch(desc_r, desc_l, false, view_r.prior, view_r.grid, dm, disp_r, threads);
  buf.prior_l = std::move(view_l.prior), buf.prior_r = std::move(view_r.prior);
  timer.Lap("dense matching");

  if (options.lr_threshold >= 0) {
    LeftRightCheck(disp_l, disp_r, options.lr_threshold, threads);
    timer.Lap("left/right check");
  }
  std::vector<cv::Mat1f*> maps{&disp_l};
  std::vector<const cv::Mat*> guides{&gl};
  if (options.compute_right) maps.push_back(&disp_r), guides.push_back(&gr);

  if (options.speckle_size > 0) {
    for (auto* m : maps) RemoveSmallSegments(*m, options.speckle_size, options.speckle_similarity, threads);
    timer.Lap("small segments");
  }
  if (options.ipol_gap_width > 0) {
    HoleFillOptions gap;
    gap.discontinuity_threshold = options.ipol_discontinuity;
    gap.max_run = options.ipol_gap_width;
    for (auto* m : maps) {
      FillHolesAlongRows(*m, gap, threads);
      FillHolesAlongColumns(*m, gap, threads);
    }
    timer.Lap("gap interpolation");
  }
  if (options.hole_fill) {
    for (auto* m : maps) {
      FillHolesAlongRows(*m, options.hole, threads);
      if (options.hole.max_run == 0) FillHolesAlongColumns(*m, options.hole, threads);  // rows with no estimate at all
    }
    timer.Lap("hole filling");
  }
  for (size_t i = 0; i < maps.size(); ++i) {
    if (options.adaptive_mean)
      AdaptiveMeanFilter(*maps[i], *guides[i], options.mean_radius, options.mean_sigma, options.mean_max_diff, threads);
    if (options.median) MedianFilterValid(*maps[i], options.median_radius, threads);
  }
  if (options.adaptive_mean || options.median) timer.Lap("filter");
  if (options.edge_smoothing) {
    for (size_t i = 0; i < maps.size(); ++i)
      EdgePreservingSmooth(*maps[i], *guides[i], options.smooth_radius, options.smooth_sigma, threads);
    timer.Lap("edge-preserving smoothing");
  }
  // Dense mode promises an answer everywhere, even for input without any match.
  if (options.hole_fill && options.hole.max_run == 0 && options.hole.fill_borders) {
    float fallback = static_cast<float>(dmin);
    if (!result.supports.empty()) {
      std::vector<float> ds;
      for (const auto& p : result.supports) ds.push_back(p.d);
      std::nth_element(ds.begin(), ds.begin() + ds.size() / 2, ds.end());
      fallback = ds[ds.size() / 2];
    }
    bool any = false;
    for (auto* m : maps)
      for (int v = 0; v < h; ++v)
        for (int u = 0; u < w; ++u)
          if (!std::isfinite((*m)(v, u))) (*m)(v, u) = fallback, any = true;
    if (any) {
      const std::string msg = fmt::format("no disparity could be estimated; filled with the fallback {:.1f} px", fallback);
      spdlog::warn("{}", msg);
      result.warnings.push_back(msg);
    }
  }
  // The maps go to the caller; the next call allocates new ones.
  result.left = disp_l;
  disp_l = cv::Mat1f();
  if (options.compute_right) {
    result.right = disp_r;
    disp_r = cv::Mat1f();
  }
  return result;
}

}  // namespace vitrine::stereo
