#include "musclerig/muscle/collider_points.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <string>

#include <Eigen/Dense>

#include "musclerig/core/errors.h"
#include "musclerig/muscle/surface_contact.h"

namespace musclerig::muscle {
namespace {

using Eigen::Matrix3d;
using Eigen::Vector3d;

constexpr int kLeafSize = 4;
constexpr int kMaxDepth = 64;
constexpr int kPasses = 8;  // reverse passes; the first kForward after the forward projection of what the last one moved,
constexpr int kForward = 4;  // the rest alone, so that several collider vertices asking one mesh vertex settle
// A local correction: a collider vertex deeper than this (world mm) in the mesh is left (the muscle's
// own shape holds the collider there, which no dent mends), and no mesh vertex moves farther.
constexpr double kMaxDent = 10.0;

Vector3d at(const double* v, int i) { return {v[3 * i], v[3 * i + 1], v[3 * i + 2]}; }

// Closest point to p on triangle abc (Ericson 5.1.5) with its barycentric weights w and feature:
// 0..2 vertex a, b, c; 3..5 edge ab, bc, ca; 6 the face.
Vector3d closest_on_triangle(const Vector3d& p, const Vector3d& a, const Vector3d& b, const Vector3d& c, int& feature,
                             double w[3]) {
  const Vector3d ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) return feature = 0, w[0] = 1, w[1] = w[2] = 0, a;
  const Vector3d bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) return feature = 1, w[1] = 1, w[0] = w[2] = 0, b;
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) {
    const double v = d1 / (d1 - d3);
    feature = 3, w[0] = 1 - v, w[1] = v, w[2] = 0;
    return a + v * ab;
  }
  const Vector3d cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) return feature = 2, w[2] = 1, w[0] = w[1] = 0, c;
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) {
    const double v = d2 / (d2 - d6);
    feature = 5, w[0] = 1 - v, w[1] = 0, w[2] = v;
    return a + v * ac;
  }
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
    const double v = (d4 - d3) / ((d4 - d3) + (d5 - d6));
    feature = 4, w[0] = 0, w[1] = 1 - v, w[2] = v;
    return b + v * (c - b);
  }
  const double denom = 1.0 / (va + vb + vc);
  const double v = vb * denom, u = vc * denom;
  feature = 6, w[0] = 1 - v - u, w[1] = v, w[2] = u;
  return a + ab * v + ac * u;
}

double box_distance2(const double* box, const Vector3d& p) {
  double d2 = 0.0;
  for (int k = 0; k < 3; ++k) {
    const double e = p[k] < box[k] ? box[k] - p[k] : (p[k] > box[3 + k] ? p[k] - box[3 + k] : 0.0);
    d2 += e * e;
  }
  return d2;
}

int build_node(SurfaceTopology& T, int first, int count, const std::vector<double>& centroids) {
  const int index = T.node_total();
  T.node_a.push_back(first);
  T.node_count.push_back(count);
  double clo[3], chi[3];
  for (int k = 0; k < 3; ++k) clo[k] = std::numeric_limits<double>::infinity(), chi[k] = -clo[k];
  for (int i = first; i < first + count; ++i)
    for (int k = 0; k < 3; ++k) {
      clo[k] = std::min(clo[k], centroids[3 * T.order[i] + k]);
      chi[k] = std::max(chi[k], centroids[3 * T.order[i] + k]);
    }
  int axis = 0;
  for (int k = 1; k < 3; ++k)
    if (chi[k] - clo[k] > chi[axis] - clo[axis]) axis = k;
  if (count <= kLeafSize || chi[axis] - clo[axis] <= 0) return index;
  const int mid = first + count / 2;
  std::nth_element(T.order.begin() + first, T.order.begin() + mid, T.order.begin() + first + count,
                   [&](int p, int q) { return centroids[3 * p + axis] < centroids[3 * q + axis]; });
  build_node(T, first, mid - first, centroids);
  const int right = build_node(T, mid, first + count - mid, centroids);
  T.node_a[index] = right;
  T.node_count[index] = 0;
  return index;
}

// A thread's buffers, grown to the largest mesh it has handled.
struct Scratch {
  std::vector<double> fn, vn, box, move, move2, x, x0;
  std::vector<unsigned char> moved, last;
};
thread_local Scratch tls;

