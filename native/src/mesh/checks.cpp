#include "musclerig/mesh/checks.h"

#include <algorithm>
#include <map>
#include <numeric>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace musclerig::mesh {

EdgeReport edge_report(const int* F, int nf) {
  std::map<std::pair<int, int>, std::pair<int, int>> count;  // undirected edge -> (uses a->b, uses b->a)
  EdgeReport r;
  for (int f = 0; f < nf; ++f) {
    const int* t = F + 3 * f;
    if (t[0] == t[1] || t[1] == t[2] || t[0] == t[2]) ++r.degenerate_faces;
    for (int k = 0; k < 3; ++k) {
      const int a = t[k], b = t[(k + 1) % 3];
      auto& c = count[{std::min(a, b), std::max(a, b)}];
      (a < b ? c.first : c.second)++;
    }
  }
  r.edges = static_cast<int>(count.size());
  for (const auto& [e, c] : count) {
    const int uses = c.first + c.second;
    if (uses == 1) ++r.boundary;
    else if (uses > 2) ++r.non_manifold;
    else if (c.first != 1 || c.second != 1) ++r.inconsistent;
  }
  return r;
}

bool segment_crosses_triangle(const double* p, const double* q, const double* a, const double* b, const double* c) {
  const Eigen::Vector3d P(p[0], p[1], p[2]), Q(q[0], q[1], q[2]);
  const Eigen::Vector3d A(a[0], a[1], a[2]), B(b[0], b[1], b[2]), C(c[0], c[1], c[2]);
  const Eigen::Vector3d d = Q - P, e1 = B - A, e2 = C - A;
  const Eigen::Vector3d h = d.cross(e2);
  const double det = e1.dot(h);
  const double scale = e1.norm() * e2.norm() * d.norm();
  if (std::abs(det) <= 1e-12 * scale) return false;  // parallel (coplanar overlaps are not reported)
  const double inv = 1.0 / det;
  const Eigen::Vector3d s = P - A;
  const double u = s.dot(h) * inv;
  if (u < 0 || u > 1) return false;
  const Eigen::Vector3d qv = s.cross(e1);
  const double v = d.dot(qv) * inv;
  if (v < 0 || u + v > 1) return false;
  const double t = e2.dot(qv) * inv;
  return t >= 0 && t <= 1;
}

std::vector<std::pair<int, int>> self_intersections(const double* V, int nv, const int* F, int nf, int limit) {
  (void)nv;
  std::vector<std::pair<int, int>> out;
  std::vector<double> lo(3 * nf), hi(3 * nf);
  for (int f = 0; f < nf; ++f)
    for (int k = 0; k < 3; ++k) {
      double l = 1e300, h = -1e300;
      for (int c = 0; c < 3; ++c) {
        const double x = V[3 * F[3 * f + c] + k];
        l = std::min(l, x);
        h = std::max(h, x);
      }
      lo[3 * f + k] = l;
      hi[3 * f + k] = h;
    }
  std::vector<int> order(nf);
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](int a, int b) { return lo[3 * a] < lo[3 * b]; });
  const auto vtx = [&](int f, int c) { return V + 3 * F[3 * f + c]; };
  for (int i = 0; i < nf && static_cast<int>(out.size()) < limit; ++i) {
    const int a = order[i];
    for (int j = i + 1; j < nf; ++j) {
      const int b = order[j];
      if (lo[3 * b] > hi[3 * a]) break;
      if (lo[3 * b + 1] > hi[3 * a + 1] || lo[3 * a + 1] > hi[3 * b + 1] || lo[3 * b + 2] > hi[3 * a + 2] ||
          lo[3 * a + 2] > hi[3 * b + 2])
        continue;
      bool shared = false;
      for (int x = 0; x < 3; ++x)
        for (int y = 0; y < 3; ++y) shared = shared || F[3 * a + x] == F[3 * b + y];
      if (shared) continue;
      bool cut = false;
      for (int k = 0; k < 3 && !cut; ++k) {
        cut = segment_crosses_triangle(vtx(a, k), vtx(a, (k + 1) % 3), vtx(b, 0), vtx(b, 1), vtx(b, 2)) ||
              segment_crosses_triangle(vtx(b, k), vtx(b, (k + 1) % 3), vtx(a, 0), vtx(a, 1), vtx(a, 2));
      }
      if (cut) {
        out.emplace_back(std::min(a, b), std::max(a, b));
        if (static_cast<int>(out.size()) >= limit) break;
      }
    }
  }
  return out;
}

}  // namespace musclerig::mesh
