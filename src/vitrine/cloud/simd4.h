#pragma once
// Four-lane float/int vectors through GCC/Clang vector extensions (SSE2 on x86-64, NEON
// on arm64, plain code elsewhere), for the per-pixel and per-voxel kernels: a point is
// one register (x, y, z, 1), a colour (r, g, b, 0).
#include <algorithm>
#include <cstdint>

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
inline F4 Select(I4 mask, F4 v) { return reinterpret_cast<F4>(reinterpret_cast<I4>(v) & mask); }  // v where mask, else 0

}  // namespace vitrine::cloud::simd