template <class T>
void ensure(std::vector<T>& v, size_t n) {
  if (v.size() < n) v.resize(n);
}

// Face normals, vertex pseudonormals and the hierarchy's boxes on the vertices X.
void refit(const SurfaceTopology& T, const double* X, Scratch& S) {
  const int nf = T.face_count(), nv = T.vertex_count;
  std::fill(S.vn.begin(), S.vn.begin() + 3 * nv, 0.0);
  for (int f = 0; f < nf; ++f) {
    const int* t = &T.faces[3 * f];
    const Vector3d a = at(X, t[0]), b = at(X, t[1]), c = at(X, t[2]);
    const Vector3d cr = (b - a).cross(c - a);
    const double len = cr.norm();
    const Vector3d n = len > 0 ? Vector3d(cr / len) : Vector3d::Zero();
    for (int k = 0; k < 3; ++k) S.fn[3 * f + k] = n[k];
    const Vector3d corner[3] = {a, b, c};
    for (int j = 0; j < 3; ++j) {
      const Vector3d e1 = corner[(j + 1) % 3] - corner[j], e2 = corner[(j + 2) % 3] - corner[j];
      const double den = e1.norm() * e2.norm();
      const double angle = den > 0 ? std::acos(std::clamp(e1.dot(e2) / den, -1.0, 1.0)) : 0.0;
      for (int k = 0; k < 3; ++k) S.vn[3 * t[j] + k] += angle * n[k];
    }
  }
  for (int i = T.node_total() - 1; i >= 0; --i) {  // pre-order: children after their parent
    double* box = &S.box[6 * i];
    if (T.node_count[i] > 0) {
      for (int k = 0; k < 3; ++k) box[k] = std::numeric_limits<double>::infinity(), box[3 + k] = -box[k];
      for (int o = T.node_a[i]; o < T.node_a[i] + T.node_count[i]; ++o)
        for (int j = 0; j < 3; ++j) {
          const double* v = X + 3 * T.faces[3 * T.order[o] + j];
          for (int k = 0; k < 3; ++k) box[k] = std::min(box[k], v[k]), box[3 + k] = std::max(box[3 + k], v[k]);
        }
    } else {
      const double *l = &S.box[6 * (i + 1)], *r = &S.box[6 * T.node_a[i]];
      for (int k = 0; k < 3; ++k) box[k] = std::min(l[k], r[k]), box[3 + k] = std::max(l[3 + k], r[3 + k]);
    }
  }
}

struct Hit {
  Vector3d point, normal;  // normal: the mesh's outward normal there (unit)
  double distance = 0.0;   // signed, negative inside
  int triangle = -1;
  double w[3] = {0, 0, 0};
};

// The closest point of the mesh to p within max_distance (false: none that near).
bool closest(const SurfaceTopology& T, const double* X, const Scratch& S, const Vector3d& p, double max_distance,
             Hit& out) {
  double best2 = max_distance * max_distance;
  int best_tri = -1, best_feature = 6;
  double best_w[3] = {0, 0, 0};
  Vector3d best_point = Vector3d::Zero();
  int stack[2 * kMaxDepth + 8];
  int top = 0;
  if (box_distance2(&S.box[0], p) > best2) return false;
  stack[top++] = 0;
  while (top > 0) {
    const int ni = stack[--top];
    if (box_distance2(&S.box[6 * ni], p) > best2) continue;
    if (T.node_count[ni] > 0) {
      for (int o = T.node_a[ni]; o < T.node_a[ni] + T.node_count[ni]; ++o) {
        const int f = T.order[o];
        const int* t = &T.faces[3 * f];
        int feature = 6;
        double w[3];
        const Vector3d c = closest_on_triangle(p, at(X, t[0]), at(X, t[1]), at(X, t[2]), feature, w);
        const double d2 = (p - c).squaredNorm();
        if (d2 < best2 || (best_tri < 0 && d2 <= best2)) {
          best2 = d2, best_tri = f, best_feature = feature, best_point = c;
          std::copy(w, w + 3, best_w);
        }
      }
      continue;
    }
    const int left = ni + 1, right = T.node_a[ni];
    const double dl = box_distance2(&S.box[6 * left], p), dr = box_distance2(&S.box[6 * right], p);
    if (top + 2 > static_cast<int>(sizeof(stack) / sizeof(stack[0]))) continue;
    if (dl <= dr) {
      if (dr <= best2) stack[top++] = right;
      if (dl <= best2) stack[top++] = left;
    } else {
      if (dl <= best2) stack[top++] = left;
      if (dr <= best2) stack[top++] = right;
    }
  }
  if (best_tri < 0) return false;
  const int* t = &T.faces[3 * best_tri];
  Vector3d pseudo;
  if (best_feature < 3) {
    pseudo = at(S.vn.data(), t[best_feature]);
  } else if (best_feature < 6) {
    pseudo = at(S.fn.data(), best_tri);
    const int other = T.mate[3 * best_tri + (best_feature - 3)];
    if (other >= 0) pseudo += at(S.fn.data(), other);
  } else {
    pseudo = at(S.fn.data(), best_tri);
  }
  const Vector3d d = p - best_point;
  const double dist = std::sqrt(best2);
  const bool inside = d.dot(pseudo) < 0;
  out.point = best_point;
  out.triangle = best_tri;
  out.distance = inside ? -dist : dist;
  std::copy(best_w, best_w + 3, out.w);
  if (dist > 1e-9) out.normal = inside ? Vector3d(-d / dist) : Vector3d(d / dist);
  else out.normal = pseudo.norm() > 0 ? Vector3d(pseudo.normalized()) : at(S.fn.data(), best_tri);
  return true;
}

