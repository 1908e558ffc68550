// The muscle system and its frame step: the rig's pose read in bulk (RigPose), each muscle's drive
// (MuscleDrive), the per-frame caches and bakes. `evaluate` checks every array, then runs the whole
// frame without the GIL.
#include <cmath>

#include <Eigen/Dense>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "arrays.h"
#include "bindings.h"
#include "deform_jobs.h"
#include "musclerig/muscle/frame_cache.h"
#include "musclerig/muscle/rig.h"
#include "musclerig/muscle/system.h"

namespace musclerig::python {
namespace {

using namespace musclerig::muscle;

Eigen::Matrix3d mat3(const py::object& o, const char* what) {
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  if (o.is_none()) return R;
  const ArrayD a = o.cast<ArrayD>();
  if (a.size() != 9) throw ValidationError(std::string(what) + ": expected a 3x3 matrix");
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) R(r, c) = a.data()[3 * r + c];
  return R;
}

const double* mat4(const ArrayD& a, const char* what) {
  if (a.size() != 16) throw ValidationError(std::string(what) + ": expected a 4x4 matrix");
  return a.data();
}

int add_armature(RigPose& p, const std::string& name, const ArrayD& world, const ArrayF& pose, double mm) {
  if (pose.size() % 16) throw ValidationError("armature '" + name + "': pose matrices come 16 floats a bone");
  if (!(mm > 0)) throw ValidationError("armature '" + name + "': mm per unit must be positive");
  return p.add_armature(name, mat4(world, "armature world matrix"), pose.data(), static_cast<int>(pose.size() / 16), mm);
}

MuscleDrive make_drive(const std::string& name, const std::vector<ActionLine>& lines, int armature,
                       double rest_scale, int turn_frame, const py::object& turn_local, const py::object& rest_turn,
                       int spine_points) {
  MuscleDrive d;
  d.name = name;
  d.lines = lines;
  d.armature = armature;
  d.rest_scale = rest_scale;
  d.turn_frame = turn_frame;
  d.turn_local = mat3(turn_local, "turn_local");
  d.rest_turn = mat3(rest_turn, "rest_turn");
  d.spine_points = spine_points;
  return d;
}

py::dict drive_value(const MuscleDrive& d, const RigPose& pose, double activation) {
  d.validate(pose);
  DriveValue v;
  LinePose scratch;
  evaluate_drive(d, pose, activation, v, scratch);
  py::dict out;
  out["spine"] = xyz_f64(v.spine.data(), d.spine_points);
  py::array_t<double> turn({py::ssize_t(3), py::ssize_t(3)});
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) turn.mutable_data()[3 * r + c] = v.turn(r, c);
  out["turn"] = turn;
  out["scale"] = v.scale;
  py::array_t<double> key(static_cast<py::ssize_t>(v.key.size()));
  std::copy(v.key.begin(), v.key.end(), key.mutable_data());
  out["key"] = key;
  return out;
}

int add_driven(MuscleSystem& s, std::shared_ptr<Muscle> m, const MuscleDrive& drive, const SurfaceBinding& b,
               int start_frame) {
  return s.add_driven(std::move(m), drive, b, start_frame);
}

