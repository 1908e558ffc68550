// The skin's settings, declared once (as the muscle parameters are: see muscle/params.h). Each
// row: the SkinParams field and type, kind, the label shown in Blender, the .M file's key (in the
// `inst skin` instance), the valid range (refused outside, never clamped), a slider maximum, the
// default, the unit and a one-line doc. The .M reader and writer, validation, the bindings
// (`skin_parameters()`), the Blender properties and the panel iterate it.
#pragma once

#include <string>
#include <vector>

namespace musclerig::skin {

enum class SkinParamKind { Real, Int };

// P(field, type, kind, label, .M key, min, max, soft max, default, unit, doc)
#define MUSCLERIG_SKIN_PARAMS(P)                                                                               \
  P(rays, int, Int, "Rays", "rays", 6, 128, 48, 16, "",                                                        \
    "Rays per contour around a limb (the torso's contours take twice as many)")                                \
  P(sections, int, Int, "Sections per Link", "sections", 2, 64, 16, 6, "",                                     \
    "Contours along each limb link (upper arm, forearm, hand, thigh, shank, foot)")                            \
  P(torso_sections, int, Int, "Torso Sections", "torso_sections", 6, 200, 60, 24, "",                          \
    "Contours along the torso, from the crotch to the top of the head")                                        \
  P(transitions, int, Int, "Junction Sections", "transitions", 1, 8, 4, 2, "",                                 \
    "Contours that carry the skin from the torso to a limb's first contour")                                   \
  P(tessellation, int, Int, "Tessellation", "tessellation", 1, 8, 4, 2, "",                                    \
    "Vertices per B-spline span in each direction")                                                            \
  P(ray_length, double, Real, "Ray Length", "ray_length", 1, 1e5, 1000, 400, "mm",                             \
    "How far a ray looks from the skeleton for the outermost surface")                                         \
  P(threshold, double, Real, "Metaball Threshold", "threshold", 0.001, 100, 5, 0.6, "",                        \
    "Density at which the blended metaballs' surface lies (Blender's metaball threshold)")                     \
  P(joint_zone, double, Real, "Joint Zone", "joint_zone", 0, 0.5, 0.5, 0.35, "",                               \
    "Fraction of the shorter link over which contours turn from one link to the next at a joint")             \
  P(smoothing, int, Int, "Junction Smoothing", "smoothing", 0, 50, 10, 4, "",                                  \
    "Smoothing passes over the band where a limb's patch meets the torso's (0 = a crease)")

struct SkinParams {
#define MUSCLERIG_SKIN_FIELD(field, type, kind, label, key, lo, hi, soft, def, unit, doc) type field = def;
  MUSCLERIG_SKIN_PARAMS(MUSCLERIG_SKIN_FIELD)
#undef MUSCLERIG_SKIN_FIELD
  // Throws ValidationError naming `who` and the parameter's .M key for a value out of range.
  void validate(const std::string& who) const;
};

struct SkinParamInfo {
  const char* name;
  SkinParamKind kind;
  const char* label;
  const char* model_key;
  double min, max, soft_max, default_value;
  const char* unit;
  const char* doc;
};

const std::vector<SkinParamInfo>& skin_param_table();
int find_skin_param(const std::string& name_or_key);  // -1 if none
double get_skin_param(const SkinParams& p, int i);
void set_skin_param(SkinParams& p, int i, double value);

}  // namespace musclerig::skin
