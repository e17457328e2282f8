// Multi-view stereo on the Middlebury templeSparseRing (16 calibrated 640x480 views on a
// ring) with our two-view matchers, fused into one coloured cloud, and measures that
// need no ground-truth surface (none ships with the data).
//
//   bench_temple_mvs [--data DIR] [--output DIR] [--matcher s-elas|sgbm] [--preset robotics|dense]
//                    [--pairs ring|A-B,C-D,...] [--threads N] [--mesh none|poisson|tsdf]
//   bench_temple_mvs --colmap-ply FILE|MODEL_TXT_DIR [--reference-ply FILE] [--label NAME] [--output DIR]
//
// Ring: the file order is not the ring order (the set mixes upright and upside-down shots,
// and view 11 repeats view 1's pose), so the views are sorted by their angle around the
// ring axis fitted to the camera centres; duplicates are left out of the pairs.
//
// Pipeline, per ring-neighbour pair:
//   1. both views are turned by quarter turns (lossless) so the baseline runs along +x: the
//      ring axis is the cameras' x axis, so the raw pairs are vertical stereo;
//   2. cv::stereoRectify from the relative pose gives the rectifying rotations; the
//      principal points are then placed from the object's bounding box: the views converge
//      (~23 deg), so raw disparities are ~500-700 px; shifting cx_right makes the box's
//      disparities fall in [margin, N - margin) and the image is sized to hold the box;
//   3. S-ELAS (or OpenCV StereoSGBM) on the rectified pair, Q reprojection, world frame,
//      points kept inside the (slightly grown) box and on bright pixels (black background);
//   4. cross-check: a pair's point survives when another pair's depth map agrees (1 mm);
//   5. the pair clouds are voxelised, get normals oriented towards their camera, and are
//      fused: voxel grid (0.5 mm) and radius-outlier removal; optionally meshed (TSDF of
//      the confirmed depth maps, or screened Poisson of the fused cloud).
//
// Measures, per view and overall (all are proxies; none is an accuracy against GT):
//   coverage       share of silhouette pixels (bright, inside the box's projection, largest
//                  blob) covered by the fused points splatted into the view (2 px discs,
//                  z-buffer): completeness proxy. Points on the far side also cover
//                  holes in the near side, so
//   front cov.     splats only points whose normal faces the camera (needs normals).
//   hull out       share of points that land outside some view's silhouette (dilated 3 px):
//                  floaters. Dark shadowed object parts count too, so it is not zero for GT.
//   consistency    distance of each pair cloud's points to the nearest point of the other
//                  pairs' clouds (median / p90, mm): accuracy proxy; its floor is the
//                  sampling (about voxel / 2) and points seen by one pair only inflate p90.
//   ref distance   (--reference-ply) distance of each evaluated point to the nearest point
//                  of a reference cloud (e.g. COLMAP's points to our fused cloud).
//   colour MAD     mean absolute grey difference between a point's grey in each view that
//                  sees it and its mean; "sees" = z-buffer and normal within 75 deg, or the
//                  COLMAP track for a text model. Lighting changes between views add to it.
#include <fmt/format.h>
#include <time.h>

#include <CLI/CLI.hpp>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <numeric>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <string>
#include <tuple>
#include <unordered_map>
#include <vector>

#include "vitrine/cloud/filters.h"
#include "vitrine/cloud/ply_io.h"
#include "vitrine/cloud/point_cloud.h"
#include "vitrine/cloud/poisson.h"
#include "vitrine/cloud/spatial_hash.h"
#include "vitrine/cloud/tsdf.h"
#include "vitrine/core/camera.h"
#include "vitrine/core/colormap.h"
#include "vitrine/core/error.h"
#include "vitrine/core/file_util.h"
#include "vitrine/core/image_io.h"
#include "vitrine/core/parallel.h"
#include "vitrine/stereo/opencv_matchers.h"
#include "vitrine/stereo/s_elas.h"

namespace {

using namespace vitrine;
using cloud::PointCloud;
constexpr float kInf = std::numeric_limits<float>::infinity();
const double kNaN = std::numeric_limits<double>::quiet_NaN();

// ---------------------------------------------------------------------------------------
// Timing

double WallS() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }
double CpuS() {  // all threads of the process
  timespec t;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return t.tv_sec + t.tv_nsec * 1e-9;
}

// Wall and CPU seconds per named stage; a stage timed several times (once per pair) adds up.
class StageTimes {
 public:
  struct Row {
    std::string name;
    double wall_s = 0, cpu_s = 0;
    bool pipeline = true;  // counted in the pipeline total (evaluation is not)
  };
  class Scope {
   public:
    Scope(StageTimes& t, std::string name, bool pipeline) : t_(t), name_(std::move(name)), pipeline_(pipeline) {}
    ~Scope() { t_.Add(name_, WallS() - w0_, CpuS() - c0_, pipeline_); }

   private:
    StageTimes& t_;
    std::string name_;
    bool pipeline_;
    double w0_ = WallS(), c0_ = CpuS();
  };
  Scope Time(const std::string& name, bool pipeline = true) { return Scope(*this, name, pipeline); }
  void Add(const std::string& name, double wall, double cpu, bool pipeline) {
    for (Row& r : rows_) {
      if (r.name == name) {
        r.wall_s += wall, r.cpu_s += cpu;
        return;
      }
    }
    rows_.push_back({name, wall, cpu, pipeline});
  }
  const std::vector<Row>& rows() const { return rows_; }
  std::pair<double, double> PipelineTotal() const {
    double w = 0, c = 0;
    for (const Row& r : rows_) {
      if (r.pipeline) w += r.wall_s, c += r.cpu_s;
    }
    return {w, c};
  }

 private:
  std::vector<Row> rows_;
};

// ---------------------------------------------------------------------------------------
// Data set

struct Camera {  // x_cam = R X + t, pixel = K x_cam (no distortion)
  cv::Matx33d K, R;
  cv::Vec3d t;
  cv::Size size;
  cv::Vec3d Centre() const { return -(R.t() * t); }
  cv::Vec3d ToCamera(const cv::Vec3d& X) const { return R * X + t; }
};

struct View {
  int number = 0;  // 1-based, as in the file names
  std::string name;
  Camera cam;
  cv::Mat bgr;
  cv::Mat1b gray;
  cv::Mat1b silhouette;  // object pixels (see Silhouette)
  cv::Mat1b hull_mask;   // silhouette dilated: tolerance for the "hull out" test
};

struct Box {
  cv::Vec3d min, max;
  bool Contains(const cv::Vec3d& p, double margin) const {
    for (int i = 0; i < 3; ++i) {
      if (p[i] < min[i] - margin || p[i] > max[i] + margin) return false;
    }
    return true;
  }
  std::array<cv::Vec3d, 8> Corners() const {
    std::array<cv::Vec3d, 8> c;
    for (int i = 0; i < 8; ++i) c[i] = {i & 1 ? max[0] : min[0], i & 2 ? max[1] : min[1], i & 4 ? max[2] : min[2]};
    return c;
  }
};

double ParseNumber(const std::string& token, const std::function<void(const std::string&)>& fail, int field) {
  char* end = nullptr;
  const double v = std::strtod(token.c_str(), &end);
  if (end == token.c_str() || *end != '\0' || !std::isfinite(v))
    fail(fmt::format("field {} ('{}') is not a number", field, token));
  return v;
}

// templeSR_par.txt: line 1 = number of views, then "imgname.png k11..k33 r11..r33 t1 t2 t3".
std::vector<View> LoadViews(const fs::path& dir) {
  const fs::path par = dir / "templeSR_par.txt";
  std::istringstream in(ReadFile(par));
  std::string line;
  int line_no = 0;
  auto fail = [&](const std::string& problem) {
    throw InputError(par.string(), fmt::format("line {}: {}", line_no, problem));
  };
  int count = -1;
  while (count < 0 && std::getline(in, line)) {
    ++line_no;
    std::istringstream ls(line);
    std::string token, extra;
    if (!(ls >> token)) continue;
    char* end = nullptr;
    const long n = std::strtol(token.c_str(), &end, 10);
    if (*end != '\0' || n < 2 || (ls >> extra)) fail(fmt::format("expected the number of views, got '{}'", line));
    count = static_cast<int>(n);
  }
  if (count < 0) throw InputError(par.string(), "is empty (expected the number of views on line 1)");

  std::vector<View> views;
  while (std::getline(in, line)) {
    ++line_no;
    std::istringstream ls(line);
    std::vector<std::string> tokens;
    for (std::string t; ls >> t;) tokens.push_back(t);
    if (tokens.empty()) continue;
    if (tokens.size() != 22)
      fail(fmt::format("expected 'imgname.png' and 21 numbers (K row-major, R row-major, t), got {} fields",
                       tokens.size()));
    double v[21];
    for (int i = 0; i < 21; ++i) v[i] = ParseNumber(tokens[i + 1], fail, i + 2);  // field 1 is the name
    View view;
    view.name = tokens[0];
    view.number = static_cast<int>(views.size()) + 1;
    view.cam.K = cv::Matx33d(v);
    view.cam.R = cv::Matx33d(v + 9);
    view.cam.t = {v[18], v[19], v[20]};
    const cv::Matx33d& K = view.cam.K;
    if (!(K(0, 0) > 0 && K(1, 1) > 0 && std::abs(K(2, 2) - 1) < 1e-9 && K(1, 0) == 0 && K(2, 0) == 0 && K(2, 1) == 0))
      fail("K is not an upper-triangular camera matrix with positive focal lengths and k33 = 1");
    const double orth = cv::norm(view.cam.R * view.cam.R.t() - cv::Matx33d::eye(), cv::NORM_INF);
    if (orth > 1e-4 || cv::determinant(view.cam.R) < 0)
      fail(fmt::format("R is not a rotation (max |R R^T - I| = {:.2g}, det = {:.3f})", orth,
                       cv::determinant(view.cam.R)));
    view.bgr = ReadImage(dir / view.name, cv::IMREAD_COLOR);
    cv::cvtColor(view.bgr, view.gray, cv::COLOR_BGR2GRAY);
    view.cam.size = view.bgr.size();
    views.push_back(std::move(view));
  }
  if (static_cast<int>(views.size()) != count)
    throw InputError(par.string(), fmt::format("says {} views on line 1 but lists {}", count, views.size()));
  return views;
}

