#pragma once
// Four-lane float/int vectors through GCC/Clang vector extensions (SSE2 on x86-64, NEON
// on arm64, plain code elsewhere), for the per-pixel and per-voxel kernels: a point is
// one register (x, y, z, 1), a colour (r, g, b, 0).
#include <algorithm>
#include <cstdint>
#include <cstring>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

namespace vitrine::cloud::simd {

using F4 = float __attribute__((vector_size(16)));
using I4 = std::int32_t __attribute__((vector_size(16)));

// True when every lane of a comparison result is set.
inline bool AllSet(I4 m) {
#if defined(__SSE2__)
  return _mm_movemask_epi8(reinterpret_cast<__m128i>(m)) == 0xFFFF;
#else
  return (m[0] & m[1] & m[2] & m[3]) == -1;
#endif
}
// Bit k set when lane k of a comparison result is set.
inline int LaneBits(I4 m) {
#if defined(__SSE2__)
  return _mm_movemask_ps(reinterpret_cast<__m128>(m));
#else
  return (m[0] & 1) | (m[1] & 2) | (m[2] & 4) | (m[3] & 8);
#endif
}
inline I4 FloorI4(F4 v) {  // for |v| < 2^31
  const I4 i = __builtin_convertvector(v, I4);
  return i + (__builtin_convertvector(i, F4) > v);  // (a true comparison lane is -1)
}
inline F4 Max(F4 a, F4 b) { return a > b ? a : b; }
inline F4 Min(F4 a, F4 b) { return a < b ? a : b; }
inline float LaneMax(F4 a) { return std::max(std::max(a[0], a[1]), std::max(a[2], a[3])); }
inline float LaneMin(F4 a) { return std::min(std::min(a[0], a[1]), std::min(a[2], a[3])); }
// (r, g, b, 0) from a BGR(A) pixel; reads 4 bytes, so for BGR the byte after the pixel
// must be readable (not past the end of the image).
inline F4 BgrxToRgb0(const std::uint8_t* px) {
#if defined(__SSE2__)
  std::int32_t word;
  std::memcpy(&word, px, 4);
  const __m128i zero = _mm_setzero_si128();
  const __m128i lanes = _mm_unpacklo_epi16(_mm_unpacklo_epi8(_mm_cvtsi32_si128(word), zero), zero);  // b, g, r, x
  const __m128 bgrx = _mm_cvtepi32_ps(lanes);
  const __m128 rgb = _mm_shuffle_ps(bgrx, bgrx, _MM_SHUFFLE(3, 0, 1, 2));  // r, g, b, x
  return reinterpret_cast<F4>(_mm_and_ps(rgb, _mm_castsi128_ps(_mm_setr_epi32(-1, -1, -1, 0))));
#else
  return F4{static_cast<float>(px[2]), static_cast<float>(px[1]), static_cast<float>(px[0]), 0.0f};
#endif
}
inline F4 Select(I4 mask, F4 v) { return reinterpret_cast<F4>(reinterpret_cast<I4>(v) & mask); }  // v where mask, else 0

}  // namespace vitrine::cloud::simd
