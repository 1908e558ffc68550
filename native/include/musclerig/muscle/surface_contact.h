// The bound mesh's own vertices kept out of the colliders (issue 19).
//
// Contact is solved on the grid's nodes (contact.h): the muscle's springs and its volume carry it.
// The artist's mesh is bound between those nodes (binding.h), so where a collider is thinner than
// the grid's spacing (a bone's crest, a capsule's rim) a face of the mesh can still dip into it
// between two nodes that are both outside. After the deform, each vertex within reach of a collider
// is therefore moved out to the gap along the collider's normal at its closest point: a local
// correction of what the grid already resolved (it moves vertices by at most the dip, never the
// whole muscle), the same on every frame, live, baked and rendered, so nothing is history.
#pragma once

#include <vector>

#include "musclerig/muscle/binding.h"
#include "musclerig/muscle/contact.h"

namespace musclerig::muscle {

// As deform_surface (out float32 [vertex_count*3], `affine` 3x4 row-major from the rest frame to
// the output's space, or null), with every vertex kept `gap` mm outside `colliders`.
// `world_from_rest`: 4x4 row-major, world mm from rest-frame mm (a similarity: the muscle's frame).
// Returns the vertices moved. Allocates nothing.
int deform_surface_outside(const SurfaceBinding& b, const double* nodes, float* out, const double* affine,
                           const double* world_from_rest, const std::vector<const RigidCollider*>& colliders,
                           double gap);

}  // namespace musclerig::muscle
