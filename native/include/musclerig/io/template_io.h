// Reading and writing `.tpl` templates and `.jts` joint limits (Appendix A).
// Errors: musclerig::ParseError with the file, line and column of the offending item.
#pragma once

#include <string>

#include "musclerig/core/text_file.h"
#include "musclerig/skeleton/template.h"

namespace musclerig::io {

skeleton::Template parse_template(const std::string& text, const std::string& file);
skeleton::Template read_template(const std::string& path);
std::string write_template(const skeleton::Template& tpl);

// `known_dofs`: the DOF names a limit may name (see skeleton::body_dof_names()); an unknown or
// repeated name, a vector that is not [min, default, max] with min <= default <= max, is an error.
skeleton::JointLimits parse_joint_limits(const std::string& text, const std::string& file);
skeleton::JointLimits read_joint_limits(const std::string& path);
std::string write_joint_limits(const skeleton::JointLimits& limits);

}  // namespace musclerig::io