// The farthest a point of the box [lo, hi] that lies inside the mesh can be from the mesh's
// surface: along each axis the surface is met before the box's side, so no farther than the
// nearer side.
double inside_bound(const double* box, const Vector3d& p) {
  double b = std::numeric_limits<double>::infinity();
  for (int k = 0; k < 3; ++k) b = std::min(b, std::min(p[k] - box[k], box[3 + k] - p[k]));
  return std::max(b, 0.0);
}

}  // namespace

std::shared_ptr<const SurfaceTopology> make_surface_topology(const double* V, int nv, const int* F, int nf,
                                                             const std::string& name) {
  if (nv < 4 || nf < 4) throw ValidationError("muscle '" + name + "': its mesh has too few triangles to hold bones out");
  for (int i = 0; i < 3 * nv; ++i)
    if (!std::isfinite(V[i])) throw ValidationError("muscle '" + name + "': vertex " + std::to_string(i / 3) + " is not finite");
  for (int i = 0; i < 3 * nf; ++i)
    if (F[i] < 0 || F[i] >= nv)
      throw ValidationError("muscle '" + name + "': face " + std::to_string(i / 3) + " has a vertex index out of range");
  auto T = std::make_shared<SurfaceTopology>();
  T->vertex_count = nv;
  T->faces.assign(F, F + 3 * nf);
  // Mates: the two half-edges of a manifold edge (opposite directions); anything else has none.
  struct Half {
    long long key;
    int slot;
  };
  std::vector<Half> half(3 * static_cast<size_t>(nf));
  for (int f = 0; f < nf; ++f)
    for (int j = 0; j < 3; ++j) {
      const long long u = F[3 * f + j], w = F[3 * f + (j + 1) % 3];
      half[3 * f + j] = {std::min(u, w) * nv + std::max(u, w), 3 * f + j};
    }
  std::sort(half.begin(), half.end(), [](const Half& p, const Half& q) {
    return p.key < q.key || (p.key == q.key && p.slot < q.slot);
  });
  T->mate.assign(3 * nf, -1);
  for (size_t a = 0; a < half.size();) {
    size_t b = a;
    while (b < half.size() && half[b].key == half[a].key) ++b;
    if (b - a == 2) {
      T->mate[half[a].slot] = half[a + 1].slot / 3;
      T->mate[half[a + 1].slot] = half[a].slot / 3;
    }
    a = b;
  }
  std::vector<double> centroids(3 * static_cast<size_t>(nf));
  for (int f = 0; f < nf; ++f)
    for (int k = 0; k < 3; ++k)
      centroids[3 * f + k] = (V[3 * F[3 * f] + k] + V[3 * F[3 * f + 1] + k] + V[3 * F[3 * f + 2] + k]) / 3.0;
  T->order.resize(nf);
  std::iota(T->order.begin(), T->order.end(), 0);
  T->node_a.reserve(2 * nf / kLeafSize + 2);
  T->node_count.reserve(2 * nf / kLeafSize + 2);
  build_node(*T, 0, nf, centroids);
  return T;
}

