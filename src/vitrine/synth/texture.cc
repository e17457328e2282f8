// Seeded procedural solid textures: value noise, fBm and a few material patterns.
#include <algorithm>
#include <cmath>

#include "vitrine/synth/scene.h"

namespace vitrine::synth {
namespace {

inline std::uint64_t Mix64(std::uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

// Pseudo-random value in [0, 1) for an integer lattice point.
inline double Lattice(std::int64_t x, std::int64_t y, std::int64_t z, std::uint64_t seed) {
  const std::uint64_t h = Mix64(seed ^ (static_cast<std::uint64_t>(x) * 0x8da6b343ULL) ^
                                (static_cast<std::uint64_t>(y) * 0xd8163841ULL) ^
                                (static_cast<std::uint64_t>(z) * 0xcb1ab31fULL));
  return static_cast<double>(h >> 11) * (1.0 / 9007199254740992.0);
}

inline double Fade(double t) { return t * t * t * (t * (t * 6 - 15) + 10); }
inline double Clamp01(double v) { return std::clamp(v, 0.0, 1.0); }
inline double SmoothStep(double a, double b, double x) {
  const double t = Clamp01((x - a) / (b - a));
  return t * t * (3 - 2 * t);
}
inline double Frac(double v) { return v - std::floor(v); }

}  // namespace

double ValueNoise(const Eigen::Vector3d& p, std::uint64_t seed) {
  const double fx = std::floor(p.x()), fy = std::floor(p.y()), fz = std::floor(p.z());
  const auto ix = static_cast<std::int64_t>(fx), iy = static_cast<std::int64_t>(fy), iz = static_cast<std::int64_t>(fz);
  const double u = Fade(p.x() - fx), v = Fade(p.y() - fy), w = Fade(p.z() - fz);
  auto lerp = [](double a, double b, double t) { return a + (b - a) * t; };
  const double c000 = Lattice(ix, iy, iz, seed), c100 = Lattice(ix + 1, iy, iz, seed);
  const double c010 = Lattice(ix, iy + 1, iz, seed), c110 = Lattice(ix + 1, iy + 1, iz, seed);
  const double c001 = Lattice(ix, iy, iz + 1, seed), c101 = Lattice(ix + 1, iy, iz + 1, seed);
  const double c011 = Lattice(ix, iy + 1, iz + 1, seed), c111 = Lattice(ix + 1, iy + 1, iz + 1, seed);
  return lerp(lerp(lerp(c000, c100, u), lerp(c010, c110, u), v), lerp(lerp(c001, c101, u), lerp(c011, c111, u), v), w);
}

double FractalNoise(const Eigen::Vector3d& p, std::uint64_t seed, int octaves, double footprint) {
  double sum = 0, norm = 0, amp = 1, freq = 1;
  for (int o = 0; o < octaves; ++o) {
    // Octaves with a period below ~2 footprints would alias: fade them to their mean.
    const double w = footprint > 0 ? Clamp01((0.5 - freq * footprint) / 0.25) : 1.0;
    // Each octave gets its own lattice (seed) and a shift so lattice points do not line up.
    const double n = w > 0 ? ValueNoise(p * freq + Eigen::Vector3d(0.37 * o, 0.71 * o, 0.13 * o), seed + 7919ULL * o) : 0.5;
    sum += amp * (w * n + (1 - w) * 0.5);
    norm += amp;
    amp *= 0.5;
    freq *= 2.0;
  }
  // fBm clusters around 0.5: stretch it so patterns use the whole range.
  return Clamp01(0.5 + (sum / norm - 0.5) * 2.2);
}

Eigen::Vector3d EvaluateAlbedo(const Material& m, const Eigen::Vector3d& p, double footprint) {
  const Eigen::Vector3d q = p * m.scale;
  const double fp = footprint * m.scale;  // footprint in pattern units
  // Sharp pattern edges (grout, gaps) are at least about one pixel wide.
  const double edge = std::max(0.0, fp);
  double t = 0;  // blend weight of colour_b
  Eigen::Vector3d tint = Eigen::Vector3d::Ones();
  switch (m.pattern) {
    case Pattern::kUniform:
      t = 0.15 * FractalNoise(q, m.seed, 3, fp);
      break;
    case Pattern::kNoise:
      t = FractalNoise(q, m.seed, 5, fp);
      break;
    case Pattern::kWood: {
      const double r = std::sqrt(q.y() * q.y() + q.z() * q.z()) * 3.0 + 1.5 * FractalNoise(q * 0.5, m.seed, 3, 0.5 * fp);
      // Rings: period 1/3 in pattern units; fade to the mean when they get too fine.
      const double ring_w = Clamp01((0.5 - 3.0 * fp) / 0.25);
      const double ring = ring_w * std::pow(Frac(r), 2.5) + (1 - ring_w) * (1.0 / 3.5);
      const double grain_w = Clamp01((0.5 - 25.0 * fp) / 0.25);
      const double grain = grain_w * ValueNoise(Eigen::Vector3d(q.x() * 0.7, q.y() * 25, q.z() * 25), m.seed + 1) + (1 - grain_w) * 0.5;
      t = Clamp01(0.75 * ring + 0.25 * grain);
      break;
    }
    case Pattern::kMarble: {
      const double v = q.x() + q.y() * 0.5 + 4.0 * FractalNoise(q, m.seed, 5, fp);
      const double s = 0.5 + 0.5 * std::sin(v * M_PI);
      t = Clamp01(0.2 * FractalNoise(q * 3.0, m.seed + 2, 3, 3.0 * fp) + std::pow(s, 6.0));
      break;
    }
    case Pattern::kChecker: {
      const double fx = std::floor(q.x()), fy = std::floor(q.y());
      const bool odd = (static_cast<std::int64_t>(fx) + static_cast<std::int64_t>(fy)) & 1;
      const double tile = Lattice(static_cast<std::int64_t>(fx), static_cast<std::int64_t>(fy), 0, m.seed);
      const double dx = std::min(Frac(q.x()), 1 - Frac(q.x())), dy = std::min(Frac(q.y()), 1 - Frac(q.y()));
      const double grout = 1.0 - SmoothStep(0.02, 0.05 + edge, std::min(dx, dy));
      t = Clamp01((odd ? 0.8 : 0.15) + 0.25 * (tile - 0.5) + 0.3 * (FractalNoise(q * 2.0, m.seed + 3, 4, 2.0 * fp) - 0.5));
      tint *= 1.0 - 0.6 * grout * m.contrast;
      break;
    }
    case Pattern::kPlanks: {
      const double fy = std::floor(q.y());
      const auto plank = static_cast<std::int64_t>(fy);
      const double shift = 4.0 * Lattice(plank, 17, 0, m.seed);
      const double fb = std::floor((q.x() + shift) / 4.0);
      const double board = Lattice(plank, static_cast<std::int64_t>(fb), 1, m.seed);
      const double dy = std::min(Frac(q.y()), 1 - Frac(q.y()));
      const double dx = std::min(Frac((q.x() + shift) / 4.0), 1 - Frac((q.x() + shift) / 4.0)) * 4.0;
      const double gap = 1.0 - SmoothStep(0.015, 0.04 + edge, std::min(dx, dy));
      const double grain = FractalNoise(Eigen::Vector3d(q.x() * 0.4, q.y() * 9.0, board * 11.0), m.seed + 4, 4, 9.0 * fp);
      t = Clamp01(0.55 * board + 0.45 * grain);
      tint *= 1.0 - 0.55 * gap * m.contrast;
      break;
    }
    case Pattern::kPainting: {
      // Vivid colours from three independent fields; contrast blends them over colour_a.
      const Eigen::Vector3d vivid(FractalNoise(q, m.seed + 11, 4, fp), FractalNoise(q, m.seed + 12, 4, fp),
                                  FractalNoise(q, m.seed + 13, 4, fp));
      const double detail = FractalNoise(q * 4.0, m.seed + 14, 3, 4.0 * fp);
      const Eigen::Vector3d c = (0.75 * vivid + 0.25 * Eigen::Vector3d::Constant(detail)).cwiseProduct(m.color_b * 1.3);
      const Eigen::Vector3d out = m.color_a + m.contrast * (c - m.color_a);
      return out.cwiseMax(0.02).cwiseMin(0.98);
    }
  }
  const Eigen::Vector3d out = (m.color_a + (m.color_b - m.color_a) * (t * m.contrast)).cwiseProduct(tint);
  return out.cwiseMax(0.02).cwiseMin(0.98);
}

}  // namespace vitrine::synth
