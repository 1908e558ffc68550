#include "musclerig/muscle/binding.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Geometry>

namespace musclerig::muscle {
namespace {

// Closest point on triangle abc to p, as barycentric coordinates (Ericson, Real-Time Collision Detection).
Eigen::Vector3d closest_bary(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                             const Eigen::Vector3d& c) {
  const Eigen::Vector3d ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) return {1, 0, 0};
  const Eigen::Vector3d bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) return {0, 1, 0};
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) {
    const double v = d1 / (d1 - d3);
    return {1 - v, v, 0};
  }
  const Eigen::Vector3d cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) return {0, 0, 1};
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) {
    const double w = d2 / (d2 - d6);
    return {1 - w, 0, w};
  }
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
    const double w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
    return {0, 1 - w, w};
  }
  const double denom = 1.0 / (va + vb + vc);
  const double v = vb * denom, w = vc * denom;
  return {1 - v - w, v, w};
}

// The triangle's frame: unit edge ab, normal x edge, unit normal. Degenerate triangles give axes.
void tri_frame(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c, Eigen::Vector3d& t,
               Eigen::Vector3d& s, Eigen::Vector3d& n) {
  const Eigen::Vector3d e = b - a;
  Eigen::Vector3d nn = e.cross(c - a);
  const double el = e.norm(), nl = nn.norm();
  if (el < 1e-12 || nl < 1e-12 * el * el) {
    t = Eigen::Vector3d::UnitX();
    s = Eigen::Vector3d::UnitY();
    n = Eigen::Vector3d::UnitZ();
    return;
  }
  t = e / el;
  n = nn / nl;
  s = n.cross(t);
}

Eigen::Vector3d corner(const double* nodes, int i) { return {nodes[3 * i], nodes[3 * i + 1], nodes[3 * i + 2]}; }

}  // namespace

SurfaceBinding bind_surface(const mesh::Vertices& G, const mesh::Faces& F, const mesh::Vertices& H) {
  SurfaceBinding b;
  b.vertex_count = static_cast<int>(H.rows());
  b.grid_nodes = static_cast<int>(G.rows());
  b.bary.resize(3 * H.rows());
  b.offset.resize(3 * H.rows());
  b.corners.resize(3 * H.rows());
  for (Eigen::Index v = 0; v < H.rows(); ++v) {
    const Eigen::Vector3d p = H.row(v);
    double best = 1e300;
    int best_f = 0;
    for (Eigen::Index f = 0; f < F.rows(); ++f) {
      const Eigen::Vector3d a = G.row(F(f, 0)), bb = G.row(F(f, 1)), c = G.row(F(f, 2));
      const Eigen::Vector3d w = closest_bary(p, a, bb, c);
      const double d = (w[0] * a + w[1] * bb + w[2] * c - p).squaredNorm();
      if (d < best) {
        best = d;
        best_f = static_cast<int>(f);
        for (int k = 0; k < 3; ++k) b.bary[3 * v + k] = w[k];
      }
    }
    const int f = best_f;
    for (int k = 0; k < 3; ++k) b.corners[3 * v + k] = F(f, k);
    const Eigen::Vector3d a = G.row(F(f, 0)), bb = G.row(F(f, 1)), c = G.row(F(f, 2));
    const Eigen::Vector3d q = b.bary[3 * v] * a + b.bary[3 * v + 1] * bb + b.bary[3 * v + 2] * c;
    Eigen::Vector3d t, s, n;
    tri_frame(a, bb, c, t, s, n);
    const Eigen::Vector3d d = p - q;
    b.offset[3 * v] = d.dot(t);
    b.offset[3 * v + 1] = d.dot(s);
    b.offset[3 * v + 2] = d.dot(n);
  }
  return b;
}

void deform_surface(const SurfaceBinding& b, const double* nodes, float* out, const double* affine) {
  for (int v = 0; v < b.vertex_count; ++v) {
    const int* f = &b.corners[3 * v];
    const Eigen::Vector3d a = corner(nodes, f[0]), bb = corner(nodes, f[1]), c = corner(nodes, f[2]);
    Eigen::Vector3d t, s, n;
    tri_frame(a, bb, c, t, s, n);
    const double* w = &b.bary[3 * v];
    const double* o = &b.offset[3 * v];
    const Eigen::Vector3d p = w[0] * a + w[1] * bb + w[2] * c + o[0] * t + o[1] * s + o[2] * n;
    for (int k = 0; k < 3; ++k) {
      const double q = affine ? affine[4 * k] * p[0] + affine[4 * k + 1] * p[1] + affine[4 * k + 2] * p[2] + affine[4 * k + 3]
                              : p[k];
      out[3 * v + k] = static_cast<float>(q);
    }
  }
}

}  // namespace musclerig::muscle
