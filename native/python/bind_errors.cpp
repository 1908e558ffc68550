// Native errors become named Python exceptions:
//   MuscleRigError (RuntimeError)         base of all
//   ParseError (MuscleRigError, ValueError)  .file .line .column .message
//   ValidationError (MuscleRigError, ValueError)
#include <pybind11/pybind11.h>

#include "bindings.h"
#include "musclerig/core/errors.h"

namespace py = pybind11;

namespace musclerig::python {

void bind_errors(py::module_& m) {
  static py::exception<Error> base(m, "MuscleRigError", PyExc_RuntimeError);
  py::object bases = py::make_tuple(base, py::handle(PyExc_ValueError));
  py::object type_fn = py::module_::import("builtins").attr("type");
  static py::object parse_error = type_fn("ParseError", bases, py::dict());
  static py::object validation_error = type_fn("ValidationError", bases, py::dict());
  parse_error.attr("__module__") = "musclerig_native";
  validation_error.attr("__module__") = "musclerig_native";
  m.attr("ParseError") = parse_error;
  m.attr("ValidationError") = validation_error;

  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const ParseError& e) {
      py::object exc = parse_error(e.what());
      exc.attr("file") = e.file();
      exc.attr("line") = e.line();
      exc.attr("column") = e.column();
      exc.attr("message") = e.message();
      PyErr_SetObject(parse_error.ptr(), exc.ptr());
    } catch (const ValidationError& e) {
      PyErr_SetString(validation_error.ptr(), e.what());
    } catch (const Error& e) {
      PyErr_SetString(base.ptr(), e.what());
    }
  });
}

}  // namespace musclerig::python
