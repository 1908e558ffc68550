#include "musclerig/skeleton/topology.h"

namespace musclerig::skeleton {
namespace {

DofSpec R(const std::string& name, int power) { return {name, power, false}; }
DofSpec T(const std::string& name, int power) { return {name, power, true}; }

std::vector<JointSpec> make_joints() {
  std::vector<JointSpec> j;
  // Global positioning (not among the thesis's 31 joints). Translations along x, y, z, then
  // tilt (x), roll (y), turn (z); ending on a power-0 node keeps its last frame equal to its family
  // frame, so the body hangs from it unrotated at the zero pose.
  j.push_back({"skeleton_root", "", "floor_to_root", "",
               {T("tr_lateral", 1), T("tr_frontal", 2), T("tr_vertical", 0), R("rt_body_tilt", 1),
                R("rt_body_roll", 2), R("rt_body_turn", 0)},
               Region::Lower, false});
  j.push_back({"pelvic", "skeleton_root", "", "spine_orientation",
               {R("pelvic_tilt", 2), R("pelvic_torsion", 1), R("pelvic_roll", 0)}, Region::Lower, true});
  for (const char* s : {"r", "l"}) {
    const std::string p = std::string(s) + "_";
    j.push_back({p + "cp_pelvic", "pelvic", p + "thigh_offset", "",
                 {R(p + "cp_pelvic_roll", 0), R(p + "cp_pelvic_torsion", 1), R(p + "cp_pelvic_tilt", 2)},
                 Region::Lower, false});
    j.push_back({p + "hip", p + "cp_pelvic", "", p + "thigh_orientation",
                 {R(p + "hip_flexion", 0), R(p + "hip_abduct", 2), R(p + "hip_twisting", 1)}, Region::Lower, true});
    j.push_back({p + "knee", p + "hip", p + "knee_offset", p + "knee_orientation",
                 {R(p + "knee_flexion", 0), R(p + "knee_twisting", 1)}, Region::Lower, true});
    j.push_back({p + "ankle", p + "knee", p + "ankle_offset", p + "ankle_orientation",
                 {R(p + "ankle_flexion", 0)}, Region::Lower, true});
    j.push_back({p + "subtalar", p + "ankle", p + "subtalar_offset", p + "subtalar_orientation",
                 {R(p + "ankle_subtalar", 0)}, Region::Lower, true});
    j.push_back({p + "mid_foot", p + "subtalar", p + "mid_foot_offset", p + "mid_foot_orientation",
                 {R(p + "mid_foot", 0)}, Region::Lower, true});
    j.push_back({p + "toe", p + "mid_foot", p + "toe_offset", p + "toe_orientation",
                 {R(p + "toe_flexion", 0)}, Region::Lower, true});
  }
  // The spine: vl1 takes the spine orientation at the root, the other vertebrae stay in its frame
  // family. Lumbar vertebrae have no torsion, vt5 no tilt.
  j.push_back({"vl1", "skeleton_root", "", "spine_orientation", {R("vl1_tilt", 2)}, Region::Upper, true});
  j.push_back({"vl2", "vl1", "vl2_offset", "", {R("vl2_roll", 0), R("vl2_tilt", 2)}, Region::Upper, true});
  j.push_back({"vl3", "vl2", "vl3_offset", "", {R("vl3_roll", 0), R("vl3_tilt", 2)}, Region::Upper, true});
  j.push_back({"vt4", "vl3", "vt4_offset", "", {R("vt4_roll", 0), R("vt4_torsion", 1), R("vt4_tilt", 2)},
               Region::Upper, true});
  j.push_back({"vt5", "vt4", "vt5_offset", "", {R("vt5_roll", 0), R("vt5_torsion", 1)}, Region::Upper, true});
  for (const char* v : {"vt6", "vc7", "vc8"}) {
    const std::string n = v;
    const std::string parent = n == "vt6" ? "vt5" : (n == "vc7" ? "vt6" : "vc7");
    j.push_back({n, parent, n + "_offset", "", {R(n + "_roll", 0), R(n + "_torsion", 1), R(n + "_tilt", 2)},
                 Region::Upper, true});
  }
  // Arms hang from vt5. The rotate DOFs of clavicle and scapula use opposite frames on the two sides.
  for (const char* s : {"r", "l"}) {
    const std::string p = std::string(s) + "_";
    const int rot = p == "r_" ? 1 : 2;
    j.push_back({p + "clav", "vt5", p + "clav_offset", p + "clav_orientation",
                 {R(p + "clav_abduct", 0), R(p + "clav_rotate", rot)}, Region::Upper, true});
    j.push_back({p + "scap", p + "clav", p + "scap_offset", p + "scap_orientation",
                 {R(p + "scap_abduct", 0), R(p + "scap_rotate", rot)}, Region::Upper, true});
    j.push_back({p + "shoulder", p + "scap", p + "shoulder_offset", p + "shoulder_orientation",
                 {R(p + "shoulder_flexion", 0), R(p + "shoulder_abduct", 2), R(p + "shoulder_twisting", 1)},
                 Region::Upper, true});
    j.push_back({p + "elbow", p + "shoulder", p + "elbow_offset", p + "elbow_orientation",
                 {R(p + "elbow_flexion", 0), R(p + "elbow_twisting", 2)}, Region::Upper, true});
    j.push_back({p + "wrist", p + "elbow", p + "wrist_offset", p + "wrist_orientation",
                 {R(p + "wrist_flexion", 0), R(p + "wrist_pivot", 2)}, Region::Upper, true});
  }
  // The virtual floor: a vertical slide, at z = 0 in the zero pose.
  j.push_back({"virtual_floor", "", "", "", {T("virtual_floor", 0)}, Region::Lower, false});
  return j;
}

std::vector<SiteSpec> make_sites() {
  std::vector<SiteSpec> s;
  for (const char* side : {"r", "l"}) {
    const std::string p = std::string(side) + "_";
    s.push_back({p + "heel_extr", p + "subtalar", p + "heel_extr_offset", "", Region::Lower});
    s.push_back({p + "toe_base", p + "toe", p + "toe_base_offset", "", Region::Lower});
    s.push_back({p + "toe_extr", p + "toe", p + "toe_extr_offset", "", Region::Lower});
  }
  s.push_back({"head_origin", "vc8", "head_origin_offset", "", Region::Upper});
  // Appendix A labels this "virtual floor to head_top"; the numbers place it from vc8.
  s.push_back({"head_top", "vc8", "head_top_offset", "", Region::Upper});
  s.push_back({"vision", "vc8", "vision_offset", "vision_orientation", Region::Upper});
  for (const char* side : {"r", "l"}) {
    const std::string p = std::string(side) + "_";
    s.push_back({p + "hand_center", p + "wrist", p + "hand_center_offset", p + "hand_center_orientation",
                 Region::Upper});
  }
  s.push_back({"floor", "virtual_floor", "", "", Region::Lower});
  return s;
}

}  // namespace

std::vector<JointSpec> hand_joints(const std::string& side) {
  const std::string p = side + "_";
  const int block = side == "r" ? 0 : 1;  // RIGHT_HAND, LEFT_HAND
  std::vector<JointSpec> j;
  const auto add = [&](const std::string& name, const std::string& parent, const std::string& offset,
                       const std::string& orientation, const std::string& dof) {
    JointSpec js{p + name, parent.empty() ? p + "wrist" : p + parent, offset, orientation, {R(p + dof, 0)},
                 Region::Upper, false, block};
    j.push_back(js);
  };
  // Fingers: a metacarpal joint, then three phalanges along x. A finger whose metacarpal origin or
  // orientation is not given takes the previous finger's (ring: the pinky's origin; middle: the
  // ring's metacarpal; index: the ring's orientation).
  add("pinky_metac", "", "pinky_metac_offset", "pinky_metac_orientation", "pinky_metac_flexion");
  add("pinky_fl1", "pinky_metac", "pinky_fl1_offset", "pinky_fl1_orientation", "pinky_fl1_flexion");
  add("pinky_fl2", "pinky_fl1", "pinky_fl2_length", "", "pinky_fl2_flexion");
  add("pinky_fl3", "pinky_fl2", "pinky_fl3_length", "", "pinky_fl3_flexion");
  add("ring_metac", "", "pinky_metac_offset", "ring_metac_orientation", "ring_metac_flexion");
  add("ring_fl1", "ring_metac", "ring_fl1_offset", "ring_fl1_orientation", "ring_fl1_flexion");
  add("ring_fl2", "ring_fl1", "ring_fl2_length", "", "ring_fl2_flexion");
  add("ring_fl3", "ring_fl2", "ring_fl3_length", "", "ring_fl3_flexion");
  add("middle_fl1", "ring_metac", "middle_fl1_offset", "middle_fl1_orientation", "middle_fl1_flexion");
  add("middle_fl2", "middle_fl1", "middle_fl2_length", "", "middle_fl2_flexion");
  add("middle_fl3", "middle_fl2", "middle_fl3_length", "", "middle_fl3_flexion");
  add("index_metac", "", "index_metac_offset", "ring_metac_orientation", "index_metac_flexion");
  add("index_fl1", "index_metac", "index_fl1_offset", "index_fl1_orientation", "index_fl1_flexion");
  add("index_fl2", "index_fl1", "index_fl2_length", "", "index_fl2_flexion");
  add("index_fl3", "index_fl2", "index_fl3_length", "", "index_fl3_flexion");
  add("thumb_piv", "", "thumb_offset", "thumb_piv_orientation", "thumb_pivot");
  add("thumb_fl1", "thumb_piv", "", "thumb_fl1_orientation", "thumb_fl1_flexion");
  add("thumb_fl2", "thumb_fl1", "thumb_fl2_length", "", "thumb_fl2_flexion");
  add("thumb_fl3", "thumb_fl2", "thumb_fl3_length", "", "thumb_fl3_flexion");
  return j;
}

std::vector<SiteSpec> hand_sites(const std::string& side) {
  const std::string p = side + "_";
  std::vector<SiteSpec> s;
  for (const char* f : {"pinky", "ring", "middle", "index", "thumb"})
    s.push_back({p + f + "_tip", p + f + "_fl3", std::string(f) + "_extr_length", "", Region::Upper,
                 side == "r" ? 0 : 1});
  return s;
}

const std::vector<JointSpec>& body_joints() {
  static const std::vector<JointSpec> j = make_joints();
  return j;
}

const std::vector<SiteSpec>& body_sites() {
  static const std::vector<SiteSpec> s = make_sites();
  return s;
}

const std::vector<std::string>& body_dof_names() {
  static const std::vector<std::string> names = [] {
    std::vector<std::string> n;
    for (const JointSpec& j : body_joints())
      for (const DofSpec& d : j.dofs) n.push_back(d.name);
    for (const char* side : {"r", "l"})
      for (const JointSpec& j : hand_joints(side))
        for (const DofSpec& d : j.dofs) n.push_back(d.name);
    return n;
  }();
  return names;
}

}  // namespace musclerig::skeleton
