#include "vitrine/stereo/descriptor.h"

#include <atomic>
#include <cstdlib>
#include <cstring>

#include <algorithm>
#include <cmath>
#include <vector>

#include "vitrine/core/error.h"
#include "vitrine/core/parallel.h"

#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#define VITRINE_STEREO_X86 1
#endif

namespace vitrine::stereo {
namespace {

// Sampling pattern (du = horizontal Sobel, dv = vertical Sobel): offsets (dx, dy).
// Horizontal gradients carry most of the information for horizontal matching, so
// they get 9 of the 16 bytes.
constexpr int kDuPattern[9][2] = {{0, -2}, {-2, 0}, {0, 0}, {2, 0}, {0, 2}, {-1, -1}, {1, -1}, {-1, 1}, {1, 1}};
constexpr int kDvPattern[7][2] = {{0, -2}, {-2, 0}, {0, 0}, {2, 0}, {0, 2}, {0, -1}, {0, 1}};
constexpr int kPad = 2;

int SadScalar(const uint8_t* a, const uint8_t* b) {
  int s = 0;
  for (int i = 0; i < kDescriptorBytes; ++i) s += std::abs(int(a[i]) - int(b[i]));
  return s;
}

void SadRunScalar(const uint8_t* ref, const uint8_t* first, int step, int count, int32_t* out) {
  for (int i = 0; i < count; ++i) out[i] = SadScalar(ref, first + static_cast<ptrdiff_t>(i) * step * kDescriptorBytes);
}

#ifdef VITRINE_STEREO_X86
inline int SadSse2(const uint8_t* a, const uint8_t* b) {
  const __m128i s = _mm_sad_epu8(_mm_load_si128(reinterpret_cast<const __m128i*>(a)),
                                 _mm_load_si128(reinterpret_cast<const __m128i*>(b)));
  return _mm_cvtsi128_si32(s) + _mm_extract_epi16(s, 4);
}

void SadRunSse2(const uint8_t* ref, const uint8_t* first, int step, int count, int32_t* out) {
  const __m128i r = _mm_load_si128(reinterpret_cast<const __m128i*>(ref));
  const ptrdiff_t stride = static_cast<ptrdiff_t>(step) * kDescriptorBytes;
  for (int i = 0; i < count; ++i) {
    const __m128i s = _mm_sad_epu8(r, _mm_load_si128(reinterpret_cast<const __m128i*>(first + i * stride)));
    out[i] = _mm_cvtsi128_si32(s) + _mm_extract_epi16(s, 4);
  }
}

// Two descriptors per instruction: 32 contiguous bytes hold descriptors k and k+1.
__attribute__((target("avx2"))) void SadRunAvx2(const uint8_t* ref, const uint8_t* first, int step, int count,
                                                int32_t* out) {
  const __m256i r = _mm256_broadcastsi128_si256(_mm_load_si128(reinterpret_cast<const __m128i*>(ref)));
  int i = 0;
  if (step == 1) {
    for (; i + 4 <= count; i += 4) {
      const __m256i a = _mm256_sad_epu8(r, _mm256_loadu_si256(reinterpret_cast<const __m256i*>(first + i * 16)));
      const __m256i b = _mm256_sad_epu8(r, _mm256_loadu_si256(reinterpret_cast<const __m256i*>(first + i * 16 + 32)));
      // a = [s0lo s0hi | s1lo s1hi] (64-bit), b likewise for descriptors i+2, i+3.
      const __m256i t = _mm256_add_epi64(_mm256_unpacklo_epi64(a, b), _mm256_unpackhi_epi64(a, b));
      alignas(32) int64_t lt[4];  // [s0, s2, s1, s3]
      _mm256_store_si256(reinterpret_cast<__m256i*>(lt), t);
      out[i + 0] = static_cast<int32_t>(lt[0]);
      out[i + 1] = static_cast<int32_t>(lt[2]);
      out[i + 2] = static_cast<int32_t>(lt[1]);
      out[i + 3] = static_cast<int32_t>(lt[3]);
    }
  } else {
    // Descending addresses: descriptors k-1 and k are contiguous starting at k-1.
    for (; i + 2 <= count; i += 2) {
      const uint8_t* p = first - (i + 1) * 16;  // holds [i+1, i]
      const __m256i a = _mm256_sad_epu8(r, _mm256_loadu_si256(reinterpret_cast<const __m256i*>(p)));
      alignas(32) int64_t la[4];
      _mm256_store_si256(reinterpret_cast<__m256i*>(la), a);
      out[i + 1] = static_cast<int32_t>(la[0] + la[1]);
      out[i + 0] = static_cast<int32_t>(la[2] + la[3]);
    }
  }
  for (; i < count; ++i) {
    const __m128i s = _mm_sad_epu8(_mm256_castsi256_si128(r),
                                   _mm_loadu_si128(reinterpret_cast<const __m128i*>(first + ptrdiff_t(i) * step * 16)));
    out[i] = _mm_cvtsi128_si32(s) + _mm_extract_epi16(s, 4);
  }
}
#endif

SimdLevel DetectSimdLevel() {
#ifdef VITRINE_STEREO_X86
  if (std::getenv("VITRINE_NO_AVX2") == nullptr && __builtin_cpu_supports("avx2")) return SimdLevel::kAvx2;
  return SimdLevel::kSse2;
#else
  return SimdLevel::kScalar;
#endif
}

std::atomic<int>& Level() {
  static std::atomic<int> level{static_cast<int>(DetectSimdLevel())};
  return level;
}

}  // namespace

SimdLevel ActiveSimdLevel() { return static_cast<SimdLevel>(Level().load(std::memory_order_relaxed)); }

SimdLevel SetSimdLevel(SimdLevel level) {
  const SimdLevel best = DetectSimdLevel();
  if (static_cast<int>(level) > static_cast<int>(best)) level = best;
  Level().store(static_cast<int>(level));
  return level;
}

const char* SimdLevelName(SimdLevel level) {
  switch (level) {
    case SimdLevel::kAvx2: return "avx2";
    case SimdLevel::kSse2: return "sse2";
    default: return "scalar";
  }
}

int DescriptorSad(const uint8_t* a, const uint8_t* b) {
#ifdef VITRINE_STEREO_X86
  if (ActiveSimdLevel() != SimdLevel::kScalar) return SadSse2(a, b);
#endif
  return SadScalar(a, b);
}

void DescriptorSadRun(const uint8_t* ref, const uint8_t* first, int step, int count, int32_t* out) {
  if (count <= 0) return;
#ifdef VITRINE_STEREO_X86
  switch (ActiveSimdLevel()) {
    case SimdLevel::kAvx2: return SadRunAvx2(ref, first, step, count, out);
    case SimdLevel::kSse2: return SadRunSse2(ref, first, step, count, out);
    default: break;
  }
#endif
  SadRunScalar(ref, first, step, count, out);
}

void DescriptorImage::Resize(int width, int height) {
  if (width == width_ && height == height_ && data_ != nullptr) return;
  width_ = width;
  height_ = height;
  // Fresh storage each time the size changes, so the guards are zero (resize() on a
  // reused vector would keep old contents in them).
  std::vector<uint8_t>().swap(storage_);
  storage_.resize((static_cast<size_t>(width) * height + 2 * kDescriptorGuard) * kDescriptorBytes + 64);
  const uintptr_t p = reinterpret_cast<uintptr_t>(storage_.data());
  data_ = storage_.data() + ((64 - (p % 64)) % 64) + static_cast<size_t>(kDescriptorGuard) * kDescriptorBytes;
}

DescriptorImage ComputeDescriptors(const cv::Mat& gray, int threads, double scale) {
  DescriptorImage desc;
  ComputeDescriptors(gray, desc, threads, scale);
  return desc;
}

void ComputeDescriptors(const cv::Mat& gray, DescriptorImage& desc, int threads, double scale) {
  if (gray.empty() || gray.type() != CV_8UC1) throw InputError("descriptor input", "needs a non-empty 8-bit grey image");
  const int w = gray.cols, h = gray.rows;
  // Sobel responses, saturate(128 + scale * response), on a frame padded by kPad so the
  // sampling pattern needs no bounds checks (image borders replicated).
  const int pw = w + 2 * kPad, ph = h + 2 * kPad;
  std::vector<uint8_t> du(static_cast<size_t>(pw) * ph), dv(static_cast<size_t>(pw) * ph);
  // Response -> byte table (3x3 Sobel responses lie in [-1020, 1020]).
  uint8_t lut[2041];
  for (int g = -1020; g <= 1020; ++g) lut[g + 1020] = static_cast<uint8_t>(std::clamp(static_cast<int>(std::lrint(128 + scale * g)), 0, 255));
  auto src_row = [&](int y) { return gray.ptr<uint8_t>(std::clamp(y, 0, h - 1)); };
  ParallelFor(ph, threads, [&](int begin, int end) {
    for (int py = begin; py < end; ++py) {
      const int y = std::clamp(py - kPad, 0, h - 1);
      const uint8_t *r0 = src_row(y - 1), *r1 = src_row(y), *r2 = src_row(y + 1);
      uint8_t* ou = &du[static_cast<size_t>(py) * pw + kPad];
      uint8_t* ov = &dv[static_cast<size_t>(py) * pw + kPad];
      auto pixel = [&](int x) {
        const int xl = x > 0 ? x - 1 : 0, xr = x < w - 1 ? x + 1 : w - 1;
        const int gx = (r0[xr] - r0[xl]) + 2 * (r1[xr] - r1[xl]) + (r2[xr] - r2[xl]);
        const int gy = (r2[xl] + 2 * r2[x] + r2[xr]) - (r0[xl] + 2 * r0[x] + r0[xr]);
        ou[x] = lut[gx + 1020];
        ov[x] = lut[gy + 1020];
      };
      int x = 0;
      pixel(x++);
#if defined(__SSE2__)
      // Interior pixels 8 at a time in 16-bit arithmetic (exact: |g| <= 1020); the table
      // lookup stays scalar.
      alignas(16) int16_t gxs[8], gys[8];
      const __m128i zero = _mm_setzero_si128();
      auto load = [&](const uint8_t* p) { return _mm_unpacklo_epi8(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(p)), zero); };
      for (; x + 9 <= w; x += 8) {
        const __m128i a0 = load(r0 + x - 1), b0 = load(r0 + x), c0 = load(r0 + x + 1);
        const __m128i a1 = load(r1 + x - 1), c1 = load(r1 + x + 1);
        const __m128i a2 = load(r2 + x - 1), b2 = load(r2 + x), c2 = load(r2 + x + 1);
        const __m128i d1 = _mm_sub_epi16(c1, a1);
        const __m128i gx = _mm_add_epi16(_mm_add_epi16(_mm_sub_epi16(c0, a0), _mm_add_epi16(d1, d1)), _mm_sub_epi16(c2, a2));
        const __m128i s2 = _mm_add_epi16(_mm_add_epi16(a2, c2), _mm_add_epi16(b2, b2));
        const __m128i s0 = _mm_add_epi16(_mm_add_epi16(a0, c0), _mm_add_epi16(b0, b0));
        _mm_store_si128(reinterpret_cast<__m128i*>(gxs), _mm_add_epi16(gx, _mm_set1_epi16(1020)));
        _mm_store_si128(reinterpret_cast<__m128i*>(gys), _mm_add_epi16(_mm_sub_epi16(s2, s0), _mm_set1_epi16(1020)));
        for (int k = 0; k < 8; ++k) ou[x + k] = lut[gxs[k]], ov[x + k] = lut[gys[k]];
      }
#endif
      for (; x < w; ++x) pixel(x);
      for (int k = 1; k <= kPad; ++k) {
        ou[-k] = ou[0], ou[w - 1 + k] = ou[w - 1];
        ov[-k] = ov[0], ov[w - 1 + k] = ov[w - 1];
      }
    }
  }, 8);
  desc.Resize(w, h);
  ParallelFor(h, threads, [&](int begin, int end) {
    ptrdiff_t off_u[9], off_v[7];
    for (int k = 0; k < 9; ++k) off_u[k] = static_cast<ptrdiff_t>(kDuPattern[k][1]) * pw + kDuPattern[k][0];
    for (int k = 0; k < 7; ++k) off_v[k] = static_cast<ptrdiff_t>(kDvPattern[k][1]) * pw + kDvPattern[k][0];
    for (int v = begin; v < end; ++v) {
      const uint8_t* cu = &du[static_cast<size_t>(v + kPad) * pw + kPad];
      const uint8_t* cv = &dv[static_cast<size_t>(v + kPad) * pw + kPad];
      int u = 0;
#if defined(__SSE2__)
      // 16 pixels at a time: row k of a 16x16 byte block is descriptor byte k of the 16
      // pixels (one unaligned load each); a transpose makes the rows descriptors.
      const uint8_t* srcs[16];
      for (int k = 0; k < 9; ++k) srcs[k] = cu + off_u[k];
      for (int k = 0; k < 7; ++k) srcs[9 + k] = cv + off_v[k];
      for (; u + 16 <= w; u += 16) {
        __m128i a[16], b[16], c[16], e[16];
        for (int k = 0; k < 16; ++k) a[k] = _mm_loadu_si128(reinterpret_cast<const __m128i*>(srcs[k] + u));
        for (int i = 0; i < 8; ++i) {
          b[2 * i] = _mm_unpacklo_epi8(a[2 * i], a[2 * i + 1]);      // pixels 0..7, rows 2i, 2i+1
          b[2 * i + 1] = _mm_unpackhi_epi8(a[2 * i], a[2 * i + 1]);  // pixels 8..15
        }
        for (int g = 0; g < 4; ++g) {  // rows 4g..4g+3, 4 pixels per vector
          c[4 * g + 0] = _mm_unpacklo_epi16(b[4 * g], b[4 * g + 2]);
          c[4 * g + 1] = _mm_unpackhi_epi16(b[4 * g], b[4 * g + 2]);
          c[4 * g + 2] = _mm_unpacklo_epi16(b[4 * g + 1], b[4 * g + 3]);
          c[4 * g + 3] = _mm_unpackhi_epi16(b[4 * g + 1], b[4 * g + 3]);
        }
        for (int hh = 0; hh < 2; ++hh)  // rows 8h..8h+7, 2 pixels per vector
          for (int q = 0; q < 4; ++q) {
            e[8 * hh + 2 * q] = _mm_unpacklo_epi32(c[8 * hh + q], c[8 * hh + 4 + q]);
            e[8 * hh + 2 * q + 1] = _mm_unpackhi_epi32(c[8 * hh + q], c[8 * hh + 4 + q]);
          }
        __m128i* d = reinterpret_cast<__m128i*>(desc.at(u, v));
        for (int q = 0; q < 8; ++q) {
          _mm_store_si128(d + 2 * q, _mm_unpacklo_epi64(e[q], e[8 + q]));
          _mm_store_si128(d + 2 * q + 1, _mm_unpackhi_epi64(e[q], e[8 + q]));
        }
      }
#endif
      uint8_t* d = desc.at(u, v);
      for (; u < w; ++u, d += kDescriptorBytes) {
        for (int k = 0; k < 9; ++k) d[k] = cu[u + off_u[k]];
        for (int k = 0; k < 7; ++k) d[9 + k] = cv[u + off_v[k]];
      }
    }
  }, 8);
}

}  // namespace vitrine::stereo
