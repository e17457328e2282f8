#pragma once
// Synthetic indoor scenes for exact ground truth: a room (floor, walls, ceiling)
// with boxes, panels, pedestals carrying "artefacts" (spheres, vases, ...), all
// made of analytic primitives with seeded procedural solid textures.
//
// World frame: Z up, floor at z = 0, floor plan in X, Y (metres).
// Colours are view-independent (Lambertian + ambient), so a 3D point has the same
// colour in every camera: stereo and multi-view correspondences are photo-consistent.
#include <Eigen/Geometry>
#include <cstdint>
#include <string>
#include <vector>

namespace vitrine::synth {

// --- Procedural textures ----------------------------------------------------

enum class Pattern {
  kUniform,   // colour_a with faint noise
  kNoise,     // fBm noise blending colour_a / colour_b (plaster, stone, fabric)
  kWood,      // rings around the local x axis plus grain
  kMarble,    // veins: sin(x + turbulence)
  kChecker,   // tiles in local x/y with grout lines and per-tile tint
  kPlanks,    // floor planks along local x with per-plank tint and grain
  kPainting,  // colourful low-frequency blobs (pictures, posters, book spines)
};

struct Material {
  Pattern pattern = Pattern::kNoise;
  Eigen::Vector3d color_a{0.7, 0.7, 0.7};  // linear RGB albedo in [0, 1]
  Eigen::Vector3d color_b{0.4, 0.4, 0.4};
  double scale = 4.0;     // pattern frequency: features per metre
  double contrast = 1.0;  // 0: colour_a only (no texture), 1: full pattern
  std::uint64_t seed = 1;
};

// Albedo (linear RGB) of `material` at texture coordinate `p` (object-local metres).
// `footprint` is the size of one pixel on the surface (metres): detail finer than about
// two pixels fades to its mean (like mip-mapping), so textures do not alias. 0 = full detail.
Eigen::Vector3d EvaluateAlbedo(const Material& material, const Eigen::Vector3d& p, double footprint = 0);

// Seeded 3D value noise in [0, 1] and its fractal sum (fBm, `octaves` >= 1), in [0, 1].
// `footprint` is in units of `p` (octaves finer than ~2 footprints fade out).
double ValueNoise(const Eigen::Vector3d& p, std::uint64_t seed);
double FractalNoise(const Eigen::Vector3d& p, std::uint64_t seed, int octaves, double footprint = 0);

// --- Geometry ---------------------------------------------------------------

enum class Shape {
  kBox,      // half extents size = (hx, hy, hz)
  kSphere,   // radius size.x()
  kFrustum,  // capped cone/cylinder along local z: size = (bottom radius, top radius, half height)
  kQuad,     // rectangle in the local z = 0 plane: size = (hx, hy, -), two-sided
};

struct Primitive {
  Shape shape = Shape::kBox;
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();  // world_from_local
  Eigen::Vector3d position = Eigen::Vector3d::Zero();      // local origin in the world
  Eigen::Vector3d size = Eigen::Vector3d::Ones();
  int material = 0;
  int object_id = 0;  // pixels of one object share it (person masks, instance maps)
  Eigen::Vector3d texture_offset = Eigen::Vector3d::Zero();  // shifts the pattern so copies differ
};

struct PointLight {
  Eigen::Vector3d position{0, 0, 2.5};
  Eigen::Vector3d intensity{1, 1, 1};  // linear RGB at distance `falloff`
  double falloff = 3.0;                // irradiance ~ 1 / (1 + (distance / falloff)^2)
  bool shadows = true;                 // casts shadows (costs one shadow ray per hit)
};

// Object ids: 0 = room shell, 1.. = furniture/artefacts, kPersonObjectId = the walking person.
constexpr int kRoomObjectId = 0;
constexpr int kPersonObjectId = 1000;

struct Scene {
  std::vector<Primitive> primitives;
  std::vector<Material> materials;
  std::vector<PointLight> lights;
  Eigen::Vector3d ambient{0.25, 0.25, 0.25};
  Eigen::AlignedBox3d room;  // inner bounds of the room shell
  std::string name;

  // Suggested stereo view (world_from_camera, OpenCV camera axes) with a near
  // foreground object and the far wall in view: a wide depth range.
  Eigen::Isometry3d stereo_view = Eigen::Isometry3d::Identity();
  // Free floor path (z = 0) for walk-through trajectories and the walking person.
  std::vector<Eigen::Vector3d> walk_path;
  std::vector<Eigen::Vector3d> person_path;
  Eigen::Vector3d orbit_center = Eigen::Vector3d::Zero();  // point orbits look at
  double orbit_radius = 1.5;

  int AddMaterial(const Material& m);
  void Add(const Primitive& p) { primitives.push_back(p); }
};

enum class SceneKind { kRoom, kGallery, kOffice };
enum class TextureMode { kRich, kPoor };

struct SceneOptions {
  SceneKind kind = SceneKind::kGallery;
  TextureMode texture = TextureMode::kRich;
  std::uint64_t seed = 1;
  double light_intensity = 1.0;  // scales every light
  void Check() const;            // throws OptionsError listing every problem
};

// Builds the scene; same options -> identical scene.
Scene MakeScene(const SceneOptions& options);

// A camera pose (world_from_camera, OpenCV axes: x right, y down, z forward)
// at `eye` looking at `target`, with the world Z axis up.
Eigen::Isometry3d LookAt(const Eigen::Vector3d& eye, const Eigen::Vector3d& target);

// Parsing helpers for the CLI; throw OptionsError naming the valid values.
SceneKind ParseSceneKind(const std::string& name);
TextureMode ParseTextureMode(const std::string& name);
std::string ToString(SceneKind kind);
std::string ToString(TextureMode mode);

}  // namespace vitrine::synth
