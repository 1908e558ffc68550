// Volume of a closed triangulated surface and its exact preservation as a global constraint (the
// muscles' exact volume mode, beyond the thesis, whose angular springs control volume only
// approximately).
#pragma once

#include <vector>

#include "musclerig/mesh/trimesh.h"

namespace musclerig::mesh {

// Enclosed volume of the surface F over positions x [n*3].
double surface_volume(const mesh::Faces& F, const double* x);

// Moves the nodes with free[i] != 0 along the volume gradient until the volume is within
// `tolerance` (relative) of `target`, at most `iterations` Newton steps. grad is scratch [n*3].
// Returns the relative error left.
double project_volume(const mesh::Faces& F, const std::vector<unsigned char>& free, double target, double tolerance,
                      int iterations, double* x, std::vector<double>& grad);

}  // namespace musclerig::mesh
