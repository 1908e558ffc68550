// The muscle parameters, declared once. MUSCLERIG_MUSCLE_PARAMS lists every parameter with all
// that the rest of the system needs to know of it: the MuscleParams field and its type, the label
// shown in Blender, the .mms key (Figure 4.19 and MuscleRig's extensions), the .M file's mms
// instance key, the valid range (refused outside, never clamped), a slider range, the default, the
// value of the thesis's own model (Figure 4.19), the unit, flags and a one-line doc. The .mms
// reader and writer, validation, the Python bindings (`muscle_parameters()`), the Blender properties,
// the panel, the presets and the .M schema all iterate this table.
//
// Units: "mm" lengths (Blender shows them in the scene's unit system), "s" seconds, "mass" and
// "stiffness" in the .mms file's units, "" dimensionless. Enum values are the index of their choice.
#pragma once

#include <string>
#include <vector>

namespace musclerig::muscle {

enum class Integrator { RK4, Implicit };
enum class VolumeMode { Approx, Exact };
enum class SolveMode { Dynamic, QuasiStatic };

// Flags of a parameter.
enum ParamFlag : unsigned {
  kFigure = 1,        // printed in the thesis's Figure 4.19: always written to .mms files
  kOpenMin = 2,       // the minimum itself is not allowed (the range is "above min")
  kDynamicOnly = 4,   // only a dynamic muscle uses it
  kAnimated = 8,      // animatable per frame: part of each frame's input, not of the muscle's set-up
  kResamples = 16,    // changing it needs a new resampling of the shape
};

enum class ParamKind { Real, Int, Enum };

// P(field, type, kind, label, mms key, .M key, min, max, soft max, default, thesis, unit, flags,
//   choices (enums: "name:doc|name:doc"), doc)
#define MUSCLERIG_MUSCLE_PARAMS(P)                                                                           \
  P(time_step, double, Real, "Time Step", "TIME STEP FOR THE SIMULATION", "time_step", 0, 10, 0.1, 0.01, 0.4,  \
    "s", kFigure | kOpenMin | kDynamicOnly, "", "Largest integration step")                                    \
  P(points, int, Int, "Points per Slice (X)", "DEGREE OF SUBDIVISION IN X", "degree_of_subdivision_on_x", 3,    \
    1000, 64, 12, 8, "", kFigure | kResamples, "", "Nodes around each slice of the resampled shape")           \
  P(slices, int, Int, "Slices (Y)", "DEGREE OF SUBDIVISION IN Y", "degree_of_subdivision_on_y", 1, 1000, 64,   \
    12, 7, "", kFigure | kResamples, "", "Slices along the action line")                                       \
  P(elasticity_h, double, Real, "Elasticity (H)", "ELASTICITY CONSTANT (H)", "elasticity_horizontal", 0, 1e9,  \
    1000, 2, 0, "stiffness", kFigure, "", "Springs between neighbours within a slice")                         \
  P(elasticity_v, double, Real, "Elasticity (V)", "ELASTICITY CONSTANT (V)", "elasticity_vertical", 0, 1e9,    \
    1000, 5, 5, "stiffness", kFigure, "", "Springs between neighbouring slices")                               \
  P(curvature_h, double, Real, "Curvature (H)", "CURVATURE CONSTANT (H)", "curvature_horizontal", 0, 1e9,      \
    1000, 2, 0, "stiffness", kFigure, "", "Angular springs within a slice: resist bending around the line")    \
  P(curvature_v, double, Real, "Curvature (V)", "CURVATURE CONSTANT (V)", "curvature_vertical", 0, 1e9, 1000,  \
    5, 5, "stiffness", kFigure, "", "Angular springs along the line: resist bending of the meridians")         \
  P(total_mass, double, Real, "Total Mass", "TOTAL MASS", "total_mass", 0, 1e9, 1000, 20, 16, "mass",          \
    kFigure | kOpenMin | kDynamicOnly, "", "Mass of all particles together")                                   \
  P(damping, double, Real, "Damping", "DAMPING", "damping", 0, 1e9, 100, 3, 0.5, "mass/s",                     \
    kFigure | kDynamicOnly, "", "Velocity damping per particle (gamma)")                                       \
  P(length_stepsize, double, Real, "Length Stepsize", "LENGTH STEPSIZE", "length_stepsize", 0, 1e6, 100, 5,    \
    0.5, "mm", kFigure | kOpenMin, "",                                                                         \
    "Largest change of the line's length per iteration in the .mms simulator")                                 \
  P(integrator, Integrator, Enum, "Integrator", "INTEGRATOR", "integrator", 0, 1, 1, 0, 0, "", kDynamicOnly,    \
    "rk4:The thesis's fourth-order Runge-Kutta|implicit:Backward Euler by local/global iterations, stable at large steps", \
    "How a dynamic muscle is stepped through time")         \
  P(volume, VolumeMode, Enum, "Volume", "VOLUME", "volume", 0, 1, 1, 1, 0, "", 0,                              \
    "approx:Angular springs only, as in the thesis|exact:The rest volume is kept after every step",            \
    "How the muscle keeps its volume")                       \
  P(activation, double, Real, "Activation", "ACTIVATION", "activation", 0, 1, 1, 0, 0, "", kAnimated, "",       \
    "Isometric contraction, 0 to 1 (animatable): the belly shortens and thickens at constant line length")     \
  P(max_contraction, double, Real, "Max Contraction", "MAX CONTRACTION", "max_contraction", 0, 0.9, 0.9, 0.3,  \
    0.3, "", 0, "", "How much the belly shortens at activation 1")                                             \
  P(substeps, int, Int, "Substeps", "SUBSTEPS", "substeps", 0, 100000, 1000, 0, 0, "", kDynamicOnly, "",       \
    "Integration steps per frame; 0 = as many as the time step needs")                                         \
  P(fiber_stiffness, double, Real, "Fiber Stiffness", "FIBER STIFFNESS", "fiber_stiffness", 0, 1e9, 1000, 2,   \
    0, "stiffness", 0, "", "Pulls particles along the line toward their rest place in the belly")              \
  P(mode, SolveMode, Enum, "Mode", "MODE", "mode", 0, 1, 1, 1, 0, "", 0,                                        \
    "dynamic:Simulated through time from the start frame (mass, damping, jiggle): play from the start or bake " \
    "before rendering|quasi-static:Every frame is the equilibrium on that frame's line, with no history: "      \
    "scrubbing, any frame order, farm chunks and F12 give the same shapes without a bake",                    \
    "How a frame's shape is found")   \
  P(shape_stiffness, double, Real, "Shape Stiffness", "SHAPE STIFFNESS", "shape_stiffness", 0, 1e9, 1000, 50,  \
    0, "stiffness", 0, "",                                                                                     \
    "Pull toward the rest shape laid on the current line: keeps the belly on its line and the ends in shape")  \
  P(jiggle, double, Real, "Jiggle", "JIGGLE", "jiggle", 0, 1, 1, 0, 0, "", kDynamicOnly, "",                    \
    "How much of the rig's acceleration the muscle feels as inertia (0 = rides with the rig exactly)")         \
  P(contact_thickness, double, Real, "Contact Thickness", "CONTACT THICKNESS", "contact_thickness", 0, 1000,   \
    20, 0, 0, "mm", 0, "",                                                                                     \
    "Gap kept between the muscle's surface and the colliders it is given; 0 = no contact")                     \
  P(contact_friction, double, Real, "Contact Friction", "CONTACT FRICTION", "contact_friction", 0, 1, 1, 0, 0, \
    "", kDynamicOnly, "", "How much sliding over a collider is slowed, 0 (frictionless) to 1")

// The .mms parameters (Figure 4.19) and MuscleRig's extensions, at the defaults of the table.
struct MuscleParams {
  std::string mesh_file;  // .IV FILE NAME (relative to the .mms); not a parameter of the model
#define MUSCLERIG_FIELD(field, type, kind, label, key, mkey, lo, hi, soft, def, thesis, unit, flags, choices, doc) \
  type field = static_cast<type>(def);
  MUSCLERIG_MUSCLE_PARAMS(MUSCLERIG_FIELD)
#undef MUSCLERIG_FIELD

