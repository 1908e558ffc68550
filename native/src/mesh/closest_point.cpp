#include "musclerig/mesh/closest_point.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <utility>

#include <Eigen/Geometry>

#include "musclerig/core/errors.h"

namespace musclerig::mesh {
namespace {

using Eigen::Vector3d;

constexpr int kLeafSize = 4;
constexpr int kMaxDepth = 64;

Vector3d at(const double* v, int i) { return {v[3 * i], v[3 * i + 1], v[3 * i + 2]}; }

// Closest point to p on triangle abc (Ericson, Real-Time Collision Detection 5.1.5). feature:
// 0..2 vertex a, b, c; 3..5 edge ab, bc, ca; 6 the face.
Vector3d closest_on_triangle(const Vector3d& p, const Vector3d& a, const Vector3d& b, const Vector3d& c,
                             int& feature) {
  const Vector3d ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) return feature = 0, a;
  const Vector3d bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) return feature = 1, b;
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) {
    feature = 3;
    return a + (d1 / (d1 - d3)) * ab;
  }
  const Vector3d cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) return feature = 2, c;
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) {
    feature = 5;
    return a + (d2 / (d2 - d6)) * ac;
  }
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
    feature = 4;
    return b + ((d4 - d3) / ((d4 - d3) + (d5 - d6))) * (c - b);
  }
  const double denom = 1.0 / (va + vb + vc);
  feature = 6;
  return a + ab * (vb * denom) + ac * (vc * denom);
}

double box_distance2(const double* lo, const double* hi, const Vector3d& p) {
  double d2 = 0.0;
  for (int k = 0; k < 3; ++k) {
    const double e = p[k] < lo[k] ? lo[k] - p[k] : (p[k] > hi[k] ? p[k] - hi[k] : 0.0);
    d2 += e * e;
  }
  return d2;
}

}  // namespace

void ClosestPointTree::build(const double* V, int nv, const int* F, int nf) {
  if (nv < 3 || nf < 1) throw ValidationError("collider mesh: no triangles");
  verts_.assign(V, V + 3 * nv);
  faces_.assign(F, F + 3 * nf);
  for (double v : verts_)
    if (!std::isfinite(v)) throw ValidationError("collider mesh: vertices that are not finite");
  for (int i : faces_)
    if (i < 0 || i >= nv) throw ValidationError("collider mesh: a face index out of range");
  // Each edge's pseudonormal is the sum of its faces' normals: the half-edges sorted by edge.
  struct HalfEdge {
    long long key;
    int slot;  // 3 * face + j: edge (t[j], t[j + 1]) of face
  };
  std::vector<HalfEdge> half(3 * static_cast<size_t>(nf));
  for (int f = 0; f < nf; ++f)
    for (int j = 0; j < 3; ++j) {
      const long long u = faces_[3 * f + j], w = faces_[3 * f + (j + 1) % 3];
      half[3 * f + j] = {std::min(u, w) * nv + std::max(u, w), 3 * f + j};
    }
  std::sort(half.begin(), half.end(), [](const HalfEdge& p, const HalfEdge& q) {
    return p.key < q.key || (p.key == q.key && p.slot < q.slot);
  });
  edge_slots_.resize(half.size());
  edge_start_.clear();
  for (size_t a = 0; a < half.size(); ++a) {
    edge_slots_[a] = half[a].slot;
    if (a == 0 || half[a].key != half[a - 1].key) edge_start_.push_back(static_cast<int>(a));
  }
  edge_start_.push_back(static_cast<int>(half.size()));
  face_normal_.assign(3 * nf, 0.0);
  edge_normal_.assign(9 * nf, 0.0);
  vert_normal_.assign(3 * nv, 0.0);
  compute_normals();
  std::vector<double> centroids(3 * nf);
  for (int f = 0; f < nf; ++f)
    for (int k = 0; k < 3; ++k)
      centroids[3 * f + k] = (V[3 * faces_[3 * f] + k] + V[3 * faces_[3 * f + 1] + k] + V[3 * faces_[3 * f + 2] + k]) / 3.0;
  std::vector<int> order(nf);
  std::iota(order.begin(), order.end(), 0);
  nodes_.clear();
  nodes_.reserve(2 * nf / kLeafSize + 2);
  depth_ = 0;
  build_node(order, 0, nf, centroids);
  tri_ = order;
  lo_ = Vector3d(nodes_[0].lo[0], nodes_[0].lo[1], nodes_[0].lo[2]);
  hi_ = Vector3d(nodes_[0].hi[0], nodes_[0].hi[1], nodes_[0].hi[2]);
}

