// OpenSim models for Python: built from the plain description python/musclerig/osim.py makes of a
// parsed model (`build_osim_model`), evaluated natively with the GIL released.
//
// The description is a dict: body_count; joints [body_count] of {parent, X_PF [4,4], X_MB [4,4],
// axes [(rotation, axis [3], coordinate, function)]}; functions of {kind, a, b, x, y, cb, cc, cd,
// inner}; couplers [(dependent, independent, function)] in dependency order; defaults [n];
// muscles of {name, points [{body, local [3], condition, lo, hi, moving, coordinates [3],
// functions [3]}], wraps [(object, start, end, method)]}; wraps of {kind, body, X [4,4], axis,
// sign, active, radius, length, inner, outer, dims [3]}. Indices are 0-based, -1 for none.
#include <cmath>
#include <string>

#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "arrays.h"
#include "bindings.h"
#include "musclerig/core/errors.h"
#include "musclerig/osim/model.h"

namespace musclerig::python {

using namespace musclerig::osim;

namespace {

Eigen::Matrix4d mat4(const py::handle& h, const char* what) {
  const ArrayD a = h.cast<ArrayD>();
  if (a.size() != 16) throw ValidationError(std::string("OpenSim model: ") + what + " must be 4 x 4");
  Eigen::Matrix4d M;
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) M(r, c) = a.data()[4 * r + c];
  return M;
}

Eigen::Vector3d vec3(const py::handle& h, const char* what) {
  const ArrayD a = h.cast<ArrayD>();
  if (a.size() != 3) throw ValidationError(std::string("OpenSim model: ") + what + " must have 3 numbers");
  return Eigen::Vector3d(a.data()[0], a.data()[1], a.data()[2]);
}

// A tuple of the description of at least `n` items: ValidationError naming `what` when shorter
// (rather than IndexError from t[k]).
py::tuple items(const py::handle& h, size_t n, const std::string& what) {
  const py::tuple t = h.cast<py::tuple>();
  if (t.size() < n)
    throw ValidationError("OpenSim model: " + what + " has " + std::to_string(t.size()) + " items, not " +
                          std::to_string(n));
  return t;
}

std::vector<double> list(const py::handle& h) { return h.is_none() ? std::vector<double>() : h.cast<std::vector<double>>(); }

void check_muscle(const OsimModel& o, int muscle) {
  if (muscle < 0 || muscle >= static_cast<int>(o.muscles.size()))
    throw ValidationError("OpenSim model: no muscle " + std::to_string(muscle));
}

// float64 [n, 3] of ground points (Vector3d is three packed doubles).
py::array_t<double> points_array(const std::vector<Eigen::Vector3d>& P) {
  static_assert(sizeof(Eigen::Vector3d) == 3 * sizeof(double), "Vector3d is packed");
  return xyz_f64(P.empty() ? nullptr : P.front().data(), static_cast<py::ssize_t>(P.size()));
}

OsimModel build(const py::dict& d) {
  OsimModel m;
  m.body_count = d["body_count"].cast<int>();
  for (const auto& f : d["functions"]) {
    const py::dict fd = f.cast<py::dict>();
    Function fn;
    fn.kind = static_cast<FunctionKind>(fd["kind"].cast<int>());
    fn.a = fd["a"].cast<double>();
    fn.b = fd["b"].cast<double>();
    if (fd.contains("c")) fn.c = fd["c"].cast<double>();
    if (fd.contains("d")) fn.d = fd["d"].cast<double>();
    fn.x = list(fd["x"]);
    fn.y = list(fd["y"]);
    fn.cb = list(fd["cb"]);
    fn.cc = list(fd["cc"]);
    fn.cd = list(fd["cd"]);
    fn.inner = fd["inner"].cast<int>();
    m.functions.push_back(std::move(fn));
  }
  for (const auto& j : d["joints"]) {
    const py::dict jd = j.cast<py::dict>();
    Joint jt;
    jt.parent = jd["parent"].cast<int>();
    jt.X_PF = mat4(jd["X_PF"], "X_PF");
    jt.X_MB = mat4(jd["X_MB"], "X_MB");
    for (const auto& a : jd["axes"]) {
      const py::tuple t = items(a, 4, "joint " + std::to_string(m.joints.size()) + "'s axis " +
                                          std::to_string(jt.axes.size()) + " (rotation, axis, coordinate, function)");
      Axis ax;
      ax.rotation = t[0].cast<bool>();
      ax.axis = vec3(t[1], "an axis").normalized();
      ax.coordinate = t[2].cast<int>();
      ax.function = t[3].cast<int>();
      jt.axes.push_back(ax);
    }
    m.joints.push_back(std::move(jt));
  }
  for (const auto& c : d["couplers"]) {
    const py::tuple t =
        items(c, 3, "coupler " + std::to_string(m.couplers.size()) + " (dependent, independent, function)");
    m.couplers.push_back({t[0].cast<int>(), t[1].cast<int>(), t[2].cast<int>()});
  }
  m.defaults = d["defaults"].cast<std::vector<double>>();
  for (size_t i = 0; i < m.defaults.size(); ++i)
    if (!std::isfinite(m.defaults[i]))
      throw ValidationError("OpenSim model: the default of coordinate " + std::to_string(i) + " is not finite");
  for (const auto& w : d["wraps"]) {
    const py::dict wd = w.cast<py::dict>();
    WrapObject o;
    o.kind = static_cast<WrapKind>(wd["kind"].cast<int>());
    o.body = wd["body"].cast<int>();
    o.X = mat4(wd["X"], "a wrap frame");
    o.axis = wd["axis"].cast<int>();
    o.sign = wd["sign"].cast<int>();
    o.active = wd["active"].cast<bool>();
    o.radius = wd["radius"].cast<double>();
    o.length = wd["length"].cast<double>();
    o.inner = wd["inner"].cast<double>();
    o.outer = wd["outer"].cast<double>();
    o.dims = vec3(wd["dims"], "an ellipsoid's dimensions");
    m.wraps.push_back(o);
  }
  for (const auto& mu : d["muscles"]) {
    const py::dict md = mu.cast<py::dict>();
    Muscle out;
    out.name = md["name"].cast<std::string>();
    for (const auto& p : md["points"]) {
      const py::dict pd = p.cast<py::dict>();
      PathPoint pt;
      pt.body = pd["body"].cast<int>();
      pt.local = vec3(pd["local"], "a path point");
      pt.condition = pd["condition"].cast<int>();
      pt.lo = pd["lo"].cast<double>();
      pt.hi = pd["hi"].cast<double>();
      pt.moving = pd["moving"].cast<bool>();
      const auto cs = pd["coordinates"].cast<std::vector<int>>(), fs = pd["functions"].cast<std::vector<int>>();
      for (int k = 0; k < 3 && k < static_cast<int>(cs.size()); ++k) pt.moving_coordinate[k] = cs[k];
      for (int k = 0; k < 3 && k < static_cast<int>(fs.size()); ++k) pt.moving_function[k] = fs[k];
      out.points.push_back(pt);
    }
    for (const auto& w : md["wraps"]) {
      const py::tuple t = items(w, 4, "muscle '" + out.name + "': wrap " + std::to_string(out.wraps.size()) +
                                          " (object, start, end, method)");
      out.wraps.push_back({t[0].cast<int>(), t[1].cast<int>(), t[2].cast<int>(), static_cast<WrapMethod>(t[3].cast<int>())});
    }
    m.muscles.push_back(std::move(out));
  }
  m.validate();
  return m;
}

// The coordinate values an entry point `who` was given: one per coordinate, each finite (NaN or an
// infinity is refused naming the entry point and the coordinate, rather than evaluated).
std::vector<double> values_of(const OsimModel& m, const ArrayD& q, const char* who) {
  if (q.size() != static_cast<py::ssize_t>(m.defaults.size()))
    throw ValidationError(std::string("OpenSim model: ") + who + ": " + std::to_string(m.defaults.size()) +
                          " coordinates but " + std::to_string(q.size()) + " values");
  for (py::ssize_t i = 0; i < q.size(); ++i)
    if (!std::isfinite(q.data()[i]))
      throw ValidationError(std::string("OpenSim model: ") + who + ": values[" + std::to_string(i) +
                            "] (coordinate " + std::to_string(i) + ") is " + (std::isnan(q.data()[i]) ? "NaN" : "infinite") +
                            ", not a finite number");
  return std::vector<double>(q.data(), q.data() + q.size());
}

}  // namespace

