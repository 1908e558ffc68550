#include "musclerig/skin/groups.h"

#include <algorithm>
#include <cctype>
#include <utility>

namespace musclerig::skin {

const std::vector<std::string>& group_names() {
  static const std::vector<std::string> names = {
      "root",          "upper_torso",    "lower_torso",     "hip",
      "left_shoulder", "right_shoulder", "left_upper_arm",  "left_lower_arm",
      "right_upper_arm", "right_lower_arm", "left_upper_leg", "left_lower_leg",
      "right_upper_leg", "right_lower_leg", "left_ankle",   "right_ankle"};
  return names;
}

int group_index(std::string_view name) {
  std::string key(name);
  std::transform(key.begin(), key.end(), key.begin(), [](unsigned char c) { return std::tolower(c); });
  const auto& names = group_names();
  for (int g = 0; g < kGroupCount; ++g)
    if (names[g] == key) return g;
  // The model file's spellings (Figures 5.9 and 5.10) and their obvious variants.
  static const std::pair<const char*, int> aliases[] = {
      {"l_shoulder", kLeftShoulder},   {"r_shoulder", kRightShoulder},
      {"l_arm_upper", kLeftUpperArm},  {"l_arm_lower", kLeftLowerArm},
      {"r_arm_upper", kRightUpperArm}, {"r_arm_lower", kRightLowerArm},
      {"l_leg_upper", kLeftUpperLeg},  {"l_leg_lower", kLeftLowerLeg},
      {"r_leg_upper", kRightUpperLeg}, {"r_leg_lower", kRightLowerLeg},
      {"l_ankle", kLeftAnkle},         {"r_ankle", kRightAnkle},
      {"torso_upper", kUpperTorso},    {"torso_lower", kLowerTorso},
      {"hips", kHip},
  };
  for (const auto& [alias, g] : aliases)
    if (key == alias) return g;
  return -1;
}

std::string describe_groups(GroupMask mask) {
  std::string out;
  for (int g = 0; g < kGroupCount; ++g)
    if (mask & group_bit(g)) out += (out.empty() ? "" : ", ") + group_names()[g];
  return out;
}

}  // namespace musclerig::skin
