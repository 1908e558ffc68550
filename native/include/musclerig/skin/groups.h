// The skin groups of Body Builder Plus (thesis 5.2.3): a bone, muscle or primitive belongs to one
// or more of fifteen body regions, and a skin contour samples only its own groups and the root
// group, so a bent arm never gets one contour spanning upper and lower arm, nor one piece covering
// both legs. Group 0 is the root group (sampled by every contour); the fifteen follow in the
// thesis's order. The model file's spellings (Figures 5.9-5.10: l_arm_upper, r_shoulder,
// left_ankle, ...) are accepted as aliases.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace musclerig::skin {

using GroupMask = std::uint32_t;  // bit g: group g

constexpr int kGroupCount = 16;
enum Group : int {
  kRoot = 0,
  kUpperTorso, kLowerTorso, kHip,
  kLeftShoulder, kRightShoulder,
  kLeftUpperArm, kLeftLowerArm, kRightUpperArm, kRightLowerArm,
  kLeftUpperLeg, kLeftLowerLeg, kRightUpperLeg, kRightLowerLeg,
  kLeftAnkle, kRightAnkle,
};

constexpr GroupMask group_bit(int g) { return GroupMask(1) << g; }
constexpr GroupMask kAllGroups = (GroupMask(1) << kGroupCount) - 1;

// The canonical names, index = group: "root", "upper_torso", ..., "right_ankle".
const std::vector<std::string>& group_names();
// The group a name (canonical or alias, case-insensitive) stands for, or -1.
int group_index(std::string_view name);
// "upper_torso, left_shoulder" (canonical names in group order); "" for an empty mask.
std::string describe_groups(GroupMask mask);

}  // namespace musclerig::skin
