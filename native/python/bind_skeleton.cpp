// The compiled BODY skeleton and its pose state.
//   Skeleton: topology and limits (copies; small).
//   SkeletonState: NumPy float64 views onto native memory, valid while the state lives:
//     q [ndof] (writable), joint_origin [njoint, 3] mm, joint_basis / joint_family / joint_frame
//     [njoint, 3, 3], site_pos [nsite, 3] mm, site_frame [nsite, 3, 3]; rotations map local to BODY.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "bindings.h"
#include "musclerig/skeleton/kinematics.h"
#include "musclerig/skeleton/skeleton.h"

namespace py = pybind11;
using namespace musclerig::skeleton;

namespace musclerig::python {
namespace {

template <typename T>
py::array_t<T> copy_array(const std::vector<T>& v) {
  return py::array_t<T>(static_cast<py::ssize_t>(v.size()), v.data());
}

py::array_t<bool> copy_flags(const std::vector<uint8_t>& v) {
  py::array_t<bool> a(static_cast<py::ssize_t>(v.size()));
  auto w = a.mutable_unchecked<1>();
  for (size_t i = 0; i < v.size(); ++i) w(i) = v[i] != 0;
  return a;
}

// A view of `rows` rows of `shape_tail` doubles onto owner's memory.
py::array_t<double> view(py::handle owner, std::vector<double>& data, std::vector<py::ssize_t> shape) {
  std::vector<py::ssize_t> strides(shape.size());
  py::ssize_t s = sizeof(double);
  for (size_t i = shape.size(); i-- > 0;) {
    strides[i] = s;
    s *= shape[i];
  }
  return py::array_t<double>(shape, strides, data.data(), owner);
}

py::array_t<double> limits_table(const Skeleton& sk) {
  py::array_t<double> a({sk.ndof, 3});
  auto w = a.mutable_unchecked<2>();
  for (int d = 0; d < sk.ndof; ++d) {
    w(d, 0) = sk.dof_min[d];
    w(d, 1) = sk.dof_default[d];
    w(d, 2) = sk.dof_max[d];
  }
  return a;
}

std::vector<std::string> clamp_state(const Skeleton& sk, SkeletonState& st) {
  std::vector<std::string> names;
  for (int d : clamp_to_limits(sk, st.q.data())) names.push_back(sk.dof_name[d]);
  return names;
}

}  // namespace

void bind_skeleton(py::module_& m) {
  py::class_<Normalization>(m, "Normalization", "The five BODY instance normalization parameters")
      .def(py::init<>())
      .def_readwrite("total_height", &Normalization::total_height, "mm; 0 = the template's")
      .def_readwrite("frontal_ratio", &Normalization::frontal_ratio)
      .def_readwrite("high_lateral_scale", &Normalization::high_lateral_scale)
      .def_readwrite("low_lateral_scale", &Normalization::low_lateral_scale)
      .def_readwrite("spine_ratio", &Normalization::spine_ratio);

  py::class_<Skeleton>(m, "Skeleton", "A BODY instance: template + limits + normalization")
      .def_readonly("template_name", &Skeleton::template_name)
      .def_readonly("template_height", &Skeleton::template_height)
      .def_readonly("normalization", &Skeleton::normalization)
      .def_readonly("njoint", &Skeleton::njoint)
      .def_readonly("ndof", &Skeleton::ndof)
      .def_readonly("nsite", &Skeleton::nsite)
      .def_readonly("joint_names", &Skeleton::joint_name)
      .def_readonly("dof_names", &Skeleton::dof_name)
      .def_readonly("site_names", &Skeleton::site_name)
      .def_property_readonly("joint_parent", [](const Skeleton& s) { return copy_array(s.joint_parent); },
                             "int32 [njoint], -1 for a tree root")
      .def_property_readonly("joint_dof_adr", [](const Skeleton& s) { return copy_array(s.joint_dof_adr); })
      .def_property_readonly("joint_dof_num", [](const Skeleton& s) { return copy_array(s.joint_dof_num); })
      .def_property_readonly("joint_counted", [](const Skeleton& s) { return copy_flags(s.joint_counted); },
                             "bool [njoint]: one of the thesis's 31 joints")
      .def_property_readonly("dof_joint", [](const Skeleton& s) { return copy_array(s.dof_joint); })
      .def_property_readonly("dof_power", [](const Skeleton& s) { return copy_array(s.dof_power); },
                             "int32 [ndof]: 0, 1, 2 = axis z, x, y of the joint's basis frame")
      .def_property_readonly("dof_translation", [](const Skeleton& s) { return copy_flags(s.dof_translation); })
      .def_property_readonly("dof_limits", &limits_table, "float64 [ndof, 3]: min, default, max")
      .def_property_readonly("site_joint", [](const Skeleton& s) { return copy_array(s.site_joint); })
      .def_property_readonly("counted_joints", &Skeleton::counted_joints)
      .def_property_readonly("counted_dofs", &Skeleton::counted_dofs)
      .def("joint_index", &Skeleton::joint_index, py::arg("name"))
      .def("dof_index", &Skeleton::dof_index, py::arg("name"))
      .def("site_index", &Skeleton::site_index, py::arg("name"))
      .def("state", &make_state, "a SkeletonState at the zero pose")
      .def("forward", &forward_kinematics, py::arg("state"), "evaluate the state's q",
           py::call_guard<py::gil_scoped_release>())
      .def("clamp", &clamp_state, py::arg("state"), "clamp q into the limits; returns the clamped DOF names")
      .def("set_dof", &set_dof, py::arg("state"), py::arg("name"), py::arg("value"));

  py::class_<SkeletonState>(m, "SkeletonState", "Pose and forward-kinematics results of one Skeleton")
      .def_property_readonly("q", [](py::object self) {
        auto& st = self.cast<SkeletonState&>();
        return view(self, st.q, {static_cast<py::ssize_t>(st.q.size())});
      })
      .def_property_readonly("joint_origin", [](py::object self) {
        auto& st = self.cast<SkeletonState&>();
        return view(self, st.joint_origin, {static_cast<py::ssize_t>(st.joint_origin.size() / 3), 3});
      })
      .def_property_readonly("joint_basis", [](py::object self) {
        auto& st = self.cast<SkeletonState&>();
        return view(self, st.joint_basis, {static_cast<py::ssize_t>(st.joint_basis.size() / 9), 3, 3});
      })
      .def_property_readonly("joint_family", [](py::object self) {
        auto& st = self.cast<SkeletonState&>();
        return view(self, st.joint_family, {static_cast<py::ssize_t>(st.joint_family.size() / 9), 3, 3});
      })
      .def_property_readonly("joint_frame", [](py::object self) {
        auto& st = self.cast<SkeletonState&>();
        return view(self, st.joint_frame, {static_cast<py::ssize_t>(st.joint_frame.size() / 9), 3, 3});
      })
      .def_property_readonly("dof_frame", [](py::object self) {
        auto& st = self.cast<SkeletonState&>();
        return view(self, st.dof_frame, {static_cast<py::ssize_t>(st.dof_frame.size() / 9), 3, 3});
      })
      .def_property_readonly("site_pos", [](py::object self) {
        auto& st = self.cast<SkeletonState&>();
        return view(self, st.site_pos, {static_cast<py::ssize_t>(st.site_pos.size() / 3), 3});
      })
      .def_property_readonly("site_frame", [](py::object self) {
        auto& st = self.cast<SkeletonState&>();
        return view(self, st.site_frame, {static_cast<py::ssize_t>(st.site_frame.size() / 9), 3, 3});
      });

  m.def("build_skeleton", &build_skeleton, py::arg("template"), py::arg("limits") = nullptr,
        py::arg("normalization") = Normalization{},
        "compile a BODY instance; limits may be None (every DOF within [-pi, pi])");
}

}  // namespace musclerig::python
