// Meshes: files, checks, ellipsoids. Vertices cross as float32 [n, 3] (mm), faces as int32 [m, 3].
#include <algorithm>
#include <array>
#include <set>
#include <vector>

#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "arrays.h"
#include "bindings.h"
#include "musclerig/io/mesh_io.h"

namespace musclerig::python {
namespace {

py::tuple mesh_tuple(const mesh::TriMesh& m) {
  return py::make_tuple(xyz_f32(m.V.data(), m.V.rows()), faces_i32(m.F));
}

py::tuple read_mesh_arrays(const std::string& path) { return mesh_tuple(io::read_mesh(path)); }

py::tuple ellipsoid_arrays(double a, double b, double c, int rings, int segments) {
  return mesh_tuple(mesh::ellipsoid(a, b, c, rings, segments));
}

// Validates (and orients outward) a closed mesh; returns the possibly flipped faces.
py::array_t<int> validate_closed_arrays(const ArrayD& V, const ArrayI& F, const std::string& name) {
  mesh::Vertices v = to_vertices(V);  // V's shape first: V.shape(0) of a 0-d array is an IndexError
  mesh::Faces f = to_faces(F, v.rows(), "mesh '" + name + "'");
  mesh::TriMesh m{std::move(v), std::move(f), name};
  mesh::validate_closed(m);
  return faces_i32(m.F);
}

double volume_arrays(const ArrayD& V, const ArrayI& F) {
  const mesh::Vertices v = to_vertices(V);
  return mesh::enclosed_volume(v, to_faces(F, v.rows(), "mesh_volume"));
}

void write_obj_arrays(const std::string& path, const ArrayD& V, const ArrayI& F) {
  const mesh::Vertices v = to_vertices(V);
  io::write_obj(path, v, to_faces(F, v.rows(), "write_obj '" + path + "'"));
}

// A mesh about to be built elsewhere (Blender): shapes, finite coordinates, every face's indices;
// returns the triangles less those that repeat a corner or another triangle's corners (which
// change nothing drawn, and which Blender's Mesh.validate() would remove).
py::array_t<int> check_mesh_arrays(const ArrayD& V, const ArrayI& F, const std::string& name) {
  const mesh::Vertices v = to_vertices(V);
  for (Eigen::Index i = 0; i < v.rows(); ++i)
    if (!v.row(i).allFinite())
      throw ValidationError("mesh '" + name + "': vertices: row " + std::to_string(i) + " is not finite");
  const mesh::Faces f = to_faces(F, v.rows(), "mesh '" + name + "'");
  std::vector<int> kept;
  kept.reserve(static_cast<size_t>(f.size()));
  std::set<std::array<int, 3>> seen;
  for (Eigen::Index r = 0; r < f.rows(); ++r) {
    std::array<int, 3> t{f(r, 0), f(r, 1), f(r, 2)};
    std::sort(t.begin(), t.end());
    if (t[0] == t[1] || t[1] == t[2] || !seen.insert(t).second) continue;
    kept.insert(kept.end(), {f(r, 0), f(r, 1), f(r, 2)});
  }
  py::array_t<int> out({static_cast<py::ssize_t>(kept.size() / 3), py::ssize_t(3)});
  std::copy(kept.begin(), kept.end(), out.mutable_data());
  return out;
}

}  // namespace

void bind_mesh(py::module_& m) {
  m.def("read_mesh", &read_mesh_arrays, py::arg("path"),
        "(vertices float32 [n,3], faces int32 [m,3]) from .obj .ply .off .stl or .iv");
  m.def("write_obj", &write_obj_arrays, py::arg("path"), py::arg("vertices"), py::arg("faces"));
  m.def("ellipsoid", &ellipsoid_arrays, py::arg("a"), py::arg("b"), py::arg("c"), py::arg("rings") = 16,
        py::arg("segments") = 24, "a polygonized ellipsoid with semi-axes a, b, c (mm) along x, y, z");
  m.def("validate_closed_mesh", &validate_closed_arrays, py::arg("vertices"), py::arg("faces"),
        py::arg("name") = "mesh", "raise ValidationError unless closed and manifold; returns outward faces");
  m.def("mesh_volume", &volume_arrays, py::arg("vertices"), py::arg("faces"));
  m.def("check_mesh", &check_mesh_arrays, py::arg("vertices"), py::arg("faces"), py::arg("name") = "mesh",
        "raise ValidationError (a ValueError) naming the mesh, the argument and the row unless the vertices are "
        "finite [n, 3] and every face [m, 3] names one of them; returns the faces less those that repeat a corner "
        "or another face's corners (what Blender's Mesh.validate() would remove), int32 [k, 3]");
}

}  // namespace musclerig::python
