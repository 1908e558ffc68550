// Forward kinematics of a compiled Skeleton.
//
// For joint J with parent p (last frame L_p, family frame F_p, origin o_p):
//   origin   o_J = o_p + L_p * offset_J
//   base     B_J = (J.family ? F_p : L_p) * base_J
//   family   F_J = B_J * A_1(q_1) * ... * A_n(q_n), A_i a turn about axis (z, x, y for power 0, 1, 2)
//            (a slide DOF instead moves o_J along that axis of the current frame)
//   last     L_J = F_J * P^(power of the last DOF)
// Tree roots use identity frames and a zero origin for the missing parent.
#pragma once

#include <string_view>
#include <vector>

#include "musclerig/skeleton/skeleton.h"

namespace musclerig::skeleton {

// Per-pose results, sized once by make_state; forward_kinematics allocates nothing.
struct SkeletonState {
  std::vector<double> q;             // [ndof] DOF values: radians, or mm for slides
  std::vector<double> joint_origin;  // [njoint*3] mm, BODY frame
  std::vector<double> joint_basis;   // [njoint*9] B_J, the frame the joint's DOFs turn in
  std::vector<double> joint_family;  // [njoint*9] F_J
  std::vector<double> joint_frame;   // [njoint*9] L_J, the frame children and sites hang from
  std::vector<double> dof_frame;     // [ndof*9] each DOF node's own frame (its z is the DOF's axis,
                                     // after its rotation); the last DOF's equals L_J
  std::vector<double> site_pos;      // [nsite*3] mm
  std::vector<double> site_frame;    // [nsite*9]
};

// A state at the zero pose (all q = 0, the template's standing posture), kinematics evaluated.
SkeletonState make_state(const Skeleton& sk);
void forward_kinematics(const Skeleton& sk, SkeletonState& st);

// Clamps q [ndof] into [dof_min, dof_max]; returns the indices of the DOFs that were changed.
// Non-finite values are set to the DOF's default and reported too.
std::vector<int> clamp_to_limits(const Skeleton& sk, double* q);

}  // namespace musclerig::skeleton

namespace musclerig::skeleton {

// Sets one DOF by name; throws ValidationError naming the DOF when it is unknown or the value
// is not finite. Call forward_kinematics afterwards.
void set_dof(const Skeleton& sk, SkeletonState& st, std::string_view name, double value);

}  // namespace musclerig::skeleton
