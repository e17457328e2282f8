#pragma once
// Pictures of reconstructions without a GPU or a window: z-buffered point splats
// and a triangle rasteriser with vertex colours or a texture atlas (bilinear,
// perspective-correct) and head-light shading, seen from a pinhole camera. For README
// figures, command previews, regression images and re-projection checks.
#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include "vitrine/cloud/point_cloud.h"
#include "vitrine/core/camera.h"

namespace vitrine::cloud {

struct TexturedMesh;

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
// `depth` (optional) receives the z-buffer (CV_32F, z along the optical axis, +inf where
// nothing was drawn).
cv::Mat RenderPoints(const PointCloud& cloud, const PinholeCamera& camera, const Eigen::Isometry3d& world_from_camera, const PreviewOptions& options = {});
cv::Mat RenderMesh(const TriangleMesh& mesh, const PinholeCamera& camera, const Eigen::Isometry3d& world_from_camera, const PreviewOptions& options = {},
                   cv::Mat* depth = nullptr);
// The mesh coloured from its atlas (texture_atlas.h); throws InputError unless mesh.Check() passes.
cv::Mat RenderTexturedMesh(const TexturedMesh& mesh, const PinholeCamera& camera, const Eigen::Isometry3d& world_from_camera,
                           const PreviewOptions& options = {}, cv::Mat* depth = nullptr);

}  // namespace vitrine::cloud
