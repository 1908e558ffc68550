// The reverse case of contact (issue 19): a collider's own vertices kept out of the muscle.
//
// Contact keeps the muscle's nodes (contact.h) and its bound mesh's vertices (surface_contact.h)
// outside the colliders. That leaves the reverse case: a collider's sharp end, crest or rim lying
// inside the muscle between the muscle's vertices, every one of which is outside the collider (a
// bone's epicondyle or trochanter in a belly, a thin crest through it). Here, after the bound mesh
// is deformed and its vertices kept out, every collider vertex that lies inside the bound mesh, or
// within the gap of its surface, pushes the mesh's surface off it: the closest point of the mesh
// (its triangle and barycentric weights w) must move inward along the mesh's normal by
// gap - signed distance, and each of the triangle's corners takes w_k / sum w^2 of that (the least
// move of the corners that puts the surface point there). Per pass each mesh vertex takes the
// largest such move asked of it (Jacobi); the first half of the passes follow the forward
// projection (the mesh's vertices the last pass moved, out of the colliders again) so that the mesh
// wraps a bone's end from both sides; the rest are reverse passes alone, so that collider vertices
// asking one mesh vertex for different moves settle, and the last word is theirs. It is a local
// correction: a collider vertex more than 10 mm inside the mesh is left alone (the muscle's own shape
// holds the bone there, which no dent mends) and no mesh vertex moves more than 10 mm. It is a
// local correction of the shown surface, like surface_contact's, the same on every frame (live,
// baked, rendered), with no history.
//
// The bound mesh's inside and outside come from a closest point on it and the sign of that
// feature's pseudonormal (as mesh/closest_point.h), over a bounding-volume hierarchy whose
// hierarchy is built once on the rest mesh (SurfaceTopology, kept in the SurfaceBinding) and whose
// boxes are refitted on each frame's vertices, in a buffer each thread keeps: nothing allocates
// once a thread has handled a mesh this large. A collider vertex is asked only when it lies in the
// mesh's box; a query is bounded by the mesh's thickness (a point farther than that from the surface
// cannot be inside it), so the far ones are answered from the top boxes.
#pragma once

#include <memory>
#include <vector>

#include "musclerig/muscle/binding.h"
#include "musclerig/muscle/contact.h"

namespace musclerig::muscle {

// A closed mesh's triangles and the hierarchy over them (built on its rest vertices; its boxes are
// refitted on new vertices each time).
struct SurfaceTopology {
  int vertex_count = 0;
  std::vector<int> faces;      // [nf*3] outward (counter-clockwise from outside)
  std::vector<int> mate;       // [nf*3] per half-edge 3f+j (edge t[j] t[j+1]): the face across it, -1: none
  std::vector<int> order;      // leaf order -> face
  std::vector<int> node_a;     // per node (pre-order): inner: its right child (the left is the next node); leaf: first in order
  std::vector<int> node_count; // per node: leaf: its faces; inner: 0
  int face_count() const { return static_cast<int>(faces.size() / 3); }
  int node_total() const { return static_cast<int>(node_a.size()); }
};

// Builds the topology of the mesh V [nv*3] (mm, at rest), F [nf*3]. Throws ValidationError naming
// `name` for bad indices, non-finite vertices or no faces. Allocates.
std::shared_ptr<const SurfaceTopology> make_surface_topology(const double* V, int nv, const int* F, int nf,
                                                             const std::string& name);

// Figures of one mesh's last pass (for the tests and the tools; per thread).
struct ColliderPointStats {
  int points_asked = 0;     // collider vertices in the mesh's box
  int points_pushed = 0;    // of them, inside the mesh or within the gap of it (first pass)
  double max_depth = 0.0;   // world mm: the deepest collider vertex inside the mesh before (0: none)
  double max_after = 0.0;   // world mm: the deepest inside after the last pass (0: none)
  int passes = 0;
};

// As deform_surface_outside (surface_contact.h), then, when the binding has a surface topology
// (b.surface), the colliders' vertices pushed out of the mesh to the gap (see the top of this file).
// Returns the mesh vertices moved by either. Allocates nothing once a thread's buffers are sized.
int deform_surface_clear(const SurfaceBinding& b, const double* nodes, float* out, const double* affine,
                         const double* world_from_rest, const std::vector<const RigidCollider*>& colliders,
                         double gap, ColliderPointStats* stats = nullptr);

// The reverse pass alone on a mesh in world mm (X [nv*3], moved in place), for the tests: every
// collider vertex pushed out of the mesh to `gap` by `passes` alternations (forward projection of
// the mesh's vertices, in the first half of the passes, when `forward`). Returns the vertices moved.
int push_collider_points_out(const SurfaceTopology& T, double* X, const std::vector<const RigidCollider*>& colliders,
                             double gap, int passes, bool forward, ColliderPointStats* stats = nullptr);

}  // namespace musclerig::muscle
