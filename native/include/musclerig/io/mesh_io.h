// Mesh files: OBJ, PLY (ASCII and binary), OFF and STL (ASCII and binary), and Open Inventor (.iv) triangle sets
// (Coordinate3 + IndexedFaceSet, the thesis's muscle files), each read by our own reader within the
// limits of io/limits.h: counts checked against the bytes that could hold them, every index checked.
#pragma once

#include <string>

#include "musclerig/mesh/trimesh.h"

namespace musclerig::io {

// Reads a triangle mesh (polygons are fan-triangulated; STL's equal corners merged). Throws
// ParseError naming the file, line and column (binary data: the element's header line, or the
// byte) for malformed content: counts the file cannot hold, non-finite numbers, indices out of
// range. Does not check closedness.
mesh::TriMesh read_mesh(const std::string& path);
// Writes OBJ (1-based indices); ValidationError for a face naming no vertex.
void write_obj(const std::string& path, const mesh::Vertices& V, const mesh::Faces& F);

}  // namespace musclerig::io
