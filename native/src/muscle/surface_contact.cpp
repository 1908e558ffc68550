#include "musclerig/muscle/surface_contact.h"

#include <Eigen/Dense>

namespace musclerig::muscle {

using Eigen::Matrix3d;
using Eigen::Vector3d;

int deform_surface_outside(const SurfaceBinding& b, const double* nodes, float* out, const double* affine,
                           const double* world_from_rest, const std::vector<const RigidCollider*>& colliders,
                           double gap) {
  deform_surface(b, nodes, out, nullptr);  // the rest frame, mm
  const int n = b.vertex_count;
  Matrix3d W;
  Vector3d t;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) W(r, c) = world_from_rest[4 * r + c];
    t[r] = world_from_rest[4 * r + 3];
  }
  const Matrix3d Winv = W.inverse();
  // Each collider's world box, grown by the gap: vertices outside it are not asked.
  constexpr int kMaxColliders = 64;
  Vector3d lo[kMaxColliders], hi[kMaxColliders];
  const int nc = std::min<int>(static_cast<int>(colliders.size()), kMaxColliders);
  for (int k = 0; k < nc; ++k) {
    colliders[k]->world_bounds(lo[k], hi[k]);
    lo[k].array() -= gap;
    hi[k].array() += gap;
  }
  int moved = 0;
  mesh::ClosestPoint cp;
  for (int i = 0; i < n; ++i) {
    float* o = out + 3 * i;
    Vector3d q = W * Vector3d(o[0], o[1], o[2]) + t;
    bool changed = false;
    for (int pass = 0; pass < 2; ++pass) {  // a vertex pushed out of one collider into another: once more
      bool again = false;
      for (int k = 0; k < nc; ++k) {
        if ((q.array() < lo[k].array()).any() || (q.array() > hi[k].array()).any()) continue;
        if (!colliders[k]->closest_world(q, cp) || cp.distance >= gap) continue;
        q = cp.point + gap * cp.normal;
        changed = again = true;
      }
      if (!again) break;
    }
    if (changed) {
      ++moved;
      const Vector3d p = Winv * (q - t);
      o[0] = static_cast<float>(p[0]);
      o[1] = static_cast<float>(p[1]);
      o[2] = static_cast<float>(p[2]);
    }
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
