// Muscles: parameters (.mms), resampled grids, the deformable muscle, surface binding, the
// multi-muscle system and the length-driven simulator. Positions cross as float32 [n, 3] (mm);
// stepping releases the GIL.
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "arrays.h"
#include "deform_jobs.h"
#include "bindings.h"
#include "musclerig/io/mms_io.h"
#include "musclerig/muscle/binding.h"
#include "musclerig/muscle/collider_points.h"
#include "musclerig/muscle/constraints.h"
#include "musclerig/muscle/grid_kernels.h"
#include "musclerig/muscle/muscle.h"
#include "musclerig/muscle/resample.h"
#include "musclerig/muscle/simulator.h"

namespace musclerig::python {
namespace {

using namespace musclerig::muscle;

MuscleGrid resample_arrays(const ArrayD& V, const ArrayI& F, int slices, int points, const ArrayD& origin,
                           const ArrayD& insertion, double rotation, const std::string& name) {
  mesh::TriMesh m{to_vertices(V), to_faces(F, V.shape(0), "resample '" + name + "'"), name};
  const Eigen::Vector3d o = to_vec3(origin, "origin"), i = to_vec3(insertion, "insertion");
  py::gil_scoped_release release;
  return resample(m, slices, points, o, i, rotation);
}

py::tuple principal_axis_arrays(const ArrayD& V, const ArrayI& F) {
  mesh::TriMesh m{to_vertices(V), to_faces(F, V.shape(0), "principal_axis"), "mesh"};
  Eigen::Vector3d a, b;
  principal_axis(m, a, b);
  return py::make_tuple(xyz_f32(a.data(), 1), xyz_f32(b.data(), 1));
}

std::string simd_kernel_name() { return best_grid_kernels().isa; }

py::array_t<float> grid_nodes(const MuscleGrid& g) { return xyz_f32(g.nodes.data(), g.nodes.rows()); }
py::array_t<int> grid_face_array(const MuscleGrid& g) { return faces_i32(grid_faces(g.slices, g.points)); }

std::shared_ptr<Muscle> make_muscle(const MuscleGrid& g, const MuscleParams& p, const std::string& name,
                                    const py::object& rest_spine) {
  std::vector<double> spine;
  if (!rest_spine.is_none()) {
    const ArrayD a = rest_spine.cast<ArrayD>();
    check_shape(a, 3, "rest spine");
    spine.assign(a.data(), a.data() + a.size());
  }
  return std::make_shared<Muscle>(g, p, name, spine);
}

void set_belly_arrays(Muscle& m, const ArrayD& a, const ArrayD& b) {
  m.set_belly(to_vec3(a, "belly start"), to_vec3(b, "belly end"));
}

py::array_t<float> positions(const Muscle& m) { return xyz_f32(m.positions(), m.node_count()); }
py::array_t<float> velocities(const Muscle& m) { return xyz_f32(m.velocities(), m.node_count()); }

// The whole state as one float64 vector (Muscle::get_state), for caches that must replay bit for bit.
py::array_t<double> state_of(const Muscle& m) {
  py::array_t<double> out(m.state_size());
  m.get_state(out.mutable_data());
  return out;
}

void set_state_array(Muscle& m, const ArrayD& state) {
  if (state.ndim() != 1 || state.shape(0) != m.state_size())
    throw ValidationError("muscle '" + m.name() + "': a state is a float64 vector of " + std::to_string(m.state_size()) +
                          " values (from Muscle.state())");
  m.set_state(state.data());
}

void set_line_arrays(Muscle& m, const ArrayD& points, const py::object& turn, double scale) {
  check_shape(points, 3, "belly line points");
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  if (!turn.is_none()) {
    const ArrayD t = turn.cast<ArrayD>();
    if (t.size() != 9) throw ValidationError("set_line: turn must be a 3x3 rotation");
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) R(r, c) = t.data()[3 * r + c];
  }
  m.set_line(points.data(), static_cast<int>(points.shape(0)), R, scale);
}

py::dict frame_of(const Muscle& m) {
  const LineFrame& f = m.frame();
  py::array_t<double> rot({py::ssize_t(3), py::ssize_t(3)});
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) rot.mutable_data()[3 * r + c] = f.rotation(r, c);
  py::dict d;
  d["origin"] = xyz_f64(f.origin.data(), 1).attr("reshape")(3);
  d["rotation"] = rot;
  d["scale"] = f.scale;
  py::array_t<double> mat({py::ssize_t(4), py::ssize_t(4)});
  double* o = mat.mutable_data();
  m.world_from_local(o);
  o[12] = o[13] = o[14] = 0.0;
  o[15] = 1.0;
  d["matrix"] = mat;
  return d;
}

