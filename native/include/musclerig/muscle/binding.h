// The artist's high-resolution mesh follows the simulated grid: each vertex is bound to its
// closest grid triangle (barycentric coordinates of the closest point plus an offset in that
// triangle's frame), so at rest the binding reproduces the vertex exactly.
#pragma once

#include <vector>

#include "musclerig/mesh/trimesh.h"

namespace musclerig::muscle {

struct SurfaceBinding {
  int vertex_count = 0;
  int grid_nodes = 0;          // nodes of the grid it was bound to
  std::vector<int> corners;    // [nv*3] the grid nodes of the vertex's closest grid triangle
  std::vector<double> bary;    // [nv*3] barycentric coordinates of the closest point
  std::vector<double> offset;  // [nv*3] offset along (edge, normal x edge, normal) of that triangle
};

SurfaceBinding bind_surface(const mesh::Vertices& grid_nodes, const mesh::Faces& grid_faces, const mesh::Vertices& hires);

// Writes the deformed vertices, out [nv*3] float32, from grid node positions nodes [n*3].
// With `affine` (3x4 row-major [R | t]), each vertex p is written as R p + t: e.g. world mm to an
// object's local metres in the same pass.
void deform_surface(const SurfaceBinding& b, const double* nodes, float* out, const double* affine = nullptr);

}  // namespace musclerig::muscle
