// The BODY topology (thesis section 3.2, Figure 3.2): which joints exist, their parents, which
// template fields place them, and their DOF nodes in composition order.
//
// Every DOF node turns about (or, for the global positioning DOFs, slides along) the z axis of its
// own frame. Frames of one joint differ by powers of P, the 120-degree turn about (1,1,1)
// (P e_x = e_y, P e_y = e_z, P e_z = e_x); a DOF's `power` k picks the frame whose z lies along
// its anatomical axis. In the joint's base frame that axis is z for k = 0, x for k = 1, y for k = 2.
#pragma once

#include <string>
#include <vector>

namespace musclerig::skeleton {

enum class Region { Lower, Upper };  // which normalization parameters scale a joint's offset

struct DofSpec {
  std::string name;
  int power = 0;             // 0, 1 or 2 (see above)
  bool translation = false;  // global positioning DOFs tr_* and virtual_floor slide, all others turn
};

struct JointSpec {
  std::string name;
  std::string parent;       // "" for a tree root
  std::string offset_key;   // template field placing the origin in the parent's last frame; "" = none
  std::string orientation_key;  // template field: base = parent's last frame * R(field); "" = the
                                // base is the parent's family frame (see kinematics.h)
  std::vector<DofSpec> dofs;    // composition order (the joint's Euler sequence)
  Region region = Region::Lower;
  bool counted = true;  // one of the thesis's 31 joints / 62 DOFs
  int section = -1;     // -1: fields of the SKELETON section; else the digit block (template.h) that
                        // places it, whose "..._length" fields are offsets along x
};

struct SiteSpec {  // a functional location: a point (and frame) fixed to a joint
  std::string name;
  std::string joint;
  std::string offset_key;
  std::string orientation_key;  // "" = the joint's last frame
  Region region = Region::Lower;
  int section = -1;             // as JointSpec::section
};

// Joints in tree order (every parent before its children).
const std::vector<JointSpec>& body_joints();
const std::vector<SiteSpec>& body_sites();
// Every DOF name a `.jts` file may list, in topology order (the hands' included).
const std::vector<std::string>& body_dof_names();

// The finger joints of one hand (side "r" or "l"), placed by its digit block. The thesis does not
// define how hand frames compose; see docs/skeleton.md for the reading MuscleRig uses (under it
// the left and right hands, built from their own numbers, mirror to a few millimetres).
std::vector<JointSpec> hand_joints(const std::string& side);
std::vector<SiteSpec> hand_sites(const std::string& side);

}  // namespace musclerig::skeleton
