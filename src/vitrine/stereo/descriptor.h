#pragma once
// ELAS-style pixel descriptors: 16 bytes per pixel sampled from the horizontal and
// vertical 3x3 Sobel responses in a 5x5 neighbourhood (our own sampling pattern),
// compared with the sum of absolute differences (SAD). The SAD kernels are
// vectorised (SSE2 on every x86-64, AVX2 chosen at run time) with a scalar fallback.
#include <cstdint>
#include <vector>

#include <opencv2/core.hpp>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

namespace vitrine::stereo {

constexpr int kDescriptorBytes = 16;
// Zero-filled descriptors kept before the first and after the last pixel. Matching
// kernels load whole vectors of candidates at u +- d (d <= 1023, plus a vector's worth of
// overshoot) without clamping: out-of-row candidates read adjacent rows or these guards,
// inside the allocation, and are masked out afterwards. This keeps the inner loops free
// of bounds branches.
constexpr int kDescriptorGuard = 1024 + 64;

// SAD of two descriptors inlined for hot loops: SSE2 where the compiler targets it (every x86-64),
// else scalar. Integer SAD, so every kernel gives the same value.
inline int DescriptorSadInline(const uint8_t* a, const uint8_t* b) {
#if defined(__SSE2__)
  const __m128i s = _mm_sad_epu8(_mm_load_si128(reinterpret_cast<const __m128i*>(a)),
                                 _mm_load_si128(reinterpret_cast<const __m128i*>(b)));
  return _mm_cvtsi128_si32(s) + _mm_extract_epi16(s, 4);
#else
  int s = 0;
  for (int i = 0; i < kDescriptorBytes; ++i) s += a[i] > b[i] ? a[i] - b[i] : b[i] - a[i];
  return s;
#endif
}

// Descriptors of a whole image, row-major, 64-byte aligned; width() x height() entries,
// with kDescriptorGuard zero descriptors on both sides (at(u, v) may be formed for any
// u, v whose linear index lies within the guards).
class DescriptorImage {
 public:
  DescriptorImage() = default;
  int width() const { return width_; }
  int height() const { return height_; }
  bool empty() const { return width_ == 0; }
  const uint8_t* at(int u, int v) const { return data_ + (static_cast<std::ptrdiff_t>(v) * width_ + u) * kDescriptorBytes; }
  uint8_t* at(int u, int v) { return data_ + (static_cast<std::ptrdiff_t>(v) * width_ + u) * kDescriptorBytes; }
  // Texture measure: SAD of the descriptor against a flat patch (all bytes 128).
  int Texture(int u, int v) const {
    alignas(16) static constexpr uint8_t kFlat[kDescriptorBytes] = {128, 128, 128, 128, 128, 128, 128, 128,
                                                                    128, 128, 128, 128, 128, 128, 128, 128};
    return DescriptorSadInline(at(u, v), kFlat);
  }

  // Keeps the buffer when the size does not change (contents are then undefined).
  void Resize(int width, int height);

 private:
  std::vector<uint8_t> storage_;  // over-allocated for alignment and guards; never zero-filled twice
  uint8_t* data_ = nullptr;
  int width_ = 0, height_ = 0;
};

// Computes descriptors of an 8-bit single-channel image (rows in parallel). Each byte is
// saturate(128 + scale * sobel): a larger scale keeps weak texture, strong edges saturate.
DescriptorImage ComputeDescriptors(const cv::Mat& gray, int threads = 1, double scale = 0.5);
// The same into `out`, reusing its memory (for video streams).
void ComputeDescriptors(const cv::Mat& gray, DescriptorImage& out, int threads = 1, double scale = 0.5);

// SAD between two descriptors (honours SetSimdLevel; for tests and cold paths).
int DescriptorSad(const uint8_t* a, const uint8_t* b);



// SAD of `ref` against `count` consecutive descriptors starting at `first` and
// stepping `step` descriptors (+1 or -1) each time: out[i] = SAD(ref, first + i*step*16).
void DescriptorSadRun(const uint8_t* ref, const uint8_t* first, int step, int count, int32_t* out);

// Which SAD kernel is in use: "avx2", "sse2" or "scalar". SetSimdLevel forces a lower
// level (for tests comparing kernels); it returns the level actually set.
enum class SimdLevel { kScalar = 0, kSse2 = 1, kAvx2 = 2 };
SimdLevel ActiveSimdLevel();
SimdLevel SetSimdLevel(SimdLevel level);
const char* SimdLevelName(SimdLevel level);

}  // namespace vitrine::stereo