Box LoadBox(const fs::path& dir) {
  const fs::path meta = dir / "meta.json";
  try {
    const nlohmann::json j = nlohmann::json::parse(ReadFile(meta));
    const auto& b = j.at("object_bounding_box_m");
    Box box;
    for (int i = 0; i < 3; ++i)
      box.min[i] = b.at("min").at(i).get<double>(), box.max[i] = b.at("max").at(i).get<double>();
    for (int i = 0; i < 3; ++i) {
      if (!(box.min[i] < box.max[i])) throw InputError(meta.string(), "object_bounding_box_m: min must be < max");
    }
    return box;
  } catch (const nlohmann::json::exception& e) {
    throw InputError(meta.string(),
                     fmt::format("needs object_bounding_box_m {{min: [x,y,z], max: [x,y,z]}} ({})", e.what()));
  }
}

// Object pixels: brighter than the background threshold, inside the box's projection,
// opened (drops single bright specks of the dark backdrop cloth) and the largest blob.
void ComputeSilhouette(View& v, const Box& box, int threshold) {
  std::vector<cv::Point> corners;
  for (const cv::Vec3d& X : box.Corners()) {
    const cv::Vec3d p = v.cam.K * v.cam.ToCamera(X);
    corners.emplace_back(cvRound(p[0] / p[2]), cvRound(p[1] / p[2]));
  }
  std::vector<cv::Point> hull;
  cv::convexHull(corners, hull);
  cv::Mat1b inside(v.gray.size(), 0);
  cv::fillConvexPoly(inside, hull, 255);
  cv::Mat1b m = (v.gray > threshold) & inside;
  cv::morphologyEx(m, m, cv::MORPH_OPEN, cv::getStructuringElement(cv::MORPH_ELLIPSE, {3, 3}));
  cv::Mat labels, stats, centroids;
  const int n = cv::connectedComponentsWithStats(m, labels, stats, centroids, 8, CV_32S);
  int best = 0;
  for (int i = 1; i < n; ++i) {
    if (best == 0 || stats.at<int>(i, cv::CC_STAT_AREA) > stats.at<int>(best, cv::CC_STAT_AREA)) best = i;
  }
  v.silhouette = best > 0 ? cv::Mat1b(labels == best) : cv::Mat1b(m.size(), 0);
  cv::dilate(v.silhouette, v.hull_mask, cv::getStructuringElement(cv::MORPH_ELLIPSE, {7, 7}));
}

// ---------------------------------------------------------------------------------------
// Ring order and pairs

double RotationAngleDeg(const cv::Matx33d& a, const cv::Matx33d& b) {
  const cv::Matx33d r = a * b.t();
  return std::acos(std::clamp((cv::trace(r) - 1) / 2, -1.0, 1.0)) * 180 / CV_PI;
}

struct Ring {
  std::vector<int> order;                       // view indices sorted by angle around the ring axis
  std::vector<double> angle;                    // degrees, same order
  std::vector<std::pair<int, int>> duplicates;  // (dropped, kept): same pose as an earlier view
};

// The file order is not the ring order (the data set mixes upright and upside-down shots),
// so the ring is found from the camera centres: plane fit, angles around their mean.
Ring FindRing(const std::vector<View>& views) {
  Ring ring;
  std::vector<int> distinct;
  for (int i = 0; i < static_cast<int>(views.size()); ++i) {
    bool dup = false;
    for (int j : distinct) {
      if (cv::norm(views[i].cam.Centre() - views[j].cam.Centre()) < 1e-3 &&
          RotationAngleDeg(views[i].cam.R, views[j].cam.R) < 0.5) {
        ring.duplicates.push_back({i, j});
        dup = true;
        break;
      }
    }
    if (!dup) distinct.push_back(i);
  }
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  auto centre = [&](int i) {
    const cv::Vec3d c = views[i].cam.Centre();
    return Eigen::Vector3d(c[0], c[1], c[2]);
  };
  for (int i : distinct) mean += centre(i);
  mean /= distinct.size();
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (int i : distinct) cov += (centre(i) - mean) * (centre(i) - mean).transpose();
  const Eigen::Vector3d normal = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(cov).eigenvectors().col(0);
  Eigen::Vector3d e1 = centre(distinct[0]) - mean;
  e1 = (e1 - normal * normal.dot(e1)).normalized();
  const Eigen::Vector3d e2 = normal.cross(e1);
  std::vector<std::pair<double, int>> by_angle;
  for (int i : distinct) {
    const Eigen::Vector3d d = centre(i) - mean;
    by_angle.push_back({std::atan2(d.dot(e2), d.dot(e1)) * 180 / CV_PI, i});
  }
  std::sort(by_angle.begin(), by_angle.end());
  for (const auto& [a, i] : by_angle) ring.order.push_back(i), ring.angle.push_back(a);
  return ring;
}

std::vector<std::pair<int, int>> ParsePairs(const std::string& spec, const Ring& ring, int view_count) {
  std::vector<std::pair<int, int>> pairs;
  if (spec == "ring") {
    const int n = static_cast<int>(ring.order.size());
    for (int k = 0; k < n; ++k) pairs.push_back({ring.order[k], ring.order[(k + 1) % n]});
    return pairs;
  }
  std::stringstream ss(spec);
  for (std::string item; std::getline(ss, item, ',');) {
    int a = 0, b = 0;
    char dash = 0, extra = 0;
    std::istringstream is(item);
    if (!(is >> a >> dash >> b) || dash != '-' || (is >> extra) || a < 1 || b < 1 || a > view_count || b > view_count ||
        a == b)
      throw OptionsError(fmt::format(
          "--pairs: '{}' is not A-B with two different view numbers in 1..{} (or use 'ring')", item, view_count));
    pairs.push_back({a - 1, b - 1});
  }
  if (pairs.empty()) throw OptionsError("--pairs: no pairs given");
  return pairs;
}

// ---------------------------------------------------------------------------------------
// Rectification

// A view turned by q quarter turns clockwise: pixel p' = A p, x_cam' = M x_cam, K' = A K M^T.
struct TurnedView {
  Camera cam;
  cv::Mat bgr;
};

TurnedView Turn(const View& v, int q) {
  const double W = v.cam.size.width, H = v.cam.size.height;
  cv::Matx33d A = cv::Matx33d::eye(), M = cv::Matx33d::eye();
  TurnedView out;
  switch (q) {
    case 0:
      out.bgr = v.bgr;
      break;
    case 1:  // u' = H-1-v, v' = u
      A = {0, -1, H - 1, 1, 0, 0, 0, 0, 1}, M = {0, -1, 0, 1, 0, 0, 0, 0, 1};
      cv::rotate(v.bgr, out.bgr, cv::ROTATE_90_CLOCKWISE);
      break;
    case 2:
      A = {-1, 0, W - 1, 0, -1, H - 1, 0, 0, 1}, M = {-1, 0, 0, 0, -1, 0, 0, 0, 1};
      cv::rotate(v.bgr, out.bgr, cv::ROTATE_180);
      break;
    case 3:  // u' = v, v' = W-1-u
      A = {0, 1, 0, -1, 0, W - 1, 0, 0, 1}, M = {0, 1, 0, -1, 0, 0, 0, 0, 1};
      cv::rotate(v.bgr, out.bgr, cv::ROTATE_90_COUNTERCLOCKWISE);
      break;
    default:
      throw std::logic_error("quarter turn must be 0..3");
  }
  out.cam.K = A * v.cam.K * M.t();
  out.cam.R = M * v.cam.R;
  out.cam.t = M * v.cam.t;
  out.cam.size = out.bgr.size();
  return out;
}

// Quarter turn that makes `baseline` (world direction, left -> right camera) point along
// the camera's +x.
int QuarterTurnFor(const Camera& cam, const cv::Vec3d& baseline) {
  const cv::Vec3d b = cam.R * baseline;
  const std::array<double, 4> x_after = {b[0], -b[1], -b[0], b[1]};  // x' for q = 0..3
  return static_cast<int>(std::max_element(x_after.begin(), x_after.end()) - x_after.begin());
}

struct RectifiedPair {
  int a = 0, b = 0;  // view indices: left, right
  int turn_a = 0, turn_b = 0;
  double axis_angle_deg = 0;  // between the optical axes
  double baseline_m = 0;
  cv::Mat left, right;                                      // rectified BGR
  cv::Mat1b mask;                                           // left pixels bright enough to be the object
  double f = 0, cx_left = 0, cx_right = 0, cy = 0, tx = 0;  // tx < 0 (right camera at +x)
  int num_disp = 0;                                         // disparities searched: [0, num_disp)
  double box_disp_min = 0, box_disp_max = 0;                // the box's disparities after the shift
  cv::Matx44d Q;
  cv::Matx33d world_from_rect;  // rotation; the translation is the left camera centre
  cv::Vec3d centre;
  PinholeCamera RectifiedCamera() const {
    PinholeCamera c;
    c.fx = c.fy = f, c.cx = cx_left, c.cy = cy, c.width = left.cols, c.height = left.rows;
    return c;
  }
};