// evaluate(frame, frac, dt, pose, handles, activations [m], object_world [m, 4, 4] row-major in
// scene units, mm (per scene unit), outputs [m] of float32 [vertices, 3] or None, attachments)
// -> [(decision, error, bake_stale)]
py::list evaluate(MuscleSystem& s, int frame, double frac, double dt, const RigPose& pose,
                  const std::vector<int>& handles, const ArrayD& activations, const ArrayD& object_world,
                  double mm, const py::list& outputs, const py::object& attachments) {
  const size_t m = handles.size();
  if (static_cast<size_t>(activations.size()) != m || static_cast<size_t>(object_world.size()) != 16 * m ||
      outputs.size() != m)
    throw ValidationError("evaluate: " + std::to_string(m) + " muscles need as many activations, 4x4 object "
                          "matrices and outputs");
  if (!(mm > 0) || !std::isfinite(mm)) throw ValidationError("evaluate: mm per scene unit must be positive");
  for (int h : handles) s.muscle(h).node_count();  // names a missing handle
  // Each object's map of world mm to its local space: the inverse of its world matrix after mm to units.
  // A muscle whose object cannot be inverted (a zero scale) is not evaluated; it gets its message.
  std::vector<double> to_object(16 * m);
  std::vector<std::string> refused(m);
  for (size_t k = 0; k < m; ++k) {
    const Eigen::Map<const Eigen::Matrix<double, 4, 4, Eigen::RowMajor>> W(object_world.data() + 16 * k);
    Eigen::Matrix4d inv;
    bool invertible = false;
    if (W.allFinite()) W.computeInverseWithCheck(inv, invertible, 1e-300);
    if (!invertible || !inv.allFinite()) {
      refused[k] = "muscle '" + s.muscle(handles[k]).name() +
                   "': its object's transform cannot be inverted (a scale of 0?); give it a non-zero scale";
      inv.setIdentity();
    }
    inv.block<4, 3>(0, 0) /= mm;
    Eigen::Map<Eigen::Matrix<double, 4, 4, Eigen::RowMajor>>(to_object.data() + 16 * k) = inv;
  }
  ArrayD attach;
  size_t total = 0;
  if (!attachments.is_none()) {
    attach = attachments.cast<ArrayD>();
    for (int h : handles) total += s.attachment_size(h);
    if (static_cast<size_t>(attach.size()) != total)
      throw ValidationError("evaluate: the attachments hold " + std::to_string(attach.size()) + " values, the " +
                            "muscles' drives take " + std::to_string(total));
  }
  std::vector<FrameInput> inputs(m);
  size_t offset = 0;
  for (size_t k = 0; k < m; ++k) {
    inputs[k].activation = activations.data()[k];
    inputs[k].to_object = to_object.data() + 16 * k;
    if (!attachments.is_none()) {
      inputs[k].attachments = attach.data() + offset;
      offset += s.attachment_size(handles[k]);
    }
    if (!outputs[k].is_none()) {
      ArrayOutF out = out_buffer(outputs[k], s.vertex_count(handles[k]),
                                 "muscle '" + s.muscle(handles[k]).name() + "': its vertex buffer");
      inputs[k].out = out.mutable_data();
    }
  }
  std::vector<int> live_handles;
  std::vector<FrameInput> live_inputs;
  for (size_t k = 0; k < m; ++k)
    if (refused[k].empty()) {
      live_handles.push_back(handles[k]);
      live_inputs.push_back(inputs[k]);
    }
  std::vector<FrameOutcome> result;
  {
    py::gil_scoped_release release;
    result = s.evaluate(frame, frac, dt, pose, live_handles, live_inputs);
  }
  py::list out;
  size_t j = 0;
  for (size_t k = 0; k < m; ++k) {
    if (!refused[k].empty()) {
      out.append(py::make_tuple(decision_name(Decision::Rest), refused[k], false));
      continue;
    }
    const FrameOutcome& o = result[j++];
    out.append(py::make_tuple(decision_name(o.decision), o.error, o.bake_stale));
  }
  return out;
}

// (frames int [F], states float64 [F, state_size], keys float64 [F, key_size]) of a muscle's cache.
py::tuple cache_frames(const MuscleSystem& s, int h) {
  const auto& frames = s.cache(h).frames();
  const size_t F = frames.size();
  const size_t S = F ? frames.begin()->second.state.size() : 0, K = F ? frames.begin()->second.key.size() : 0;
  py::array_t<int> f(static_cast<py::ssize_t>(F));
  py::array_t<double> st({static_cast<py::ssize_t>(F), static_cast<py::ssize_t>(S)});
  py::array_t<double> ky({static_cast<py::ssize_t>(F), static_cast<py::ssize_t>(K)});
  size_t i = 0;
  for (const auto& [frame, c] : frames) {
    f.mutable_data()[i] = frame;
    std::copy(c.state.begin(), c.state.end(), st.mutable_data() + i * S);
    std::copy(c.key.begin(), c.key.end(), ky.mutable_data() + i * K);
    ++i;
  }
  return py::make_tuple(f, st, ky);
}

