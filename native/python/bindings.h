// Shared declarations of the musclerig_native binding units (one file per native unit).
#pragma once

#include <pybind11/pybind11.h>

namespace musclerig::python {
void bind_errors(pybind11::module_& m);
void bind_io(pybind11::module_& m);
void bind_skeleton(pybind11::module_& m);
void bind_mesh(pybind11::module_& m);
void bind_action_line(pybind11::module_& m);
void bind_muscle(pybind11::module_& m);
void bind_system(pybind11::module_& m);
void bind_contact(pybind11::module_& m);  // after bind_system and bind_muscle: adds to their classes
void bind_skin(pybind11::module_& m);
void bind_osim(pybind11::module_& m);
}  // namespace musclerig::python