struct RectifyOptions {
  int disp_margin = 8;    // px of disparity kept free at both ends of the box's range
  int pixel_margin = 16;  // px around the box's projection
  int threshold = 40;     // background grey level
};

RectifiedPair RectifyPair(const std::vector<View>& views, int a, int b, const Box& box, const RectifyOptions& o) {
  RectifiedPair p;
  p.a = a, p.b = b;
  const cv::Vec3d baseline = views[b].cam.Centre() - views[a].cam.Centre();
  p.baseline_m = cv::norm(baseline);
  if (p.baseline_m < 1e-3)
    throw InputError(views[b].name, fmt::format("has the same camera centre as {} (no baseline)", views[a].name));
  p.turn_a = QuarterTurnFor(views[a].cam, baseline);
  p.turn_b = QuarterTurnFor(views[b].cam, baseline);
  if ((p.turn_a ^ p.turn_b) & 1)
    throw InputError(views[b].name, fmt::format("needs a quarter turn of other parity than {} (cameras rolled ~90 deg)",
                                                views[a].name));
  const TurnedView L = Turn(views[a], p.turn_a), R = Turn(views[b], p.turn_b);
  const cv::Matx33d R_rel = R.cam.R * L.cam.R.t();
  const cv::Vec3d T_rel = R.cam.t - R_rel * L.cam.t;
  p.axis_angle_deg = RotationAngleDeg(L.cam.R, R.cam.R);  // turns are rolls about z: same axis angle

  // Only the rectifying rotations and the rectified focal length and baseline are used;
  // the principal points are placed below from the bounding box.
  cv::Mat R1, R2, P1, P2, Q;
  cv::stereoRectify(cv::Mat(L.cam.K), cv::Mat(), cv::Mat(R.cam.K), cv::Mat(), L.cam.size, cv::Mat(R_rel),
                    cv::Mat(T_rel), R1, R2, P1, P2, Q, 0, -1);
  p.f = P1.at<double>(0, 0);
  p.tx = P2.at<double>(0, 3) / P2.at<double>(0, 0);
  if (std::abs(P2.at<double>(1, 3)) > 1e-6 * std::abs(P2.at<double>(0, 3)) || !(p.tx < 0))
    throw std::logic_error(
        fmt::format("views {}-{}: rectification is not horizontal left-to-right", views[a].number, views[b].number));
  const cv::Matx33d r1(R1), r2(R2);

  // The box in the rectified left view: u = f x/z, v = f y/z, raw disparity = -f tx / z.
  double u0 = 1e18, u1 = -1e18, v0 = 1e18, v1 = -1e18, d0 = 1e18, d1 = -1e18;
  for (const cv::Vec3d& X : box.Corners()) {
    const cv::Vec3d Xr = r1 * L.cam.ToCamera(X);
    if (Xr[2] <= 0)
      throw InputError(views[a].name, "the object's bounding box is not in front of the rectified camera");
    const double u = p.f * Xr[0] / Xr[2], v = p.f * Xr[1] / Xr[2], d = -p.f * p.tx / Xr[2];
    u0 = std::min(u0, u), u1 = std::max(u1, u), v0 = std::min(v0, v), v1 = std::max(v1, v);
    d0 = std::min(d0, d), d1 = std::max(d1, d);
  }
  p.num_disp = stereo::OpenCvNumDisparities(static_cast<int>(std::ceil(d1 - d0)) + 2 * o.disp_margin);
  if (p.num_disp > 1024)
    throw InputError(views[a].name,
                     fmt::format("the box spans {:.0f} px of disparity with {} (too many)", d1 - d0, views[b].name));
  // Left box starts at x = margin + N so every box pixel has its whole search range in the
  // right image (SGBM has no estimate for x < N - 1).
  p.cx_left = o.pixel_margin + p.num_disp - u0;
  p.cx_right = p.cx_left + d0 - o.disp_margin;  // disparity = raw + cx_left - cx_right
  p.cy = o.pixel_margin - v0;
  p.box_disp_min = o.disp_margin, p.box_disp_max = d1 - d0 + o.disp_margin;
  const cv::Size size(static_cast<int>(std::ceil(u1 - u0)) + p.num_disp + 2 * o.pixel_margin,
                      static_cast<int>(std::ceil(v1 - v0)) + 2 * o.pixel_margin);

  auto remap = [&](const TurnedView& v, const cv::Matx33d& rot, double cx) {
    const cv::Matx33d K_new(p.f, 0, cx, 0, p.f, p.cy, 0, 0, 1);
    cv::Mat mx, my, out;
    cv::initUndistortRectifyMap(cv::Mat(v.cam.K), cv::Mat(), cv::Mat(rot), cv::Mat(K_new), size, CV_32FC1, mx, my);
    cv::remap(v.bgr, out, mx, my, cv::INTER_LINEAR, cv::BORDER_CONSTANT, cv::Scalar::all(0));
    return out;
  };
  p.left = remap(L, r1, p.cx_left);
  p.right = remap(R, r2, p.cx_right);
  cv::Mat gray;
  cv::cvtColor(p.left, gray, cv::COLOR_BGR2GRAY);
  p.mask = gray > o.threshold;

  // OpenCV's Q for our principal points: [x y d 1] -> homogeneous rectified-left point.
  p.Q =
      cv::Matx44d(1, 0, 0, -p.cx_left, 0, 1, 0, -p.cy, 0, 0, 0, p.f, 0, 0, -1 / p.tx, (p.cx_left - p.cx_right) / p.tx);
  p.world_from_rect = L.cam.R.t() * r1.t();
  p.centre = L.cam.Centre();
  return p;
}

// ---------------------------------------------------------------------------------------
// Matching and reprojection

struct MatchOptions {
  std::string matcher = "s-elas";
  std::string preset = "robotics";  // fewer floaters and better consistency than dense here
  int threads = 0;
};

cv::Mat1f Match(const RectifiedPair& p, const MatchOptions& o, std::vector<std::string>* warnings) {
  if (o.matcher == "sgbm") {
    stereo::SgbmOptions s;
    s.max_disp = p.num_disp;
    return stereo::ComputeSgbmDisparity(p.left, p.right, s);
  }
  stereo::SElasOptions s = stereo::SElasPreset(o.preset);
  s.disp_min = 0;
  s.disp_max = p.num_disp - 1;
  s.threads = o.threads;
  stereo::SElasResult r = stereo::ComputeSElas(p.left, p.right, s);
  for (auto& w : r.warnings) warnings->push_back(std::move(w));
  return r.left;
}

struct PairCloud {
  PointCloud cloud;
  cv::Mat1f depth;         // rectified-left z (m), 0 = none
  std::vector<int> pixel;  // per point: y * cols + x in the rectified left image
  double density = 0;      // share of mask pixels with a disparity
  std::size_t raw_points = 0;
};

PairCloud Reproject(const RectifiedPair& p, const cv::Mat1f& disp, const Box& box, double box_margin) {
  PairCloud out;
  out.depth = cv::Mat1f(disp.size(), 0.f);
  std::size_t mask_pixels = 0, with_disp = 0;
  for (int y = 0; y < disp.rows; ++y) {
    for (int x = 0; x < disp.cols; ++x) {
      if (!p.mask(y, x)) continue;
      ++mask_pixels;
      const float d = disp(y, x);
      if (!std::isfinite(d) || d < 0) continue;
      ++with_disp;
      const cv::Vec4d h = p.Q * cv::Vec4d(x, y, d, 1);
      if (h[3] <= 0) continue;
      const cv::Vec3d Xr(h[0] / h[3], h[1] / h[3], h[2] / h[3]);
      const cv::Vec3d Xw = p.world_from_rect * Xr + p.centre;
      if (!box.Contains(Xw, box_margin)) continue;
      out.depth(y, x) = static_cast<float>(Xr[2]);
      out.pixel.push_back(y * disp.cols + x);
      const cv::Vec3b c = p.left.at<cv::Vec3b>(y, x);
      out.cloud.points.emplace_back(Xw[0], Xw[1], Xw[2]);
      out.cloud.colors.push_back({c[2], c[1], c[0]});
    }
  }
  out.density = mask_pixels ? static_cast<double>(with_disp) / mask_pixels : 0;
  out.raw_points = out.cloud.size();
  return out;
}

// ---------------------------------------------------------------------------------------
// Measures

struct Render {
  cv::Mat1f z;   // +inf = empty
  cv::Mat1i id;  // point index, -1 = empty
};

// Points splatted as discs of `radius` px with a z-buffer; keep (optional) selects points.
Render RenderCloud(const PointCloud& cloud, const Camera& cam, int radius, const std::vector<char>* keep = nullptr) {
  Render r{cv::Mat1f(cam.size, kInf), cv::Mat1i(cam.size, -1)};
  std::vector<cv::Point> disc;
  for (int dy = -radius; dy <= radius; ++dy) {
    for (int dx = -radius; dx <= radius; ++dx) {
      if (dx * dx + dy * dy <= radius * radius) disc.emplace_back(dx, dy);
    }
  }
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    if (keep && !(*keep)[i]) continue;
    const Eigen::Vector3f& P = cloud.points[i];
    const cv::Vec3d x = cam.ToCamera({P.x(), P.y(), P.z()});
    if (x[2] <= 0) continue;
    const int u = cvRound(cam.K(0, 0) * x[0] / x[2] + cam.K(0, 2)),
              v = cvRound(cam.K(1, 1) * x[1] / x[2] + cam.K(1, 2));
    const float z = static_cast<float>(x[2]);
    for (const cv::Point& o : disc) {
      const int uu = u + o.x, vv = v + o.y;
      if (uu < 0 || vv < 0 || uu >= cam.size.width || vv >= cam.size.height) continue;
      if (z < r.z(vv, uu)) r.z(vv, uu) = z, r.id(vv, uu) = static_cast<int>(i);
    }
  }
  return r;
}

