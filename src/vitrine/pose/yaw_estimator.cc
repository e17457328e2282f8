#include "vitrine/pose/yaw_estimator.h"

#include <fmt/format.h>

#include <Eigen/Eigenvalues>
#include <cmath>
#include <numbers>
#include <opencv2/imgproc.hpp>

#include "vitrine/core/error.h"

namespace vitrine::pose {
namespace {

constexpr double kRadToDeg = 180.0 / std::numbers::pi;

cv::Matx33d ToCv(const Eigen::Matrix3d& m) {
  cv::Matx33d out;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) out(r, c) = m(r, c);
  return out;
}

// Where the pixel's ray meets the plane Z = 0; false above the horizon or too far.
bool PixelToPlane(const PlaneCamera& g, const cv::Point2d& px, Eigen::Vector2d& out, double max_range = 25.0) {
  const Eigen::Vector3d ray = g.plane_from_camera.linear() * g.camera.Backproject(px.x, px.y, 1.0);
  const Eigen::Vector3d c = g.plane_from_camera.translation();
  if (c.z() <= 0 || ray.z() >= -1e-9) return false;
  const double s = -c.z() / ray.z();
  if (s * ray.norm() > max_range) return false;
  out = (c + s * ray).head<2>();
  return true;
}

double WrapDeg180(double a) {  // -> (-180, 180]
  a = std::fmod(a, 360.0);
  if (a <= -180) a += 360;
  if (a > 180) a -= 360;
  return a;
}

double WrapDeg90(double a) {  // -> (-90, 90]
  a = std::fmod(a, 180.0);
  if (a <= -90) a += 180;
  if (a > 90) a -= 180;
  return a;
}

cv::Mat Segment(const cv::Mat& view, const cv::Mat& roi_mask, const cv::Mat& box_mask, const YawOptions& o) {
  cv::Mat fg;
  if (o.segmentation == YawOptions::Segmentation::kGrabCut) {
    cv::Mat gc(view.size(), CV_8U, cv::Scalar(cv::GC_BGD));
    gc.setTo(cv::GC_PR_BGD, roi_mask);
    gc.setTo(cv::GC_PR_FGD, box_mask);
    if (cv::countNonZero(gc == cv::GC_BGD) == 0) {
      // No sure background: use a one-pixel frame so GrabCut has a model to start from.
      cv::rectangle(gc, cv::Rect(0, 0, gc.cols, gc.rows), cv::Scalar(cv::GC_BGD), 1);
    }
    cv::Mat bgd, fgd;
    // GrabCut seeds its colour models with k-means on the thread's default RNG: without a
    // reset the result depends on what ran before on this thread (a different yaw for the
    // same box in a pipeline and in a single call). The state is restored afterwards.
    const std::uint64_t saved = cv::theRNG().state;
    cv::theRNG().state = 0x5eed5eedULL;
    cv::grabCut(view, gc, cv::Rect(), bgd, fgd, o.grabcut_iterations, cv::GC_INIT_WITH_MASK);
    cv::theRNG().state = saved;
    fg = (gc == cv::GC_FGD) | (gc == cv::GC_PR_FGD);
  } else {
    cv::Mat grey;
    cv::cvtColor(view, grey, cv::COLOR_BGR2GRAY);
    cv::Mat bin;
    if (o.segmentation == YawOptions::Segmentation::kOtsu) {
      // Otsu on the ROI's pixels only.
      std::vector<uchar> values;
      for (int y = 0; y < grey.rows; ++y)
        for (int x = 0; x < grey.cols; ++x)
          if (roi_mask.at<uchar>(y, x)) values.push_back(grey.at<uchar>(y, x));
      if (values.empty()) return cv::Mat::zeros(view.size(), CV_8U);
      cv::Mat column(values, false), dummy;
      const double t = cv::threshold(column, dummy, 0, 255, cv::THRESH_BINARY | cv::THRESH_OTSU);
      bin = grey > t;
    } else {
      const int block = std::max(3, (std::min(view.cols, view.rows) / 3) | 1);
      cv::adaptiveThreshold(grey, bin, 255, cv::ADAPTIVE_THRESH_GAUSSIAN_C, cv::THRESH_BINARY, block, 0);
    }
    // Polarity: the class rarer in the ring between box and ROI border is the object.
    const cv::Mat ring = roi_mask & ~box_mask;
    const double ring_n = std::max(1, cv::countNonZero(ring)), box_n = std::max(1, cv::countNonZero(box_mask));
    const double ring_on = cv::countNonZero(bin & ring) / ring_n, box_on = cv::countNonZero(bin & box_mask) / box_n;
    fg = (box_on - ring_on >= 0) ? bin : ~bin;
  }
  return fg & roi_mask;
}

// Where the segmentation is cut by the ROI's edge, the contour follows the ROI, not
// the object: those straight runs (horizontal in the view for a camera without roll)
// would outvote the object's own edges. `interior` is the ROI eroded by 2 px.
bool OnInterior(const cv::Mat& interior, const cv::Point& q) {
  return q.x >= 0 && q.y >= 0 && q.x < interior.cols && q.y < interior.rows && interior.at<uchar>(q) != 0;
}

// Direction (unit, view coordinates) shared by the contour points along the
// rectangle's two long sides: a joint total-least-squares fit of two parallel lines.
// `axis` in: the side direction to refine (unit); out: the refined direction.
bool RefineLongAxis(const std::vector<cv::Point>& contour, const cv::Mat& interior, double zoom, const cv::RotatedRect& rect, Eigen::Vector2d& axis, double& support) {
  cv::Point2f c[4];
  rect.points(c);
  Eigen::Vector2d p[4];
  for (int i = 0; i < 4; ++i) p[i] = {c[i].x, c[i].y};
  // The rectangle side p[a] -> p[a+1] most parallel to `axis`.
  const int a = std::abs((p[1] - p[0]).normalized().dot(axis)) >= std::abs((p[2] - p[1]).normalized().dot(axis)) ? 0 : 1;
  Eigen::Vector2d u = (p[a + 1] - p[a]).normalized();
  const double length = (p[a + 1] - p[a]).norm();
  Eigen::Vector2d side_origin[2] = {p[a], p[(a + 3) % 4]};
  if (length < 8) return false;
  for (int pass = 0; pass < 3; ++pass) {
    const Eigen::Vector2d n(-u.y(), u.x());
    const double tol = pass == 0 ? std::max(3.0, 0.75 * zoom) : std::max(1.5, 0.5 * zoom);
    std::vector<Eigen::Vector2d> sets[2];
    for (const auto& q : contour) {
      if (!OnInterior(interior, q)) continue;
      const Eigen::Vector2d x(q.x, q.y);
      for (int s = 0; s < 2; ++s) {
        const double t = (x - side_origin[s]).dot(u) / length;
        if (t < 0.12 || t > 0.88) continue;
        if (std::abs((x - side_origin[s]).dot(n)) < tol) sets[s].push_back(x);
      }
    }
    Eigen::Matrix2d scatter = Eigen::Matrix2d::Zero();
    int used = 0;
    Eigen::Vector2d means[2];
    for (int s = 0; s < 2; ++s) {
      if (sets[s].size() < 6) continue;
      Eigen::Vector2d m = Eigen::Vector2d::Zero();
      for (const auto& x : sets[s]) m += x;
      m /= static_cast<double>(sets[s].size());
      means[s] = m;
      for (const auto& x : sets[s]) scatter += (x - m) * (x - m).transpose();
      used += static_cast<int>(sets[s].size());
    }
    support = used / (2 * 0.76 * length);
    if (used < 0.3 * length) return false;
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> es(scatter);
    Eigen::Vector2d v = es.eigenvectors().col(1);
    if (v.dot(u) < 0) v = -v;
    u = v.normalized();
    // Re-anchor the side lines on the fitted points (keeping the t origin along u).
    for (int s = 0; s < 2; ++s) {
      if (sets[s].size() < 6) continue;
      const double shift = (means[s] - side_origin[s]).dot(Eigen::Vector2d(-u.y(), u.x()));
      side_origin[s] += shift * Eigen::Vector2d(-u.y(), u.x());
    }
  }
  axis = u;
  return true;
}

// Dominant direction (unit, view coordinates) of the contour's polygon edges that
// are not radial from `foot` (the camera's foot point in the top-down view):
// vertical 3-D edges map to radial lines there, horizontal ones keep their true
// direction, so this is the object's axis even for tall objects (monitors) whose
// silhouette is smeared away from the camera. Length-weighted, 1-degree bins.
// `axis` in: the minimum-area rectangle's long side, kept (and refined) when its
// edges carry at least half the peak's weight; out: the chosen direction.
bool DominantHorizontalAxis(const std::vector<cv::Point>& contour, const cv::Mat& interior, double zoom, const Eigen::Vector2d& foot, Eigen::Vector2d& axis) {
  std::vector<cv::Point> poly;
  // An upsampled view turns image pixel rows into stair steps; simplify across them.
  cv::approxPolyDP(contour, poly, std::max(1.5, 0.75 * zoom), true);
  if (poly.size() < 3) return false;
  constexpr int kBins = 180;
  std::vector<double> hist(kBins, 0.0);
  const double sin_radial = std::sin(10.0 / kRadToDeg);
  double total = 0;
  for (std::size_t i = 0; i < poly.size(); ++i) {
    const Eigen::Vector2d a(poly[i].x, poly[i].y), b(poly[(i + 1) % poly.size()].x, poly[(i + 1) % poly.size()].y);
    const Eigen::Vector2d e = b - a;
    const double len = e.norm();
    if (len < std::max(4.0, 1.5 * zoom)) continue;
    if (!OnInterior(interior, poly[i]) || !OnInterior(interior, poly[(i + 1) % poly.size()])) continue;
    const Eigen::Vector2d to_foot = foot - 0.5 * (a + b);
    if (to_foot.norm() > 1e-9 && std::abs(e.x() * to_foot.y() - e.y() * to_foot.x()) / (len * to_foot.norm()) < sin_radial) continue;
    double deg = std::atan2(e.y(), e.x()) * kRadToDeg;
    deg = std::fmod(deg + 360.0, 180.0);
    for (int k = -3; k <= 3; ++k) {  // triangular kernel
      const int bin = ((static_cast<int>(std::floor(deg)) + k) % kBins + kBins) % kBins;
      hist[bin] += len * (4 - std::abs(k));
    }
    total += len;
  }
  if (total <= 0) return false;
  int peak = static_cast<int>(std::max_element(hist.begin(), hist.end()) - hist.begin());
  const int preferred = static_cast<int>(std::floor(std::fmod(std::atan2(axis.y(), axis.x()) * kRadToDeg + 360.0, 180.0))) % kBins;
  double near_preferred = 0;
  for (int k = -2; k <= 2; ++k) near_preferred = std::max(near_preferred, hist[((preferred + k) % kBins + kBins) % kBins]);
  if (near_preferred >= 0.5 * hist[peak]) peak = preferred;
  // Length-weighted doubled-angle mean of the edges near the peak.
  double cx = 0, cy = 0;
  for (std::size_t i = 0; i < poly.size(); ++i) {
    const Eigen::Vector2d a(poly[i].x, poly[i].y), b(poly[(i + 1) % poly.size()].x, poly[(i + 1) % poly.size()].y);
    const Eigen::Vector2d e = b - a;
    const double len = e.norm();
    if (len < std::max(4.0, 1.5 * zoom)) continue;
    if (!OnInterior(interior, poly[i]) || !OnInterior(interior, poly[(i + 1) % poly.size()])) continue;
    const double deg = std::fmod(std::atan2(e.y(), e.x()) * kRadToDeg + 360.0, 180.0);
    double d = std::abs(deg - (peak + 0.5));
    d = std::min(d, 180 - d);
    if (d > 4) continue;
    cx += len * std::cos(2 * deg / kRadToDeg);
    cy += len * std::sin(2 * deg / kRadToDeg);
  }
  const double angle = 0.5 * std::atan2(cy, cx);
  axis = Eigen::Vector2d(std::cos(angle), std::sin(angle));
  return true;
}

// The bounding rectangle of the contour aligned with `axis`, its long side along `axis`.
cv::RotatedRect AlignedRect(const std::vector<cv::Point>& contour, const Eigen::Vector2d& axis) {
  const Eigen::Vector2d n(-axis.y(), axis.x());
  double lo_u = 1e300, hi_u = -1e300, lo_n = 1e300, hi_n = -1e300;
  for (const auto& q : contour) {
    const Eigen::Vector2d x(q.x, q.y);
    lo_u = std::min(lo_u, x.dot(axis));
    hi_u = std::max(hi_u, x.dot(axis));
    lo_n = std::min(lo_n, x.dot(n));
    hi_n = std::max(hi_n, x.dot(n));
  }
  const Eigen::Vector2d c = 0.5 * (lo_u + hi_u) * axis + 0.5 * (lo_n + hi_n) * n;
  return cv::RotatedRect(cv::Point2f(static_cast<float>(c.x()), static_cast<float>(c.y())), cv::Size2f(static_cast<float>(hi_u - lo_u), static_cast<float>(hi_n - lo_n)),
                         static_cast<float>(std::atan2(axis.y(), axis.x()) * kRadToDeg));
}

}  // namespace

