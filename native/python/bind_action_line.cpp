// Action lines: points on frames (skeleton joints or bones), tendons, rotation, wrap surfaces.
// Frames cross as origin float64 [n, 3] and rot float64 [n, 3, 3] (local to world, row-major).
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "arrays.h"
#include "bindings.h"
#include "musclerig/muscle/action_line.h"
#include "musclerig/skeleton/kinematics.h"

namespace musclerig::python {
namespace {

using muscle::ActionLine;
using muscle::Attachment;
using muscle::LinePose;
using muscle::WrapShape;
using muscle::WrapSurface;

muscle::Frames frames_of(const ArrayD& origin, const ArrayD& rot) {
  check_shape(origin, 3, "frame origins");
  if (rot.ndim() != 3 || rot.shape(0) != origin.shape(0) || rot.shape(1) != 3 || rot.shape(2) != 3)
    throw ValidationError("frame rotations: expected an array of shape (n, 3, 3) matching the origins");
  return {origin.data(), rot.data(), static_cast<int>(origin.shape(0))};
}

LinePose evaluate_frames(const ActionLine& line, const ArrayD& origin, const ArrayD& rot) {
  const muscle::Frames f = frames_of(origin, rot);
  line.validate(f.n);
  LinePose p;
  muscle::evaluate(line, f, p);
  return p;
}

LinePose evaluate_state(const ActionLine& line, const skeleton::SkeletonState& st) {
  const muscle::Frames f = muscle::skeleton_frames(st);
  line.validate(f.n);
  LinePose p;
  muscle::evaluate(line, f, p);
  return p;
}

void add_point(ActionLine& line, int frame, const ArrayD& local) {
  line.points.push_back({frame, to_vec3(local, "action line point")});
}

WrapSurface make_wrap(const std::string& kind, int frame, const ArrayD& center, double radius, const ArrayD& axis,
                      const ArrayD& side) {
  WrapSurface w;
  if (kind == "cylinder") {
    w.shape.kind = WrapShape::Kind::Cylinder;
  } else if (kind == "sphere") {
    w.shape.kind = WrapShape::Kind::Sphere;
  } else {
    throw ValidationError("wrap surface kind must be 'cylinder' or 'sphere', not '" + kind + "'");
  }
  w.frame = frame;
  w.shape.center = to_vec3(center, "wrap centre");
  w.shape.axis = to_vec3(axis, "wrap axis");
  w.shape.radius = radius;
  w.shape.side = to_vec3(side, "wrap side");
  return w;
}

py::array_t<double> sides_of(const ActionLine& line, const ArrayD& origin, const ArrayD& rot) {
  const muscle::Frames f = frames_of(origin, rot);
  line.validate(f.n);
  std::vector<Eigen::Vector3d> sides;
  {
    py::gil_scoped_release release;
    sides = muscle::wrap_sides(line, f);
  }
  py::array_t<double> out({static_cast<py::ssize_t>(sides.size()), py::ssize_t(3)});
  for (size_t i = 0; i < sides.size(); ++i)
    for (int c = 0; c < 3; ++c) out.mutable_data()[3 * i + c] = sides[i][c];
  return out;
}

py::list points_of(const ActionLine& line) {
  py::list out;
  for (const Attachment& a : line.points) out.append(py::make_tuple(a.frame, xyz_f32(a.local.data(), 1)));
  return out;
}

py::tuple belly_of(const LinePose& p, const ActionLine& line) {
  Eigen::Vector3d a, b;
  p.belly(line, a, b);
  return py::make_tuple(xyz_f64(a.data(), 1), xyz_f64(b.data(), 1));
}

py::array_t<double> belly_path_of(const LinePose& p, const ActionLine& line, int count) {
  if (count < 2 || count > 100000) throw ValidationError("belly_path: count must be 2 to 100000");
  py::array_t<double> out({static_cast<py::ssize_t>(count), py::ssize_t(3)});
  p.belly_path(line, count, out.mutable_data());
  return out;
}

std::vector<double> seg_lengths(const LinePose& p) { return p.segment_length; }

}  // namespace

void bind_action_line(py::module_& m) {
  py::class_<WrapSurface>(m, "WrapSurface", "A cylinder or sphere fixed to a frame that lines wrap around")
      .def(py::init(&make_wrap), py::arg("kind"), py::arg("frame"), py::arg("center"), py::arg("radius"),
           py::arg("axis") = std::vector<double>{0, 0, 1}, py::arg("side") = std::vector<double>{0, 0, 0},
           "centre and axis (a cylinder's) in the frame, radius mm; side: the direction from the axis (or "
           "centre) the path keeps to, in the frame (OpenSim's quadrant: e.g. [0, 1, 0] for '+y'); zeros: "
           "the shorter way each time")
      .def_readonly("frame", &WrapSurface::frame)
      .def_property_readonly("kind", [](const WrapSurface& w) {
        return w.shape.kind == WrapShape::Kind::Cylinder ? "cylinder" : "sphere";
      })
      .def_property_readonly("radius", [](const WrapSurface& w) { return w.shape.radius; })
      .def_property_readonly("center", [](const WrapSurface& w) { return xyz_f64(w.shape.center.data(), 1); },
                             "float64 [1, 3] mm in the frame")
      .def_property_readonly("axis", [](const WrapSurface& w) { return xyz_f64(w.shape.axis.data(), 1); },
                             "float64 [1, 3] in the frame")
      .def_property(
          "side", [](const WrapSurface& w) { return xyz_f64(w.shape.side.data(), 1); },
          [](WrapSurface& w, const ArrayD& side) { w.shape.side = to_vec3(side, "wrap side"); },
          "float64 [1, 3] in the frame: the side the path keeps to (zeros: the shorter way each time)");

  py::class_<ActionLine>(m, "ActionLine", "Origin, control points and insertion, each fixed to a frame")
      .def(py::init<>())
      .def_readwrite("name", &ActionLine::name)
      .def_readwrite("tendon_origin", &ActionLine::tendon_origin, "mm")
      .def_readwrite("tendon_insertion", &ActionLine::tendon_insertion, "mm")
      .def_readwrite("rotation", &ActionLine::rotation, "radians about the line")
      .def_readwrite("wraps", &ActionLine::wraps)
      .def("add_point", &add_point, py::arg("frame"), py::arg("local"), "append a point (mm in the frame)")
      .def_property_readonly("points", &points_of, "[(frame, float32 [1, 3])]")
      .def("validate", &ActionLine::validate, py::arg("frame_count"));

  py::class_<LinePose>(m, "LinePose", "An evaluated action line")
      .def_readonly("length", &LinePose::length, "mm")
      .def_property_readonly("segment_lengths", &seg_lengths)
      .def_property_readonly("points", [](const LinePose& p) { return xyz_f32(p.points[0].data(), p.points.size()); },
                             "float32 [points, 3] mm")
      .def_property_readonly("path", [](const LinePose& p) { return xyz_f32(p.path[0].data(), p.path.size()); },
                             "float32 [k, 3] mm: the line with wrapped arcs sampled")
      .def("belly", &belly_of, py::arg("line"), "(start, end) of the muscle belly, float64 [1, 3] each")
      .def("belly_path", &belly_path_of, py::arg("line"), py::arg("count"),
           "float64 [count, 3] mm: points at equal arclength along the belly, start to end");

  m.def("evaluate_line", &evaluate_frames, py::arg("line"), py::arg("frame_origin"), py::arg("frame_rot"));
  m.def("evaluate_line_on_skeleton", &evaluate_state, py::arg("line"), py::arg("state"));
  m.def("line_wrap_sides", &sides_of, py::arg("line"), py::arg("frame_origin"), py::arg("frame_rot"),
        "float64 [wraps, 3]: the side each wrap is passed on in this pose, in the wrap's frame (unit; zeros "
        "where a point is inside it): given back as the wraps' sides, the line keeps to them in every pose");
  m.def("moment_arm", &muscle::moment_arm, py::arg("line"), py::arg("skeleton"), py::arg("state"), py::arg("dof"),
        "-dL/dq for DOF index `dof` (mm per radian)");
  m.def("line_to_normalized", &muscle::to_normalized, py::arg("line"), py::arg("skeleton"));
  m.def("line_from_normalized", &muscle::from_normalized, py::arg("line"), py::arg("skeleton"));
}

}  // namespace musclerig::python
