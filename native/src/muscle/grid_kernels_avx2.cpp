// The AVX2 + FMA build of the grid kernels (compiled with -mavx2 -mfma on x86-64; see CMakeLists).
#include "grid_kernels_isa.h"

#if defined(__AVX2__) && defined(__FMA__)
#include <immintrin.h>

namespace musclerig::muscle {
namespace avx2_isa {

struct Pack {
  using V = __m256;
  static constexpr int W = 8;
  static constexpr const char* isa = "avx2";
  static V load(const float* p) { return _mm256_loadu_ps(p); }
  static void store(float* p, V v) { _mm256_storeu_ps(p, v); }
  static V set(float x) { return _mm256_set1_ps(x); }
  static V rsqrt(V x) {  // 12-bit estimate and one Newton step: 22 bits
    const V y = _mm256_rsqrt_ps(x);
    const V hx = _mm256_mul_ps(_mm256_set1_ps(0.5f), x);
    return _mm256_mul_ps(y, _mm256_fnmadd_ps(_mm256_mul_ps(hx, y), y, _mm256_set1_ps(1.5f)));
  }
  static V at_least(V x, float t) { return _mm256_max_ps(_mm256_set1_ps(t), x); }  // NaN in x stays NaN
  static float ssqrt(float x) { return _mm_cvtss_f32(_mm_sqrt_ss(_mm_set_ss(x))); }
};

#include "grid_kernels_impl.h"

}  // namespace avx2_isa

namespace detail {
const GridKernels* avx2_grid_table() {
  static const GridKernels k = avx2_isa::table();
  return &k;
}
}  // namespace detail
}  // namespace musclerig::muscle

#else
namespace musclerig::muscle::detail {
const GridKernels* avx2_grid_table() { return nullptr; }
}  // namespace musclerig::muscle::detail
#endif
