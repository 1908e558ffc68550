// The portable build of the grid kernels (four lanes), and the choice of the widest build the CPU runs.
#include <cmath>
#include <cstdlib>
#include <cstring>

#include "grid_kernels_isa.h"

namespace musclerig::muscle {
namespace generic_isa {

// Four lanes through the compiler's vector extension: SSE2 on any x86-64, NEON on ARM.
struct Pack {
  typedef float V __attribute__((vector_size(16)));
  static constexpr int W = 4;
  static constexpr const char* isa = "generic";
  static V load(const float* p) {
    V v;
    std::memcpy(&v, p, sizeof v);
    return v;
  }
  static void store(float* p, V v) { std::memcpy(p, &v, sizeof v); }
  static V set(float x) { return V{x, x, x, x}; }
  static V rsqrt(V x) {
    V r;
    for (int i = 0; i < W; ++i) r[i] = 1.0f / std::sqrt(x[i]);
    return r;
  }
  static V at_least(V x, float t) {
    V r;
    for (int i = 0; i < W; ++i) r[i] = x[i] >= t || x[i] != x[i] ? x[i] : t;  // NaN stays NaN
    return r;
  }
  static float ssqrt(float x) { return std::sqrt(x); }
};

#include "grid_kernels_impl.h"

}  // namespace generic_isa

const GridKernels& generic_grid_kernels() {
  static const GridKernels k = generic_isa::table();
  return k;
}

const GridKernels* avx2_grid_kernels() {
#if defined(__GNUC__) && (defined(__x86_64__) || defined(__i386__))
  if (__builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma")) return detail::avx2_grid_table();
#endif
  return nullptr;
}

const GridKernels* avx512_grid_kernels() {
#if defined(__GNUC__) && (defined(__x86_64__) || defined(__i386__))
  if (__builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512vl") && __builtin_cpu_supports("fma"))
    return detail::avx512_grid_table();
#endif
  return nullptr;
}

const GridKernels& best_grid_kernels() {
  // MUSCLERIG_SIMD=generic|avx2|avx512 narrows the choice (to compare builds on one machine).
  static const GridKernels* best = [] {
    const char* want = std::getenv("MUSCLERIG_SIMD");
    const auto allowed = [&](const char* isa) { return !want || !*want || std::strcmp(want, isa) == 0; };
    if (allowed("avx512"))
      if (const GridKernels* k = avx512_grid_kernels()) return k;
    if (allowed("avx2"))
      if (const GridKernels* k = avx2_grid_kernels()) return k;
    return &generic_grid_kernels();
  }();
  return *best;
}

}  // namespace musclerig::muscle
