// Mesh files. OBJ, PLY, OFF and STL through OpenMesh; Open Inventor (.iv) triangle sets
// (Coordinate3 + IndexedFaceSet, the thesis's muscle files) with our own reader.
#pragma once

#include <string>

#include "musclerig/mesh/trimesh.h"

namespace musclerig::io {

// Reads a triangle mesh (polygons are fan-triangulated). Throws ParseError naming the file (with
// line and column for .iv) and ValidationError for unusable content. Does not check closedness.
mesh::TriMesh read_mesh(const std::string& path);
// Writes OBJ (1-based indices).
void write_obj(const std::string& path, const mesh::Vertices& V, const mesh::Faces& F);

}  // namespace musclerig::io
