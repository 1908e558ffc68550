// Mesh files through io::read_mesh, one target per format (MUSCLERIG_FUZZ_EXT: off, obj, ply,
// stl and iv, all MuscleRig's own readers). The input is the file;
// a mesh read is then checked for closedness as a muscle's mesh is (mesh::validate_closed).
#include <cstdint>

#include "../fuzz_common.h"
#include "musclerig/io/mesh_io.h"
#include "musclerig/mesh/trimesh.h"

#ifndef MUSCLERIG_FUZZ_EXT
#error "define MUSCLERIG_FUZZ_EXT (off, obj, ply, stl, iv)"
#endif

using namespace musclerig;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  fuzz::TempFile file(data, size, MUSCLERIG_FUZZ_EXT);
  if (!file.ok()) return 0;
  return fuzz::run_expecting_errors([&] {
    mesh::TriMesh m = io::read_mesh(file.path());
    mesh::validate_closed(m);
  });
}
