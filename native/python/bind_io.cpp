// Template (.tpl) and joint-limit (.jts) files.
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "bindings.h"
#include "musclerig/io/template_io.h"

namespace py = pybind11;
using musclerig::skeleton::JointLimits;
using musclerig::skeleton::Template;

namespace musclerig::python {

void bind_io(py::module_& m) {
  py::class_<Template>(m, "Template", "A BODY template as read from a .tpl file (thesis Appendix A)")
      .def_readonly("file", &Template::file)
      .def_property_readonly("name", &Template::name)
      .def_property_readonly("total_height", &Template::total_height, "mm")
      .def_property_readonly("joint_file", &Template::joint_file, "the .jts named in the header")
      .def("to_text", &io::write_template, "the template in canonical .tpl text");

  py::class_<JointLimits>(m, "JointLimits", "DOF limits as read from a .jts file")
      .def_readonly("file", &JointLimits::file)
      .def("to_text", &io::write_joint_limits, "the limits in canonical .jts text");

  m.def("read_template", &io::read_template, py::arg("path"));
  m.def("parse_template", &io::parse_template, py::arg("text"), py::arg("file") = "<string>");
  m.def("read_joint_limits", &io::read_joint_limits, py::arg("path"));
  m.def("parse_joint_limits", &io::parse_joint_limits, py::arg("text"), py::arg("file") = "<string>");
}

}  // namespace musclerig::python