struct ViewScore {
  double coverage = kNaN, front_coverage = kNaN;
  std::size_t silhouette_pixels = 0;
};

struct CloudScore {
  std::vector<ViewScore> views;
  double coverage = kNaN, front_coverage = kNaN;  // means over views, %
  double hull_outside = kNaN;                     // % of points
  double colour_mad = kNaN;                       // grey levels
  std::size_t colour_points = 0;                  // points seen by >= 2 views
  std::vector<char> outside;                      // per point: outside some silhouette
};

struct EvalOptions {
  int splat = 2;                  // px
  double visibility_tol = 0.002;  // m: a point is seen when within this of the z-buffer
  int threads = 0;
};

// seen_by (optional): per point, the views that observed it (COLMAP tracks); then the colour
// measure uses those views instead of the z-buffer (a sparse cloud hides nothing).
CloudScore ScoreCloud(const PointCloud& cloud, const std::vector<View>& views, const EvalOptions& o,
                      const std::vector<std::vector<int>>* seen_by = nullptr) {
  const int nv = static_cast<int>(views.size());
  const std::size_t np = cloud.size();
  CloudScore s;
  s.views.resize(nv);
  std::vector<std::vector<char>> outside(nv, std::vector<char>(np, 0));
  std::vector<std::vector<float>> grey(nv, std::vector<float>(np, kInf));
  std::vector<std::vector<char>> track;  // [view][point]
  if (seen_by) {
    track.assign(nv, std::vector<char>(np, 0));
    for (std::size_t i = 0; i < np; ++i) {
      for (int k : (*seen_by)[i]) track[k][i] = 1;
    }
  }
  ParallelFor(nv, o.threads, [&](int begin, int end) {
    for (int k = begin; k < end; ++k) {
      const View& v = views[k];
      const Render r = RenderCloud(cloud, v.cam, o.splat);
      ViewScore& vs = s.views[k];
      std::size_t sil = 0, covered = 0;
      for (int y = 0; y < r.z.rows; ++y) {
        for (int x = 0; x < r.z.cols; ++x) {
          if (!v.silhouette(y, x)) continue;
          ++sil;
          covered += std::isfinite(r.z(y, x));
        }
      }
      vs.silhouette_pixels = sil;
      vs.coverage = sil ? 100.0 * covered / sil : kNaN;
      if (cloud.HasNormals()) {
        // A normal facing away from the camera is on the far side; zero normals are kept.
        const cv::Vec3d C = v.cam.Centre();
        std::vector<char> front(np);
        for (std::size_t i = 0; i < np; ++i) {
          const Eigen::Vector3f& n = cloud.normals[i];
          const Eigen::Vector3f& P = cloud.points[i];
          const double dot = n.x() * (C[0] - P.x()) + n.y() * (C[1] - P.y()) + n.z() * (C[2] - P.z());
          front[i] = dot >= 0;
        }
        const Render rf = RenderCloud(cloud, v.cam, o.splat, &front);
        std::size_t fc = 0;
        for (int y = 0; y < rf.z.rows; ++y) {
          for (int x = 0; x < rf.z.cols; ++x) fc += v.silhouette(y, x) && std::isfinite(rf.z(y, x));
        }
        vs.front_coverage = sil ? 100.0 * fc / sil : kNaN;
      }
      // Visual-hull test and the grey seen by this view (visible points only).
      for (std::size_t i = 0; i < np; ++i) {
        const Eigen::Vector3f& P = cloud.points[i];
        const cv::Vec3d x = v.cam.ToCamera({P.x(), P.y(), P.z()});
        if (x[2] <= 0) continue;
        const double uf = v.cam.K(0, 0) * x[0] / x[2] + v.cam.K(0, 2), vf = v.cam.K(1, 1) * x[1] / x[2] + v.cam.K(1, 2);
        const int u = cvRound(uf), vv = cvRound(vf);
        if (u < 0 || vv < 0 || u >= v.cam.size.width || vv >= v.cam.size.height) continue;
        if (!v.hull_mask(vv, u)) outside[k][i] = 1;
        if (uf < 0 || vf < 0 || uf > v.cam.size.width - 1 || vf > v.cam.size.height - 1) continue;
        if (seen_by) {
          if (!track[k][i]) continue;
        } else if (x[2] > r.z(vv, u) + o.visibility_tol) {
          continue;
        }
        // With normals, a point seen edge-on or from behind is not counted as seen (holes in a
        // cloud let the z-buffer miss occluders; the normal test keeps most far-side points out).
        if (!seen_by && cloud.HasNormals()) {
          const Eigen::Vector3f& n = cloud.normals[i];
          const cv::Vec3d C = v.cam.Centre();
          const cv::Vec3d ray(C[0] - P.x(), C[1] - P.y(), C[2] - P.z());
          if (n.x() * ray[0] + n.y() * ray[1] + n.z() * ray[2] < 0.26 * cv::norm(ray) * n.norm()) continue;  // > 75 deg
        }
        const int u0 = static_cast<int>(uf), v0 = static_cast<int>(vf);
        const int u1 = std::min(u0 + 1, v.cam.size.width - 1), v1 = std::min(v0 + 1, v.cam.size.height - 1);
        const double fx = uf - u0, fy = vf - v0;
        grey[k][i] = static_cast<float>((1 - fy) * ((1 - fx) * v.gray(v0, u0) + fx * v.gray(v0, u1)) +
                                        fy * ((1 - fx) * v.gray(v1, u0) + fx * v.gray(v1, u1)));
      }
    }
  });
  auto mean_of = [&](auto member) {
    double sum = 0;
    int n = 0;
    for (const ViewScore& vs : s.views) {
      if (std::isfinite(vs.*member)) sum += vs.*member, ++n;
    }
    return n ? sum / n : kNaN;
  };
  s.coverage = mean_of(&ViewScore::coverage);
  s.front_coverage = mean_of(&ViewScore::front_coverage);
  std::size_t out_count = 0;
  double mad_sum = 0;
  s.outside.assign(np, 0);
  for (std::size_t i = 0; i < np; ++i) {
    bool out = false;
    double sum = 0;
    int n = 0;
    for (int k = 0; k < nv; ++k) {
      out |= outside[k][i] != 0;
      if (std::isfinite(grey[k][i])) sum += grey[k][i], ++n;
    }
    out_count += out;
    s.outside[i] = out;
    if (n < 2) continue;
    const double mean = sum / n;
    double dev = 0;
    for (int k = 0; k < nv; ++k) {
      if (std::isfinite(grey[k][i])) dev += std::abs(grey[k][i] - mean);
    }
    mad_sum += dev / n;
    ++s.colour_points;
  }
  s.hull_outside = np ? 100.0 * out_count / np : kNaN;
  s.colour_mad = s.colour_points ? mad_sum / s.colour_points : kNaN;
  return s;
}

// Distance from each query point to the nearest reference point (skipping reference points
// whose label equals the query's when labels are given), capped at `cap`.
std::vector<float> NearestDistances(const std::vector<Eigen::Vector3f>& query, const std::vector<int>* query_labels,
                                    const std::vector<Eigen::Vector3f>& reference, const std::vector<int>* ref_labels,
                                    double cap, int threads) {
  const double near = std::min(cap, 0.001);
  const cloud::PointGrid grid(reference, near);
  std::vector<float> out(query.size(), static_cast<float>(cap));
  ParallelFor(
      static_cast<int>(query.size()), threads,
      [&](int begin, int end) {
        for (int i = begin; i < end; ++i) {
          const Eigen::Vector3f& q = query[i];
          const int label = query_labels ? (*query_labels)[i] : -1;
          float best = kInf;
          auto visit = [&](const Eigen::Vector3f* pts, const std::uint32_t* ids, std::uint32_t n) {
            for (std::uint32_t k = 0; k < n; ++k) {
              if (ref_labels && (*ref_labels)[ids[k]] == label) continue;
              best = std::min(best, (pts[k] - q).squaredNorm());
            }
            return true;
          };
          // Exact when the nearest point lies within the first radius; otherwise search to the cap.
          grid.ForEachNeighbourCell(q, near, visit);
          if (best > near * near) grid.ForEachNeighbourCell(q, cap, visit);
          out[i] = static_cast<float>(std::min<double>(std::sqrt(best), cap));
        }
      },
      256);
  return out;
}

struct DistanceStats {
  double median_mm = kNaN, p90_mm = kNaN, capped_pct = kNaN;
  std::size_t count = 0;
};

DistanceStats Summarise(std::vector<float> d, double cap) {
  DistanceStats s;
  s.count = d.size();
  if (d.empty()) return s;
  auto q = [&](double f) {
    const std::size_t k = std::min(d.size() - 1, static_cast<std::size_t>(f * d.size()));
    std::nth_element(d.begin(), d.begin() + k, d.end());
    return d[k] * 1e3;
  };
  s.median_mm = q(0.5);
  s.p90_mm = q(0.9);
  s.capped_pct = 100.0 * std::count_if(d.begin(), d.end(), [&](float x) { return x >= cap * (1 - 1e-6); }) / d.size();
  return s;
}