int push_collider_points_out(const SurfaceTopology& T, double* X, const std::vector<const RigidCollider*>& colliders,
                             double gap, int passes, bool forward, ColliderPointStats* stats) {
  Scratch& S = tls;
  const int nv = T.vertex_count, nf = T.face_count();
  ensure(S.fn, 3 * static_cast<size_t>(nf));
  ensure(S.vn, 3 * static_cast<size_t>(nv));
  ensure(S.box, 6 * static_cast<size_t>(T.node_total()));
  ensure(S.move, 3 * static_cast<size_t>(nv));
  ensure(S.move2, static_cast<size_t>(nv));
  ensure(S.moved, static_cast<size_t>(nv));
  ensure(S.last, static_cast<size_t>(nv));
  ensure(S.x0, 3 * static_cast<size_t>(nv));
  std::copy(X, X + 3 * nv, S.x0.begin());
  std::fill(S.moved.begin(), S.moved.begin() + nv, 0);
  if (stats) *stats = ColliderPointStats();
  if (colliders.empty() || nf == 0) return 0;
  int moved_total = 0;
  mesh::ClosestPoint cp;
  // One sweep of the colliders' vertices against the mesh: with `apply`, the moves each asks for.
  const auto sweep = [&](bool apply, int& pushed, double& deepest) {
    pushed = 0;
    deepest = 0.0;
    const double* root = &S.box[0];
    Vector3d lo(root[0] - gap, root[1] - gap, root[2] - gap), hi(root[3] + gap, root[4] + gap, root[5] + gap);
    int asked = 0;
    for (const RigidCollider* c : colliders) {
      Vector3d clo, chi;
      c->world_bounds(clo, chi);
      if ((chi.array() < lo.array()).any() || (clo.array() > hi.array()).any()) continue;
      const Matrix3d& R = c->rotation();
      const Vector3d& t = c->translation();
      // The mesh's box in the collider's frame, so that most vertices are dismissed untransformed.
      Vector3d qlo = Vector3d::Constant(std::numeric_limits<double>::infinity()), qhi = -qlo;
      for (int k = 0; k < 8; ++k) {
        const Vector3d w((k & 1) ? hi[0] : lo[0], (k & 2) ? hi[1] : lo[1], (k & 4) ? hi[2] : lo[2]);
        const Vector3d q = R.transpose() * (w - t);
        qlo = qlo.cwiseMin(q);
        qhi = qhi.cwiseMax(q);
      }
      const double* CV = c->tree().vertices();
      const int cn = c->tree().vertex_count();
      for (int i = 0; i < cn; ++i) {
        const double* q = CV + 3 * i;
        if (q[0] < qlo[0] || q[0] > qhi[0] || q[1] < qlo[1] || q[1] > qhi[1] || q[2] < qlo[2] || q[2] > qhi[2]) continue;
        const Vector3d p = R * Vector3d(q[0], q[1], q[2]) + t;
        if ((p.array() < lo.array()).any() || (p.array() > hi.array()).any()) continue;
        ++asked;
        Hit h;
        if (!closest(T, X, S, p, inside_bound(root, p) + gap, h) || h.distance >= gap) continue;
        if (h.distance < -kMaxDent) continue;  // not a local case
        ++pushed;
        if (h.distance < 0) deepest = std::max(deepest, -h.distance);
        if (!apply) continue;
        const Vector3d delta = -(gap - h.distance) * h.normal;  // the surface point's move: inward, past p
        const int* f = &T.faces[3 * h.triangle];
        const double sw2 = h.w[0] * h.w[0] + h.w[1] * h.w[1] + h.w[2] * h.w[2];
        for (int k = 0; k < 3; ++k) {
          if (h.w[k] <= 0) continue;
          const Vector3d m = (h.w[k] / sw2) * delta;
          const double m2 = m.squaredNorm();
          const int v = f[k];
          if (m2 > S.move2[v]) {
            S.move2[v] = m2;
            for (int e = 0; e < 3; ++e) S.move[3 * v + e] = m[e];
          }
        }
      }
    }
    return asked;
  };
  const int forward_passes = forward ? std::min(passes, std::max(1, passes / 2)) : 0;
  int pass = 0;
  for (; pass < passes; ++pass) {
    if (pass > 0 && pass < forward_passes) {  // what the last pass moved, out of the colliders again
      for (int v = 0; v < nv; ++v) {
        if (!S.last[v]) continue;
        Vector3d q = at(X, v);
        for (const RigidCollider* c : colliders) {
          if (!c->closest_world(q, cp) || cp.distance >= gap) continue;
          q = cp.point + gap * cp.normal;
        }
        for (int e = 0; e < 3; ++e) X[3 * v + e] = q[e];
      }
    }
    refit(T, X, S);
    std::fill(S.move.begin(), S.move.begin() + 3 * nv, 0.0);
    std::fill(S.move2.begin(), S.move2.begin() + nv, 0.0);
    int pushed = 0;
    double deepest = 0.0;
    const int asked = sweep(true, pushed, deepest);
    if (stats && pass == 0) stats->points_asked = asked, stats->points_pushed = pushed, stats->max_depth = deepest;
    if (!pushed) break;
    for (int v = 0; v < nv; ++v) {
      S.last[v] = S.move2[v] > 0;
      if (!S.last[v]) continue;
      for (int e = 0; e < 3; ++e) X[3 * v + e] += S.move[3 * v + e];
      Vector3d off = at(X, v) - at(S.x0.data(), v);  // at most kMaxDent from where the deform put it
      if (off.norm() > kMaxDent) {
        off *= kMaxDent / off.norm();
        for (int e = 0; e < 3; ++e) X[3 * v + e] = S.x0[3 * v + e] + off[e];
      }
      if (!S.moved[v]) S.moved[v] = 1, ++moved_total;
    }
  }
  if (stats) {
    stats->passes = pass;
    refit(T, X, S);
    int pushed = 0;
    double deepest = 0.0;
    sweep(false, pushed, deepest);
    stats->max_after = deepest;
  }
  return moved_total;
}