Eigen::Matrix3d PlaneCamera::ImageFromPlane(double z) const {
  const Eigen::Isometry3d cp = plane_from_camera.inverse();
  Eigen::Matrix3d m;
  m.col(0) = cp.linear().col(0);
  m.col(1) = cp.linear().col(1);
  m.col(2) = z * cp.linear().col(2) + cp.translation();
  Eigen::Matrix3d k;
  k << camera.fx, 0, camera.cx, 0, camera.fy, camera.cy, 0, 0, 1;
  return k * m;
}

void YawOptions::Check() const {
  ProblemList p("yaw options");
  p.Require(roi_margin >= 0 && roi_margin <= 1, "--margin must be in [0, 1]");
  p.Require(std::isfinite(sharpen_amount) && sharpen_amount >= 0, "--sharpen must be >= 0");
  p.Require(sharpen_sigma > 0, "sharpening sigma must be > 0");
  p.Require(grabcut_iterations >= 1, "GrabCut iterations must be >= 1");
  p.Require(morph_radius >= 0, "morphology radius must be >= 0");
  p.Require(rectified_size >= 32 && rectified_size <= 2048, fmt::format("--view-size must be in 32..2048, got {}", rectified_size));
  p.Require(refine_window_deg > 0 && refine_window_deg < 45, "refine window must be in (0, 45) degrees");
  p.Require(flat_rectangularity > 0 && flat_rectangularity <= 1.01, "flat rectangularity must be in (0, 1]");
  p.ThrowIfAny();
}

