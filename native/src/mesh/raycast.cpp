#include "musclerig/mesh/raycast.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

#include <Eigen/Geometry>

namespace musclerig::mesh {
namespace {

constexpr int kLeafSize = 4;
constexpr double kInf = std::numeric_limits<double>::infinity();

struct Ray {
  double o[3], d[3], inv[3];
  Ray(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir) {
    for (int k = 0; k < 3; ++k) {
      o[k] = origin[k];
      d[k] = dir[k];
      inv[k] = std::abs(dir[k]) > 1e-300 ? 1.0 / dir[k] : std::copysign(1e300, dir[k]);
    }
  }
};

// Where the ray enters and leaves the box within [tmin, tmax]; false if it misses it.
bool slab(const double* lo, const double* hi, const Ray& r, double tmin, double tmax, double& enter, double& exit) {
  double t0 = tmin, t1 = tmax;
  for (int k = 0; k < 3; ++k) {
    double a = (lo[k] - r.o[k]) * r.inv[k], b = (hi[k] - r.o[k]) * r.inv[k];
    if (a > b) std::swap(a, b);
    t0 = std::max(t0, a);
    t1 = std::min(t1, b);
  }
  enter = t0;
  exit = t1 + 1e-12 * std::abs(t1);  // conservative: a hit on the box's face stays inside
  return t0 <= exit;
}

// Moller-Trumbore on the corners s[0..8]; -1 on a miss.
double hit_soup(const double* s, const Ray& r) {
  const double e1[3] = {s[3] - s[0], s[4] - s[1], s[5] - s[2]}, e2[3] = {s[6] - s[0], s[7] - s[1], s[8] - s[2]};
  const double* d = r.d;
  const double p[3] = {d[1] * e2[2] - d[2] * e2[1], d[2] * e2[0] - d[0] * e2[2], d[0] * e2[1] - d[1] * e2[0]};
  const double det = e1[0] * p[0] + e1[1] * p[1] + e1[2] * p[2];
  const double n1 = e1[0] * e1[0] + e1[1] * e1[1] + e1[2] * e1[2], n2 = e2[0] * e2[0] + e2[1] * e2[1] + e2[2] * e2[2];
  if (det * det < 1e-28 * n1 * n2 * (d[0] * d[0] + d[1] * d[1] + d[2] * d[2])) return -1.0;
  const double inv = 1.0 / det;
  const double q0[3] = {r.o[0] - s[0], r.o[1] - s[1], r.o[2] - s[2]};
  const double u = (q0[0] * p[0] + q0[1] * p[1] + q0[2] * p[2]) * inv;
  if (u < -1e-12 || u > 1 + 1e-12) return -1.0;
  const double q[3] = {q0[1] * e1[2] - q0[2] * e1[1], q0[2] * e1[0] - q0[0] * e1[2], q0[0] * e1[1] - q0[1] * e1[0]};
  const double v = (d[0] * q[0] + d[1] * q[1] + d[2] * q[2]) * inv;
  if (v < -1e-12 || u + v > 1 + 1e-12) return -1.0;
  return (e2[0] * q[0] + e2[1] * q[1] + e2[2] * q[2]) * inv;
}

}  // namespace

double ray_triangle(const Eigen::Vector3d& o, const Eigen::Vector3d& d, const Eigen::Vector3d& a,
                    const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
  const double s[9] = {a[0], a[1], a[2], b[0], b[1], b[2], c[0], c[1], c[2]};
  return hit_soup(s, Ray(o, d));
}

void TriangleBVH::build(const double* V, int nv, const int* F, int nf, const int* owner) {
  verts_.assign(V, V + 3 * nv);
  faces_.assign(F, F + 3 * nf);
  owner_.assign(nf, 0);
  if (owner) std::copy(owner, owner + nf, owner_.begin());
  std::vector<int> order(nf);
  std::iota(order.begin(), order.end(), 0);
  std::vector<double> centroids(3 * nf);
  for (int f = 0; f < nf; ++f)
    for (int k = 0; k < 3; ++k)
      centroids[3 * f + k] = (V[3 * F[3 * f] + k] + V[3 * F[3 * f + 1] + k] + V[3 * F[3 * f + 2] + k]) / 3.0;
  nodes_.clear();
  nodes_.reserve(2 * std::max(1, nf / kLeafSize) + 1);
  if (nf > 0) build_node(order, 0, nf, centroids);
  tri_ = order;
  soup_.resize(9 * static_cast<size_t>(nf));
  gather_leaves();
}

int TriangleBVH::build_node(std::vector<int>& order, int first, int count, const std::vector<double>& centroids) {
  const int index = static_cast<int>(nodes_.size());
  nodes_.emplace_back();
  if (count <= kLeafSize) {
    nodes_[index].a = first;
    nodes_[index].count = count;
    return index;
  }
  // Split at the median centroid along the centroids' longest extent.
  double clo[3] = {kInf, kInf, kInf}, chi[3] = {-kInf, -kInf, -kInf};
  for (int i = first; i < first + count; ++i)
    for (int k = 0; k < 3; ++k) {
      clo[k] = std::min(clo[k], centroids[3 * order[i] + k]);
      chi[k] = std::max(chi[k], centroids[3 * order[i] + k]);
    }
  int axis = 0;
  for (int k = 1; k < 3; ++k)
    if (chi[k] - clo[k] > chi[axis] - clo[axis]) axis = k;
  const int mid = first + count / 2;
  std::nth_element(order.begin() + first, order.begin() + mid, order.begin() + first + count,
                   [&](int a, int b) { return centroids[3 * a + axis] < centroids[3 * b + axis]; });
  build_node(order, first, mid - first, centroids);  // the left child: index + 1
  const int right = build_node(order, mid, first + count - mid, centroids);
  nodes_[index].a = right;
  return index;
}

void TriangleBVH::gather_leaves() {
  // Children come after their parent: bounds from the back.
  for (int i = static_cast<int>(nodes_.size()) - 1; i >= 0; --i) {
    Node& n = nodes_[i];
    if (n.count > 0) {
      for (int k = 0; k < 3; ++k) {
        n.lo[k] = kInf;
        n.hi[k] = -kInf;
      }
      for (int t = n.a; t < n.a + n.count; ++t) {
        const int f = tri_[t];
        double* s = &soup_[9 * static_cast<size_t>(t)];
        for (int c = 0; c < 3; ++c)
          for (int k = 0; k < 3; ++k) {
            const double x = verts_[3 * faces_[3 * f + c] + k];
            s[3 * c + k] = x;
            n.lo[k] = std::min(n.lo[k], x);
            n.hi[k] = std::max(n.hi[k], x);
          }
      }
    } else {
      const Node &l = nodes_[i + 1], &r = nodes_[n.a];
      for (int k = 0; k < 3; ++k) {
        n.lo[k] = std::min(l.lo[k], r.lo[k]);
        n.hi[k] = std::max(l.hi[k], r.hi[k]);
      }
    }
  }
}

void TriangleBVH::refit(const double* V) {
  std::copy(V, V + verts_.size(), verts_.begin());
  gather_leaves();
}

void TriangleBVH::all_hits(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double tmin,
                           std::vector<RayHit>& out) const {
  if (nodes_.empty()) return;
  const Ray r(o, d);
  int stack[128];
  int top = 0;
  stack[top++] = 0;
  while (top > 0) {
    const int i = stack[--top];
    const Node& n = nodes_[i];
    double en, ex;
    if (!slab(n.lo, n.hi, r, tmin, kInf, en, ex)) continue;
    if (n.count > 0) {
      for (int t = n.a; t < n.a + n.count; ++t) {
        const double h = hit_soup(&soup_[9 * static_cast<size_t>(t)], r);
        if (h > tmin) out.push_back({h, tri_[t], owner_[tri_[t]]});
      }
    } else if (top + 2 <= 128) {
      stack[top++] = i + 1;
      stack[top++] = n.a;
    }
  }
}

bool TriangleBVH::nearest(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double tmin, RayHit& hit) const {
  if (nodes_.empty()) return false;
  const Ray r(o, d);
  double best = kInf;
  bool found = false;
  struct Item {
    int node;
    double enter;
  } stack[128];
  int top = 0;
  double en, ex;
  if (!slab(nodes_[0].lo, nodes_[0].hi, r, tmin, best, en, ex)) return false;
  stack[top++] = {0, en};
  while (top > 0) {
    const Item it = stack[--top];
    if (it.enter > best) continue;
    const Node& n = nodes_[it.node];
    if (n.count > 0) {
      for (int t = n.a; t < n.a + n.count; ++t) {
        const double h = hit_soup(&soup_[9 * static_cast<size_t>(t)], r);
        if (h > tmin && h < best) {
          best = h;
          hit = {h, tri_[t], owner_[tri_[t]]};
          found = true;
        }
      }
      continue;
    }
    const int c0 = it.node + 1, c1 = n.a;
    double en0, ex0, en1, ex1;
    const bool h0 = slab(nodes_[c0].lo, nodes_[c0].hi, r, tmin, best, en0, ex0);
    const bool h1 = slab(nodes_[c1].lo, nodes_[c1].hi, r, tmin, best, en1, ex1);
    if (top + 2 > 128) continue;
    if (h0 && h1) {  // the nearer child is popped first
      if (en0 < en1) {
        stack[top++] = {c1, en1};
        stack[top++] = {c0, en0};
      } else {
        stack[top++] = {c0, en0};
        stack[top++] = {c1, en1};
      }
    } else if (h0) {
      stack[top++] = {c0, en0};
    } else if (h1) {
      stack[top++] = {c1, en1};
    }
  }
  return found;
}

bool TriangleBVH::farthest(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double tmin, double tmax, double& best,
                           RayHit& hit) const {
  if (nodes_.empty()) return false;
  const Ray r(o, d);
  double bst = std::max(best, tmin);
  bool found = false;
  struct Item {
    int node;
    double exit;
  } stack[128];
  int top = 0;
  double en, ex;
  if (!slab(nodes_[0].lo, nodes_[0].hi, r, tmin, tmax, en, ex) || ex <= bst) return false;
  stack[top++] = {0, ex};
  while (top > 0) {
    const Item it = stack[--top];
    if (it.exit <= bst) continue;
    const Node& n = nodes_[it.node];
    if (n.count > 0) {
      for (int t = n.a; t < n.a + n.count; ++t) {
        const double h = hit_soup(&soup_[9 * static_cast<size_t>(t)], r);
        if (h > tmin && h <= tmax && h > bst) {
          bst = h;
          hit = {h, tri_[t], owner_[tri_[t]]};
          found = true;
        }
      }
      continue;
    }
    const int c0 = it.node + 1, c1 = n.a;
    double en0, ex0, en1, ex1;
    const bool h0 = slab(nodes_[c0].lo, nodes_[c0].hi, r, tmin, tmax, en0, ex0) && ex0 > bst;
    const bool h1 = slab(nodes_[c1].lo, nodes_[c1].hi, r, tmin, tmax, en1, ex1) && ex1 > bst;
    if (top + 2 > 128) continue;
    if (h0 && h1) {  // the child that ends farther is popped first
      if (ex0 > ex1) {
        stack[top++] = {c1, ex1};
        stack[top++] = {c0, ex0};
      } else {
        stack[top++] = {c0, ex0};
        stack[top++] = {c1, ex1};
      }
    } else if (h0) {
      stack[top++] = {c0, ex0};
    } else if (h1) {
      stack[top++] = {c1, ex1};
    }
  }
  if (found) best = bst;
  return found;
}

bool TriangleBVH::farthest(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double tmin, RayHit& hit) const {
  double best = tmin;
  return farthest(o, d, tmin, kInf, best, hit);
}

}  // namespace musclerig::mesh
