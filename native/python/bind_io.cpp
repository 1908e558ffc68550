// Template (.tpl) and joint-limit (.jts) files.
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "bindings.h"
#include "musclerig/io/model_file.h"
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

  py::class_<io::ModelValue> mv(m, "ModelValue", "A value of a .M field: number, bare word or string");
  py::enum_<io::ModelValue::Kind>(mv, "Kind")
      .value("NUMBER", io::ModelValue::Kind::Number)
      .value("WORD", io::ModelValue::Kind::Word)
      .value("STRING", io::ModelValue::Kind::String);
  mv.def(py::init<>())
      .def_readwrite("kind", &io::ModelValue::kind)
      .def_readwrite("text", &io::ModelValue::text)
      .def_readwrite("number", &io::ModelValue::number);
  py::class_<io::ModelField>(m, "ModelField", "A key and its values")
      .def(py::init<>())
      .def_readwrite("key", &io::ModelField::key)
      .def_readwrite("values", &io::ModelField::values)
      .def_property_readonly("line", [](const io::ModelField& f) { return f.pos.line; })
      .def_property_readonly("column", [](const io::ModelField& f) { return f.pos.column; });
  py::class_<io::ModelInstance>(m, "ModelInstance", "inst TYPE ID { fields }")
      .def(py::init<>())
      .def_readwrite("type", &io::ModelInstance::type)
      .def_readwrite("id", &io::ModelInstance::id)
      .def_readwrite("fields", &io::ModelInstance::fields)
      .def_property_readonly("line", [](const io::ModelInstance& i) { return i.pos.line; });
  py::class_<io::ModelFile>(m, "ModelFile", "A Body Builder Plus .M model file")
      .def(py::init<>())
      .def_readwrite("file", &io::ModelFile::file)
      .def_readwrite("instances", &io::ModelFile::instances)
      .def("to_text", &io::write_model_file);
  m.def("read_model_file", &io::read_model_file, py::arg("path"));
  m.def("parse_model_file", &io::parse_model_file, py::arg("text"), py::arg("file") = "<string>");

  m.def("read_template", &io::read_template, py::arg("path"));
  m.def("parse_template", &io::parse_template, py::arg("text"), py::arg("file") = "<string>");
  m.def("read_joint_limits", &io::read_joint_limits, py::arg("path"));
  m.def("parse_joint_limits", &io::parse_joint_limits, py::arg("text"), py::arg("file") = "<string>");
}

}  // namespace musclerig::python