// ---------------------------------------------------------------------------------------
// Fusion

// Multi-view geometric check: a pair's point is kept when at least `min_confirm` other
// pairs' depth maps hold a depth within `tol` of it near its projection (3x3 pixels).
// Surfaces a matcher interpolates across the gaps between columns do not survive it:
// other pairs see through those gaps.
std::vector<std::uint32_t> ConfirmedPoints(const PointCloud& c, int self, const std::vector<RectifiedPair>& rps,
                                           const std::vector<PairCloud>& pcs, int min_confirm, double tol,
                                           int threads) {
  const int n = static_cast<int>(c.size());
  std::vector<char> ok(n, 0);
  ParallelFor(
      n, threads,
      [&](int begin, int end) {
        for (int i = begin; i < end; ++i) {
          const cv::Vec3d X(c.points[i].x(), c.points[i].y(), c.points[i].z());
          int confirmed = 0;
          for (int k = 0; k < static_cast<int>(rps.size()) && confirmed < min_confirm; ++k) {
            if (k == self) continue;
            const RectifiedPair& rp = rps[k];
            const cv::Vec3d Xr = rp.world_from_rect.t() * (X - rp.centre);
            if (Xr[2] <= 0) continue;
            const int u = cvRound(rp.f * Xr[0] / Xr[2] + rp.cx_left), v = cvRound(rp.f * Xr[1] / Xr[2] + rp.cy);
            const cv::Mat1f& depth = pcs[k].depth;
            bool hit = false;
            for (int dy = -1; dy <= 1 && !hit; ++dy) {
              for (int dx = -1; dx <= 1 && !hit; ++dx) {
                const int uu = u + dx, vv = v + dy;
                if (uu < 0 || vv < 0 || uu >= depth.cols || vv >= depth.rows) continue;
                const float d = depth(vv, uu);
                hit = d > 0 && std::abs(d - Xr[2]) <= tol;
              }
            }
            confirmed += hit;
          }
          ok[i] = confirmed >= min_confirm;
        }
      },
      1024);
  std::vector<std::uint32_t> keep;
  for (int i = 0; i < n; ++i) {
    if (ok[i]) keep.push_back(static_cast<std::uint32_t>(i));
  }
  return keep;
}

struct FuseOptions {
  double voxel = 0.0005;
  double outlier_radius = 0.002;
  int outlier_min = 10;
  int min_pairs = 1;  // voxels seen by fewer pairs are dropped
  int threads = 0;
};

PointCloud Fuse(const std::vector<PointCloud>& pair_clouds, const FuseOptions& o, std::size_t* before_outliers) {
  PointCloud all;
  std::vector<int> label;
  for (std::size_t k = 0; k < pair_clouds.size(); ++k) {
    all.Append(pair_clouds[k]);
    label.insert(label.end(), pair_clouds[k].size(), static_cast<int>(k));
  }
  if (o.min_pairs > 1) {
    // Count distinct pairs per voxel (own grid: the support test only needs to be local).
    std::unordered_map<std::uint64_t, std::vector<int>> seen;
    std::vector<std::uint64_t> keys(all.size());
    for (std::size_t i = 0; i < all.size(); ++i) {
      const Eigen::Vector3f& p = all.points[i];
      keys[i] =
          cloud::PackCell(static_cast<int>(std::floor(p.x() / o.voxel)), static_cast<int>(std::floor(p.y() / o.voxel)),
                          static_cast<int>(std::floor(p.z() / o.voxel)));
      std::vector<int>& s = seen[keys[i]];
      if (std::find(s.begin(), s.end(), label[i]) == s.end()) s.push_back(label[i]);
    }
    std::vector<std::uint32_t> keep;
    for (std::size_t i = 0; i < all.size(); ++i) {
      if (static_cast<int>(seen[keys[i]].size()) >= o.min_pairs) keep.push_back(static_cast<std::uint32_t>(i));
    }
    all = all.Select(keep);
  }
  cloud::VoxelDownsampleOptions vo;
  vo.voxel_size = o.voxel, vo.threads = o.threads;
  PointCloud fused = cloud::VoxelDownsample(all, vo);
  *before_outliers = fused.size();
  cloud::RadiusOutlierOptions ro;
  ro.radius = o.outlier_radius, ro.min_neighbours = o.outlier_min, ro.threads = o.threads;
  return cloud::RemoveRadiusOutliers(fused, ro);
}

// ---------------------------------------------------------------------------------------
// Output

std::string Fmt(double v, int decimals = 1) { return std::isfinite(v) ? fmt::format("{:.{}f}", v, decimals) : "n/a"; }

cv::Mat PadToHeight(const cv::Mat& m, int h) {
  cv::Mat out;
  cv::copyMakeBorder(m, out, 0, h - m.rows, 0, 0, cv::BORDER_CONSTANT, cv::Scalar::all(0));
  return out;
}

// The cloud rendered from a view's camera (1 px splats, z-buffer) beside the photo.
// highlight (optional): points drawn red.
cv::Mat RenderColours(const PointCloud& cloud, const Camera& cam, const std::vector<char>* highlight = nullptr) {
  const Render r = RenderCloud(cloud, cam, 1);
  cv::Mat img(cam.size, CV_8UC3, cv::Scalar::all(0));
  for (int y = 0; y < img.rows; ++y) {
    for (int x = 0; x < img.cols; ++x) {
      const int id = r.id(y, x);
      if (id < 0) continue;
      cloud::Rgb c = cloud.HasColors() ? cloud.colors[id] : cloud::Rgb{200, 200, 200};
      if (highlight && (*highlight)[id]) c = {255, 0, 0};
      img.at<cv::Vec3b>(y, x) = {c.b, c.g, c.r};
    }
  }
  return img;
}

// Points outside some silhouette drawn red, seen from four views spread around the ring.
cv::Mat PreviewHullOutliers(const PointCloud& cloud, const std::vector<char>& outside, const std::vector<View>& views) {
  std::vector<cv::Mat> tiles;
  for (std::size_t k = 0; k < views.size(); k += std::max<std::size_t>(1, views.size() / 4)) {
    if (tiles.size() == 4) break;
    cv::Mat t = RenderColours(cloud, views[k].cam, &outside);
    cv::putText(t, fmt::format("view {}: red = outside a silhouette", views[k].number), {10, 25},
                cv::FONT_HERSHEY_SIMPLEX, 0.6, {255, 255, 255}, 1);
    tiles.push_back(t);
  }
  cv::Mat out;
  cv::hconcat(tiles, out);
  return out;
}

cv::Mat PreviewFromView(const PointCloud& cloud, const View& v, const std::string& title) {
  const Render r = RenderCloud(cloud, v.cam, 1);
  cv::Mat img(v.cam.size, CV_8UC3, cv::Scalar::all(0));
  for (int y = 0; y < img.rows; ++y) {
    for (int x = 0; x < img.cols; ++x) {
      const int id = r.id(y, x);
      if (id < 0) continue;
      const cloud::Rgb c = cloud.HasColors() ? cloud.colors[id] : cloud::Rgb{200, 200, 200};
      img.at<cv::Vec3b>(y, x) = {c.b, c.g, c.r};
    }
  }
  cv::Mat photo = v.bgr.clone(), out;
  cv::putText(img, title, {10, 25}, cv::FONT_HERSHEY_SIMPLEX, 0.7, {255, 255, 255}, 2);
  cv::putText(photo, v.name, {10, 25}, cv::FONT_HERSHEY_SIMPLEX, 0.7, {255, 255, 255}, 2);
  cv::hconcat(img, photo, out);
  return out;
}

cv::Mat PreviewPair(const RectifiedPair& p, const cv::Mat1f& disp, const std::vector<View>& views) {
  ColormapOptions cm;
  cm.min_value = 0, cm.max_value = p.num_disp, cm.unit = "px disparity";
  cv::Mat masked(disp.size(), CV_32F, cv::Scalar(kInf));
  disp.copyTo(masked, p.mask);
  const cv::Mat raw = ColorizeScalarField(disp, cm), on_object = ColorizeScalarField(masked, cm);
  cv::Mat left = p.left.clone(), right = p.right.clone();
  cv::putText(left, fmt::format("view {} (left, rectified)", views[p.a].number), {8, 20}, cv::FONT_HERSHEY_SIMPLEX, 0.5,
              {255, 255, 255}, 1);
  cv::putText(right, fmt::format("view {} (right)", views[p.b].number), {8, 20}, cv::FONT_HERSHEY_SIMPLEX, 0.5,
              {255, 255, 255}, 1);
  const int h = std::max(raw.rows, left.rows);
  cv::Mat out;
  cv::hconcat(
      std::vector<cv::Mat>{PadToHeight(left, h), PadToHeight(right, h), PadToHeight(raw, h), PadToHeight(on_object, h)},
      out);
  return out;
}

struct Summary {
  std::string method;
  std::size_t points = 0;
  CloudScore score;
  DistanceStats consistency;  // leave-one-pair-out (our pipeline only)
  DistanceStats reference;    // to --reference-ply
  double wall_s = kNaN, cpu_s = kNaN;
};