double AngleDifferenceDeg(double a, double b) { return std::abs(WrapDeg180(a - b)); }

YawResult EstimateYaw(const cv::Mat& image_in, const cv::Rect2d& box, const YawOptions& o, const PlaneCamera* geometry) {
  o.Check();
  if (image_in.empty()) throw InputError("image", "empty image");
  cv::Mat image;
  if (image_in.channels() == 1) {
    cv::cvtColor(image_in, image, cv::COLOR_GRAY2BGR);
  } else if (image_in.channels() == 4) {
    cv::cvtColor(image_in, image, cv::COLOR_BGRA2BGR);
  } else {
    image = image_in;
  }
  if (image.depth() != CV_8U) image.convertTo(image, CV_8U);
  YawResult r;
  if (!std::isfinite(box.x) || !std::isfinite(box.y) || !std::isfinite(box.width) || !std::isfinite(box.height)) {
    r.failure = "box has non-finite coordinates";
    return r;
  }
  const cv::Rect2d bounds(0, 0, image.cols, image.rows);
  const cv::Rect2d b = box & bounds;
  if (b.width < 4 || b.height < 4) {
    r.failure = "box is (nearly) outside the image";
    return r;
  }
  cv::Rect2d roi(b.x - o.roi_margin * b.width, b.y - o.roi_margin * b.height, b.width * (1 + 2 * o.roi_margin), b.height * (1 + 2 * o.roi_margin));
  roi &= bounds;

  cv::Mat view, roi_mask, box_mask;
  cv::Matx33d view_to_image;  // homography from view pixels to image pixels
  Eigen::Matrix3d view_to_plane_inverse = Eigen::Matrix3d::Identity();  // plane (X, Y) -> view pixels
  if (geometry) {
    // Shrink the ROI from the top until its corners see the plane (none above the horizon).
    Eigen::Vector2d q[4];
    bool valid = false;
    for (int tries = 0; tries < 40 && roi.height >= 4; ++tries) {
      const cv::Point2d corners[4] = {roi.tl(), {roi.x + roi.width, roi.y}, roi.br(), {roi.x, roi.y + roi.height}};
      valid = true;
      for (int i = 0; i < 4; ++i) valid = valid && PixelToPlane(*geometry, corners[i], q[i]);
      if (valid) break;
      roi.y += 0.05 * roi.height;
      roi.height *= 0.95;
    }
    if (!valid) {
      r.failure = "the box does not see the support plane (above the horizon)";
      return r;
    }
    Eigen::Vector2d lo = q[0], hi = q[0];
    for (const auto& x : q) {
      lo = lo.cwiseMin(x);
      hi = hi.cwiseMax(x);
    }
    const double scale = std::max(hi.x() - lo.x(), hi.y() - lo.y()) / o.rectified_size;  // m per view pixel
    const cv::Size size(std::max(8, static_cast<int>(std::ceil((hi.x() - lo.x()) / scale))), std::max(8, static_cast<int>(std::ceil((hi.y() - lo.y()) / scale))));
    // View pixel (i, j) is plane point (lo.x + (i + .5) s, hi.y - (j + .5) s): a top-down map, X right, Y up.
    Eigen::Matrix3d plane_from_view;
    plane_from_view << scale, 0, lo.x() + 0.5 * scale, 0, -scale, hi.y() - 0.5 * scale, 0, 0, 1;
    view_to_image = ToCv(geometry->ImageFromPlane(0) * plane_from_view);
    view_to_plane_inverse = plane_from_view.inverse();
    cv::warpPerspective(image, view, cv::Mat(view_to_image), size, cv::INTER_LINEAR | cv::WARP_INVERSE_MAP, cv::BORDER_REFLECT_101);
    cv::Mat im_roi = cv::Mat::zeros(image.size(), CV_8U), im_box = cv::Mat::zeros(image.size(), CV_8U);
    cv::rectangle(im_roi, cv::Rect(roi), cv::Scalar(255), cv::FILLED);
    cv::rectangle(im_box, cv::Rect(b), cv::Scalar(255), cv::FILLED);
    cv::warpPerspective(im_roi, roi_mask, cv::Mat(view_to_image), size, cv::INTER_NEAREST | cv::WARP_INVERSE_MAP, cv::BORDER_CONSTANT, 0);
    cv::warpPerspective(im_box, box_mask, cv::Mat(view_to_image), size, cv::INTER_NEAREST | cv::WARP_INVERSE_MAP, cv::BORDER_CONSTANT, 0);
    r.rectified = true;
  } else {
    // Crop with a ring of context around the ROI (it is the sure background for GrabCut).
    const cv::Rect2d ctx = cv::Rect2d(roi.x - 0.1 * roi.width, roi.y - 0.1 * roi.height, roi.width * 1.2, roi.height * 1.2) & bounds;
    const cv::Rect c(cv::Point(static_cast<int>(std::floor(ctx.x)), static_cast<int>(std::floor(ctx.y))),
                     cv::Point(static_cast<int>(std::ceil(ctx.x + ctx.width)), static_cast<int>(std::ceil(ctx.y + ctx.height))));
    view = image(c & cv::Rect(0, 0, image.cols, image.rows)).clone();
    roi_mask = cv::Mat::zeros(view.size(), CV_8U);
    box_mask = cv::Mat::zeros(view.size(), CV_8U);
    cv::rectangle(roi_mask, cv::Rect(roi - cv::Point2d(c.x, c.y)), cv::Scalar(255), cv::FILLED);
    cv::rectangle(box_mask, cv::Rect(b - cv::Point2d(c.x, c.y)), cv::Scalar(255), cv::FILLED);
    view_to_image = cv::Matx33d(1, 0, c.x, 0, 1, c.y, 0, 0, 1);
  }
  if (o.sharpen_amount > 0) {
    cv::Mat blurred;
    cv::GaussianBlur(view, blurred, cv::Size(), o.sharpen_sigma);
    cv::addWeighted(view, 1 + o.sharpen_amount, blurred, -o.sharpen_amount, 0, view);
  }
  r.view = view;
  cv::Mat fg = Segment(view, roi_mask, box_mask, o);
  if (o.morph_radius > 0) {
    const cv::Mat k = cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(2 * o.morph_radius + 1, 2 * o.morph_radius + 1));
    cv::morphologyEx(fg, fg, cv::MORPH_CLOSE, k);
    cv::morphologyEx(fg, fg, cv::MORPH_OPEN, k);
  }
  r.mask = fg;
  std::vector<std::vector<cv::Point>> contours;
  cv::findContours(fg.clone(), contours, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_NONE);
  // The largest blob that overlaps the detection box.
  int best = -1;
  double best_area = 0;
  for (int i = 0; i < static_cast<int>(contours.size()); ++i) {
    const double area = cv::contourArea(contours[i]);
    const cv::Moments m = cv::moments(contours[i]);
    if (m.m00 <= 0) continue;
    const cv::Point centre(static_cast<int>(m.m10 / m.m00), static_cast<int>(m.m01 / m.m00));
    const bool inside = cv::Rect(0, 0, box_mask.cols, box_mask.rows).contains(centre) && box_mask.at<uchar>(centre) > 0;
    if (inside && area > best_area) {
      best_area = area;
      best = i;
    }
  }
  const double box_area = std::max(1, cv::countNonZero(box_mask));
  if (best < 0 || best_area < 0.02 * box_area) {
    r.failure = "segmentation found no object in the box";
    return r;
  }
  const auto& contour = contours[best];
  r.rect = cv::minAreaRect(contour);
  const double long_side = std::max(r.rect.size.width, r.rect.size.height), short_side = std::max(1e-6f, std::min(r.rect.size.width, r.rect.size.height));
  r.aspect = long_side / short_side;
  r.rectangularity = std::min(1.0, best_area / std::max(1e-6, static_cast<double>(r.rect.size.area())));
  cv::Point2f c[4];
  r.rect.points(c);
  Eigen::Vector2d e1(c[1].x - c[0].x, c[1].y - c[0].y), e2(c[2].x - c[1].x, c[2].y - c[1].y);
  Eigen::Vector2d axis = (e1.norm() >= e2.norm() ? e1 : e2).normalized();  // view coordinates, y down
  const Eigen::Vector2d rect_axis = axis;
  cv::RotatedRect refine_rect = r.rect;
  cv::Mat interior;
  cv::erode(roi_mask, interior, cv::getStructuringElement(cv::MORPH_RECT, cv::Size(5, 5)), cv::Point(-1, -1), 1, cv::BORDER_CONSTANT, 0);
  // View pixels per image pixel (the rectified view of a small box is upsampled).
  const double zoom = std::sqrt(std::max(1.0, static_cast<double>(cv::countNonZero(roi_mask))) / std::max(1.0, roi.area()));
  // A flat object (keyboard, closed laptop) fills its rectangle in the top-down view and the
  // long side is its axis; only smeared silhouettes of tall objects (monitors) need the
  // dominant horizontal edge, which for a near-square flat object may be its short side.
  // Auto: a box under ~12 px on a side has too few edge pixels to tell a smeared silhouette
  // from a blocky one; its rectangle is the better guess.
  const bool resolvable = std::min(b.width, b.height) >= 12;
  const bool tall = o.shape == YawOptions::Shape::kTall ||
                    (o.shape == YawOptions::Shape::kAuto && resolvable && r.rectangularity < o.flat_rectangularity);
  if (geometry && o.refine && tall) {
    // The camera's foot point in view pixels (see DominantHorizontalAxis).
    const Eigen::Vector3d cam = geometry->plane_from_camera.translation();
    const Eigen::Vector3d foot_view = view_to_plane_inverse * Eigen::Vector3d(cam.x(), cam.y(), 1.0);
    Eigen::Vector2d horizontal = axis;
    if (DominantHorizontalAxis(contour, interior, zoom, foot_view.hnormalized(), horizontal)) {
      axis = horizontal;
      refine_rect = AlignedRect(contour, horizontal);
    }
  }
  double support = 0;
  if (o.refine) {
    Eigen::Vector2d refined = axis;
    if (RefineLongAxis(contour, interior, zoom, refine_rect, refined, support)) {
      const double diff = std::acos(std::min(1.0, std::abs(refined.dot(axis)))) * kRadToDeg;
      if (diff <= o.refine_window_deg) axis = refined;
    }
  }
  auto to_yaw = [&](Eigen::Vector2d a) {
    if (geometry) {
      Eigen::Vector2d d(a.x(), -a.y());  // view y is plane -Y
      const Eigen::Vector3d right = geometry->plane_from_camera.linear().col(0);
      if (d.dot(right.head<2>()) < 0) d = -d;  // the object faces the camera: its axis points to the camera's right
      return WrapDeg180(std::atan2(d.y(), d.x()) * kRadToDeg);
    }
    return WrapDeg90(std::atan2(-a.y(), a.x()) * kRadToDeg);
  };
  r.yaw_deg = to_yaw(axis);
  r.rect_yaw_deg = to_yaw(rect_axis);
  const double elongation = std::clamp((r.aspect - 1.1) / 0.4, 0.0, 1.0);
  r.confidence = std::clamp(r.rectangularity * r.rectangularity * elongation * (0.5 + 0.5 * std::min(1.0, support)), 0.0, 1.0);
  r.ok = true;
  return r;
}

