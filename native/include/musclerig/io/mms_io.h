// `.mms` muscle parameter files (thesis Figure 4.19): one `KEY = value` per line.
//
//   .IV FILE NAME = triceps_longhead.iv
//   TIME STEP FOR THE SIMULATION = 0.4
//   DEGREE OF SUBDIVISION IN X = 8
//   DEGREE OF SUBDIVISION IN Y = 7
//   ELASTICITY CONSTANT (H) = 0.0
//   ELASTICITY CONSTANT (V) = 5.0
//   CURVATURE CONSTANT (H) = 0.0
//   CURVATURE CONSTANT (V) = 5.0
//   TOTAL MASS = 16.0
//   DAMPING = 0.5
//   LENGTH STEPSIZE = 0.5
//
// MuscleRig also reads (and writes when not at their defaults) INTEGRATOR = rk4 | implicit,
// VOLUME = approx | exact, ACTIVATION, MAX CONTRACTION, SUBSTEPS and FIBER STIFFNESS. Blank lines and lines starting
// with '#' are ignored. An unknown or repeated key, a missing '=', a bad value, or a missing
// .IV FILE NAME is a ParseError with the line number.
#pragma once

#include <string>

#include "musclerig/muscle/muscle.h"

namespace musclerig::io {

muscle::MuscleParams parse_mms(const std::string& text, const std::string& file);
muscle::MuscleParams read_mms(const std::string& path);
std::string write_mms(const muscle::MuscleParams& p);
// The mesh file named by the parameters, resolved relative to the .mms file's folder.
std::string mms_mesh_path(const std::string& mms_path, const muscle::MuscleParams& p);

}  // namespace musclerig::io