void PrintAndWriteSummary(const Summary& s, const std::vector<View>& views, const fs::path& out_dir) {
  fmt::print("\n### Per view\n\n| view | silhouette px | coverage % | front coverage % |\n|---|---:|---:|---:|\n");
  std::string views_csv = "view,name,silhouette_px,coverage_pct,front_coverage_pct\n";
  for (std::size_t k = 0; k < views.size(); ++k) {
    const ViewScore& v = s.score.views[k];
    fmt::print("| {} | {} | {} | {} |\n", views[k].number, v.silhouette_pixels, Fmt(v.coverage), Fmt(v.front_coverage));
    views_csv += fmt::format("{},{},{},{:.3f},{:.3f}\n", views[k].number, views[k].name, v.silhouette_pixels,
                             v.coverage, v.front_coverage);
  }
  WriteFileAtomically(out_dir / "views.csv", views_csv);

  fmt::print(
      "\n### Summary\n\n| method | points | coverage % | front coverage % | hull out % | consistency median / p90 mm | "
      "to reference median / p90 mm | colour MAD | wall s | CPU s "
      "|\n|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n");
  fmt::print("| {} | {} | {} | {} | {} | {} / {} | {} / {} | {} | {} | {} |\n", s.method, s.points,
             Fmt(s.score.coverage), Fmt(s.score.front_coverage), Fmt(s.score.hull_outside, 2),
             Fmt(s.consistency.median_mm, 3), Fmt(s.consistency.p90_mm, 3), Fmt(s.reference.median_mm, 3),
             Fmt(s.reference.p90_mm, 3), Fmt(s.score.colour_mad, 2), Fmt(s.wall_s, 2), Fmt(s.cpu_s, 2));
  std::string csv_method = s.method;  // the CSV has no quoting
  std::replace(csv_method.begin(), csv_method.end(), ',', ';');
  const std::string csv = fmt::format(
      "method,points,coverage_pct,front_coverage_pct,hull_outside_pct,"
      "consistency_median_mm,consistency_p90_mm,consistency_capped_pct,"
      "reference_median_mm,reference_p90_mm,reference_capped_pct,colour_mad,colour_points,wall_s,cpu_s\n"
      "{},{},{:.3f},{:.3f},{:.3f},{:.4f},{:.4f},{:.3f},{:.4f},{:.4f},{:.3f},{:.3f},{},{:.3f},{:.3f}\n",
      csv_method, s.points, s.score.coverage, s.score.front_coverage, s.score.hull_outside, s.consistency.median_mm,
      s.consistency.p90_mm, s.consistency.capped_pct, s.reference.median_mm, s.reference.p90_mm, s.reference.capped_pct,
      s.score.colour_mad, s.score.colour_points, s.wall_s, s.cpu_s);
  WriteFileAtomically(out_dir / "summary.csv", csv);
}

void PrintAndWriteStages(const StageTimes& t, const fs::path& out_dir) {
  fmt::print("\n### Stages\n\n| stage | wall s | CPU s |\n|---|---:|---:|\n");
  std::string csv = "stage,wall_s,cpu_s,in_pipeline_total\n";
  double w_all = 0, c_all = 0;
  for (const auto& r : t.rows()) {
    fmt::print("| {}{} | {:.2f} | {:.2f} |\n", r.name, r.pipeline ? "" : " (not in total)", r.wall_s, r.cpu_s);
    csv += fmt::format("{},{:.4f},{:.4f},{}\n", r.name, r.wall_s, r.cpu_s, r.pipeline ? 1 : 0);
    w_all += r.wall_s, c_all += r.cpu_s;
  }
  const auto [w, c] = t.PipelineTotal();
  fmt::print("| **pipeline total** | **{:.2f}** | **{:.2f}** |\n| total incl. evaluation | {:.2f} | {:.2f} |\n", w, c,
             w_all, c_all);
  csv += fmt::format("pipeline_total,{:.4f},{:.4f},1\n", w, c);
  WriteFileAtomically(out_dir / "stages.csv", csv);
}

// ---------------------------------------------------------------------------------------

struct Args {
  std::string data = std::string(VITRINE_SHARED_DATA_DEFAULT) + "/slam/middlebury_templeSparseRing";
  std::string output = "temple_mvs_out";
  std::string pairs = "ring";
  std::string colmap_ply, reference_ply, label;
  std::string mesh = "none";
  int poisson_depth = 8;
  int threads = 0;
  double box_margin = 0.003;
  double cap = 0.005;
  int confirm = 1;             // other pairs that must confirm a point (0: no cross-check)
  double confirm_tol = 0.001;  // m
  MatchOptions match;
  RectifyOptions rectify;
  FuseOptions fuse;
  EvalOptions eval;
};

// Loads the views and their silhouettes.
std::vector<View> LoadDataSet(const Args& a, Box* box) {
  std::vector<View> views = LoadViews(a.data);
  *box = LoadBox(a.data);
  for (View& v : views) {
    if (v.cam.size != views[0].cam.size) throw InputError(v.name, "differs in size from the first view");
    ComputeSilhouette(v, *box, a.rectify.threshold);
  }
  return views;
}

void WriteSilhouettes(const std::vector<View>& views, const fs::path& out_dir) {
  // Contact sheet of the silhouettes used by the coverage measure (object tinted on the photo).
  std::vector<cv::Mat> tiles;
  for (const View& v : views) {
    cv::Mat t = v.bgr.clone(), tint(v.bgr.size(), CV_8UC3, cv::Scalar(0, 160, 0));
    cv::addWeighted(t, 1.0, tint, 0.5, 0, t);
    v.bgr.copyTo(t, ~v.silhouette);
    cv::resize(t, t, {}, 0.5, 0.5, cv::INTER_AREA);
    cv::putText(t, std::to_string(v.number), {6, 22}, cv::FONT_HERSHEY_SIMPLEX, 0.7, {255, 255, 255}, 2);
    tiles.push_back(t);
  }
  while (tiles.size() % 4) tiles.push_back(cv::Mat::zeros(tiles[0].size(), CV_8UC3));
  std::vector<cv::Mat> rows;
  for (std::size_t i = 0; i < tiles.size(); i += 4) {
    cv::Mat r;
    cv::hconcat(std::vector<cv::Mat>(tiles.begin() + i, tiles.begin() + i + 4), r);
    rows.push_back(r);
  }
  cv::Mat sheet;
  cv::vconcat(rows, sheet);
  WriteImage(out_dir / "silhouettes.png", sheet);
}

// A COLMAP text model (images.txt, points3D.txt; e.g. model_converter --output_type TXT):
// the points with their colours and, per point, the views of its track.
struct ColmapPoints {
  PointCloud cloud;
  std::vector<std::vector<int>> seen_by;
};

ColmapPoints ReadColmapText(const fs::path& dir, const std::vector<View>& views) {
  std::map<long, int> view_of_image;  // COLMAP IMAGE_ID -> view index
  {
    const fs::path path = dir / "images.txt";
    std::istringstream in(ReadFile(path));
    std::string line;
    int line_no = 0;
    bool header = true;  // lines alternate: image header, its 2D points (possibly empty)
    while (std::getline(in, line)) {
      ++line_no;
      if (!line.empty() && line[0] == '#') continue;
      if (header) {
        if (line.empty()) continue;
        std::istringstream ls(line);
        long id = 0;
        double q[7];
        long camera = 0;
        std::string name;
        if (!(ls >> id) || !(ls >> q[0] >> q[1] >> q[2] >> q[3] >> q[4] >> q[5] >> q[6] >> camera >> name))
          throw InputError(path.string(),
                           fmt::format("line {}: expected IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME", line_no));
        const std::string base = fs::path(name).filename().string();
        for (std::size_t k = 0; k < views.size(); ++k) {
          if (views[k].name == base) view_of_image[id] = static_cast<int>(k);
        }
        if (!view_of_image.count(id))
          throw InputError(path.string(),
                           fmt::format("line {}: image '{}' is not a view of the data set", line_no, name));
      }
      header = !header;
    }
  }
  ColmapPoints out;
  const fs::path path = dir / "points3D.txt";
  std::istringstream in(ReadFile(path));
  std::string line;
  int line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    if (line.empty() || line[0] == '#') continue;
    std::istringstream ls(line);
    long id = 0;
    double x, y, z, error;
    int r, g, b;
    if (!(ls >> id >> x >> y >> z >> r >> g >> b >> error))
      throw InputError(path.string(), fmt::format("line {}: expected POINT3D_ID X Y Z R G B ERROR TRACK[]", line_no));
    std::vector<int> seen;
    for (long image, point2d; ls >> image >> point2d;) {
      const auto it = view_of_image.find(image);
      if (it == view_of_image.end())
        throw InputError(path.string(), fmt::format("line {}: unknown IMAGE_ID {}", line_no, image));
      if (std::find(seen.begin(), seen.end(), it->second) == seen.end()) seen.push_back(it->second);
    }
    out.cloud.points.emplace_back(x, y, z);
    out.cloud.colors.push_back(
        {static_cast<std::uint8_t>(r), static_cast<std::uint8_t>(g), static_cast<std::uint8_t>(b)});
    out.seen_by.push_back(std::move(seen));
  }
  return out;
}

