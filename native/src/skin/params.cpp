#include "musclerig/skin/params.h"

#include <cmath>
#include <limits>
#include <sstream>

#include "musclerig/core/errors.h"

namespace musclerig::skin {

const std::vector<SkinParamInfo>& skin_param_table() {
  static const std::vector<SkinParamInfo> table = {
#define MUSCLERIG_SKIN_ROW(field, type, kind, label, key, lo, hi, soft, def, unit, doc) \
  {#field, SkinParamKind::kind, label, key, lo, hi, soft, def, unit, doc},
      MUSCLERIG_SKIN_PARAMS(MUSCLERIG_SKIN_ROW)
#undef MUSCLERIG_SKIN_ROW
  };
  return table;
}

int find_skin_param(const std::string& s) {
  const auto& t = skin_param_table();
  for (size_t i = 0; i < t.size(); ++i)
    if (s == t[i].name || s == t[i].model_key) return static_cast<int>(i);
  return -1;
}

double get_skin_param(const SkinParams& p, int i) {
  int k = 0;
#define MUSCLERIG_SKIN_GET(field, type, kind, label, key, lo, hi, soft, def, unit, doc) \
  if (i == k++) return static_cast<double>(p.field);
  MUSCLERIG_SKIN_PARAMS(MUSCLERIG_SKIN_GET)
#undef MUSCLERIG_SKIN_GET
  throw ValidationError("skin parameters: no parameter " + std::to_string(i));
}

void set_skin_param(SkinParams& p, int i, double v) {
  // An Int setting is rounded and cast to int: NaN, infinities and numbers past int's range have no
  // int (the cast would be undefined), so they are refused here, before it; in-range values are
  // checked against the setting's limits by validate().
  const auto& t = skin_param_table();
  if (i >= 0 && i < static_cast<int>(t.size()) && t[i].kind == SkinParamKind::Int &&
      !(std::abs(v) <= static_cast<double>(std::numeric_limits<int>::max()))) {
    std::ostringstream m;
    m << "skin parameters: " << t[i].model_key << " = " << v << " is not a whole number in range (" << t[i].min
      << " to " << t[i].max << ")";
    throw ValidationError(m.str());
  }
  int k = 0;
#define MUSCLERIG_SKIN_SET(field, type, kind, label, key, lo, hi, soft, def, unit, doc)        \
  if (i == k++) {                                                                              \
    p.field = static_cast<type>(SkinParamKind::kind == SkinParamKind::Real ? v : std::round(v)); \
    return;                                                                                    \
  }
  MUSCLERIG_SKIN_PARAMS(MUSCLERIG_SKIN_SET)
#undef MUSCLERIG_SKIN_SET
  throw ValidationError("skin parameters: no parameter " + std::to_string(i));
}

void SkinParams::validate(const std::string& who) const {
  const auto& t = skin_param_table();
  for (size_t i = 0; i < t.size(); ++i) {
    const double v = get_skin_param(*this, static_cast<int>(i));
    if (!std::isfinite(v) || v < t[i].min || v > t[i].max) {
      std::ostringstream m;
      m << who << ": " << t[i].model_key << " = " << v << " is out of range (" << t[i].min << " to " << t[i].max
        << (*t[i].unit ? std::string(" ") + t[i].unit : "") << ")";
      throw ValidationError(m.str());
    }
  }
}

}  // namespace musclerig::skin
