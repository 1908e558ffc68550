// A BODY skeleton instance compiled from a template, its joint limits and the five normalization
// parameters (thesis sections 3.2 and 5.4.1). Flat arrays, one entry per joint / DOF / site;
// validated once here, so kinematics never checks again.
//
// Frames (see docs/skeleton.md): the BODY frame has x to the body's right, y to its front, z up,
// millimetres, z = 0 at the virtual floor. Rotation matrices are 3x3 row-major, mapping a frame's
// local coordinates to BODY coordinates.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "musclerig/skeleton/template.h"

namespace musclerig::skeleton {

// The BODY instance's normalization parameters (names as in the `.M` model file).
struct Normalization {
  double total_height = 0.0;        // mm, head top above the floor; 0 = the template's own height
  double frontal_ratio = 1.0;       // scales front-back (y) extents of the whole body
  double high_lateral_scale = 1.0;  // scales left-right (x) extents of the spine, head and arms
  double low_lateral_scale = 1.0;   // scales left-right (x) extents of the pelvis and legs
  double spine_ratio = 1.0;         // height of the spine origin (leg length) relative to the
                                    // template; the trunk takes up the rest of total_height
};

struct Skeleton {
  std::string template_name;
  double template_height = 0.0;  // mm, the template's total_height
  Normalization normalization;   // as given, total_height resolved
  double lower_scale[3] = {1, 1, 1};  // x, y, z scale of lower-region offsets
  double upper_scale[3] = {1, 1, 1};  // x, y, z scale of upper-region offsets

  int njoint = 0;
  int ndof = 0;
  int nsite = 0;

  // ---- joints [njoint] ----
  std::vector<std::string> joint_name;
  std::vector<int> joint_parent;        // -1 for a tree root; parents come before children
  std::vector<double> joint_offset;     // [njoint*3] mm, origin in the parent's last frame (scaled)
  std::vector<double> joint_base;       // [njoint*9] base frame relative to the parent's frame
  std::vector<uint8_t> joint_family;    // 1: base relative to the parent's family frame, else to its last
  std::vector<int> joint_dof_adr;       // first DOF of the joint
  std::vector<int> joint_dof_num;       // 1..6
  std::vector<uint8_t> joint_counted;   // one of the thesis's 31 joints
  std::vector<uint8_t> joint_region;    // 0 lower, 1 upper

  // ---- DOFs [ndof], in joint order, each joint's in composition order ----
  std::vector<std::string> dof_name;
  std::vector<int> dof_joint;
  std::vector<int> dof_power;           // 0, 1, 2: axis z, x, y of the joint's base frame
  std::vector<uint8_t> dof_translation; // 1: slides (mm), 0: turns (radians)
  std::vector<double> dof_min, dof_default, dof_max;

  // ---- sites [nsite] ----
  std::vector<std::string> site_name;
  std::vector<int> site_joint;
  std::vector<double> site_offset;      // [nsite*3] mm in the joint's last frame (scaled)
  std::vector<double> site_rot;         // [nsite*9] site frame relative to the joint's last frame

  int joint_index(std::string_view name) const;  // -1 if absent
  int dof_index(std::string_view name) const;    // -1 if absent
  int site_index(std::string_view name) const;   // -1 if absent
  int counted_joints() const;                    // 31 for the BODY
  int counted_dofs() const;                      // 62 for the BODY
};

// Builds an instance. `limits` may be null (rotations get [-pi, 0, pi], slides [-1000, 0, 1000] mm);
// otherwise it must list every BODY DOF. Throws ValidationError naming the parameter, the file and
// the DOF on bad input.
Skeleton build_skeleton(const Template& tpl, const JointLimits* limits, const Normalization& norm = {});

}  // namespace musclerig::skeleton
