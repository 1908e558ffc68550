#include "musclerig/mesh/raycast.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

#include <Eigen/Geometry>

namespace musclerig::mesh {
namespace {

constexpr int kLeafSize = 4;

// Where the ray enters and leaves the box [lo, hi], within [tmin, tmax]; false if it misses.
bool slab(const double* lo, const double* hi, const Eigen::Vector3d& o, const Eigen::Vector3d& inv, double tmin,
          double tmax, double& enter) {
  double t0 = tmin, t1 = tmax;
  for (int k = 0; k < 3; ++k) {
    double a = (lo[k] - o[k]) * inv[k], b = (hi[k] - o[k]) * inv[k];
    if (a > b) std::swap(a, b);
    if (std::isnan(a)) a = -std::numeric_limits<double>::infinity();  // parallel ray on the slab's face
    if (std::isnan(b)) b = std::numeric_limits<double>::infinity();
    t0 = std::max(t0, a);
    t1 = std::min(t1, b);
    if (t0 > t1) return false;
  }
  enter = t0;
  return true;
}

}  // namespace

double ray_triangle(const Eigen::Vector3d& o, const Eigen::Vector3d& d, const Eigen::Vector3d& a,
                    const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
  const Eigen::Vector3d e1 = b - a, e2 = c - a;
  const Eigen::Vector3d p = d.cross(e2);
  const double det = e1.dot(p);
  if (std::abs(det) < 1e-14 * e1.norm() * e2.norm()) return -1.0;
  const double inv = 1.0 / det;
  const Eigen::Vector3d s = o - a;
  const double u = s.dot(p) * inv;
  if (u < -1e-12 || u > 1 + 1e-12) return -1.0;
  const Eigen::Vector3d q = s.cross(e1);
  const double v = d.dot(q) * inv;
  if (v < -1e-12 || u + v > 1 + 1e-12) return -1.0;
  return e2.dot(q) * inv;
}

void TriangleBVH::build(const double* V, int nv, const int* F, int nf, const int* owner) {
  verts_.assign(V, V + 3 * nv);
  faces_.assign(F, F + 3 * nf);
  owner_.assign(nf, 0);
  if (owner) std::copy(owner, owner + nf, owner_.begin());
  order_.resize(nf);
  std::iota(order_.begin(), order_.end(), 0);
  std::vector<double> centroids(3 * nf);
  for (int f = 0; f < nf; ++f)
    for (int k = 0; k < 3; ++k)
      centroids[3 * f + k] = (V[3 * F[3 * f] + k] + V[3 * F[3 * f + 1] + k] + V[3 * F[3 * f + 2] + k]) / 3.0;
  nodes_.clear();
  nodes_.reserve(2 * std::max(1, nf / kLeafSize) + 1);
  if (nf > 0) build_node(0, nf, centroids);
}

void TriangleBVH::bounds_of(int first, int count, double* lo, double* hi) const {
  for (int k = 0; k < 3; ++k) {
    lo[k] = std::numeric_limits<double>::infinity();
    hi[k] = -std::numeric_limits<double>::infinity();
  }
  for (int i = first; i < first + count; ++i) {
    const int f = order_[i];
    for (int c = 0; c < 3; ++c) {
      const double* p = &verts_[3 * faces_[3 * f + c]];
      for (int k = 0; k < 3; ++k) {
        lo[k] = std::min(lo[k], p[k]);
        hi[k] = std::max(hi[k], p[k]);
      }
    }
  }
}

int TriangleBVH::build_node(int first, int count, std::vector<double>& centroids) {
  const int index = static_cast<int>(nodes_.size());
  nodes_.emplace_back();
  bounds_of(first, count, nodes_[index].lo, nodes_[index].hi);
  if (count <= kLeafSize) {
    nodes_[index].first = first;
    nodes_[index].count = count;
    return index;
  }
  // Split at the median centroid along the centroids' longest extent.
  double clo[3] = {1e300, 1e300, 1e300}, chi[3] = {-1e300, -1e300, -1e300};
  for (int i = first; i < first + count; ++i)
    for (int k = 0; k < 3; ++k) {
      clo[k] = std::min(clo[k], centroids[3 * order_[i] + k]);
      chi[k] = std::max(chi[k], centroids[3 * order_[i] + k]);
    }
  int axis = 0;
  for (int k = 1; k < 3; ++k)
    if (chi[k] - clo[k] > chi[axis] - clo[axis]) axis = k;
  const int mid = first + count / 2;
  std::nth_element(order_.begin() + first, order_.begin() + mid, order_.begin() + first + count,
                   [&](int a, int b) { return centroids[3 * a + axis] < centroids[3 * b + axis]; });
  const int left = build_node(first, mid - first, centroids);
  const int right = build_node(mid, first + count - mid, centroids);
  nodes_[index].left = left;
  nodes_[index].right = right;
  return index;
}

void TriangleBVH::refit(const double* V) {
  std::copy(V, V + verts_.size(), verts_.begin());
  // Children come after their parent in build order: refit from the back.
  for (int i = static_cast<int>(nodes_.size()) - 1; i >= 0; --i) {
    Node& n = nodes_[i];
    if (n.left < 0) {
      bounds_of(n.first, n.count, n.lo, n.hi);
      continue;
    }
    const Node &a = nodes_[n.left], &b = nodes_[n.right];
    for (int k = 0; k < 3; ++k) {
      n.lo[k] = std::min(a.lo[k], b.lo[k]);
      n.hi[k] = std::max(a.hi[k], b.hi[k]);
    }
  }
}

template <typename Visit>
void TriangleBVH::traverse(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double tmin, double& tmax,
                           Visit&& visit) const {
  if (nodes_.empty()) return;
  const Eigen::Vector3d inv(1.0 / d[0], 1.0 / d[1], 1.0 / d[2]);
  int stack[128];
  int top = 0;
  stack[top++] = 0;
  while (top > 0) {
    const Node& n = nodes_[stack[--top]];
    double enter;
    if (!slab(n.lo, n.hi, o, inv, tmin, tmax, enter)) continue;
    if (n.left < 0) {
      for (int i = n.first; i < n.first + n.count; ++i) {
        const int f = order_[i];
        const double t = ray_triangle(o, d, vertex(faces_[3 * f]), vertex(faces_[3 * f + 1]), vertex(faces_[3 * f + 2]));
        if (t > tmin) visit(t, f, tmax);
      }
    } else if (top + 2 <= 128) {
      stack[top++] = n.left;
      stack[top++] = n.right;
    }
  }
}

void TriangleBVH::all_hits(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double tmin,
                           std::vector<RayHit>& out) const {
  double tmax = std::numeric_limits<double>::infinity();
  traverse(o, d, tmin, tmax, [&](double t, int f, double&) { out.push_back({t, f, owner_[f]}); });
}

bool TriangleBVH::nearest(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double tmin, RayHit& hit) const {
  double tmax = std::numeric_limits<double>::infinity();
  bool found = false;
  traverse(o, d, tmin, tmax, [&](double t, int f, double& cap) {
    if (t < cap) {
      cap = t;  // boxes beyond the nearest hit so far are skipped
      hit = {t, f, owner_[f]};
      found = true;
    }
  });
  return found;
}

bool TriangleBVH::farthest(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double tmin, RayHit& hit) const {
  double tmax = std::numeric_limits<double>::infinity();
  bool found = false;
  traverse(o, d, tmin, tmax, [&](double t, int f, double&) {
    if (!found || t > hit.t) {
      hit = {t, f, owner_[f]};
      found = true;
    }
  });
  return found;
}

}  // namespace musclerig::mesh
