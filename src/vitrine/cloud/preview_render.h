#pragma once
// Pictures of reconstructions without a GPU or a window: z-buffered point splats
// and a triangle rasteriser with vertex colours and head-light shading, seen from
// a pinhole camera. For README figures, command previews and regression images.
#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include "vitrine/cloud/point_cloud.h"
#include "vitrine/core/camera.h"

namespace vitrine::cloud {

struct PreviewOptions {
  int point_radius = 1;           // splat half-size in pixels (0: single pixel)
  cv::Scalar background{250, 250, 250};  // BGR
  bool shade = true;              // Lambert head-light shading (normals needed for points)
  Eigen::Vector3f uniform_color{0.75f, 0.72f, 0.68f};  // RGB 0..1 where there are no colours
  void Check() const;
};

// A camera looking at the centre of `bounds` from azimuth/elevation (degrees; world
// Z up, azimuth 0 along +X), far enough that the bounds fit the view.
// `up` is the world's up axis (e.g. -Y for camera-frame clouds).
Eigen::Isometry3d OrbitView(const Bounds& bounds, const PinholeCamera& camera, double azimuth_deg, double elevation_deg,
                            const Eigen::Vector3d& up = Eigen::Vector3d::UnitZ());

// Throws InputError for an empty cloud/mesh. world_from_camera uses OpenCV axes.
cv::Mat RenderPoints(const PointCloud& cloud, const PinholeCamera& camera, const Eigen::Isometry3d& world_from_camera, const PreviewOptions& options = {});
cv::Mat RenderMesh(const TriangleMesh& mesh, const PinholeCamera& camera, const Eigen::Isometry3d& world_from_camera, const PreviewOptions& options = {});

}  // namespace vitrine::cloud
