#include "vitrine/synth/render.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>

#include "vitrine/core/error.h"
#include "vitrine/core/parallel.h"
#include "vitrine/synth/random.h"
#include "vitrine/synth/raycast.h"

namespace vitrine::synth {
namespace {

using Eigen::Vector3d;
constexpr float kInfF = std::numeric_limits<float>::infinity();

// Deterministic standard normal sample for one pixel channel (Box-Muller on hashed uniforms).
double PixelNoise(std::uint64_t seed, int u, int v, int c) {
  const std::uint64_t key = SplitMix64(seed) ^ (static_cast<std::uint64_t>(v) << 32) ^ (static_cast<std::uint64_t>(u) << 2) ^
                            static_cast<std::uint64_t>(c);
  const double u1 = std::max(1e-12, HashToUnit(key)), u2 = HashToUnit(key ^ 0xabcdef1234567ULL);
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * M_PI * u2);
}

// Linear radiance -> 8-bit: exposure, sRGB-like gamma, bias, noise, rounding.
inline std::uint8_t ToByte(double linear, double exposure, double bias, double noise) {
  const double v = 255.0 * std::pow(std::clamp(linear * exposure, 0.0, 1.0), 1.0 / 2.2) + bias + noise;
  return static_cast<std::uint8_t>(std::clamp(std::lround(v), 0L, 255L));
}

// Size of one (sub)pixel on the surface: distance / focal, widened at grazing incidence.
inline double Footprint(const Hit& hit, const Ray& ray, double focal, int supersample) {
  const double len = ray.direction.norm();
  const double cos_incidence = std::abs(hit.normal.dot(ray.direction)) / len;
  return hit.t * len / (focal * supersample) / std::max(0.3, cos_incidence);
}

RenderedView RenderWithCaster(const RayCaster& caster, const PinholeCamera& cam, const Eigen::Isometry3d& pose,
                              const RenderOptions& o) {
  const std::int64_t pixels = static_cast<std::int64_t>(cam.width) * cam.height;
  if (pixels > kMaxSynthPixels || pixels * o.supersample * o.supersample > kMaxSynthSamples) {
    throw OptionsError(fmt::format("{}x{} at --supersample {} is {} Msamples per view; the limit is {} Mpixel and {} Msamples",
                                   cam.width, cam.height, o.supersample, (pixels * o.supersample * o.supersample) >> 20,
                                   kMaxSynthPixels >> 20, kMaxSynthSamples >> 20));
  }
  RenderedView out;
  out.color.create(cam.height, cam.width, CV_8UC3);
  out.depth.create(cam.height, cam.width, CV_32F);
  out.object_id.create(cam.height, cam.width, CV_32S);
  const Eigen::Matrix3d R = pose.linear();
  const Vector3d origin = pose.translation();
  const int k = o.supersample;
  ParallelFor(cam.height, o.threads, [&](int row_begin, int row_end) {
    for (int v = row_begin; v < row_end; ++v) {
      auto* color = out.color.ptr<cv::Vec3b>(v);
      auto* depth = out.depth.ptr<float>(v);
      auto* ids = out.object_id.ptr<int>(v);
      for (int u = 0; u < cam.width; ++u) {
        const Ray centre{origin, R * Vector3d((u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy, 1.0)};
        const Hit hit = caster.Intersect(centre);
        // The camera-frame direction has z = 1, so the ray parameter is the depth z.
        depth[u] = hit.valid() ? static_cast<float>(hit.t) : kInfF;
        ids[u] = hit.valid() ? caster.object_id(hit) : -1;
        Vector3d radiance = Vector3d::Zero();
        if (k <= 1) {
          if (hit.valid()) radiance = caster.Shade(hit, o.light_scale, o.shadows, Footprint(hit, centre, cam.fx, 1));
        } else {
          for (int sy = 0; sy < k; ++sy) {
            for (int sx = 0; sx < k; ++sx) {
              const double du = (sx + 0.5) / k - 0.5, dv = (sy + 0.5) / k - 0.5;
              const Ray ray{origin, R * Vector3d((u + du - cam.cx) / cam.fx, (v + dv - cam.cy) / cam.fy, 1.0)};
              const Hit h = caster.Intersect(ray);
              if (h.valid()) radiance += caster.Shade(h, o.light_scale, o.shadows, Footprint(h, ray, cam.fx, k));
            }
          }
          radiance /= static_cast<double>(k * k);
        }
        cv::Vec3b px;
        for (int c = 0; c < 3; ++c) {
          const double noise = o.noise_sigma > 0 ? o.noise_sigma * PixelNoise(o.noise_seed, u, v, c) : 0.0;
          px[2 - c] = ToByte(radiance[c], o.exposure, o.bias, noise);  // RGB -> BGR
        }
        color[u] = px;
      }
    }
  });
  return out;
}

float MaxFinite(const cv::Mat& m) {
  float best = 0;
  for (int r = 0; r < m.rows; ++r) {
    const float* p = m.ptr<float>(r);
    for (int c = 0; c < m.cols; ++c) {
      if (std::isfinite(p[c])) best = std::max(best, p[c]);
    }
  }
  return best;
}

cv::Mat DisparityFromDepth(const cv::Mat& depth, double fb) {
  cv::Mat d(depth.size(), CV_32F);
  for (int r = 0; r < depth.rows; ++r) {
    const float* z = depth.ptr<float>(r);
    float* out = d.ptr<float>(r);
    for (int c = 0; c < depth.cols; ++c) out[c] = (std::isfinite(z[c]) && z[c] > 0) ? static_cast<float>(fb / z[c]) : kInfF;
  }
  return d;
}

}  // namespace

void RenderOptions::Check() const {
  ProblemList problems("render options");
  problems.Require(supersample >= 1 && supersample <= 8, "--supersample must be in [1, 8]");
  problems.Require(std::isfinite(light_scale) && light_scale >= 0, "light_scale must be >= 0");
  problems.Require(std::isfinite(exposure) && exposure > 0, "exposure must be > 0");
  problems.Require(std::isfinite(bias), "bias must be finite");
  problems.Require(std::isfinite(noise_sigma) && noise_sigma >= 0, "--noise must be >= 0");
  problems.ThrowIfAny();
}

void StereoRigSpec::Check() const {
  ProblemList problems("stereo rig");
  problems.Require(width >= 16 && width <= 16384, fmt::format("--width must be in [16, 16384], got {}", width));
  problems.Require(height >= 16 && height <= 16384, fmt::format("--height must be in [16, 16384], got {}", height));
  problems.Require(static_cast<std::int64_t>(width) * height <= kMaxSynthPixels,
                   fmt::format("--width x --height must be at most {} Mpixel, got {}x{}", kMaxSynthPixels >> 20, width, height));
  problems.Require(std::isfinite(focal) && focal >= 0, "--focal must be >= 0 (0 = automatic)");
  problems.Require(max_disp > 0 || (std::isfinite(baseline) && baseline > 0), "--baseline must be > 0");
  problems.Require(max_disp >= 0 && max_disp <= 1024, "--max-disp must be in [0, 1024] (0 = use the baseline)");
  problems.Require(max_disp == 0 || max_disp >= 8, "--max-disp must be >= 8 when given");
  problems.Require(std::isfinite(right_gain) && right_gain > 0, "--lighting-change must be > -1");
  problems.Require(std::isfinite(right_bias), "right_bias must be finite");
  problems.ThrowIfAny();
}

RenderedView RenderView(const Scene& scene, const PinholeCamera& camera, const Eigen::Isometry3d& world_from_camera,
                        const RenderOptions& options) {
  options.Check();
  camera.Check("synth camera");
  const RayCaster caster(scene);
  return RenderWithCaster(caster, camera, world_from_camera, options);
}

StereoCalibration StereoScene::Calibration() const {
  return StereoCalibration::Ideal(cv::Size(camera.width, camera.height), camera.fx, camera.cx, camera.cy, baseline);
}

StereoScene RenderStereoPair(const Scene& scene, const StereoRigSpec& rig, const RenderOptions& options) {
  rig.Check();
  options.Check();
  const RayCaster caster(scene);
  StereoScene s;
  s.camera.width = rig.width;
  s.camera.height = rig.height;
  s.camera.fx = s.camera.fy = rig.Focal();
  s.camera.cx = (rig.width - 1) / 2.0;
  s.camera.cy = (rig.height - 1) / 2.0;
  s.world_from_left = rig.world_from_left.value_or(scene.stereo_view);
  const double f = s.camera.fx;

  RenderedView left = RenderWithCaster(caster, s.camera, s.world_from_left, options);
  const float z_min_left = [&] {
    double z = std::numeric_limits<double>::infinity();
    cv::minMaxLoc(left.depth, &z, nullptr);
    return static_cast<float>(z);
  }();
  if (!std::isfinite(z_min_left)) throw InputError("synth scene", "the left camera sees nothing (camera outside the room?)");

  RenderOptions right_options = options;
  right_options.exposure *= rig.right_gain;
  right_options.bias += rig.right_bias;
  right_options.noise_seed = SplitMix64(options.noise_seed ^ 0x7269676874ULL);  // independent noise in the right view

  double baseline = rig.baseline;
  const double target = 0.95 * rig.max_disp;
  if (rig.max_disp > 0) baseline = target * z_min_left / f;
  RenderedView right;
  for (int attempt = 0;; ++attempt) {
    Eigen::Isometry3d world_from_right = s.world_from_left * Eigen::Translation3d(baseline, 0, 0);
    right = RenderWithCaster(caster, s.camera, world_from_right, right_options);
    if (rig.max_disp <= 0) break;
    // The right camera can see nearer points than the left one: shrink the baseline until both fit.
    double z_min_right = 0;
    cv::minMaxLoc(right.depth, &z_min_right, nullptr);
    const double d_max = f * baseline / std::min<double>(z_min_left, z_min_right);
    if (d_max < rig.max_disp - 0.5 || attempt >= 4) break;
    baseline *= target / d_max;
  }
  s.baseline = baseline;
  s.depth_left = left.depth;
  s.depth_right = right.depth;
  s.left = left.color;
  s.right = right.color;
  s.object_id_left = left.object_id;
  s.disparity_left = DisparityFromDepth(left.depth, f * baseline);
  s.disparity_right = DisparityFromDepth(right.depth, f * baseline);
  const float d_max = std::max(MaxFinite(s.disparity_left), MaxFinite(s.disparity_right));
  // Search range: the given bound, or the next multiple of 16 above the largest GT disparity.
  s.max_disp = rig.max_disp > 0 ? rig.max_disp : 16 * (static_cast<int>(std::floor(d_max)) / 16 + 1);

  // Occlusion mask: the left pixel's surface point must project inside the right image
  // and be the first surface along the ray from the right camera centre.
  s.nonocc = cv::Mat::zeros(rig.height, rig.width, CV_8U);
  const Eigen::Matrix3d R = s.world_from_left.linear();
  const Vector3d c_left = s.world_from_left.translation();
  const Vector3d c_right = c_left + R.col(0) * baseline;
  ParallelFor(rig.height, options.threads, [&](int row_begin, int row_end) {
    for (int v = row_begin; v < row_end; ++v) {
      const float* z = s.depth_left.ptr<float>(v);
      const float* d = s.disparity_left.ptr<float>(v);
      auto* mask = s.nonocc.ptr<std::uint8_t>(v);
      for (int u = 0; u < rig.width; ++u) {
        if (!std::isfinite(z[u])) continue;
        const double u_right = u - static_cast<double>(d[u]);
        if (u_right < 0 || u_right > rig.width - 1) continue;
        const Vector3d p = c_left + R * Vector3d((u - s.camera.cx) / f * z[u], (v - s.camera.cy) / f * z[u], z[u]);
        const Ray to_point{c_right, p - c_right};
        if (!caster.Occluded(to_point, 1e-9, 1.0 - 1e-6)) mask[u] = 255;
      }
    }
  });
  spdlog::debug("synth stereo: f {:.1f} px, baseline {:.4f} m, disparity max {:.2f} px, max_disp {}", f, baseline, d_max,
                s.max_disp);
  return s;
}

}  // namespace vitrine::synth
