// The AVX-512 build of the grid kernels (compiled with -mavx512f -mavx512vl -mfma on x86-64).
#include "grid_kernels_isa.h"

#if defined(__AVX512F__) && defined(__FMA__)
#include <immintrin.h>

// GCC 12 reports its own _mm512_set1_ps as maybe-uninitialized.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"

namespace musclerig::muscle {
namespace avx512_isa {

struct Pack {
  using V = __m512;
  static constexpr int W = 16;
  static constexpr const char* isa = "avx512";
  static V load(const float* p) { return _mm512_loadu_ps(p); }
  static void store(float* p, V v) { _mm512_storeu_ps(p, v); }
  static V set(float x) { return _mm512_set1_ps(x); }
  static V rsqrt(V x) {  // 14-bit estimate and one Newton step: full float precision
    const V y = _mm512_rsqrt14_ps(x);
    const V hx = _mm512_mul_ps(_mm512_set1_ps(0.5f), x);
    return _mm512_mul_ps(y, _mm512_fnmadd_ps(_mm512_mul_ps(hx, y), y, _mm512_set1_ps(1.5f)));
  }
  static V at_least(V x, float t) { return _mm512_max_ps(_mm512_set1_ps(t), x); }
  static float ssqrt(float x) { return _mm_cvtss_f32(_mm_sqrt_ss(_mm_set_ss(x))); }
};

#include "grid_kernels_impl.h"

}  // namespace avx512_isa

namespace detail {
const GridKernels* avx512_grid_table() {
  static const GridKernels k = avx512_isa::table();
  return &k;
}
}  // namespace detail
}  // namespace musclerig::muscle

#else
namespace musclerig::muscle::detail {
const GridKernels* avx512_grid_table() { return nullptr; }
}  // namespace musclerig::muscle::detail
#endif