void set_bake(MuscleSystem& s, int h, const py::array_t<int, py::array::c_style | py::array::forcecast>& frames,
              const ArrayD& states, const ArrayD& keys) {
  const size_t F = frames.size();
  if (states.ndim() != 2 || keys.ndim() != 2 || static_cast<size_t>(states.shape(0)) != F ||
      static_cast<size_t>(keys.shape(0)) != F)
    throw ValidationError("set_bake: frames [F], states [F, state_size] and keys [F, k] must agree");
  std::map<int, CachedFrame> bake;
  const size_t S = states.shape(1), K = keys.shape(1);
  for (size_t i = 0; i < F; ++i) {
    CachedFrame& c = bake[frames.data()[i]];
    c.state.assign(states.data() + i * S, states.data() + (i + 1) * S);
    c.key.assign(keys.data() + i * K, keys.data() + (i + 1) * K);
  }
  s.set_bake(h, std::move(bake));
}

py::array_t<double> shown_matrix(const MuscleSystem& s, int h) {
  py::array_t<double> out({py::ssize_t(4), py::ssize_t(4)});
  std::copy(s.shown_matrix(h), s.shown_matrix(h) + 16, out.mutable_data());
  return out;
}

py::array_t<double> shown_world(const MuscleSystem& s, int h) {
  const std::vector<double>& x = s.shown_nodes(h);
  const double* M = s.shown_matrix(h);
  const py::ssize_t n = static_cast<py::ssize_t>(x.size() / 3);
  py::array_t<double> out({n, py::ssize_t(3)});
  double* o = out.mutable_data();
  for (py::ssize_t i = 0; i < n; ++i)
    for (int r = 0; r < 3; ++r)
      o[3 * i + r] = M[4 * r] * x[3 * i] + M[4 * r + 1] * x[3 * i + 1] + M[4 * r + 2] * x[3 * i + 2] + M[4 * r + 3];
  return out;
}

// [(binding, nodes, out, affine), ...] as for SurfaceBinding.deform_nodes_into: every job is
// checked (errors name it) before the parallel deform runs without the GIL.
void deform_batch(MuscleSystem& system, const py::list& jobs) {
  std::vector<DeformJob> native_jobs;
  std::vector<ArrayD> kept(2 * jobs.size());  // converted nodes and affines live until the deform is done
  native_jobs.reserve(jobs.size());
  for (size_t k = 0; k < jobs.size(); ++k) {
    const std::string who = "deform_batch: job " + std::to_string(k);
    const py::tuple t = jobs[k].cast<py::tuple>();
    if (t.size() != 4) throw ValidationError(who + " needs (binding, nodes, out, affine)");
    kept[2 * k] = t[1].cast<ArrayD>();
    const auto& binding = t[0].cast<const SurfaceBinding&>();
    native_jobs.push_back(checked_job(binding, kept[2 * k], t[2], t[3], kept[2 * k + 1], who));
  }
  py::gil_scoped_release release;
  system.deform(native_jobs);
}

}  // namespace