void ClosestPointTree::compute_normals() {
  const int nf = triangle_count();
  const double* V = verts_.data();
  std::fill(vert_normal_.begin(), vert_normal_.end(), 0.0);
  for (int f = 0; f < nf; ++f) {
    const int* t = &faces_[3 * f];
    const Vector3d a = at(V, t[0]), b = at(V, t[1]), c = at(V, t[2]);
    const Vector3d cr = (b - a).cross(c - a);
    const Vector3d n = cr.norm() > 0 ? Vector3d(cr.normalized()) : Vector3d::Zero();
    for (int k = 0; k < 3; ++k) face_normal_[3 * f + k] = n[k];
    const Vector3d corner[3] = {a, b, c};
    for (int j = 0; j < 3; ++j) {
      const Vector3d e1 = corner[(j + 1) % 3] - corner[j], e2 = corner[(j + 2) % 3] - corner[j];
      const double den = e1.norm() * e2.norm();
      const double angle = den > 0 ? std::acos(std::clamp(e1.dot(e2) / den, -1.0, 1.0)) : 0.0;
      for (int k = 0; k < 3; ++k) vert_normal_[3 * t[j] + k] += angle * n[k];
    }
  }
  for (size_t e = 0; e + 1 < edge_start_.size(); ++e) {
    Vector3d sum = Vector3d::Zero();
    for (int h = edge_start_[e]; h < edge_start_[e + 1]; ++h) sum += at(face_normal_.data(), edge_slots_[h] / 3);
    for (int h = edge_start_[e]; h < edge_start_[e + 1]; ++h)
      for (int k = 0; k < 3; ++k) edge_normal_[3 * static_cast<size_t>(edge_slots_[h]) + k] = sum[k];
  }
}

void ClosestPointTree::refit(const double* V) {
  if (nodes_.empty()) throw ValidationError("collider mesh: refit before build");
  const size_t m = verts_.size();
  for (size_t i = 0; i < m; ++i)
    if (!std::isfinite(V[i])) throw ValidationError("collider mesh: vertices that are not finite");
  std::copy(V, V + m, verts_.begin());
  compute_normals();
  // Preorder: a node's children follow it, so boxes are made from the last node back.
  for (int index = static_cast<int>(nodes_.size()) - 1; index >= 0; --index) {
    Node& node = nodes_[index];
    for (int k = 0; k < 3; ++k) node.lo[k] = std::numeric_limits<double>::infinity(), node.hi[k] = -node.lo[k];
    if (node.count > 0) {
      for (int i = node.a; i < node.a + node.count; ++i)
        for (int j = 0; j < 3; ++j)
          for (int k = 0; k < 3; ++k) {
            const double v = verts_[3 * faces_[3 * tri_[i] + j] + k];
            node.lo[k] = std::min(node.lo[k], v);
            node.hi[k] = std::max(node.hi[k], v);
          }
      continue;
    }
    const Node& l = nodes_[index + 1];
    const Node& r = nodes_[node.a];
    for (int k = 0; k < 3; ++k) node.lo[k] = std::min(l.lo[k], r.lo[k]), node.hi[k] = std::max(l.hi[k], r.hi[k]);
  }
  lo_ = Vector3d(nodes_[0].lo[0], nodes_[0].lo[1], nodes_[0].lo[2]);
  hi_ = Vector3d(nodes_[0].hi[0], nodes_[0].hi[1], nodes_[0].hi[2]);
}

int ClosestPointTree::build_node(std::vector<int>& order, int first, int count, const std::vector<double>& centroids) {
  const int index = static_cast<int>(nodes_.size());
  nodes_.emplace_back();
  {
    Node& node = nodes_.back();
    for (int k = 0; k < 3; ++k) node.lo[k] = std::numeric_limits<double>::infinity(), node.hi[k] = -node.lo[k];
    for (int i = first; i < first + count; ++i)
      for (int j = 0; j < 3; ++j)
        for (int k = 0; k < 3; ++k) {
          const double v = verts_[3 * faces_[3 * order[i] + j] + k];
          node.lo[k] = std::min(node.lo[k], v);
          node.hi[k] = std::max(node.hi[k], v);
        }
  }
  double clo[3], chi[3];
  for (int k = 0; k < 3; ++k) clo[k] = std::numeric_limits<double>::infinity(), chi[k] = -clo[k];
  for (int i = first; i < first + count; ++i)
    for (int k = 0; k < 3; ++k) {
      clo[k] = std::min(clo[k], centroids[3 * order[i] + k]);
      chi[k] = std::max(chi[k], centroids[3 * order[i] + k]);
    }
  int axis = 0;
  for (int k = 1; k < 3; ++k)
    if (chi[k] - clo[k] > chi[axis] - clo[axis]) axis = k;
  // Depth is bounded for the traversal's fixed stack: a median split halves the count each level.
  if (count <= kLeafSize || chi[axis] - clo[axis] <= 0) {
    nodes_[index].a = first;
    nodes_[index].count = count;
    return index;
  }
  const int mid = first + count / 2;
  std::nth_element(order.begin() + first, order.begin() + mid, order.begin() + first + count,
                   [&](int p, int q) { return centroids[3 * p + axis] < centroids[3 * q + axis]; });
  build_node(order, first, mid - first, centroids);
  const int right = build_node(order, mid, first + count - mid, centroids);
  nodes_[index].a = right;
  nodes_[index].count = 0;
  return index;
}