void deform_nodes_into(const SurfaceBinding& b, const MuscleGrid& g, const ArrayD& nodes, const py::object& out,
                       const py::object& affine) {
  if (g.node_count() != b.grid_nodes)
    throw ValidationError("deform_nodes_into: the binding was made on a grid of " + std::to_string(b.grid_nodes) +
                          " nodes, this grid has " + std::to_string(g.node_count()));
  ArrayD kept_affine;
  const DeformJob job = checked_job(b, nodes, out, affine, kept_affine, "deform_nodes_into");
  py::gil_scoped_release release;
  deform_surface(*job.binding, job.nodes, job.out, job.affine);
}

// Writes the node positions into a caller's float32 [n, 3] buffer (no allocation).
void positions_into(const Muscle& m, const py::object& out_obj) {
  ArrayOutF out = out_buffer(out_obj, m.node_count(), "positions_into");
  float* o = out.mutable_data();
  const double* x = m.positions();
  for (int i = 0; i < 3 * m.node_count(); ++i) o[i] = static_cast<float>(x[i]);
}

py::array_t<float> forces_of(const Muscle& m, int kind) {
  if (kind < 0 || kind > 2) throw ValidationError("forces: kind must be 0 (elastic), 1 (curvature) or 2 (resultant)");
  std::vector<double> f(3 * m.node_count());
  m.forces(kind, f.data());
  return xyz_f32(f.data(), m.node_count());
}

SurfaceBinding bind_arrays(const MuscleGrid& g, const ArrayD& hires, const py::object& faces, const std::string& name) {
  const mesh::Vertices H = to_vertices(hires, "high-resolution vertices");
  SurfaceBinding b;
  {
    py::gil_scoped_release release;
    b = bind_surface(g, H);
  }
  if (!faces.is_none()) {  // its triangles too: the colliders' vertices are then kept out of it (collider_points.h)
    const ArrayI F = faces.cast<ArrayI>();
    check_faces(F, hires.shape(0), "muscle '" + name + "'");
    b.surface = make_surface_topology(hires.data(), static_cast<int>(hires.shape(0)), F.data(),
                                      static_cast<int>(F.shape(0)), name);
  }
  return b;
}

void deform_into(const SurfaceBinding& b, const Muscle& m, const py::object& out_obj) {
  if (b.grid_nodes != m.node_count())
    throw ValidationError("deform_into: the binding was made on a grid of " + std::to_string(b.grid_nodes) +
                          " nodes, muscle '" + m.name() + "' has " + std::to_string(m.node_count()));
  ArrayOutF out = out_buffer(out_obj, b.vertex_count, "deform_into");
  float* o = out.mutable_data();
  py::gil_scoped_release release;
  deform_surface(b, m.positions(), o);
}

py::array_t<float> deformed(const SurfaceBinding& b, const Muscle& m) {
  py::array_t<float> out({static_cast<py::ssize_t>(b.vertex_count), py::ssize_t(3)});
  deform_surface(b, m.positions(), out.mutable_data());
  return out;
}

void set_goal_stiffness_array(Muscle& m, const ArrayD& k) {
  if (k.ndim() != 1 || k.shape(0) != m.node_count())
    throw ValidationError("set_goal_stiffness: expected " + std::to_string(m.node_count()) + " values");
  m.set_goal_stiffness(std::vector<double>(k.data(), k.data() + k.shape(0)));
}

void set_goal_positions_array(Muscle& m, const ArrayD& g) {
  check_shape(g, 3, "goal positions");
  if (g.shape(0) != m.node_count())
    throw ValidationError("set_goal_positions: expected " + std::to_string(m.node_count()) + " rows");
  m.set_goal_positions(g.data());
}

muscle::Frames frames_arrays(const ArrayD& origin, const ArrayD& rot) {
  check_shape(origin, 3, "frame origins");
  if (rot.ndim() != 3 || rot.shape(0) != origin.shape(0) || rot.shape(1) != 3 || rot.shape(2) != 3)
    throw ValidationError("frame rotations: expected an array of shape (n, 3, 3) matching the origins");
  return {origin.data(), rot.data(), static_cast<int>(origin.shape(0))};
}

ZonalConstraint bind_zonal_arrays(const Muscle& m, const ArrayD& origin, const ArrayD& rot, int frame,
                                  const std::vector<int>& nodes, double stiffness) {
  return bind_zonal(m, frames_arrays(origin, rot), frame, nodes, stiffness);
}

