#include "musclerig/muscle/params.h"

#include <cmath>
#include <sstream>

#include "musclerig/core/errors.h"

namespace musclerig::muscle {
namespace {

std::string number_text(double v) {
  std::ostringstream o;
  o << v;
  return o.str();
}

}  // namespace

const std::vector<ParamInfo>& muscle_param_table() {
  static const std::vector<ParamInfo> table = {
#define MUSCLERIG_ROW(field, type, kind, label, key, mkey, lo, hi, soft, def, thesis, unit, flags, choices, doc) \
  {#field, ParamKind::kind, label, key, mkey, lo, hi, soft, def, thesis, unit, flags, choices, doc},
      MUSCLERIG_MUSCLE_PARAMS(MUSCLERIG_ROW)
#undef MUSCLERIG_ROW
  };
  return table;
}

int find_param(const std::string& s) {
  const auto& t = muscle_param_table();
  for (size_t i = 0; i < t.size(); ++i)
    if (s == t[i].name || s == t[i].mms_key || s == t[i].model_key) return static_cast<int>(i);
  return -1;
}

double get_param(const MuscleParams& p, int i) {
  int k = 0;
#define MUSCLERIG_GET(field, type, kind, label, key, mkey, lo, hi, soft, def, thesis, unit, flags, choices, doc) \
  if (i == k++) return static_cast<double>(p.field);
  MUSCLERIG_MUSCLE_PARAMS(MUSCLERIG_GET)
#undef MUSCLERIG_GET
  throw ValidationError("muscle parameters: no parameter " + std::to_string(i));
}

void set_param(MuscleParams& p, int i, double v) {
  int k = 0;
#define MUSCLERIG_SET(field, type, kind, label, key, mkey, lo, hi, soft, def, thesis, unit, flags, choices, doc) \
  if (i == k++) {                                                                                                 \
    p.field = static_cast<type>(ParamKind::kind == ParamKind::Real ? v : std::round(v));                          \
    return;                                                                                                       \
  }
  MUSCLERIG_MUSCLE_PARAMS(MUSCLERIG_SET)
#undef MUSCLERIG_SET
  throw ValidationError("muscle parameters: no parameter " + std::to_string(i));
}

namespace {

// The "name:doc" items of an enum's choices; part 0 the names, 1 the docs.
std::vector<std::string> choice_parts(const ParamInfo& info, int part) {
  std::vector<std::string> out;
  const std::string c = info.choices;
  size_t a = 0;
  while (!c.empty()) {
    const size_t b = c.find('|', a);
    const std::string item = c.substr(a, b == std::string::npos ? std::string::npos : b - a);
    const size_t colon = item.find(':');
    out.push_back(part == 0 ? item.substr(0, colon) : (colon == std::string::npos ? "" : item.substr(colon + 1)));
    if (b == std::string::npos) break;
    a = b + 1;
  }
  return out;
}

}  // namespace

std::vector<std::string> param_choices(const ParamInfo& info) { return choice_parts(info, 0); }
std::vector<std::string> param_choice_docs(const ParamInfo& info) { return choice_parts(info, 1); }

std::string param_range_text(const ParamInfo& info) {
  if (info.kind == ParamKind::Enum) {
    const auto c = param_choices(info);
    std::string s;
    for (size_t i = 0; i < c.size(); ++i) s += (i ? (i + 1 == c.size() ? " or " : ", ") : "") + c[i];
    return s;
  }
  const std::string unit = *info.unit && std::string(info.unit) != "stiffness" && std::string(info.unit) != "mass" &&
                                   std::string(info.unit) != "mass/s"
                               ? std::string(" ") + info.unit
                               : "";
  if (info.flags & kOpenMin) return "above " + number_text(info.min) + ", up to " + number_text(info.max) + unit;
  return number_text(info.min) + " to " + number_text(info.max) + unit;
}

MuscleParams thesis_params() {
  MuscleParams p;
  const auto& t = muscle_param_table();
  for (size_t i = 0; i < t.size(); ++i) set_param(p, static_cast<int>(i), t[i].thesis_value);
  return p;
}

void MuscleParams::validate(const std::string& who) const {
  const auto& t = muscle_param_table();
  for (size_t i = 0; i < t.size(); ++i) {
    const ParamInfo& info = t[i];
    const double v = get_param(*this, static_cast<int>(i));
    const bool low = (info.flags & kOpenMin) ? !(v > info.min) : !(v >= info.min);
    if (!std::isfinite(v) || low || !(v <= info.max)) {
      std::ostringstream m;
      m << who << ": " << info.mms_key << " = " << v << " is out of range (" << param_range_text(info) << ")";
      throw ValidationError(m.str());
    }
  }
}

}  // namespace musclerig::muscle
