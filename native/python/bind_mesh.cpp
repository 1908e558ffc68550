// Meshes: files, checks, ellipsoids. Vertices cross as float32 [n, 3] (mm), faces as int32 [m, 3].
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
  mesh::TriMesh m{to_vertices(V), to_faces(F), name};
  mesh::validate_closed(m);
  return faces_i32(m.F);
}

double volume_arrays(const ArrayD& V, const ArrayI& F) { return mesh::enclosed_volume(to_vertices(V), to_faces(F)); }

void write_obj_arrays(const std::string& path, const ArrayD& V, const ArrayI& F) {
  io::write_obj(path, to_vertices(V), to_faces(F));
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
}

}  // namespace musclerig::python
