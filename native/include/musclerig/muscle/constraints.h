// Zonal constraints (thesis section 4.5.3): a region of a muscle held to another structure (a bone,
// an organ) that moves with a frame. Bound once at rest: each node of the region keeps its offset
// in that frame; every frame, `apply` turns the frame's pose into goal positions for those nodes.
#pragma once

#include <vector>

#include "musclerig/muscle/action_line.h"
#include "musclerig/muscle/muscle.h"

namespace musclerig::muscle {

struct ZonalConstraint {
  int frame = -1;                     // the frame the region is held to
  std::vector<int> nodes;             // grid nodes of the region
  std::vector<Eigen::Vector3d> local; // their positions in the frame when bound (mm)
  double stiffness = 1.0;
};

// Binds the nodes at their current positions to `frame`. Throws ValidationError for a missing
// frame, a node out of range, or a non-positive stiffness.
ZonalConstraint bind_zonal(const Muscle& m, const Frames& frames, int frame, const std::vector<int>& nodes,
                           double stiffness);

// Sets the muscle's goal stiffness and goal positions from the constraints at this pose (nodes in
// no constraint are left free). Call before each step.
void apply_zonal(Muscle& m, const std::vector<ZonalConstraint>& constraints, const Frames& frames);

}  // namespace musclerig::muscle
