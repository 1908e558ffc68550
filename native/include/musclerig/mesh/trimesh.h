// A triangle mesh as two flat arrays (libigl style): V [nv, 3] positions (mm), F [nf, 3] vertex
// indices, counter-clockwise seen from outside for a closed mesh.
#pragma once

#include <string>

#include <Eigen/Core>

namespace musclerig::mesh {

using Vertices = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;
using Faces = Eigen::Matrix<int, Eigen::Dynamic, 3, Eigen::RowMajor>;

struct TriMesh {
  Vertices V;
  Faces F;
  std::string name;  // file or object name, for messages
};

// Signed volume enclosed by a closed, outward-oriented mesh (mm^3).
double enclosed_volume(const Vertices& V, const Faces& F);

// Throws ValidationError naming the mesh when it is empty, has non-finite coordinates, indices out
// of range, degenerate (zero-area) faces, is not closed (boundary edges), not manifold (an edge
// shared by more than two faces), or encloses no volume. Faces inside out are flipped silently.
void validate_closed(TriMesh& m);

// An ellipsoid with semi-axes a, b, c (mm) along x, y, z, centred at the origin, polygonized on
// `rings` latitude bands and `segments` longitudes (poles are single vertices).
TriMesh ellipsoid(double a, double b, double c, int rings = 16, int segments = 24);

}  // namespace musclerig::mesh