int EvaluateOtherCloud(const Args& a) {
  StageTimes times;
  Box box;
  std::vector<View> views;
  {
    auto t = times.Time("load", false);
    views = LoadDataSet(a, &box);
  }
  EnsureDirectory(a.output);
  // A PLY, or a COLMAP text model folder (then the tracks give each point's views).
  const bool model = fs::is_directory(a.colmap_ply);
  ColmapPoints raw;
  if (model) {
    raw = ReadColmapText(a.colmap_ply, views);
  } else {
    raw.cloud = cloud::ReadPly(a.colmap_ply);
  }
  std::vector<std::uint32_t> inside;
  std::vector<std::vector<int>> seen_by;
  for (std::size_t i = 0; i < raw.cloud.size(); ++i) {
    const Eigen::Vector3f& p = raw.cloud.points[i];
    if (!box.Contains({p.x(), p.y(), p.z()}, a.box_margin)) continue;
    inside.push_back(static_cast<std::uint32_t>(i));
    if (model) seen_by.push_back(raw.seen_by[i]);
  }
  const PointCloud cloud = raw.cloud.Select(inside);
  const std::size_t raw_size = raw.cloud.size();
  fmt::print("{}: {} points, {} inside the box (grown by {:.1f} mm); colour visibility from {}\n", a.colmap_ply,
             raw_size, cloud.size(), a.box_margin * 1e3,
             model                ? "COLMAP tracks"
             : cloud.HasNormals() ? "z-buffer + normals"
                                  : "z-buffer only");
  if (cloud.empty())
    throw InputError(a.colmap_ply,
                     "has no point inside the object's bounding box: is it in the calibrated (model_aligner) frame?");
  Summary s;
  s.method = a.label.empty() ? "colmap" : a.label;
  s.points = cloud.size();
  {
    auto t = times.Time("evaluate", false);
    s.score = ScoreCloud(cloud, views, a.eval, model ? &seen_by : nullptr);
    if (!a.reference_ply.empty()) {
      const PointCloud ref = cloud::ReadPly(a.reference_ply);
      s.reference = Summarise(NearestDistances(cloud.points, nullptr, ref.points, nullptr, a.cap, a.threads), a.cap);
      fmt::print("distance to {}: median {} mm, p90 {} mm, {} % at the {:.0f} mm cap\n", a.reference_ply,
                 Fmt(s.reference.median_mm, 3), Fmt(s.reference.p90_mm, 3), Fmt(s.reference.capped_pct, 2),
                 a.cap * 1e3);
    }
  }
  WriteImage(fs::path(a.output) / "preview_view01.png", PreviewFromView(cloud, views[0], s.method));
  WriteImage(fs::path(a.output) / "hull_outliers.png", PreviewHullOutliers(cloud, s.score.outside, views));
  PrintAndWriteStages(times, a.output);
  PrintAndWriteSummary(s, views, a.output);
  return 0;
}

