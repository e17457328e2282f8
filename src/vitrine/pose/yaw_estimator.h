#pragma once
// Yaw of a box-like object (keyboard, laptop, monitor) from its detection box
// (seed B §3.3): ROI -> sharpening -> segmentation (GrabCut / Otsu / adaptive)
// -> morphology -> largest contour -> minimum-area rectangle -> yaw + confidence.
//
// With the camera's pose w.r.t. the support plane (table or floor) the ROI is
// first rectified to a top-down view of that plane, so the rectangle's angle is
// the true yaw in the plane frame. Horizontal object edges at any height stay
// parallel to the object's axis in that view (heights only scale the view about
// the camera's foot point), so the long side's direction is refined from the
// contour edges near it. Ambiguities: 90 deg by the long side, 180 deg by the
// camera: the object is assumed to face the camera (within +-90 deg), so the
// yaw's direction is the one pointing to the camera's right.
#include <Eigen/Geometry>
#include <opencv2/core.hpp>
#include <string>

#include "vitrine/core/camera.h"

namespace vitrine::pose {

// Camera geometry w.r.t. the support plane: plane frame has Z along the plane's
// normal (towards the camera) and the plane at Z = 0.
struct PlaneCamera {
  PinholeCamera camera;
  Eigen::Isometry3d plane_from_camera = Eigen::Isometry3d::Identity();
  // Homography mapping plane points (X, Y) at height z to pixels.
  Eigen::Matrix3d ImageFromPlane(double z = 0) const;
};

struct YawOptions {
  enum class Segmentation { kGrabCut, kOtsu, kAdaptive };
  Segmentation segmentation = Segmentation::kGrabCut;
  double roi_margin = 0.15;     // ROI = box grown by this fraction of its size per side
  double sharpen_amount = 0.8;  // unsharp mask gain (0: off)
  double sharpen_sigma = 1.5;
  int grabcut_iterations = 3;
  int morph_radius = 2;         // close then open, elliptic kernel, px (in the ROI view)
  int rectified_size = 220;     // longest side of the top-down ROI view, px
  double refine_window_deg = 10;  // contour edges within this of the rectangle's long side refine it
  // With geometry, how the axis is found: flat objects (keyboard, closed laptop, mouse) by
  // the rectangle's long side; tall ones (monitor) by the dominant horizontal edge direction
  // of their smeared top-down silhouette; auto: flat when the contour fills at least
  // `flat_rectangularity` of its rectangle.
  enum class Shape { kAuto, kFlat, kTall };
  Shape shape = Shape::kAuto;
  double flat_rectangularity = 0.88;
  bool refine = true;
  void Check() const;
};

struct YawResult {
  bool ok = false;
  std::string failure;       // why not ok
  bool rectified = false;    // yaw is in the plane frame (true yaw) vs. the image
  double yaw_deg = 0;        // (-180, 180] with geometry; (-90, 90] image angle without (x right, y up)
  double rect_yaw_deg = 0;   // the minimum-area rectangle's long side alone (before refinement)
  double confidence = 0;     // 0..1
  double aspect = 0;         // rectangle long / short side
  double rectangularity = 0; // contour area / rectangle area
  cv::RotatedRect rect;      // in the ROI view
  cv::Mat view;              // the ROI view (rectified or cropped), BGR
  cv::Mat mask;              // the final binary segmentation of `view`
};

// `image`: BGR or grey. `box`: the detection (pixels). `geometry` may be null.
// Failures (box outside the image, nothing segmented) give ok = false, not exceptions;
// an empty image throws InputError.
YawResult EstimateYaw(const cv::Mat& image, const cv::Rect2d& box, const YawOptions& options = {}, const PlaneCamera* geometry = nullptr);

// Picture of the result: the view with mask outline, rectangle and yaw arrow.
cv::Mat RenderYawResult(const YawResult& result);

// Smallest absolute difference between angles in degrees (period 360).
double AngleDifferenceDeg(double a, double b);

}  // namespace vitrine::pose
