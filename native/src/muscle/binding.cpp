#include "musclerig/muscle/binding.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include <Eigen/Geometry>

#include "musclerig/core/errors.h"

namespace musclerig::muscle {
namespace {

using V3 = Eigen::Vector3d;

// The per-vertex frame is inlined into the deform loop, its rare fallback kept out of it.
#if defined(__GNUC__) || defined(__clang__)
#define MUSCLERIG_HOT_INLINE inline __attribute__((always_inline))
#define MUSCLERIG_COLD __attribute__((noinline))
#else
#define MUSCLERIG_HOT_INLINE inline
#define MUSCLERIG_COLD
#endif

V3 node_at(const double* nodes, int i) { return {nodes[3 * i], nodes[3 * i + 1], nodes[3 * i + 2]}; }

// The quad's own frame at (u, v): N along P_u x P_v, T along P_v, B = N x T. It chooses between
// equally close quads, and stands in where the smooth frame below degenerates.
MUSCLERIG_COLD void flat_frame(const V3& a, const V3& b, const V3& c, const V3& d, double u, double v, V3& T, V3& B,
                               V3& N) {
  const double u1 = 1.0 - u, v1 = 1.0 - v;
  const V3 Pu = v1 * (b - a) + v * (d - c);  // around the axis
  const V3 Pv = u1 * (c - a) + u * (d - b);  // along it
  const V3 n = Pu.cross(Pv);
  const double n2 = n.squaredNorm(), pv2 = Pv.squaredNorm();
  if (n2 > 1e-24 * Pu.squaredNorm() * pv2) {  // the usual case (P_v is perpendicular to N)
    N = n * (1.0 / std::sqrt(n2));
    T = Pv * (1.0 / std::sqrt(pv2));
    B = N.cross(T);
    return;
  }
  // A cap's apex (P_u vanishes there) or a degenerate spot: the quad's mean normal, which for a cap
  // is its plane's, and P_v made perpendicular to it.
  const V3 m = (d - a).cross(c - b);
  const double m2 = m.squaredNorm();
  if (!(m2 > 0.0)) {  // every corner in one place, or on one line
    N = V3::UnitZ();
    T = V3::UnitX();
    B = V3::UnitY();
    return;
  }
  N = m * (1.0 / std::sqrt(m2));
  V3 t = Pv - Pv.dot(N) * N;
  double t2 = t.squaredNorm();
  if (!(t2 > 1e-24 * pv2) || !(t2 > 0.0)) {  // P_v vanishes or is along the normal
    t = (c - a) + (d - b);
    t -= t.dot(N) * N;
    t2 = t.squaredNorm();
    if (!(t2 > 0.0)) {
      t = std::abs(N.x()) < 0.9 ? V3::UnitX() : V3::UnitY();
      t -= t.dot(N) * N;
      t2 = t.squaredNorm();
    }
  }
  T = t * (1.0 / std::sqrt(t2));
  B = N.cross(T);
}

// Each node's unit normal n and unit tangent t along the axis, from its neighbours: t along
// (next row - previous row), n along (next ray - previous ray) x t; at an extremity, n along the sum
// of its fan's normals (t unused). nt [6*grid_nodes]: n then t, node by node. Reflecting the grid
// and reversing its rays reflects every n and t.
void node_frames(int S, int Pn, const double* x, double* nt) {
  auto put = [&](int i, const V3& n, const V3& t) {
    const double n2 = n.squaredNorm(), t2 = t.squaredNorm();
    const V3 un = n2 > 0.0 ? V3(n * (1.0 / std::sqrt(n2))) : V3::Zero();
    const V3 ut = t2 > 0.0 ? V3(t * (1.0 / std::sqrt(t2))) : V3::Zero();
    for (int k = 0; k < 3; ++k) nt[6 * i + k] = un[k], nt[6 * i + 3 + k] = ut[k];
  };
  MuscleGrid g;
  g.slices = S;
  g.points = Pn;
  const V3 o = node_at(x, 0), e = node_at(x, g.last());
  V3 no = V3::Zero(), ne = V3::Zero();
  for (int k = 0; k < Pn; ++k) {
    no += (node_at(x, g.node(0, k + 1)) - o).cross(node_at(x, g.node(0, k)) - o);
    ne += (node_at(x, g.node(S - 1, k)) - e).cross(node_at(x, g.node(S - 1, k + 1)) - e);
  }
  put(0, no, V3::Zero());
  put(g.last(), ne, V3::Zero());
  for (int s = 0; s < S; ++s)
    for (int k = 0; k < Pn; ++k) {
      const V3 along = node_at(x, s + 1 < S ? g.node(s + 1, k) : g.last()) - node_at(x, s > 0 ? g.node(s - 1, k) : 0);
      const V3 around = node_at(x, g.node(s, k + 1)) - node_at(x, g.node(s, k - 1));
      put(g.node(s, k), around.cross(along), along);
    }
}

// A point of the grid's surface and its frame: P, then the unit vectors T, B, N (mm; unit).
struct Frame {
  double P[3], T[3], B[3], N[3];
};

MUSCLERIG_COLD void flat_frame_into(const double* x, const int* f, double u, double v, Frame& F) {
  V3 T, B, N;
  flat_frame(node_at(x, f[0]), node_at(x, f[1]), node_at(x, f[2]), node_at(x, f[3]), u, v, T, B, N);
  for (int k = 0; k < 3; ++k) F.T[k] = T[k], F.B[k] = B[k], F.N[k] = N[k];
}

// The point P and frame (T, B, N) at (u, v) on quad f (its four node indices, binding.h) of the
// grid with nodes x and node frames nt: N and T interpolated bilinearly from the corners' n and t
// (a cap's apex corners take the tangents of its ring corners), B = N x T normalized, T = B x N.
// Neighbouring quads agree along their shared edges and nodes. Bind and deform both go through
// here, so that the rest shape is reproduced to rounding. Plain scalars: this is the deform loop.
MUSCLERIG_HOT_INLINE void smooth_frame(const double* x, const double* nt, const int* f, double u, double v, Frame& F) {
  const double u1 = 1.0 - u, v1 = 1.0 - v;
  const double w0 = u1 * v1, w1 = u * v1, w2 = u1 * v, w3 = u * v;
  const double *x0 = x + 3 * f[0], *x1 = x + 3 * f[1], *x2 = x + 3 * f[2], *x3 = x + 3 * f[3];
  const double *n0 = nt + 6 * f[0], *n1 = nt + 6 * f[1], *n2 = nt + 6 * f[2], *n3 = nt + 6 * f[3];
  const bool lo = f[0] == f[1], hi = f[2] == f[3];
  const double* t0 = nt + 6 * (lo ? f[2] : f[0]) + 3;
  const double* t1 = nt + 6 * (lo ? f[3] : f[1]) + 3;
  const double* t2 = nt + 6 * (hi ? f[0] : f[2]) + 3;
  const double* t3 = nt + 6 * (hi ? f[1] : f[3]) + 3;
  double Nr[3], Tr[3];
  for (int k = 0; k < 3; ++k) {
    F.P[k] = w0 * x0[k] + w1 * x1[k] + w2 * x2[k] + w3 * x3[k];
    Nr[k] = w0 * n0[k] + w1 * n1[k] + w2 * n2[k] + w3 * n3[k];
    Tr[k] = w0 * t0[k] + w1 * t1[k] + w2 * t2[k] + w3 * t3[k];
  }
  const double Br[3] = {Nr[1] * Tr[2] - Nr[2] * Tr[1], Nr[2] * Tr[0] - Nr[0] * Tr[2], Nr[0] * Tr[1] - Nr[1] * Tr[0]};
  const double nn = Nr[0] * Nr[0] + Nr[1] * Nr[1] + Nr[2] * Nr[2];
  const double bb = Br[0] * Br[0] + Br[1] * Br[1] + Br[2] * Br[2];
  const double tt = Tr[0] * Tr[0] + Tr[1] * Tr[1] + Tr[2] * Tr[2];
  if (!(bb > 1e-20 * nn * tt && nn > 0.0)) {  // the normal and the tangent (nearly) along each other
    flat_frame_into(x, f, u, v, F);
    return;
  }
  const double in = 1.0 / std::sqrt(nn), ib = 1.0 / std::sqrt(bb);
  for (int k = 0; k < 3; ++k) F.N[k] = Nr[k] * in, F.B[k] = Br[k] * ib;
  F.T[0] = F.B[1] * F.N[2] - F.B[2] * F.N[1];
  F.T[1] = F.B[2] * F.N[0] - F.B[0] * F.N[2];
  F.T[2] = F.B[0] * F.N[1] - F.B[1] * F.N[0];
}

inline V3 quad_point(const V3& a, const V3& b, const V3& c, const V3& d, double u, double v) {
  const double u1 = 1.0 - u, v1 = 1.0 - v;
  return (u1 * v1) * a + (u * v1) * b + (u1 * v) * c + (u * v) * d;
}

// Closest point on triangle abc to p, as barycentric coordinates (Ericson, Real-Time Collision Detection).
V3 closest_bary(const V3& p, const V3& a, const V3& b, const V3& c) {
  const V3 ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) return {1, 0, 0};
  const V3 bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) return {0, 1, 0};
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) {
    const double v = d1 / (d1 - d3);
    return {1 - v, v, 0};
  }
  const V3 cp = p - c;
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