void bind_osim(py::module_& m) {
  py::class_<OsimModel>(m, "OsimModel", "An OpenSim model, evaluated natively (see musclerig.osim)")
      .def_readonly("body_count", &OsimModel::body_count)
      .def_property_readonly("coordinate_count", [](const OsimModel& o) { return o.defaults.size(); })
      .def_property_readonly("muscle_count", [](const OsimModel& o) { return o.muscles.size(); })
      .def("resolve", [](const OsimModel& o, const ArrayD& q) {
             std::vector<double> v = values_of(o, q, "resolve");
             resolve(o, v.data());
             py::array_t<double> out(static_cast<py::ssize_t>(v.size()));
             std::copy(v.begin(), v.end(), out.mutable_data());
             return out;
           }, py::arg("values"), "every coordinate with the couplers applied, float64 [n]")
      .def("body_frames", [](const OsimModel& o, const ArrayD& q) {
             std::vector<double> v = values_of(o, q, "body_frames");
             std::vector<Eigen::Matrix4d> X;
             {
               py::gil_scoped_release release;
               body_frames(o, v.data(), X);
             }
             py::array_t<double> out({static_cast<py::ssize_t>(X.size()), py::ssize_t(4), py::ssize_t(4)});
             double* d = out.mutable_data();
             for (size_t b = 0; b < X.size(); ++b)
               for (int r = 0; r < 4; ++r)
                 for (int c = 0; c < 4; ++c) d[16 * b + 4 * r + c] = X[b](r, c);
             return out;
           }, py::arg("values"), "float64 [bodies, 4, 4]: each body in ground (metres), ground first; values resolved")
      .def("lengths", [](const OsimModel& o, const ArrayD& q) {
             std::vector<double> v = values_of(o, q, "lengths");
             py::array_t<double> out(static_cast<py::ssize_t>(o.muscles.size()));
             double* d = out.mutable_data();
             {
               py::gil_scoped_release release;
               std::vector<Eigen::Matrix4d> X;
               body_frames(o, v.data(), X);
               for (size_t i = 0; i < o.muscles.size(); ++i) d[i] = path_length(o, static_cast<int>(i), X, v.data());
             }
             return out;
           }, py::arg("values"), "float64 [muscles]: every path's length (metres); values resolved")
      .def("shown_points", [](const OsimModel& o, int muscle, const ArrayD& q) {
             check_muscle(o, muscle);
             std::vector<double> v = values_of(o, q, "shown_points");
             std::vector<Eigen::Vector3d> P;
             {
               py::gil_scoped_release release;
               std::vector<Eigen::Matrix4d> X;
               body_frames(o, v.data(), X);
               shown_points(o, muscle, X, v.data(), P);
             }
             return points_array(P);
           }, py::arg("muscle"), py::arg("values"),
           "float64 [points, 3]: each path point in ground, an inactive conditional one on its neighbour")
      .def("polyline", [](const OsimModel& o, int muscle, const ArrayD& q, int arc) {
             check_muscle(o, muscle);
             std::vector<double> v = values_of(o, q, "polyline");
             std::vector<Eigen::Vector3d> P;
             {
               py::gil_scoped_release release;
               std::vector<Eigen::Matrix4d> X;
               body_frames(o, v.data(), X);
               path_length(o, muscle, X, v.data(), &P, arc);
             }
             return points_array(P);
           }, py::arg("muscle"), py::arg("values"), py::arg("arc") = 16,
           "float64 [k, 3]: the path in ground with `arc` points over each engaged wrap (see path_length)");
  m.def("osim_moment_arms", [](const OsimModel& o, const ArrayD& q, int coordinate, double step) {
          std::vector<double> v = values_of(o, q, "osim_moment_arms");
          if (!std::isfinite(step) || step <= 0)
            throw ValidationError("OpenSim model: osim_moment_arms: step must be a positive finite number");
          py::array_t<double> out(static_cast<py::ssize_t>(o.muscles.size()));
          double* d = out.mutable_data();
          {
            py::gil_scoped_release release;
            moment_arms(o, v.data(), coordinate, step, d);
          }
          return out;
        }, py::arg("model"), py::arg("values"), py::arg("coordinate"), py::arg("step") = 1e-6,
        "float64 [muscles]: r = -dL/dq about coordinate (index), couplers followed; values as given");
  m.def("build_osim_model", &build, py::arg("description"), "an OsimModel from osim.native_description(model)");
}

}  // namespace musclerig::python
