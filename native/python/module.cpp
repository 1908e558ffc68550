// musclerig_native: the MuscleRig native core for Python. Array conventions: skeleton arrays are
// float64 NumPy views (mm, radians) onto native memory; see each attribute's docstring for shape.
#include "bindings.h"

PYBIND11_MODULE(musclerig_native, m) {
  m.doc() = "MuscleRig native core: BODY skeleton, template files, action lines, muscles, skin and OpenSim models";
  m.attr("__version__") = "0.1.0";
  musclerig::python::bind_errors(m);
  musclerig::python::bind_io(m);
  musclerig::python::bind_skeleton(m);
  musclerig::python::bind_mesh(m);
  musclerig::python::bind_action_line(m);
  musclerig::python::bind_muscle(m);
  musclerig::python::bind_system(m);
  musclerig::python::bind_contact(m);
  musclerig::python::bind_skin(m);
  musclerig::python::bind_osim(m);
}