// The parameter in [0, 1] of the closest point to p on segment ab (1/2 when it is a point).
double closest_on_segment(const V3& p, const V3& a, const V3& b) {
  const V3 e = b - a;
  const double l2 = e.squaredNorm();
  if (!(l2 > 0.0)) return 0.5;
  return std::clamp((p - a).dot(e) / l2, 0.0, 1.0);
}

struct QuadHit {
  double u = 0.5, v = 0.5;
  double d2 = std::numeric_limits<double>::infinity();  // squared distance of P(u, v) to the vertex
};

void consider(QuadHit& best, const V3& p, const V3& a, const V3& b, const V3& c, const V3& d, double u, double v) {
  const double d2 = (quad_point(a, b, c, d, u, v) - p).squaredNorm();
  if (d2 < best.d2) best = {u, v, d2};
}

// The closest point to p on quad abcd's bilinear surface. A cap (a == b or c == d) is a flat
// triangle; elsewhere the minimum is on an edge or at an interior stationary point (Newton's
// method from the better of the quad's two triangles). Worked relative to corner a, so that a
// muscle far from the origin is bound as precisely as one near it.
QuadHit closest_on_quad(const V3& p_world, int ia, int ib, int ic, int id, const V3& a_world, const V3& b_world,
                        const V3& c_world, const V3& d_world) {
  const V3 p = p_world - a_world, a = V3::Zero(), b = b_world - a_world, c = c_world - a_world, d = d_world - a_world;
  QuadHit best;
  if (ia == ib) {  // origin cap: the apex a, then c, d
    const V3 w = closest_bary(p, a, c, d);
    const double v = w[1] + w[2];
    consider(best, p, a, b, c, d, v > 0.0 ? w[2] / v : 0.5, v);
    return best;
  }
  if (ic == id) {  // insertion cap: a, b, then the apex c
    const V3 w = closest_bary(p, a, b, c);
    const double s = w[0] + w[1];
    consider(best, p, a, b, c, d, s > 0.0 ? w[1] / s : 0.5, w[2]);
    return best;
  }
  consider(best, p, a, b, c, d, closest_on_segment(p, a, b), 0.0);
  consider(best, p, a, b, c, d, closest_on_segment(p, c, d), 1.0);
  consider(best, p, a, b, c, d, 0.0, closest_on_segment(p, a, c));
  consider(best, p, a, b, c, d, 1.0, closest_on_segment(p, b, d));
  // An interior stationary point of |P(u, v) - p|^2.
  const V3 w1 = closest_bary(p, a, b, d), w2 = closest_bary(p, a, d, c);
  const V3 q1 = w1[0] * a + w1[1] * b + w1[2] * d, q2 = w2[0] * a + w2[1] * d + w2[2] * c;
  double u, v;
  if ((q1 - p).squaredNorm() <= (q2 - p).squaredNorm())
    u = w1[1] + w1[2], v = w1[2];
  else
    u = w2[1], v = w2[1] + w2[2];
  const V3 Puv = a - b - c + d;
  double step = 1.0;
  for (int it = 0; it < 50 && step > 1e-15; ++it) {
    const V3 r = quad_point(a, b, c, d, u, v) - p;
    const V3 Pu = (1.0 - v) * (b - a) + v * (d - c), Pv = (1.0 - u) * (c - a) + u * (d - b);
    const double g0 = Pu.dot(r), g1 = Pv.dot(r);
    const double h00 = Pu.squaredNorm(), h11 = Pv.squaredNorm();
    double h01 = Pu.dot(Pv) + r.dot(Puv);
    double det = h00 * h11 - h01 * h01;
    if (!(det > 1e-12 * h00 * h11)) {  // not convex here: Gauss-Newton
      h01 = Pu.dot(Pv);
      det = h00 * h11 - h01 * h01;
      if (!(det > 1e-12 * h00 * h11)) break;
    }
    const double du = -(h11 * g0 - h01 * g1) / det, dv = -(h00 * g1 - h01 * g0) / det;
    u += du;
    v += dv;
    step = std::abs(du) + std::abs(dv);
    if (!(u > -0.5 && u < 1.5 && v > -0.5 && v < 1.5)) break;
  }
  // Converged (the last steps are rounding) inside the quad: a candidate like the edges' points.
  if (step < 1e-9 && u > -1e-9 && u < 1.0 + 1e-9 && v > -1e-9 && v < 1.0 + 1e-9)
    consider(best, p, a, b, c, d, std::clamp(u, 0.0, 1.0), std::clamp(v, 0.0, 1.0));
  return best;
}

}  // namespace

