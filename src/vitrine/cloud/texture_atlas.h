#pragma once
// Texture atlas of a mesh from posed colour frames: each surface patch is textured
// from the one view that sees it best, at the frame's own resolution, instead of
// the blur of per-vertex colours (a vertex every voxel).
//
// Steps: per view, project the mesh and render its z-buffer; a triangle is a
// candidate for a view when its three vertices are in front of the camera and inside
// the image, it faces the camera (cos >= min_cos) and samples spread over it are not
// occluded (mesh z-buffer, the view's depth when given, the view's mask). Score =
// projected area (px^2) x cos. The labelling is then smoothed (iterated conditional
// modes: a seam between two views costs `smoothing`, switching from the best view
// costs 1 - score/best) so charts are not confetti. Charts = edge-connected triangles
// with the same view; each chart's projected bounding rectangle (+ padding) is copied
// from its frame into the atlas (exact copy at texel_scale 1, area-resampled when the
// atlas must be scaled down to fit max_atlas_size) and packed by a skyline packer.
// The padding holds the frame's own pixels around the chart (clamped at the image
// border), so bilinear filtering at chart borders sees the true neighbours. Triangles
// no view sees get a 2x2-texel patch holding their interpolated vertex colour (or one
// shared `fallback_color` patch when the mesh has no colours). Exposure differences
// between views are levelled by per-view gains (level_exposure). Deterministic for any
// thread count.
#include <Eigen/Geometry>
#include <array>
#include <cstdint>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "vitrine/cloud/point_cloud.h"
#include "vitrine/core/camera.h"
#include "vitrine/core/file_util.h"

namespace vitrine::cloud {

struct TextureView {
  cv::Mat color;  // 8-bit BGR, camera.width x camera.height
  cv::Mat depth;  // optional CV_32F metres (0 / non-finite = none): occluders not in the mesh
  cv::Mat mask;   // optional 8-bit: pixels that are 0 are never used (e.g. people)
  PinholeCamera camera;
  Eigen::Isometry3d world_from_camera = Eigen::Isometry3d::Identity();  // OpenCV axes
};

struct TextureAtlasOptions {
  int max_atlas_size = 4096;  // texels per side at most (scaled down uniformly to fit)
  bool power_of_two = false;  // round the atlas sides up to powers of two (WebGL 1 mipmaps); needs a power-of-two max
  int padding = 2;            // texels of the frame kept around each chart (>= 1 for bilinear)
  double texel_scale = 1.0;   // atlas texels per frame pixel (before any fit-scaling)
  double min_cos = 0.2;       // views seeing a triangle at a flatter angle are not used
  // A sample is occluded when the mesh (z-buffer) or the view's depth is closer than
  // z - (depth_tolerance + relative_depth_tolerance * z), less what the slope of the
  // triangle explains over the occlusion margin.
  double depth_tolerance = 0.02;  // metres
  double relative_depth_tolerance = 0.01;
  int occlusion_margin_px = 2;   // occluders are widened by this many pixels (edge misregistration)
  double sample_spacing_px = 4;  // visibility samples per triangle, about this far apart
  double smoothing = 0.5;        // cost of a seam edge relative to the data term (0 = best view only)
  int smoothing_passes = 4;
  // Exposure levelling: per view and channel a gain that makes triangles seen by several
  // views look alike (auto-exposure and white balance change between frames), applied
  // to that view's charts; the gains are drawn to 1 with this standard deviation.
  bool level_exposure = true;
  double exposure_gain_sigma = 0.1;
  Rgb fallback_color{128, 128, 128};  // untextured triangles of a mesh without vertex colours
  int threads = 0;                    // <= 0: all cores
  void Check() const;
};

struct TextureAtlasStats {
  int charts = 0;                     // textured charts (each from one view)
  std::size_t textured_triangles = 0;  // triangles textured from a view
  std::size_t fallback_triangles = 0;  // triangles with the vertex-colour / fallback patch
  double textured_fraction = 0;       // share of the surface area textured from a view
  double texel_scale = 1;             // atlas texels per frame pixel actually used
  double atlas_fill = 0;              // share of the atlas covered by chart rectangles
  std::vector<std::size_t> triangles_per_view;
  std::vector<std::array<double, 3>> view_gains;  // RGB gain per view (1 without levelling)
};

struct TexturedMesh {
  // Vertices are split where charts meet (one UV each); triangles keep the input order.
  TriangleMesh mesh;
  std::vector<Eigen::Vector2f> uvs;  // one per vertex, glTF convention: (0,0) = top-left of the atlas
  // The input vertex each vertex was split from (empty: none merged, e.g. read from a file);
  // writers of formats with per-corner texture coordinates (OBJ, PLY) write each once.
  std::vector<std::uint32_t> source_vertices;
  std::vector<int> triangle_views;  // view index of each triangle, -1 = fallback patch (may be empty)
  cv::Mat atlas;                    // 8-bit BGR
  TextureAtlasStats stats;

  bool HasTexture() const { return !atlas.empty() && !uvs.empty(); }
  // Throws InputError naming `what` unless the mesh is consistent, has a UV per vertex
  // (finite) and a non-empty 8-bit BGR atlas.
  void Check(const std::string& what = "textured mesh") const;
  // One index per vertex into the merged vertices (input vertices when source_vertices
  // is set, else the vertices themselves); `first` receives the first vertex of each.
  std::vector<std::uint32_t> MergedVertexIndex(std::vector<std::uint32_t>* first) const;
};

// Throws InputError naming the input (mesh, "texture view i") for an empty mesh, no views,
// an image that is not 8-bit BGR or not the camera's size, a non-finite or non-rigid pose,
// a depth/mask of the wrong type or size; OptionsError for bad options.
TexturedMesh BuildTextureAtlas(const TriangleMesh& mesh, const std::vector<TextureView>& views,
                               const TextureAtlasOptions& options = {});

// Bilinear sample (clamp to edge) of an 8-bit BGR image at a glTF UV; returns RGB in 0..255.
Eigen::Vector3f SampleTexture(const cv::Mat& bgr, const Eigen::Vector2f& uv);

// The atlas as PNG bytes (what the .glb embeds and the .obj/.ply writers put beside).
std::vector<std::uint8_t> EncodeAtlasPng(const cv::Mat& atlas);
// Where the .obj and .ply writers put the atlas: `<stem>_texture.png` beside the mesh file
// (not `<stem>.png`, which a preview picture of the mesh would overwrite).
fs::path AtlasImagePath(const fs::path& mesh_path);

}  // namespace vitrine::cloud
