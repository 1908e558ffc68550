// Muscle shapes as regular grids (thesis section 4.4.4): `slices` slices perpendicular to the
// action line, `points` nodes per slice found by star-shaped rays from the line, the outermost hit
// on the input mesh; one single node at each extremity.
//
// Node numbering: 0 = origin extremity, 1 + s*points + k = slice s (0 at the origin end), ray k,
// 1 + slices*points = insertion extremity.
#pragma once

#include <Eigen/Core>

#include "musclerig/mesh/trimesh.h"

namespace musclerig::muscle {

struct MuscleGrid {
  int slices = 0;  // Y in the .mms
  int points = 0;  // X in the .mms
  mesh::Vertices nodes;  // [2 + slices*points, 3] mm
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();     // the belly axis: first extremity
  Eigen::Vector3d insertion = Eigen::Vector3d::Zero();  // and last
  double rotation = 0.0;  // radians, angle of ray 0 about the axis

  int node_count() const { return 2 + slices * points; }
  int node(int slice, int k) const { return 1 + slice * points + ((k % points) + points) % points; }
  int last() const { return 1 + slices * points; }
};

// The closed, outward-oriented triangulation of a grid with these dimensions: fans at the two
// extremities and two triangles per quad in between.
mesh::Faces grid_faces(int slices, int points);

// Both triangulations of every quad of such a grid (each quad split along one diagonal and then the
// other), the fans twice: a surface counted twice, so its enclosed volume (twice the grid's) and
// that volume's gradient are mirror-symmetric, whichever way the grid's rays turn.
mesh::Faces grid_faces_both_diagonals(int slices, int points);

// The mesh's principal axis end to end: through the area-weighted centroid along the direction of
// largest spread, from the lowest to the highest vertex projection.
void principal_axis(const mesh::TriMesh& m, Eigen::Vector3d& origin, Eigen::Vector3d& insertion);

// The perpendicular directions of ray k = 0 and k = points/4 (a right-handed frame with the axis).
void slice_basis(const Eigen::Vector3d& axis, double rotation, Eigen::Vector3d& e1, Eigen::Vector3d& e2);

// Resamples a closed mesh. Throws ValidationError naming the slice (and ray) when the line leaves
// the mesh or a ray misses, and for bad counts (slices >= 1, points >= 3).
MuscleGrid resample(const mesh::TriMesh& m, int slices, int points, const Eigen::Vector3d& origin,
                    const Eigen::Vector3d& insertion, double rotation = 0.0);

}  // namespace musclerig::muscle