void apply_zonal_arrays(Muscle& m, const std::vector<ZonalConstraint>& zc, const ArrayD& origin, const ArrayD& rot) {
  apply_zonal(m, zc, frames_arrays(origin, rot));
}

LengthDrivenSimulator make_sim(Muscle& m, const ArrayD& o, const ArrayD& i, double to, double ti) {
  return LengthDrivenSimulator(m, to_vec3(o, "origin"), to_vec3(i, "insertion"), to, ti);
}

py::list param_table_list() {
  py::list out;
  for (const ParamInfo& info : muscle_param_table()) {
    py::dict d;
    d["name"] = info.name;
    d["kind"] = info.kind == ParamKind::Real ? "real" : (info.kind == ParamKind::Int ? "int" : "enum");
    d["label"] = info.label;
    d["mms_key"] = info.mms_key;
    d["model_key"] = info.model_key;
    d["min"] = info.min;
    d["max"] = info.max;
    d["soft_max"] = info.soft_max;
    d["default"] = info.default_value;
    d["thesis"] = info.thesis_value;
    d["unit"] = info.unit;
    d["flags"] = info.flags;
    d["choices"] = param_choices(info);
    d["choice_docs"] = param_choice_docs(info);
    d["doc"] = info.doc;
    d["range"] = param_range_text(info);
    out.append(d);
  }
  return out;
}

}  // namespace