void bind_system(py::module_& m) {
  py::class_<RigPose>(m, "RigPose", "The frames action lines ride on this frame: every bone of each armature, "
                                     "read in bulk, and free frames")
      .def(py::init<>())
      .def("clear", &RigPose::clear)
      .def("add_armature", &add_armature, py::arg("name"), py::arg("world"), py::arg("pose"), py::arg("mm"),
           "world: 4x4 row-major (Blender units); pose: the pose bones' matrices as foreach_get('matrix') gives "
           "them (float32, 16 a bone, column by column); mm: mm per Blender unit. Returns the armature's index")
      .def("add_frame", [](RigPose& p, const ArrayD& world, double mm) { return p.add_frame(mat4(world, "frame"), mm); },
           py::arg("world"), py::arg("mm"), "a free frame (an object that is no bone); returns its frame index")
      .def_property_readonly("frame_count", &RigPose::frame_count)
      .def("first_frame", [](const RigPose& p, int a) { return p.first_frame.at(a); }, py::arg("armature"))
      .def("armature_scale", [](const RigPose& p, int a) { return p.armature_scale.at(a); }, py::arg("armature"))
      .def("armature_error", [](const RigPose& p, int a) { return p.armature_error.at(a); }, py::arg("armature"))
      .def("frames", [](const RigPose& p) {
             py::array_t<double> o({static_cast<py::ssize_t>(p.frame_count()), py::ssize_t(3)});
             py::array_t<double> r({static_cast<py::ssize_t>(p.frame_count()), py::ssize_t(3), py::ssize_t(3)});
             std::copy(p.origin.begin(), p.origin.end(), o.mutable_data());
             std::copy(p.rot.begin(), p.rot.end(), r.mutable_data());
             return py::make_tuple(o, r);
           }, "(origins float64 [n, 3] mm, rotations float64 [n, 3, 3]): what evaluate_line takes");

  py::class_<MuscleDrive>(m, "MuscleDrive", "How a muscle's line is driven by the rig")
      .def(py::init(&make_drive), py::arg("name"), py::arg("lines"), py::arg("armature"), py::arg("rest_scale"),
           py::arg("turn_frame"), py::arg("turn_local") = py::none(), py::arg("rest_turn") = py::none(),
           py::arg("spine_points") = 33)
      .def_readonly("name", &MuscleDrive::name)
      .def_readonly("lines", &MuscleDrive::lines)
      .def_readonly("spine_points", &MuscleDrive::spine_points)
      .def("validate", &MuscleDrive::validate, py::arg("pose"))
      .def_property_readonly("attachment_size", &MuscleDrive::attachment_size)
      .def("set_attachments", [](MuscleDrive& d, const ArrayD& a) {
             if (a.size() != d.attachment_size())
               throw ValidationError("muscle '" + d.name + "': its drive takes " + std::to_string(d.attachment_size()) +
                                     " attachment values, not " + std::to_string(a.size()));
             d.set_attachments(a.data());
           }, py::arg("values"), "each point's place in its frame, as the frame step takes them (rig.h)");
  m.def("evaluate_drive", &drive_value, py::arg("drive"), py::arg("pose"), py::arg("activation") = 0.0,
        "{spine float64 [k, 3] mm, turn [3, 3], scale, key}: the drive on this pose");

  py::class_<MuscleSystem>(m, "MuscleSystem", "Muscles in parallel: the frame step, caches and bakes")
      .def(py::init<int>(), py::arg("threads") = 0)
      .def("add", &MuscleSystem::add, py::arg("muscle"), "a muscle stepped by hand; returns its handle")
      .def("add_driven", &add_driven, py::arg("muscle"), py::arg("drive"), py::arg("binding"), py::arg("start_frame"),
           "a muscle driven by the rig, with its bound mesh; returns its handle")
      .def("remove", &MuscleSystem::remove, py::arg("handle"))
      .def("has", &MuscleSystem::has, py::arg("handle"))
      .def("muscle", py::overload_cast<int>(&MuscleSystem::muscle), py::arg("handle"),
           py::return_value_policy::reference_internal)
      .def("__len__", &MuscleSystem::size)
      .def("set_threads", &MuscleSystem::set_threads, py::arg("threads"))
      .def_property_readonly("threads", &MuscleSystem::threads)
      .def_property_readonly("total_particles", &MuscleSystem::total_particles)
      .def_readwrite("unstable_frames", &MuscleSystem::unstable_frames)
      .def("evaluate", &evaluate, py::arg("frame"), py::arg("frac"), py::arg("dt"), py::arg("pose"),
           py::arg("handles"), py::arg("activations"), py::arg("object_world"), py::arg("mm"), py::arg("outputs"),
           py::arg("attachments") = py::none(),
           "the frame step for these driven muscles: [(decision, error, bake_stale)], one per handle; "
           "attachments: all their drives' attachment arrays one after the other (None: unchanged)")
      .def("attachment_size", &MuscleSystem::attachment_size, py::arg("handle"))
      .def("cache_frames", &cache_frames, py::arg("handle"),
           "(frames int [F], states float64 [F, state_size], keys float64 [F, k]): the frames kept")
      .def("cached_state", [](const MuscleSystem& s, int h, int frame) -> py::object {
             const CachedFrame* c = s.cache(h).find(frame);
             if (!c) return py::none();
             py::array_t<double> st(static_cast<py::ssize_t>(c->state.size())), ky(static_cast<py::ssize_t>(c->key.size()));
             std::copy(c->state.begin(), c->state.end(), st.mutable_data());
             std::copy(c->key.begin(), c->key.end(), ky.mutable_data());
             return py::make_tuple(st, ky);
           }, py::arg("handle"), py::arg("frame"), "(state, key) kept for that frame, or None")
      .def("set_bake", &set_bake, py::arg("handle"), py::arg("frames"), py::arg("states"), py::arg("keys"))
      .def("clear_bake", &MuscleSystem::clear_bake, py::arg("handle"))
      .def("seed_frame", &MuscleSystem::seed_frame, py::arg("handle"), py::arg("frame"), py::arg("state"),
           py::arg("key"), "keep (state, key) as the live frame a dynamic chain continues from (chunked bakes)")
      .def("has_bake", &MuscleSystem::has_bake, py::arg("handle"))
      .def("replace_drive", &MuscleSystem::replace_drive, py::arg("handle"), py::arg("drive"))
      .def("shown_nodes", [](const MuscleSystem& s, int h) {
             const auto& x = s.shown_nodes(h);
             return xyz_f64(x.data(), static_cast<py::ssize_t>(x.size() / 3));
           }, py::arg("handle"), "float64 [n, 3]: the grid nodes shown at the last evaluation, rest frame mm")
      .def("shown_paths", [](const MuscleSystem& s, int h) {
             py::list out;
             for (const auto& p : s.shown_paths(h)) out.append(xyz_f64(p.data(), static_cast<py::ssize_t>(p.size() / 3)));
             return out;
           }, py::arg("handle"), "each shape-driving line's path at the last evaluation, float64 [k, 3] world mm")
      .def("shown_matrix", &shown_matrix, py::arg("handle"), "4x4: world mm from rest-frame mm at the last evaluation")
      .def("shown_world", &shown_world, py::arg("handle"), "float64 [n, 3]: the nodes shown, world mm")
      .def("deform_batch", &deform_batch, py::arg("jobs"),
           "deform many bound meshes at once, in parallel: [(binding, nodes float64 [n, 3], out float32 "
           "[vertex_count, 3], affine 4x4 or None), ...]")
      .def("step", &MuscleSystem::step, py::arg("dt"), py::call_guard<py::gil_scoped_release>())
      .def("step_some", &MuscleSystem::step_some, py::arg("dt"), py::arg("which"),
           py::call_guard<py::gil_scoped_release>(),
           "step only the muscles with these handles; returns a message per handle, '' where it stepped");
  m.def("instability_message", &instability_message, py::arg("muscle"), py::arg("frames"));

  py::class_<FrameCache>(m, "FrameCache", "The time rules of one muscle and the frames it keeps")
      .def(py::init<int, bool>(), py::arg("start") = 1, py::arg("history_free") = false)
      .def_property_readonly("start", &FrameCache::start)
      .def_property_readonly("history_free", &FrameCache::history_free)
      .def("decide", [](FrameCache& c, int frame, const std::vector<double>& key, bool baked) {
             return decision_name(c.decide(frame, key, baked));
           }, py::arg("frame"), py::arg("key"), py::arg("baked") = false,
           "'baked', 'cached', 'seed', 'step', 'rest' or 'static' (drops the chain on a changed key)")
      .def("store", &FrameCache::store, py::arg("frame"), py::arg("state"), py::arg("key"))
      .def_property_readonly("frames", [](const FrameCache& c) {
             std::vector<int> f;
             for (const auto& kv : c.frames()) f.push_back(kv.first);
             return f;
           }, "the frames kept, in order")
      .def("clear", &FrameCache::clear);
}

}  // namespace musclerig::python
