#include "musclerig/muscle/springs.h"

#include <cmath>

namespace musclerig::muscle {
namespace {

inline double dist(const double* x, int p, const double* m) {
  const double dx = x[3 * p] - m[0], dy = x[3 * p + 1] - m[1], dz = x[3 * p + 2] - m[2];
  return std::sqrt(dx * dx + dy * dy + dz * dz);
}

}  // namespace

void set_rest_lengths(SpringSet& s, const double* x) {
  for (int e = 0; e < s.size(); ++e) s.rest[e] = dist(x, s.i[e], x + 3 * s.j[e]);
}

void set_rest_lengths(AngularSpringSet& s, const double* x) {
  for (int e = 0; e < s.size(); ++e) {
    const int a = s.a[e], b = s.b[e];
    const double m[3] = {0.5 * (x[3 * a] + x[3 * b]), 0.5 * (x[3 * a + 1] + x[3 * b + 1]), 0.5 * (x[3 * a + 2] + x[3 * b + 2])};
    s.rest[e] = dist(x, s.c[e], m);
  }
}

void add_forces(const SpringSet& s, const double* x, double* f) {
  const int n = s.size();
  const int* I = s.i.data();
  const int* J = s.j.data();
  const double* K = s.k.data();
  const double* R = s.rest.data();
  for (int e = 0; e < n; ++e) {
    const int i = 3 * I[e], j = 3 * J[e];
    const double dx = x[i] - x[j], dy = x[i + 1] - x[j + 1], dz = x[i + 2] - x[j + 2];
    const double len2 = dx * dx + dy * dy + dz * dz;
    if (len2 < 1e-24) continue;
    const double len = std::sqrt(len2);
    const double c = -K[e] * (len - R[e]) / len;
    const double fx = c * dx, fy = c * dy, fz = c * dz;
    f[i] += fx;
    f[i + 1] += fy;
    f[i + 2] += fz;
    f[j] -= fx;
    f[j + 1] -= fy;
    f[j + 2] -= fz;
  }
}

void add_forces(const AngularSpringSet& s, const double* x, double* f) {
  const int n = s.size();
  for (int e = 0; e < n; ++e) {
    const int c = 3 * s.c[e], a = 3 * s.a[e], b = 3 * s.b[e];
    const double dx = x[c] - 0.5 * (x[a] + x[b]);
    const double dy = x[c + 1] - 0.5 * (x[a + 1] + x[b + 1]);
    const double dz = x[c + 2] - 0.5 * (x[a + 2] + x[b + 2]);
    const double len2 = dx * dx + dy * dy + dz * dz;
    if (len2 < 1e-24) continue;
    const double len = std::sqrt(len2);
    const double k = -s.k[e] * (len - s.rest[e]) / len;
    const double fx = k * dx, fy = k * dy, fz = k * dz;
    f[c] += fx;
    f[c + 1] += fy;
    f[c + 2] += fz;
    f[a] -= 0.5 * fx;
    f[a + 1] -= 0.5 * fy;
    f[a + 2] -= 0.5 * fz;
    f[b] -= 0.5 * fx;
    f[b + 1] -= 0.5 * fy;
    f[b + 2] -= 0.5 * fz;
  }
}

}  // namespace musclerig::muscle