SurfaceBinding bind_surface(const MuscleGrid& g, const mesh::Vertices& H) {
  if (g.slices < 1 || g.points < 3)
    throw ValidationError("bind_surface: a grid needs at least 1 slice and 3 points, this one has " +
                          std::to_string(g.slices) + " and " + std::to_string(g.points));
  if (g.nodes.rows() != g.node_count())
    throw ValidationError("bind_surface: a grid of " + std::to_string(g.slices) + " slices x " +
                          std::to_string(g.points) + " points has " + std::to_string(g.node_count()) +
                          " nodes, this one " + std::to_string(g.nodes.rows()));
  if (!g.nodes.allFinite()) throw ValidationError("bind_surface: the grid has a node that is not finite");
  for (Eigen::Index v = 0; v < H.rows(); ++v)
    if (!H.row(v).allFinite())
      throw ValidationError("bind_surface: vertex " + std::to_string(v) + " is not finite");

  // The quads, band by band (binding.h), with bounding spheres for a lower bound on distance.
  const int S = g.slices, Pn = g.points, nq = (S + 1) * Pn;
  std::vector<int> quad(4 * nq);
  for (int j = 0; j <= S; ++j)
    for (int k = 0; k < Pn; ++k) {
      int* q = &quad[4 * (j * Pn + k)];
      q[0] = j == 0 ? 0 : g.node(j - 1, k);
      q[1] = j == 0 ? 0 : g.node(j - 1, k + 1);
      q[2] = j == S ? g.last() : g.node(j, k);
      q[3] = j == S ? g.last() : g.node(j, k + 1);
    }
  const double* X = g.nodes.data();
  std::vector<V3> centre(nq);
  std::vector<double> radius(nq);
  for (int f = 0; f < nq; ++f) {
    const int* q = &quad[4 * f];
    centre[f] = 0.25 * (node_at(X, q[0]) + node_at(X, q[1]) + node_at(X, q[2]) + node_at(X, q[3]));
    double r = 0.0;
    for (int i = 0; i < 4; ++i) r = std::max(r, (node_at(X, q[i]) - centre[f]).norm());
    radius[f] = r;
  }
  // Distances within `tol` of the least count as equal (rounding apart, a vertex beyond a ridge is
  // equally far from both quads along it).
  const double tol = 1e-9 * (g.nodes.colwise().maxCoeff() - g.nodes.colwise().minCoeff()).norm();

  std::vector<double> nt(6 * g.node_count());
  node_frames(S, Pn, X, nt.data());

  SurfaceBinding b;
  b.vertex_count = static_cast<int>(H.rows());
  b.grid_nodes = g.node_count();
  b.slices = S;
  b.points = Pn;
  b.corners.resize(4 * H.rows());
  b.uv.resize(2 * H.rows());
  b.offset.resize(3 * H.rows());
  std::vector<double> lower(nq);
  struct Candidate {
    int quad;
    QuadHit hit;
    double dist;
  };
  std::vector<Candidate> near;
  for (Eigen::Index vi = 0; vi < H.rows(); ++vi) {
    const V3 p = H.row(vi);
    int first = 0;
    for (int f = 0; f < nq; ++f) {
      lower[f] = (p - centre[f]).norm() - radius[f];
      if (lower[f] < lower[first]) first = f;
    }
    near.clear();
    double least = std::numeric_limits<double>::infinity();
    auto evaluate = [&](int f) {
      const int* q = &quad[4 * f];
      const QuadHit h = closest_on_quad(p, q[0], q[1], q[2], q[3], node_at(X, q[0]), node_at(X, q[1]),
                                        node_at(X, q[2]), node_at(X, q[3]));
      const double dist = std::sqrt(h.d2);
      least = std::min(least, dist);
      near.push_back({f, h, dist});
    };
    evaluate(first);
    for (int f = 0; f < nq; ++f)
      if (f != first && lower[f] <= least + tol) evaluate(f);
    // Of the closest quads, the one whose own normal points most nearly at the vertex: where they
    // meet at an extremity node, their smooth frames share N but not T and B.
    int chosen = -1;
    double best_align = -2.0, best_dist = 0.0;
    V3 P, T, B, N;
    for (const Candidate& c : near) {
      if (c.dist > least + tol) continue;
      const int* q = &quad[4 * c.quad];
      const V3 qa = node_at(X, q[0]), qb = node_at(X, q[1]), qc = node_at(X, q[2]), qd = node_at(X, q[3]);
      flat_frame(qa, qb, qc, qd, c.hit.u, c.hit.v, T, B, N);
      const V3 w = p - quad_point(qa, qb, qc, qd, c.hit.u, c.hit.v);
      const double wl = w.norm();
      const double align = wl > 0.0 ? w.dot(N) / wl : 0.0;
      if (chosen < 0 || align > best_align || (align == best_align && c.dist < best_dist)) {
        chosen = static_cast<int>(&c - near.data());
        best_align = align;
        best_dist = c.dist;
      }
    }
    const Candidate& c = near[chosen];
    const int* q = &quad[4 * c.quad];
    for (int i = 0; i < 4; ++i) b.corners[4 * vi + i] = q[i];
    b.uv[2 * vi] = c.hit.u;
    b.uv[2 * vi + 1] = c.hit.v;
    Frame F;
    smooth_frame(X, nt.data(), q, c.hit.u, c.hit.v, F);
    const V3 w = p - V3(F.P[0], F.P[1], F.P[2]);
    b.offset[3 * vi] = w.dot(V3(F.T[0], F.T[1], F.T[2]));
    b.offset[3 * vi + 1] = w.dot(V3(F.B[0], F.B[1], F.B[2]));
    b.offset[3 * vi + 2] = w.dot(V3(F.N[0], F.N[1], F.N[2]));
  }
  return b;
}

