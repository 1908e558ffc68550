// The BODY template (`.tpl`) and joint limits (`.jts`) as data: what the files say, validated,
// before any skeleton is built from them. Lengths in millimetres, angles in radians, orientation
// vectors are rotation vectors (axis times angle). See docs/skeleton.md for the conventions.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "musclerig/io/block_format.h"

namespace musclerig::skeleton {

enum class FieldKind { Number, Integer, Vector3, Word };

// One positional field of a template section: the template's entries carry meaning by position,
// their comments are labels (kept for writing, not trusted for meaning).
struct Field {
  const char* key;      // identifier used by the skeleton builder, e.g. "r_knee_offset"
  FieldKind kind;
  const char* comment;  // the comment Appendix A prints for it
};

struct Value {
  Eigen::Vector3d vec = Eigen::Vector3d::Zero();  // Vector3
  double number = 0.0;                           // Number, Integer
  std::string word;                              // Word
  std::string comment;                           // as read (or the schema's comment)
  io::TextPos pos;                               // where it was read (line 0: not from a file)
};

// A block of positional fields.
struct Section {
  const std::vector<Field>* schema = nullptr;
  std::vector<Value> values;  // [schema->size()] when present, else empty
  bool present() const { return !values.empty(); }
  // Throws ValidationError if key is not in the schema or the section is absent.
  const Value& at(std::string_view key) const;
};

// Schemas, in Appendix A order.
const std::vector<Field>& body_header_schema();  // BODY / DEFAULT version 2: 5 fields
const std::vector<Field>& skeleton_schema();     // TEMPLATE / SKELETON / DEFAULT version 2: 67 fields
const std::vector<Field>& digits_schema();       // RIGHT_HAND, LEFT_HAND, RIGHT_FOOT, LEFT_FOOT: 30 fields

// The four optional digit blocks, in file order.
enum DigitBlock { kRightHand = 0, kLeftHand = 1, kRightFoot = 2, kLeftFoot = 3, kDigitBlockCount = 4 };
const char* digit_block_name(int block);  // "RIGHT_HAND", ...

struct Template {
  std::string file;  // where it was read from ("" if built in memory)
  Section header;    // BODY name, orientation_mode, handling_mode, total_height, jointfile
  Section skeleton;  // the 67 skeleton fields
  Section digits[kDigitBlockCount];

  const Eigen::Vector3d& vec(std::string_view key) const { return skeleton.at(key).vec; }
  double number(std::string_view key) const { return skeleton.at(key).number; }
  std::string name() const { return header.at("name").word; }
  double total_height() const { return header.at("total_height").number; }
  std::string joint_file() const { return header.at("jointfile").word; }
};

// One `.jts` line: [min, default, max] for the DOF named by the comment.
struct DofLimit {
  std::string name;
  double min = 0.0, value = 0.0, max = 0.0;  // value: the default
  io::TextPos pos;
};

struct JointLimits {
  std::string file;
  std::vector<DofLimit> dofs;  // in file order
  const DofLimit* find(std::string_view name) const;
};

}  // namespace musclerig::skeleton