int deform_surface_clear(const SurfaceBinding& b, const double* nodes, float* out, const double* affine,
                         const double* world_from_rest, const std::vector<const RigidCollider*>& colliders,
                         double gap, ColliderPointStats* stats) {
  if (!b.surface || b.surface->vertex_count != b.vertex_count || colliders.empty())
    return deform_surface_outside(b, nodes, out, affine, world_from_rest, colliders, gap);
  int moved = deform_surface_outside(b, nodes, out, nullptr, world_from_rest, colliders, gap);  // rest frame
  const int n = b.vertex_count;
  Matrix3d W;
  Vector3d t;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) W(r, c) = world_from_rest[4 * r + c];
    t[r] = world_from_rest[4 * r + 3];
  }
  Scratch& S = tls;
  ensure(S.x, 3 * static_cast<size_t>(n));
  double* X = S.x.data();
  for (int i = 0; i < n; ++i) {
    const Vector3d q = W * Vector3d(out[3 * i], out[3 * i + 1], out[3 * i + 2]) + t;
    for (int e = 0; e < 3; ++e) X[3 * i + e] = q[e];
  }
  const int pushed = push_collider_points_out(*b.surface, X, colliders, gap, kPasses, true, stats);
  static_assert(kForward == kPasses / 2, "push_collider_points_out alternates in the first half of its passes");
  if (pushed) {
    const Matrix3d Winv = W.inverse();
    for (int i = 0; i < n; ++i) {
      if (!S.moved[i]) continue;  // the others keep their bits
      const Vector3d p = Winv * (at(X, i) - t);
      for (int e = 0; e < 3; ++e) out[3 * i + e] = static_cast<float>(p[e]);
    }
    moved += pushed;
  }
  if (affine)
    for (int i = 0; i < n; ++i) {
      float* o = out + 3 * i;
      const double x = o[0], y = o[1], z = o[2];
      for (int r = 0; r < 3; ++r)
        o[r] = static_cast<float>(affine[4 * r] * x + affine[4 * r + 1] * y + affine[4 * r + 2] * z + affine[4 * r + 3]);
    }
  return moved;
}

}  // namespace musclerig::muscle
