// The parameter table: one row per MuscleParams field, ranges refused by name, .mms keys found.
#include <gtest/gtest.h>

#include <set>
#include <string>

#include "musclerig/core/errors.h"
#include "musclerig/muscle/params.h"

using namespace musclerig;
using namespace musclerig::muscle;

TEST(Params, EveryRowReadsAndWritesItsField) {
  const auto& t = muscle_param_table();
  std::set<std::string> names, keys;
  MuscleParams p;
  for (size_t i = 0; i < t.size(); ++i) {
    names.insert(t[i].name);
    keys.insert(t[i].mms_key);
    EXPECT_DOUBLE_EQ(get_param(p, static_cast<int>(i)), t[i].default_value) << t[i].name;
    const double v = t[i].kind == ParamKind::Real ? 0.5 * (t[i].min + t[i].max) : t[i].max;
    set_param(p, static_cast<int>(i), v);
    EXPECT_DOUBLE_EQ(get_param(p, static_cast<int>(i)), v) << t[i].name;
    EXPECT_EQ(find_param(t[i].mms_key), static_cast<int>(i));
    EXPECT_EQ(find_param(t[i].model_key), static_cast<int>(i));
  }
  EXPECT_EQ(names.size(), t.size());
  EXPECT_EQ(keys.size(), t.size());
  EXPECT_EQ(find_param("NO SUCH KEY"), -1);
}

TEST(Params, OutOfRangeIsRefusedByItsKeyWithTheRange) {
  MuscleParams p;
  p.total_mass = 0.0;  // the range is open at 0
  try {
    p.validate("muscle 'm'");
    FAIL();
  } catch (const ValidationError& e) {
    EXPECT_STREQ(e.what(), "muscle 'm': TOTAL MASS = 0 is out of range (above 0, up to 1e+09)");
  }
  p = MuscleParams();
  p.mode = static_cast<SolveMode>(5);
  EXPECT_THROW(p.validate("m"), ValidationError);
  EXPECT_EQ(param_range_text(muscle_param_table()[find_param("MODE")]), "dynamic or quasi-static");
}

TEST(Params, TheThesisModelIsFigure419WithNoExtensions) {
  const MuscleParams t = thesis_params();
  EXPECT_EQ(t.points, 8);
  EXPECT_EQ(t.slices, 7);
  EXPECT_DOUBLE_EQ(t.time_step, 0.4);
  EXPECT_DOUBLE_EQ(t.elasticity_h, 0.0);
  EXPECT_EQ(t.mode, SolveMode::Dynamic);
  EXPECT_DOUBLE_EQ(t.shape_stiffness, 0.0);
  EXPECT_EQ(t.volume, VolumeMode::Approx);
  EXPECT_NO_THROW(t.validate("thesis"));
}
