#include "musclerig/skeleton/template.h"

#include <cstring>

#include "musclerig/core/errors.h"

namespace musclerig::skeleton {

namespace {
constexpr FieldKind N = FieldKind::Number;
constexpr FieldKind I = FieldKind::Integer;
constexpr FieldKind V = FieldKind::Vector3;
constexpr FieldKind W = FieldKind::Word;
}  // namespace

const std::vector<Field>& body_header_schema() {
  static const std::vector<Field> s = {
      {"name", W, "BODY name"},
      {"orientation_mode", I, "orientation_mode"},
      {"handling_mode", I, "handling_mode"},
      {"total_height", N, "total_height"},
      {"jointfile", W, "jointfile"},
  };
  return s;
}

const std::vector<Field>& skeleton_schema() {
  static const std::vector<Field> s = {
      {"floor_to_root", N, "virtual_floor to average_position"},
      {"spine_orientation", V, "spine orientation at SKELETON_t root"},
      {"r_thigh_offset", V, "spine_origin to right thigh origin"},
      {"l_thigh_offset", V, "spine_origin to left thigh origin"},
      {"r_thigh_orientation", V, "right thigh orientation"},
      {"l_thigh_orientation", V, "left thigh orientation"},
      {"r_knee_offset", V, "right thigh to knee origin"},
      {"l_knee_offset", V, "left thigh to knee origin"},
      {"r_knee_orientation", V, "right knee orientation"},
      {"l_knee_orientation", V, "left knee orientation"},
      {"r_ankle_offset", V, "right knee to ankle origin"},
      {"l_ankle_offset", V, "left knee to ankle origin"},
      {"r_ankle_orientation", V, "right ankle orientation"},
      {"l_ankle_orientation", V, "left ankle orientation"},
      {"r_subtalar_offset", V, "right ankle to subtalar origin"},
      {"l_subtalar_offset", V, "left ankle to subtalar origin"},
      {"r_subtalar_orientation", V, "right subtalar orientation"},
      {"l_subtalar_orientation", V, "left subtalar orientation"},
      {"r_mid_foot_offset", V, "right subtalar to mid_foot origin"},
      {"l_mid_foot_offset", V, "left subtalar to mid_foot origin"},
      {"r_mid_foot_orientation", V, "right mid_foot orientation"},
      {"l_mid_foot_orientation", V, "left mid_foot orientation"},
      {"r_toe_offset", V, "right mid_foot to toe origin"},
      {"l_toe_offset", V, "left mid_foot to toe origin"},
      {"r_toe_orientation", V, "right toe orientation"},
      {"l_toe_orientation", V, "left toe orientation"},
      {"r_heel_extr_offset", V, "right subtalar to heel_extr origin"},
      {"l_heel_extr_offset", V, "left subtalar to heel_extr origin"},
      {"r_toe_base_offset", V, "right toe to toe_base origin"},
      {"l_toe_base_offset", V, "left toe to toe_base origin"},
      {"r_toe_extr_offset", V, "right toe to toe_extr origin"},
      {"l_toe_extr_offset", V, "left toe to toe_extr origin"},
      {"vl2_offset", V, "spine_origin to vertebra 2"},
      {"vl3_offset", V, "vertebra 2 to vertebra 3"},
      {"vt4_offset", V, "vertebra 3 to vertebra 4"},
      {"vt5_offset", V, "vertebra 4 to vertebra 5"},
      {"vt6_offset", V, "vertebra 5 to vertebra 6"},
      {"vc7_offset", V, "vertebra 6 to vertebra 7"},
      {"vc8_offset", V, "vertebra 7 to vertebra 8"},
      {"head_origin_offset", V, "vertebra 8 to head_origin"},
      {"vision_offset", V, "vertebra 8 to vision_origin"},
      {"vision_orientation", V, "vision orientation"},
      {"head_top_offset", V, "virtual floor to head_top"},
      {"r_clav_offset", V, "vertebra 5 to right clav origin"},
      {"l_clav_offset", V, "vertebra 5 to left clav origin"},
      {"r_clav_orientation", V, "right clav orientation"},
      {"l_clav_orientation", V, "left clav orientation"},
      {"r_scap_offset", V, "right clav to scap origin"},
      {"l_scap_offset", V, "left clav origin to scap origin"},
      {"r_scap_orientation", V, "right scapular orientation"},
      {"l_scap_orientation", V, "left scapular orientation"},
      {"r_shoulder_offset", V, "right scap to shoulder origin"},
      {"l_shoulder_offset", V, "left scap to shoulder origin"},
      {"r_shoulder_orientation", V, "right shoulder orientation"},
      {"l_shoulder_orientation", V, "left shoulder orientation"},
      {"r_elbow_offset", V, "right shoulder to elbow origin"},
      {"l_elbow_offset", V, "left shoulder to elbow origin"},
      {"r_elbow_orientation", V, "right elbow orientation"},
      {"l_elbow_orientation", V, "left elbow orientation"},
      {"r_wrist_offset", V, "right elbow to wrist origin"},
      {"l_wrist_offset", V, "left elbow to wrist origin"},
      {"r_wrist_orientation", V, "right wrist orientation"},
      {"l_wrist_orientation", V, "left wrist orientation"},
      {"r_hand_center_offset", V, "right wrist to hand center"},
      {"l_hand_center_offset", V, "left wrist to hand center"},
      {"r_hand_center_orientation", V, "right hand center orientation"},
      {"l_hand_center_orientation", V, "left hand center orientation"},
  };
  return s;
}

const std::vector<Field>& digits_schema() {
  static const std::vector<Field> s = {
      {"pinky_metac_offset", V, "wrist to pinky metac. origin"},
      {"pinky_metac_orientation", V, "metac_pinky_fl orientation"},
      {"pinky_fl1_offset", V, "metac_pinky_fl to pinky_fl1 origin"},
      {"pinky_fl1_orientation", V, "pinky_fl1 orientation"},
      {"pinky_fl2_length", N, "pinky_fl1 to pinky_fl2 origin"},
      {"pinky_fl3_length", N, "pinky_fl2 to pinky_fl3 origin"},
      {"pinky_extr_length", N, "pinky_fl3 to extrema origin"},
      {"ring_metac_orientation", V, "metac_ring_fl orientation"},
      {"ring_fl1_offset", V, "metac_ring_fl to ring_fl1 origin"},
      {"ring_fl1_orientation", V, "ring_fl1 orientation"},
      {"ring_fl2_length", N, "ring_fl1 to ring_fl2 origin"},
      {"ring_fl3_length", N, "ring_fl2 to ring_fl3 origin"},
      {"ring_extr_length", N, "ring_fl3 to extrema origin"},
      {"middle_fl1_offset", V, "middle to middle_fl1 origin"},
      {"middle_fl1_orientation", V, "middle_fl1 orientation"},
      {"middle_fl2_length", N, "middle_fl1 to middle_fl2 origin"},
      {"middle_fl3_length", N, "middle_fl2 to middle_fl3 origin"},
      {"middle_extr_length", N, "middle_fl3 to extrema origin"},
      {"index_metac_offset", V, "wrist to index metac. origin"},
      {"index_fl1_offset", V, "metac_index_fl to index_fl1 origin"},
      {"index_fl1_orientation", V, "index_fl1 orientation"},
      {"index_fl2_length", N, "index_fl1 to index_fl2 origin"},
      {"index_fl3_length", N, "index_fl2 to index_fl3 origin"},
      {"index_extr_length", N, "index_ext to extrema origin"},
      {"thumb_offset", V, "wrist to thumb origin"},
      {"thumb_piv_orientation", V, "thumb_piv orientation"},
      {"thumb_fl1_orientation", V, "thumb_fl1 orientation"},
      {"thumb_fl2_length", N, "thumb_fl1 to thumb_fl2 origin"},
      {"thumb_fl3_length", N, "thumb_fl2 to thumb_fl3 origin"},
      {"thumb_extr_length", N, "thumb_fl3 to extrema origin"},
  };
  return s;
}

const char* digit_block_name(int block) {
  static const char* names[kDigitBlockCount] = {"RIGHT_HAND", "LEFT_HAND", "RIGHT_FOOT", "LEFT_FOOT"};
  return names[block];
}

const Value& Section::at(std::string_view key) const {
  if (schema) {
    for (size_t i = 0; i < schema->size(); ++i) {
      if (key == (*schema)[i].key) {
        if (i >= values.size()) throw ValidationError("template field '" + std::string(key) + "' is absent");
        return values[i];
      }
    }
  }
  throw ValidationError("unknown template field '" + std::string(key) + "'");
}

const DofLimit* JointLimits::find(std::string_view name) const {
  for (const DofLimit& d : dofs)
    if (d.name == name) return &d;
  return nullptr;
}

}  // namespace musclerig::skeleton