int RunPipeline(const Args& a) {
  StageTimes times;
  Box box;
  std::vector<View> views;
  {
    auto t = times.Time("load");
    views = LoadDataSet(a, &box);
  }
  EnsureDirectory(a.output);
  const fs::path out_dir = a.output;
  WriteSilhouettes(views, out_dir);

  const Ring ring = FindRing(views);
  const std::vector<std::pair<int, int>> pairs = ParsePairs(a.pairs, ring, static_cast<int>(views.size()));
  fmt::print("ring order (angle around the ring axis):");
  for (std::size_t k = 0; k < ring.order.size(); ++k)
    fmt::print(" {}@{:.0f}", views[ring.order[k]].number, ring.angle[k]);
  fmt::print("\n");
  for (const auto& [dropped, kept] : ring.duplicates)
    fmt::print("view {} has the same pose as view {}: left out of the ring (still evaluated)\n", views[dropped].number,
               views[kept].number);

  struct PairRow {
    int a, b;
    double angle, baseline, box_d0, box_d1, density;
    int num_disp, turn_a, turn_b;
    cv::Size size;
    std::size_t raw, confirmed, points;
    DistanceStats consistency;
  };
  std::vector<PairRow> rows;
  std::vector<PointCloud> pair_clouds;
  cv::Mat pair_preview;
  const std::string method = a.match.matcher == "sgbm" ? "sgbm" : "s-elas " + a.match.preset;
  std::vector<RectifiedPair> rectified;
  std::vector<PairCloud> pair_raw;
  for (std::size_t k = 0; k < pairs.size(); ++k) {
    const auto [ia, ib] = pairs[k];
    const double t0 = WallS();
    RectifiedPair rp;
    {
      auto t = times.Time("rectify");
      rp = RectifyPair(views, ia, ib, box, a.rectify);
    }
    cv::Mat1f disp;
    std::vector<std::string> warnings;
    {
      auto t = times.Time("match (" + method + ")");
      disp = Match(rp, a.match, &warnings);
    }
    PairCloud pc;
    {
      auto t = times.Time("reproject + mask");
      pc = Reproject(rp, disp, box, a.box_margin);
    }
    if (k == 0) pair_preview = PreviewPair(rp, disp, views);
    fmt::print(
        "[pair {:2}/{}] views {:2}-{:2}: {:4.1f} deg, turns {}/{}, {}x{}, disparities 0..{} (box {:.0f}..{:.0f}), "
        "{:.0f} % of object pixels matched, {} points, {:.1f} s\n",
        k + 1, pairs.size(), views[ia].number, views[ib].number, rp.axis_angle_deg, rp.turn_a, rp.turn_b, rp.left.cols,
        rp.left.rows, rp.num_disp - 1, rp.box_disp_min, rp.box_disp_max, 100 * pc.density, pc.raw_points, WallS() - t0);
    // The ORB row check cannot match features across ~23 deg reliably; say so once.
    for (const std::string& w : warnings) {
      if (k == 0 || w.find("does not look rectified") == std::string::npos) fmt::print("    S-ELAS warning: {}\n", w);
    }
    std::fflush(stdout);
    rows.push_back({views[ia].number,
                    views[ib].number,
                    rp.axis_angle_deg,
                    rp.baseline_m,
                    rp.box_disp_min,
                    rp.box_disp_max,
                    pc.density,
                    rp.num_disp,
                    rp.turn_a,
                    rp.turn_b,
                    rp.left.size(),
                    pc.raw_points,
                    0,
                    0,
                    {}});
    rp.right.release();
    rectified.push_back(std::move(rp));
    pair_raw.push_back(std::move(pc));
  }

  if (a.confirm > 0 && pairs.size() > 1) {
    auto t = times.Time("cross-check");
    std::vector<std::vector<std::uint32_t>> keep(pairs.size());
    for (std::size_t k = 0; k < pairs.size(); ++k)
      keep[k] = ConfirmedPoints(pair_raw[k].cloud, static_cast<int>(k), rectified, pair_raw, a.confirm, a.confirm_tol,
                                a.threads);
    // Select only after every pair was checked against the others' unfiltered depth; the depth
    // maps then keep the confirmed pixels only (for the TSDF mesh).
    for (std::size_t k = 0; k < pairs.size(); ++k) {
      PairCloud& pc = pair_raw[k];
      pc.cloud = pc.cloud.Select(keep[k]);
      cv::Mat1f confirmed(pc.depth.size(), 0.f);
      std::vector<int> pixel;
      for (std::uint32_t i : keep[k]) {
        confirmed(pc.pixel[i] / pc.depth.cols, pc.pixel[i] % pc.depth.cols) =
            pc.depth(pc.pixel[i] / pc.depth.cols, pc.pixel[i] % pc.depth.cols);
        pixel.push_back(pc.pixel[i]);
      }
      pc.depth = confirmed;
      pc.pixel = std::move(pixel);
    }
  }
  for (std::size_t k = 0; k < pairs.size(); ++k) {
    // Voxelised per pair (even density for the consistency measure), normals towards the camera.
    auto t = times.Time("pair voxels + normals");
    cloud::VoxelDownsampleOptions vo;
    vo.voxel_size = a.fuse.voxel, vo.threads = a.threads;
    PointCloud c = cloud::VoxelDownsample(pair_raw[k].cloud, vo);
    cloud::NormalOptions no;
    no.radius = 4 * a.fuse.voxel, no.max_neighbours = 30, no.threads = a.threads;
    no.orient_towards = Eigen::Vector3f(rectified[k].centre[0], rectified[k].centre[1], rectified[k].centre[2]);
    c.normals = cloud::EstimateNormals(c, no);
    rows[k].confirmed = pair_raw[k].cloud.size();
    rows[k].points = c.size();
    pair_clouds.push_back(std::move(c));
    if (a.mesh != "tsdf") pair_raw[k] = {};
  }
  if (a.confirm > 0) {
    std::size_t before = 0, after = 0;
    for (const PairRow& r : rows) before += r.raw, after += r.confirmed;
    fmt::print("cross-check: {} of {} points ({:.1f} %) confirmed by >= {} other pair(s) within {:.1f} mm\n", after,
               before, before ? 100.0 * after / before : 0.0, a.confirm, a.confirm_tol * 1e3);
  }

  PointCloud fused;
  std::size_t before_outliers = 0;
  {
    auto t = times.Time("fuse");
    FuseOptions fo = a.fuse;
    fo.threads = a.threads;
    fused = Fuse(pair_clouds, fo, &before_outliers);
  }
  fmt::print("fused: {} voxels of {:.2f} mm, {} after radius outliers ({:.1f} mm, > {} neighbours)\n", before_outliers,
             a.fuse.voxel * 1e3, fused.size(), a.fuse.outlier_radius * 1e3, a.fuse.outlier_min);
  {
    auto t = times.Time("write PLY");
    cloud::WritePly(out_dir / "fused.ply", fused);
  }
  if (a.mesh == "poisson") {
    // Screened Poisson on the fused cloud's oriented normals (voxel means of per-pair normals
    // that face their cameras); points whose normals cancelled out are left out.
    auto t = times.Time("mesh (Poisson)", false);
    std::vector<std::uint32_t> with_normal;
    for (std::size_t i = 0; i < fused.size(); ++i) {
      const float n = fused.normals[i].norm();
      if (std::isfinite(n) && n > 0.5f) with_normal.push_back(static_cast<std::uint32_t>(i));
    }
    cloud::PoissonOptions po;
    po.depth = a.poisson_depth, po.threads = a.threads;
    cloud::PoissonStats ps;
    const cloud::TriangleMesh mesh = cloud::PoissonReconstruct(fused.Select(with_normal), po, &ps);
    cloud::WritePly(out_dir / "mesh_poisson.ply", mesh);
    fmt::print("Poisson mesh (depth {}): {} vertices ({} low-density removed), {} triangles -> {}\n", po.depth,
               mesh.vertices.size(), ps.removed_vertices, mesh.triangles.size(),
               (out_dir / "mesh_poisson.ply").string());
  } else if (a.mesh == "tsdf") {
    // The pair depth maps (rectified left cameras) fused in a TSDF, marching cubes.
    auto t = times.Time("mesh (TSDF)", false);
    cloud::TsdfOptions to;
    to.voxel_size = a.fuse.voxel, to.truncation = 4 * a.fuse.voxel, to.min_depth = 0.2, to.max_depth = 1.0,
    to.threads = a.threads;
    cloud::TsdfVolume volume(to);
    for (std::size_t k = 0; k < pair_raw.size(); ++k) {
      const RectifiedPair& rp = rectified[k];
      Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
      for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 3; ++c) pose.linear()(r, c) = rp.world_from_rect(r, c);
        pose.translation()(r) = rp.centre[r];
      }
      volume.Integrate(pair_raw[k].depth, rp.left, rp.RectifiedCamera(), pose);
    }
    const cloud::TriangleMesh mesh = volume.ExtractMesh();
    cloud::WritePly(out_dir / "mesh_tsdf.ply", mesh);
    fmt::print("TSDF mesh: {} vertices, {} triangles -> {}\n", mesh.vertices.size(), mesh.triangles.size(),
               (out_dir / "mesh_tsdf.ply").string());
  }

  Summary s;
  s.method = a.label.empty() ? method : a.label;
  s.points = fused.size();
  std::tie(s.wall_s, s.cpu_s) = times.PipelineTotal();
  {
    auto t = times.Time("evaluate", false);
    fmt::print("evaluating (coverage and colour in {} views, leave-one-pair-out distances)...\n", views.size());
    std::fflush(stdout);
    s.score = ScoreCloud(fused, views, a.eval);
    std::vector<Eigen::Vector3f> all;
    std::vector<int> labels;
    for (std::size_t k = 0; k < pair_clouds.size(); ++k) {
      all.insert(all.end(), pair_clouds[k].points.begin(), pair_clouds[k].points.end());
      labels.insert(labels.end(), pair_clouds[k].size(), static_cast<int>(k));
    }
    const std::vector<float> d = NearestDistances(all, &labels, all, &labels, a.cap, a.threads);
    s.consistency = Summarise(d, a.cap);
    std::size_t offset = 0;
    for (std::size_t k = 0; k < pair_clouds.size(); ++k) {
      rows[k].consistency =
          Summarise(std::vector<float>(d.begin() + offset, d.begin() + offset + pair_clouds[k].size()), a.cap);
      offset += pair_clouds[k].size();
    }
    if (!a.reference_ply.empty()) {
      const PointCloud ref = cloud::ReadPly(a.reference_ply);
      s.reference = Summarise(NearestDistances(fused.points, nullptr, ref.points, nullptr, a.cap, a.threads), a.cap);
    }
  }
  WriteImage(out_dir / "preview_view01.png", PreviewFromView(fused, views[0], s.method));
  WriteImage(out_dir / "hull_outliers.png", PreviewHullOutliers(fused, s.score.outside, views));
  WriteImage(out_dir / fmt::format("pair_{:02}_{:02}.png", rows[0].a, rows[0].b), pair_preview);

  fmt::print(
      "\n### Pairs ({})\n\n| pair | axes deg | baseline mm | rectified | turns | N | box disparities | matched % | "
      "points | confirmed | voxels | consistency median / p90 mm | > cap % |\n"
      "|---|---:|---:|---|---|---:|---|---:|---:|---:|---:|---:|---:|\n",
      method);
  std::string csv =
      "view_a,view_b,axis_angle_deg,baseline_mm,width,height,turn_a,turn_b,num_disp,box_disp_min,box_disp_max,"
      "matched_pct,points,confirmed,voxels,consistency_median_mm,consistency_p90_mm,consistency_capped_pct\n";
  for (const PairRow& r : rows) {
    fmt::print(
        "| {}-{} | {:.1f} | {:.0f} | {}x{} | {}/{} | {} | {:.0f}..{:.0f} | {:.1f} | {} | {} | {} | {} / {} | {} |\n",
        r.a, r.b, r.angle, r.baseline * 1e3, r.size.width, r.size.height, r.turn_a, r.turn_b, r.num_disp, r.box_d0,
        r.box_d1, 100 * r.density, r.raw, r.confirmed, r.points, Fmt(r.consistency.median_mm, 3),
        Fmt(r.consistency.p90_mm, 3), Fmt(r.consistency.capped_pct, 1));
    csv += fmt::format("{},{},{:.3f},{:.2f},{},{},{},{},{},{:.1f},{:.1f},{:.3f},{},{},{},{:.4f},{:.4f},{:.3f}\n", r.a,
                       r.b, r.angle, r.baseline * 1e3, r.size.width, r.size.height, r.turn_a, r.turn_b, r.num_disp,
                       r.box_d0, r.box_d1, 100 * r.density, r.raw, r.confirmed, r.points, r.consistency.median_mm,
                       r.consistency.p90_mm, r.consistency.capped_pct);
  }
  WriteFileAtomically(out_dir / "pairs.csv", csv);
  PrintAndWriteStages(times, out_dir);
  PrintAndWriteSummary(s, views, out_dir);
  fmt::print(
      "\nwrote {}/fused.ply, summary.csv, stages.csv, pairs.csv, views.csv, preview_view01.png, pair_*.png, "
      "silhouettes.png\n",
      out_dir.string());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "Middlebury templeSparseRing: ring-pair stereo (S-ELAS or SGBM) fused into a cloud, with GT-free measures"};
  Args a;
  app.add_option("--data", a.data, "templeSparseRing folder (templeSR_par.txt, meta.json, PNGs)");
  app.add_option("--output", a.output, "Output folder (PLY, CSV, previews)");
  app.add_option("--pairs", a.pairs, "'ring' (every ring neighbour, wrap-around included) or view numbers A-B,C-D,...");
  app.add_option("--matcher", a.match.matcher, "Two-view matcher")->check(CLI::IsMember({"s-elas", "sgbm"}));
  app.add_option("--preset", a.match.preset, "S-ELAS preset")
      ->check(CLI::IsMember({"dense", "robotics", "middlebury"}));
  app.add_option("--threads", a.threads, "Worker threads (0: all cores)")->check(CLI::NonNegativeNumber);
  app.add_option("--bg-threshold", a.rectify.threshold, "Grey level at or below which a pixel is background")
      ->check(CLI::Range(0, 254));
  app.add_option("--box-margin", a.box_margin, "Bounding box growth (m) for keeping points");
  app.add_option("--voxel", a.fuse.voxel, "Fusion voxel (m)")->check(CLI::PositiveNumber);
  app.add_option("--outlier-radius", a.fuse.outlier_radius, "Radius outlier search radius (m)")
      ->check(CLI::PositiveNumber);
  app.add_option("--outlier-min", a.fuse.outlier_min, "Radius outlier: keep points with more neighbours than this")
      ->check(CLI::NonNegativeNumber);
  app.add_option("--min-pairs", a.fuse.min_pairs, "Keep voxels seen by at least this many pairs")
      ->check(CLI::PositiveNumber);
  app.add_option("--confirm", a.confirm, "Keep a pair's point when this many other pairs' depth maps agree (0: off)")
      ->check(CLI::NonNegativeNumber);
  app.add_option("--confirm-tol", a.confirm_tol, "Depth agreement for --confirm (m)")->check(CLI::PositiveNumber);
  app.add_option("--cap", a.cap, "Distances are capped here (m)")->check(CLI::PositiveNumber);
  app.add_option("--splat", a.eval.splat, "Splat radius (px) for coverage")->check(CLI::NonNegativeNumber);
  app.add_option("--mesh", a.mesh,
                 "Also mesh: poisson (fused cloud, mesh_poisson.ply) or tsdf (pair depth maps, mesh_tsdf.ply)")
      ->check(CLI::IsMember({"none", "poisson", "tsdf"}));
  app.add_option("--poisson-depth", a.poisson_depth, "Poisson octree depth")->check(CLI::Range(4, 12));
  app.add_option(
         "--colmap-ply", a.colmap_ply,
         "Evaluate this cloud (calibrated frame) instead of running our pipeline: a PLY, or a COLMAP text model "
         "folder (images.txt, points3D.txt; its tracks then say which views see each point)")
      ->check(CLI::ExistingPath);
  app.add_option("--reference-ply", a.reference_ply, "Also report distances from the evaluated cloud to this cloud")
      ->check(CLI::ExistingFile);
  app.add_option("--label", a.label, "Method name in the tables");
  CLI11_PARSE(app, argc, argv);
  try {
    if (a.threads > 0) cv::setNumThreads(a.threads);
    a.match.threads = a.eval.threads = a.fuse.threads = a.threads;
    return a.colmap_ply.empty() ? RunPipeline(a) : EvaluateOtherCloud(a);
  } catch (const std::exception& e) {
    std::fflush(stdout);
    std::fprintf(stderr, "bench_temple_mvs: %s\n", e.what());
    return 1;
  }
}