void bind_muscle(py::module_& m) {
  py::enum_<Integrator>(m, "Integrator").value("RK4", Integrator::RK4).value("IMPLICIT", Integrator::Implicit);
  py::enum_<VolumeMode>(m, "VolumeMode").value("APPROX", VolumeMode::Approx).value("EXACT", VolumeMode::Exact);
  py::enum_<SolveMode>(m, "SolveMode")
      .value("DYNAMIC", SolveMode::Dynamic)
      .value("QUASI_STATIC", SolveMode::QuasiStatic);

  auto params = py::class_<MuscleParams>(m, "MuscleParams", "The .mms parameters (thesis Figure 4.19) and MuscleRig's "
                                                               "extensions, at their defaults (muscle_parameters())")
                    .def(py::init<>())
                    .def_readwrite("mesh_file", &MuscleParams::mesh_file)
                    .def("validate", &MuscleParams::validate, py::arg("who") = "muscle")
                    .def("to_text", &io::write_mms, "the parameters as .mms text");
  // One property per table row, typed as the row says (enums as their enum type).
  const auto& table = muscle_param_table();
  for (size_t i = 0; i < table.size(); ++i) {
    const int k = static_cast<int>(i);
    const ParamInfo& info = table[i];
    if (info.kind == ParamKind::Real) {
      params.def_property(info.name, [k](const MuscleParams& p) { return get_param(p, k); },
                          [k](MuscleParams& p, double v) { set_param(p, k, v); }, info.doc);
    } else if (info.kind == ParamKind::Int) {
      params.def_property(info.name, [k](const MuscleParams& p) { return static_cast<int>(get_param(p, k)); },
                          [k](MuscleParams& p, int v) { set_param(p, k, v); }, info.doc);
    }
  }
  params.def_readwrite("integrator", &MuscleParams::integrator)
      .def_readwrite("volume", &MuscleParams::volume)
      .def_readwrite("mode", &MuscleParams::mode);
  m.def("muscle_parameters", &param_table_list,
        "the parameter table: one dict per parameter (name, kind, label, mms_key, model_key, min, max, soft_max, "
        "default, thesis, unit, flags, choices, doc, range), in the table's order");
  m.def("thesis_params", &thesis_params, "the thesis's own model: Figure 4.19's values, dynamic, no extensions");
  m.attr("PARAM_FIGURE") = static_cast<int>(kFigure);
  m.attr("PARAM_OPEN_MIN") = static_cast<int>(kOpenMin);
  m.attr("PARAM_DYNAMIC_ONLY") = static_cast<int>(kDynamicOnly);
  m.attr("PARAM_ANIMATED") = static_cast<int>(kAnimated);
  m.attr("PARAM_RESAMPLES") = static_cast<int>(kResamples);
  m.def("read_mms", &io::read_mms, py::arg("path"));
  m.def("parse_mms", &io::parse_mms, py::arg("text"), py::arg("file") = "<string>");
  m.def("mms_mesh_path", &io::mms_mesh_path, py::arg("mms_path"), py::arg("params"));

  py::class_<MuscleGrid>(m, "MuscleGrid", "A resampled muscle shape: slices x points nodes plus two extremities")
      .def_readonly("slices", &MuscleGrid::slices)
      .def_readonly("points", &MuscleGrid::points)
      .def_property_readonly("node_count", &MuscleGrid::node_count)
      .def_property_readonly("nodes", &grid_nodes, "float32 [node_count, 3] mm")
      .def_property_readonly("faces", &grid_face_array, "int32 [m, 3], outward")
      .def_property_readonly("origin", [](const MuscleGrid& g) { return xyz_f32(g.origin.data(), 1); })
      .def_property_readonly("insertion", [](const MuscleGrid& g) { return xyz_f32(g.insertion.data(), 1); });
  m.def("resample", &resample_arrays, py::arg("vertices"), py::arg("faces"), py::arg("slices"), py::arg("points"),
        py::arg("origin"), py::arg("insertion"), py::arg("rotation") = 0.0, py::arg("name") = "mesh");
  m.def("principal_axis", &principal_axis_arrays, py::arg("vertices"), py::arg("faces"));
  m.def("simd_kernels", &simd_kernel_name,
        "the instruction set the RK4 grid kernels run with here: 'avx512', 'avx2' or 'generic' "
        "(MUSCLERIG_SIMD=generic|avx2|avx512 narrows the choice)");

  py::class_<Muscle, std::shared_ptr<Muscle>>(m, "Muscle", "A deformable muscle on a resampled grid")
      .def(py::init(&make_muscle), py::arg("grid"), py::arg("params"), py::arg("name") = "muscle",
           py::arg("rest_spine") = py::none(),
           "rest_spine: float64 [k, 3] mm, the belly's path at rest from the grid's origin to its insertion "
           "(None: the straight chord); the rest shape is laid along it, so a line that bends at rest keeps it")
      .def_property_readonly("name", &Muscle::name)
      .def_property_readonly("params", &Muscle::params)
      .def("set_params", &Muscle::set_params, py::arg("params"))
      .def_property_readonly("node_count", &Muscle::node_count)
      .def_property_readonly("particle_mass", &Muscle::particle_mass)
      .def_property_readonly("faces", [](const Muscle& mu) { return faces_i32(mu.faces()); })
      .def("set_belly", &set_belly_arrays, py::arg("start"), py::arg("end"))
      .def("set_line", &set_line_arrays, py::arg("points"), py::arg("turn") = py::none(), py::arg("scale") = 1.0,
           "the belly's spine this frame: float64 [k, 3] world mm from belly start to end; turn: the rig's 3x3 "
           "rotation since rest at the line's origin (None: identity); scale: the rig's uniform scale since rest")
      .def("set_activation", &Muscle::set_activation, py::arg("activation"))
      .def("step", &Muscle::step, py::arg("dt"), py::call_guard<py::gil_scoped_release>())
      .def("integrate", &Muscle::integrate, py::arg("dt"), py::arg("iterations"),
           py::call_guard<py::gil_scoped_release>())
      .def("reset", &Muscle::reset)
      .def("set_goal_stiffness", &set_goal_stiffness_array, py::arg("stiffness"), "float64 [n], 0 = free")
      .def("set_goal_positions", &set_goal_positions_array, py::arg("goals"), "float64 [n, 3] mm")
      .def("positions", &positions, "float32 [n, 3] copy, world mm")
      .def("world_positions", [](const Muscle& mu) { return xyz_f64(mu.positions(), mu.node_count()); },
           "float64 [n, 3] copy, world mm")
      .def("local_positions", [](const Muscle& mu) { return xyz_f64(mu.local_positions(), mu.node_count()); },
           "float64 [n, 3] copy in the rest frame (mm, as bound)")
      .def("shape_goals", [](const Muscle& mu) { return xyz_f64(mu.shape_goals(), mu.node_count()); },
           "float64 [n, 3]: the rest shape on the current line, rest frame")
      .def("positions_into", &positions_into, py::arg("out"))
      .def("velocities", &velocities, "float32 [n, 3], rest frame, mm/s")
      .def_property_readonly("frame", &frame_of, "where the rest frame sits: {origin [3], rotation [3, 3], scale, matrix [4, 4] world mm from local mm}")
      .def_property_readonly("state_size", &Muscle::state_size)
      .def("state", &state_of, "the whole state, float64 [state_size]: save, cache and restore it with set_state")
      .def("set_state", &set_state_array, py::arg("state"))
      .def("forces", &forces_of, py::arg("kind"), "float32 [n, 3]: 0 elastic, 1 curvature, 2 resultant")
      .def_property_readonly("at_rest", &Muscle::at_rest)
      .def_property_readonly("instability_count", &Muscle::instability_count)
      .def_property_readonly("consecutive_instabilities", &Muscle::consecutive_instabilities)
      .def_property_readonly("last_iterations", &Muscle::last_iterations)
      .def_property_readonly("steps_taken", &Muscle::steps_taken)
      .def_property_readonly("volume", &Muscle::volume)
      .def_property_readonly("rest_volume", &Muscle::rest_volume)
      .def_property_readonly("kinetic_energy", &Muscle::kinetic_energy)
      .def_property_readonly("mid_slice_area", &Muscle::mid_slice_area)
      .def_property_readonly("rest_mid_slice_area", &Muscle::rest_mid_slice_area)
      .def_property_readonly("max_radius", &Muscle::max_radius)
      .def_property_readonly("rest_max_radius", &Muscle::rest_max_radius)
      .def_property_readonly("belly_length", &Muscle::belly_length)
      .def_property_readonly("rest_belly_length", &Muscle::rest_belly_length);

  py::class_<SurfaceBinding>(m, "SurfaceBinding", "A high-resolution mesh bound to a muscle grid")
      .def_readonly("vertex_count", &SurfaceBinding::vertex_count)
      .def_property_readonly("has_faces", [](const SurfaceBinding& b) { return b.surface != nullptr; })
      .def("deform_into", &deform_into, py::arg("muscle"), py::arg("out"), "float32 [vertex_count, 3]")
      .def("deformed", &deformed, py::arg("muscle"))
      .def("deform_nodes_into", &deform_nodes_into, py::arg("grid"), py::arg("nodes"), py::arg("out"),
           py::arg("affine") = py::none(),
           "deform from grid node positions float64 [n, 3] into float32 [vertex_count, 3], optionally "
           "mapped by a 3x4 (or 4x4, last row ignored) row-major affine transform");
  m.def("bind_surface", &bind_arrays, py::arg("grid"), py::arg("vertices"), py::arg("faces") = py::none(),
        py::arg("name") = "muscle",
        "binds vertices [nv, 3] (mm) to the grid; with faces [nf, 3] (the closed mesh's triangles), the "
        "colliders' own vertices are kept out of the mesh too (contact, the reverse case)");

  py::class_<ZonalConstraint>(m, "ZonalConstraint", "A muscle region held to a frame")
      .def_readonly("frame", &ZonalConstraint::frame)
      .def_readonly("nodes", &ZonalConstraint::nodes)
      .def_readonly("stiffness", &ZonalConstraint::stiffness);
  m.def("bind_zonal", &bind_zonal_arrays, py::arg("muscle"), py::arg("frame_origin"), py::arg("frame_rot"),
        py::arg("frame"), py::arg("nodes"), py::arg("stiffness"));
  m.def("apply_zonal", &apply_zonal_arrays, py::arg("muscle"), py::arg("constraints"), py::arg("frame_origin"),
        py::arg("frame_rot"));

  py::class_<SimulatorFrame>(m, "SimulatorFrame")
      .def_readonly("length_ratio", &SimulatorFrame::length_ratio)
      .def_readonly("volume_ratio", &SimulatorFrame::volume_ratio)
      .def_readonly("mid_area_ratio", &SimulatorFrame::mid_area_ratio)
      .def_readonly("max_radius_ratio", &SimulatorFrame::max_radius_ratio)
      .def_readonly("kinetic_energy", &SimulatorFrame::kinetic_energy);
  py::class_<LengthDrivenSimulator>(m, "LengthDrivenSimulator", "The thesis's mms simulator without a window")
      .def(py::init(&make_sim), py::arg("muscle"), py::arg("origin"), py::arg("insertion"),
           py::arg("tendon_origin") = 0.0, py::arg("tendon_insertion") = 0.0, py::keep_alive<1, 2>())
      .def("set_target_strain", &LengthDrivenSimulator::set_target_strain, py::arg("strain"))
      .def("advance", &LengthDrivenSimulator::advance, py::arg("dt"), py::call_guard<py::gil_scoped_release>())
      .def("measure", &LengthDrivenSimulator::measure)
      .def_property_readonly("length", &LengthDrivenSimulator::length)
      .def_property_readonly("rest_length", &LengthDrivenSimulator::rest_length);
}

}  // namespace musclerig::python
