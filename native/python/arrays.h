// Array conventions shared by the binding units. Inputs: any numeric array converted to the
// documented dtype and shape (C order); outputs: float32 arrays of documented shape.
#pragma once

#include <string>

#include <pybind11/numpy.h>

#include "musclerig/core/errors.h"
#include "musclerig/io/limits.h"
#include "musclerig/mesh/trimesh.h"

namespace musclerig::python {

namespace py = pybind11;
using ArrayD = py::array_t<double, py::array::c_style | py::array::forcecast>;
using ArrayF = py::array_t<float, py::array::c_style | py::array::forcecast>;
using ArrayI = py::array_t<int, py::array::c_style | py::array::forcecast>;

// Checks an [n, cols] array; throws ValidationError naming `what`.
inline void check_shape(const py::array& a, py::ssize_t cols, const char* what) {
  if (a.ndim() != 2 || a.shape(1) != cols)
    throw ValidationError(std::string(what) + ": expected an array of shape (n, " + std::to_string(cols) + ")");
}

inline mesh::Vertices to_vertices(const ArrayD& a, const char* what = "vertices") {
  check_shape(a, 3, what);
  return Eigen::Map<const mesh::Vertices>(a.data(), a.shape(0), 3);
}

// Faces of a mesh of `vertex_count` vertices: ValidationError (a ValueError) naming `who`, the
// argument, the row and the index of a face that names no vertex.
inline void check_faces(const ArrayI& a, py::ssize_t vertex_count, const std::string& who, const char* what = "faces") {
  check_shape(a, 3, what);
  io::check_face_indices(a.data(), a.shape(0), 3, vertex_count, who, what);
}

inline mesh::Faces to_faces(const ArrayI& a, py::ssize_t vertex_count, const std::string& who, const char* what = "faces") {
  check_faces(a, vertex_count, who, what);
  return Eigen::Map<const mesh::Faces>(a.data(), a.shape(0), 3);
}

inline Eigen::Vector3d to_vec3(const ArrayD& a, const char* what) {
  if (a.size() != 3) throw ValidationError(std::string(what) + ": expected 3 numbers");
  return {a.data()[0], a.data()[1], a.data()[2]};
}

// float32 [rows, 3] copy of doubles laid out xyz.
inline py::array_t<float> xyz_f32(const double* data, py::ssize_t rows) {
  py::array_t<float> out({rows, py::ssize_t(3)});
  float* o = out.mutable_data();
  for (py::ssize_t i = 0; i < 3 * rows; ++i) o[i] = static_cast<float>(data[i]);
  return out;
}

// float64 [rows, 3] copy of doubles laid out xyz (exact values).
inline py::array_t<double> xyz_f64(const double* data, py::ssize_t rows) {
  py::array_t<double> out({rows, py::ssize_t(3)});
  std::copy(data, data + 3 * rows, out.mutable_data());
  return out;
}

inline py::array_t<int> faces_i32(const mesh::Faces& F) {
  py::array_t<int> out({static_cast<py::ssize_t>(F.rows()), py::ssize_t(3)});
  std::copy(F.data(), F.data() + F.size(), out.mutable_data());
  return out;
}

}  // namespace musclerig::python