void deform_surface(const SurfaceBinding& b, const double* nodes, float* out, const double* affine) {
  if (b.vertex_count == 0) return;
  // The node frames of this frame's grid, in a buffer each thread keeps (it grows only for a larger
  // grid than the thread has seen).
  thread_local std::vector<double> nt;
  if (nt.size() < 6 * static_cast<size_t>(b.grid_nodes)) nt.resize(6 * static_cast<size_t>(b.grid_nodes));
  const double* frames = nt.data();
  node_frames(b.slices, b.points, nodes, nt.data());
  const int* corners = b.corners.data();
  const double* uv = b.uv.data();
  const double* offset = b.offset.data();
  for (int v = 0; v < b.vertex_count; ++v) {
    const double* o = offset + 3 * v;
    Frame F;
    smooth_frame(nodes, frames, corners + 4 * v, uv[2 * v], uv[2 * v + 1], F);
    double p[3];
    for (int k = 0; k < 3; ++k) p[k] = F.P[k] + o[0] * F.T[k] + o[1] * F.B[k] + o[2] * F.N[k];
    if (affine) {
      for (int k = 0; k < 3; ++k)
        out[3 * v + k] = static_cast<float>(affine[4 * k] * p[0] + affine[4 * k + 1] * p[1] + affine[4 * k + 2] * p[2] +
                                            affine[4 * k + 3]);
    } else {
      for (int k = 0; k < 3; ++k) out[3 * v + k] = static_cast<float>(p[k]);
    }
  }
}

}  // namespace musclerig::muscle
