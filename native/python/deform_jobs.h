// Checks shared by the binding units that write into the caller's vertex buffers.
#pragma once

#include <string>

#include "arrays.h"
#include "musclerig/muscle/system.h"

namespace musclerig::python {

using ArrayOutF = py::array_t<float, py::array::c_style>;

// The caller's own writable float32 [rows, 3] buffer, never a converted copy (which would be
// written and dropped).
inline ArrayOutF out_buffer(const py::object& out_obj, int rows, const std::string& who) {
  if (!py::isinstance<ArrayOutF>(out_obj)) throw ValidationError(who + ": out must be a C-contiguous float32 array");
  auto out = py::reinterpret_borrow<ArrayOutF>(out_obj);
  if (out.ndim() != 2 || out.shape(0) != rows || out.shape(1) != 3 || !out.writeable())
    throw ValidationError(who + ": out must be a writable float32 array of shape (" + std::to_string(rows) + ", 3)");
  return out;
}

// One deform's arrays checked against its binding (messages start with `who`): nodes float64
// [grid_nodes, 3], out writable float32 [vertex_count, 3], affine None or 3x4 / 4x4 (kept in
// `kept_affine` while the job runs).
inline muscle::DeformJob checked_job(const muscle::SurfaceBinding& b, const ArrayD& nodes, const py::object& out_obj,
                                     const py::object& affine, ArrayD& kept_affine, const std::string& who) {
  if (nodes.ndim() != 2 || nodes.shape(0) != b.grid_nodes || nodes.shape(1) != 3)
    throw ValidationError(who + ": nodes must be float64 (" + std::to_string(b.grid_nodes) + ", 3)");
  ArrayOutF out = out_buffer(out_obj, b.vertex_count, who);
  const double* aff = nullptr;
  if (!affine.is_none()) {
    kept_affine = affine.cast<ArrayD>();
    if (kept_affine.size() != 12 && kept_affine.size() != 16)
      throw ValidationError(who + ": affine must be 3x4 or 4x4");
    aff = kept_affine.data();
  }
  return muscle::DeformJob{&b, nodes.data(), out.mutable_data(), aff};
}

}  // namespace musclerig::python