  // Throws ValidationError naming `who` and the parameter (its .mms key) for values out of range.
  void validate(const std::string& who) const;
};

// One row of the table, for code that iterates it.
struct ParamInfo {
  const char* name;        // MuscleParams field
  ParamKind kind;
  const char* label;       // shown in Blender
  const char* mms_key;     // .mms key
  const char* model_key;   // key in a .M file's mms instance
  double min, max, soft_max, default_value, thesis_value;
  const char* unit;
  unsigned flags;
  const char* choices;     // enums: "name:doc|name:doc"
  const char* doc;
};

const std::vector<ParamInfo>& muscle_param_table();
// Index of the parameter with this field name, .mms key or .M key; -1 if none.
int find_param(const std::string& name_or_key);
// The value of parameter i as a double (enums as their index), and setting it (no validation).
double get_param(const MuscleParams& p, int i);
void set_param(MuscleParams& p, int i, double value);
// The choices of an enum parameter, in order, and what each means.
std::vector<std::string> param_choices(const ParamInfo& info);
std::vector<std::string> param_choice_docs(const ParamInfo& info);
// The thesis's own model: Figure 4.19's values, dynamic, no extensions.
MuscleParams thesis_params();
// "0 to 10 s", "above 0, up to 1e9", "rk4 or implicit": the valid range in words.
std::string param_range_text(const ParamInfo& info);

}  // namespace musclerig::muscle