bool ClosestPointTree::closest(const Vector3d& p, ClosestPoint& out) const {
  return closest_within(p, std::numeric_limits<double>::infinity(), out);
}

bool ClosestPointTree::closest_within(const Vector3d& p, double max_distance, ClosestPoint& out, int hint) const {
  if (nodes_.empty()) return false;
  double best2 = max_distance * max_distance;
  if (!(best2 < std::numeric_limits<double>::infinity())) best2 = std::numeric_limits<double>::infinity();
  int best_tri = -1, best_feature = 6;
  Vector3d best_point = Vector3d::Zero();
  if (hint >= 0 && hint < triangle_count()) {
    const int* t = &faces_[3 * hint];
    int feature = 6;
    const Vector3d c = closest_on_triangle(p, at(verts_.data(), t[0]), at(verts_.data(), t[1]), at(verts_.data(), t[2]), feature);
    const double d2 = (p - c).squaredNorm();
    if (d2 <= best2) best2 = d2, best_tri = hint, best_feature = feature, best_point = c;
  }
  // Node indices with their box distances; a median split keeps the depth near log2(nf / 4), so
  // the near-first stack never holds more than one pending sibling per level.
  int stack[2 * kMaxDepth + 8];
  int top = 0;
  if (box_distance2(nodes_[0].lo, nodes_[0].hi, p) > best2) return false;
  stack[top++] = 0;
  while (top > 0) {
    const Node& node = nodes_[stack[--top]];
    if (box_distance2(node.lo, node.hi, p) > best2) continue;
    if (node.count > 0) {
      for (int i = node.a; i < node.a + node.count; ++i) {
        const int f = tri_[i];
        const int* t = &faces_[3 * f];
        int feature = 6;
        const Vector3d c = closest_on_triangle(p, at(verts_.data(), t[0]), at(verts_.data(), t[1]),
                                               at(verts_.data(), t[2]), feature);
        const double d2 = (p - c).squaredNorm();
        if (d2 < best2 || (best_tri < 0 && d2 <= best2)) {
          best2 = d2;
          best_tri = f;
          best_feature = feature;
          best_point = c;
        }
      }
      continue;
    }
    const int left = static_cast<int>(&node - nodes_.data()) + 1, right = node.a;
    const double dl = box_distance2(nodes_[left].lo, nodes_[left].hi, p);
    const double dr = box_distance2(nodes_[right].lo, nodes_[right].hi, p);
    if (top + 2 > static_cast<int>(sizeof(stack) / sizeof(stack[0]))) continue;  // unreachable at these depths
    // The nearer child is visited first: pushed last.
    if (dl <= dr) {
      if (dr <= best2) stack[top++] = right;
      if (dl <= best2) stack[top++] = left;
    } else {
      if (dl <= best2) stack[top++] = left;
      if (dr <= best2) stack[top++] = right;
    }
  }
  if (best_tri < 0) return false;
  const int* t = &faces_[3 * best_tri];
  Vector3d pseudo;
  if (best_feature < 3) pseudo = at(vert_normal_.data(), t[best_feature]);
  else if (best_feature < 6) pseudo = at(edge_normal_.data() + 9 * best_tri, best_feature - 3);
  else pseudo = at(face_normal_.data(), best_tri);
  const Vector3d d = p - best_point;
  const double dist = std::sqrt(best2);
  const bool inside = d.dot(pseudo) < 0;
  out.point = best_point;
  out.triangle = best_tri;
  out.distance = inside ? -dist : dist;
  // Outward: along p - c outside, along c - p inside; on the surface itself, the pseudonormal.
  const double scale = std::max(1e-9, 1e-12 * (hi_ - lo_).norm());
  if (dist > scale) out.normal = inside ? Vector3d(-d / dist) : Vector3d(d / dist);
  else out.normal = pseudo.norm() > 0 ? Vector3d(pseudo.normalized()) : at(face_normal_.data(), best_tri);
  return true;
}

double ClosestPointTree::winding_number(const Vector3d& p) const {
  // Van Oosterom and Strackee's solid angle of each triangle, summed over 4 pi.
  double sum = 0.0;
  const int nf = triangle_count();
  for (int f = 0; f < nf; ++f) {
    const Vector3d a = at(verts_.data(), faces_[3 * f]) - p, b = at(verts_.data(), faces_[3 * f + 1]) - p,
                   c = at(verts_.data(), faces_[3 * f + 2]) - p;
    const double la = a.norm(), lb = b.norm(), lc = c.norm();
    const double num = a.dot(b.cross(c));
    const double den = la * lb * lc + a.dot(b) * lc + b.dot(c) * la + c.dot(a) * lb;
    sum += 2.0 * std::atan2(num, den);
  }
  return sum / (4.0 * 3.14159265358979323846);
}

}  // namespace musclerig::mesh