cv::Mat RenderYawResult(const YawResult& r) {
  if (r.view.empty()) return cv::Mat(64, 256, CV_8UC3, cv::Scalar(40, 40, 40));
  const double zoom = std::max(1.0, 320.0 / std::max(r.view.cols, r.view.rows));
  cv::Mat out;
  cv::resize(r.view, out, cv::Size(), zoom, zoom, cv::INTER_LINEAR);
  auto z = [&](cv::Point2f p) { return cv::Point2f(static_cast<float>(p.x * zoom), static_cast<float>(p.y * zoom)); };
  if (!r.mask.empty()) {
    std::vector<std::vector<cv::Point>> contours;
    cv::Mat m;
    cv::resize(r.mask, m, out.size(), 0, 0, cv::INTER_NEAREST);
    cv::findContours(m, contours, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_SIMPLE);
    cv::drawContours(out, contours, -1, cv::Scalar(0, 220, 0), 1, cv::LINE_AA);
  }
  if (r.ok) {
    cv::Point2f c[4];
    r.rect.points(c);
    for (int i = 0; i < 4; ++i) cv::line(out, z(c[i]), z(c[(i + 1) % 4]), cv::Scalar(255, 120, 0), 2, cv::LINE_AA);
    const double a = r.yaw_deg * std::numbers::pi / 180;
    const float len = 0.4f * std::max(r.rect.size.width, r.rect.size.height);
    const cv::Point2f centre = z(r.rect.center);
    const cv::Point2f tip = centre + cv::Point2f(static_cast<float>(std::cos(a) * len * zoom), static_cast<float>(-std::sin(a) * len * zoom));
    cv::arrowedLine(out, centre, tip, cv::Scalar(0, 0, 255), 2, cv::LINE_AA, 0, 0.15);
  }
  const std::string text = r.ok ? fmt::format("yaw {:.1f} deg  conf {:.2f}{}", r.yaw_deg, r.confidence, r.rectified ? "" : " (image)") : "failed: " + r.failure;
  cv::putText(out, text, cv::Point(6, 18), cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(0, 0, 0), 3, cv::LINE_AA);
  cv::putText(out, text, cv::Point(6, 18), cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(255, 255, 255), 1, cv::LINE_AA);
  return out;
}

}  // namespace vitrine::pose
