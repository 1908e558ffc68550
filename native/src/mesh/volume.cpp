#include "musclerig/mesh/volume.h"

#include <algorithm>
#include <cmath>

namespace musclerig::mesh {

double surface_volume(const mesh::Faces& F, const double* x) {
  double v = 0.0;
  for (Eigen::Index f = 0; f < F.rows(); ++f) {
    const double* a = x + 3 * F(f, 0);
    const double* b = x + 3 * F(f, 1);
    const double* c = x + 3 * F(f, 2);
    v += a[0] * (b[1] * c[2] - b[2] * c[1]) + a[1] * (b[2] * c[0] - b[0] * c[2]) + a[2] * (b[0] * c[1] - b[1] * c[0]);
  }
  return v / 6.0;
}

double project_volume(const mesh::Faces& F, const std::vector<unsigned char>& free, double target, double tolerance,
                      int iterations, double* x, std::vector<double>& grad) {
  const size_t n = free.size();
  double err = 0.0;
  for (int it = 0; it <= iterations; ++it) {
    const double v = surface_volume(F, x);
    err = std::abs(v - target) / std::max(std::abs(target), 1e-300);
    if (err <= tolerance || it == iterations) break;
    std::fill(grad.begin(), grad.begin() + 3 * n, 0.0);
    for (Eigen::Index f = 0; f < F.rows(); ++f) {
      const int ia = F(f, 0), ib = F(f, 1), ic = F(f, 2);
      const double* a = x + 3 * ia;
      const double* b = x + 3 * ib;
      const double* c = x + 3 * ic;
      // d/da of a . (b x c) / 6 is (b x c) / 6, and cyclically.
      const double bc[3] = {b[1] * c[2] - b[2] * c[1], b[2] * c[0] - b[0] * c[2], b[0] * c[1] - b[1] * c[0]};
      const double ca[3] = {c[1] * a[2] - c[2] * a[1], c[2] * a[0] - c[0] * a[2], c[0] * a[1] - c[1] * a[0]};
      const double ab[3] = {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
      for (int k = 0; k < 3; ++k) {
        grad[3 * ia + k] += bc[k] / 6.0;
        grad[3 * ib + k] += ca[k] / 6.0;
        grad[3 * ic + k] += ab[k] / 6.0;
      }
    }
    double g2 = 0.0;
    for (size_t i = 0; i < n; ++i)
      if (free[i]) g2 += grad[3 * i] * grad[3 * i] + grad[3 * i + 1] * grad[3 * i + 1] + grad[3 * i + 2] * grad[3 * i + 2];
    if (!(g2 > 0)) break;
    const double lambda = (target - v) / g2;
    for (size_t i = 0; i < n; ++i)
      if (free[i])
        for (int k = 0; k < 3; ++k) x[3 * i + k] += lambda * grad[3 * i + k];
  }
  return err;
}

}  // namespace musclerig::mesh
