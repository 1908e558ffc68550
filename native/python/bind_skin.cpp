// The skin layer for Python: groups, primitives, the layout built on a rig's landmarks, the skin
// and its frame step (GIL released), and the mesh checks the tests use.
//
// Frames are given as origins float64 [n, 3] mm and rotations float64 [n, 3, 3] (row-major, the
// rig's uniform scale included), or as a RigPose. A rig is a dict:
//   {"spine": [(frame, (x, y, z)), ...], "spine_groups": [mask, ...], "crotch_groups": mask,
//    "head_groups": mask, "head_top": (frame, xyz),
//    "arms": [right, left] each {"shoulder", "elbow", "wrist", "hand_tip": (frame, xyz),
//             "upper", "lower", "shoulder_groups": mask},
//    "legs": [right, left] each {"hip", "knee", "ankle", "toe_tip": (frame, xyz),
//             "upper", "lower", "foot": mask}}
#include <Eigen/Core>
#include <Eigen/LU>
#include <cmath>
#include <limits>
#include <memory>

#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "arrays.h"
#include "bindings.h"
#include "musclerig/core/thread_pool.h"
#include "musclerig/mesh/checks.h"
#include "musclerig/muscle/rig.h"
#include "musclerig/muscle/system.h"
#include "musclerig/skin/bulge.h"
#include "musclerig/skin/layout.h"
#include "musclerig/skin/params.h"
#include "musclerig/skin/primitive.h"
#include "musclerig/skin/skin.h"

namespace musclerig::python {

using namespace musclerig::skin;

namespace {

ThreadPool& skin_pool() {
  static ThreadPool pool(0);
  return pool;
}

GroupMask mask_of(const py::handle& h, const std::string& what) {
  if (py::isinstance<py::int_>(h)) return h.cast<GroupMask>();
  GroupMask m = 0;
  for (const auto& item : h) {
    const std::string name = py::str(item);
    const int g = group_index(name);
    if (g < 0)
      throw ValidationError(what + ": unknown skin group '" + name + "' (groups: " + describe_groups(kAllGroups) + ")");
    m |= group_bit(g);
  }
  return m;
}

RigPoint point_of(const py::handle& h, const std::string& what) {
  const auto t = h.cast<py::tuple>();
  if (t.size() != 2) throw ValidationError("skin rig: " + what + " must be (frame, (x, y, z))");
  RigPoint p;
  p.frame = t[0].cast<int>();
  const auto xyz = t[1].cast<std::vector<double>>();
  if (xyz.size() != 3) throw ValidationError("skin rig: " + what + " needs 3 coordinates");
  p.local = Eigen::Vector3d(xyz[0], xyz[1], xyz[2]);
  return p;
}

SkinRig rig_of(const py::dict& d) {
  SkinRig r;
  const auto need = [&](const py::dict& x, const char* key, const std::string& where) -> py::handle {
    if (!x.contains(key)) throw ValidationError("skin rig: " + where + " has no '" + key + "'");
    return x[key];
  };
  for (const auto& p : need(d, "spine", "the rig")) r.spine.push_back(point_of(p, "a spine point"));
  for (const auto& g : need(d, "spine_groups", "the rig")) r.spine_groups.push_back(mask_of(g, "spine_groups"));
  r.crotch_groups = mask_of(need(d, "crotch_groups", "the rig"), "crotch_groups");
  r.head_groups = mask_of(need(d, "head_groups", "the rig"), "head_groups");
  r.head_top = point_of(need(d, "head_top", "the rig"), "head_top");
  const auto arms = need(d, "arms", "the rig").cast<py::list>();
  const auto legs = need(d, "legs", "the rig").cast<py::list>();
  if (arms.size() != 2 || legs.size() != 2) throw ValidationError("skin rig: arms and legs are [right, left]");
  const char* side[2] = {"right", "left"};
  for (int s = 0; s < 2; ++s) {
    const auto a = arms[s].cast<py::dict>();
    const std::string wa = std::string("the ") + side[s] + " arm";
    r.arms[s].shoulder = point_of(need(a, "shoulder", wa), wa + "'s shoulder");
    r.arms[s].elbow = point_of(need(a, "elbow", wa), wa + "'s elbow");
    r.arms[s].wrist = point_of(need(a, "wrist", wa), wa + "'s wrist");
    r.arms[s].hand_tip = point_of(need(a, "hand_tip", wa), wa + "'s hand tip");
    r.arms[s].upper = mask_of(need(a, "upper", wa), wa);
    r.arms[s].lower = mask_of(need(a, "lower", wa), wa);
    r.arms[s].shoulder_groups = mask_of(need(a, "shoulder_groups", wa), wa);
    const auto l = legs[s].cast<py::dict>();
    const std::string wl = std::string("the ") + side[s] + " leg";
    r.legs[s].hip = point_of(need(l, "hip", wl), wl + "'s hip");
    r.legs[s].knee = point_of(need(l, "knee", wl), wl + "'s knee");
    r.legs[s].ankle = point_of(need(l, "ankle", wl), wl + "'s ankle");
    r.legs[s].toe_tip = point_of(need(l, "toe_tip", wl), wl + "'s toe tip");
    r.legs[s].upper = mask_of(need(l, "upper", wl), wl);
    r.legs[s].lower = mask_of(need(l, "lower", wl), wl);
    r.legs[s].foot = mask_of(need(l, "foot", wl), wl);
  }
  return r;
}

// Frames from origins [n, 3] and rotations [n, 3, 3]; the arrays must outlive the FrameSet.
FrameSet frames_of(const ArrayD& origins, const ArrayD& rots) {
  if (origins.ndim() != 2 || origins.shape(1) != 3) throw ValidationError("frames: origins must be (n, 3)");
  if (rots.ndim() != 3 || rots.shape(1) != 3 || rots.shape(2) != 3 || rots.shape(0) != origins.shape(0))
    throw ValidationError("frames: rotations must be (n, 3, 3), one per origin");
  FrameSet f;
  f.origin = origins.data();
  f.rot = rots.data();
  f.count = static_cast<int>(origins.shape(0));
  return f;
}

py::array_t<double> vec(const Eigen::Vector3d& v) {
  py::array_t<double> a(3);
  std::copy(v.data(), v.data() + 3, a.mutable_data());
  return a;
}

Eigen::Quaterniond quat_of(const ArrayD& q) {
  if (q.size() != 4) throw ValidationError("rotation: expected a quaternion (w, x, y, z)");
  return Eigen::Quaterniond(q.data()[0], q.data()[1], q.data()[2], q.data()[3]).normalized();
}

py::array_t<double> quat(const Eigen::Quaterniond& q) {
  py::array_t<double> a(4);
  double* o = a.mutable_data();
  o[0] = q.w();
  o[1] = q.x();
  o[2] = q.y();
  o[3] = q.z();
  return a;
}

// The outermost hits of rays among primitives alone (tests: contours against analytic shapes).
py::array_t<double> cast_rays(const std::vector<Primitive>& prims, const ArrayD& origins, const ArrayD& rots,
                              double threshold, const ArrayD& ray_o, const ArrayD& ray_d, double tmax, GroupMask groups) {
  const FrameSet f = frames_of(origins, rots);
  check_shape(ray_o, 3, "ray origins");
  check_shape(ray_d, 3, "ray directions");
  if (ray_d.shape(0) != ray_o.shape(0))
    throw ValidationError("ray directions: " + std::to_string(ray_d.shape(0)) + " rows for " +
                          std::to_string(ray_o.shape(0)) + " ray origins");
  std::vector<PlacedPrimitive> placed;
  for (const Primitive& p : prims) {
    p.validate(threshold);
    if (p.frame < 0 || p.frame >= f.count) throw ValidationError("primitive '" + p.name + "': no such frame");
    placed.push_back(place(p, p.shape, f.origin + 3 * p.frame, f.rot + 9 * p.frame, threshold));
  }
  const std::vector<TriangleSource> none;
  const py::ssize_t n = ray_o.shape(0);
  py::array_t<double> out(n);
  for (py::ssize_t i = 0; i < n; ++i) {
    const Eigen::Vector3d o(ray_o.data() + 3 * i), d(ray_d.data() + 3 * i);
    double t;
    out.mutable_data()[i] = outermost_hit(prims, placed, none, none, threshold, o, d, tmax, groups, t) ? t : NAN;
  }
  return out;
}

py::list table_list(const std::vector<SkinParamInfo>& table) {
  py::list out;
  for (const SkinParamInfo& i : table) {
    py::dict d;
    d["name"] = i.name;
    d["kind"] = i.kind == SkinParamKind::Real ? "real" : "int";
    d["label"] = i.label;
    d["model_key"] = i.model_key;
    d["min"] = i.min;
    d["max"] = i.max;
    d["soft_max"] = i.soft_max;
    d["default"] = i.default_value;
    d["unit"] = i.unit;
    d["doc"] = i.doc;
    out.append(d);
  }
  return out;
}

struct PyBulge {
  std::string name;
  std::unique_ptr<BulgeBinding> binding;
  std::vector<int> handles;       // the muscles' system handles, in the binding's order
  std::vector<int> node_counts;   // their node counts
  std::vector<double> basis;      // [n*3] rest (object) space, its units
  std::vector<double> normals;    // [n*3] rest normals there
  std::vector<double> units_per_mm;  // [n] per vertex: mm along the world normal -> object units along the rest normal
  std::vector<double> shift;      // [n] the last frame's displacement, mm
  std::vector<double> shift3;     // [n*3] Ride: the last frame's rest-space displacement, binding mm
  double rest_from_bound[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};  // Ride: object units per binding-space mm
  std::vector<std::vector<double>> world;  // Ride: each muscle's nodes this frame, binding mm (kept: no allocation per frame)
  std::vector<const double*> world_ptrs;
  // Ride: `shift` as the displacement's component along each rest normal, mm.
  void along_normals() {
    for (int v = 0; v < binding->vertex_count(); ++v) {
      double o[3];
      for (int r = 0; r < 3; ++r)
        o[r] = rest_from_bound[3 * r] * shift3[3 * v] + rest_from_bound[3 * r + 1] * shift3[3 * v + 1] +
               rest_from_bound[3 * r + 2] * shift3[3 * v + 2];
      const double u = units_per_mm[v] > 0 ? units_per_mm[v] : 1.0;
      shift[v] = (o[0] * normals[3 * v] + o[1] * normals[3 * v + 1] + o[2] * normals[3 * v + 2]) / u;
    }
  }
};

struct PySkin {
  std::shared_ptr<Skin> skin;
  std::vector<int> muscle_handles;                // per deforming source from a muscle system: its handle
  std::vector<std::vector<double>> muscle_world;  // scratch: its world nodes this frame
};

// A driven muscle's surface this frame: its grid nodes shown, in world mm.
void muscle_world_nodes(const muscle::MuscleSystem& sys, int h, std::vector<double>& out) {
  const std::vector<double>& x = sys.shown_nodes(h);
  const double* M = sys.shown_matrix(h);
  out.resize(x.size());
  for (size_t i = 0; i < x.size(); i += 3)
    for (int r = 0; r < 3; ++r)
      out[i + r] = M[4 * r] * x[i] + M[4 * r + 1] * x[i + 1] + M[4 * r + 2] * x[i + 2] + M[4 * r + 3];
}

void evaluate_frames(Skin& s, const FrameSet& f, const py::object& angles, const py::list& deforming) {
  std::vector<double> a(s.primitives().size());
  for (size_t i = 0; i < a.size(); ++i) a[i] = s.primitives()[i].angle_default;
  if (!angles.is_none()) {
    const ArrayD arr = angles.cast<ArrayD>();
    if (static_cast<size_t>(arr.size()) != a.size())
      throw ValidationError("skin '" + s.name() + "': " + std::to_string(a.size()) + " primitives but " +
                            std::to_string(arr.size()) + " angles");
    std::copy(arr.data(), arr.data() + a.size(), a.begin());
  }
  if (static_cast<int>(deforming.size()) != s.deforming_count())
    throw ValidationError("skin '" + s.name() + "': " + std::to_string(s.deforming_count()) + " muscles but " +
                          std::to_string(deforming.size()) + " vertex arrays");
  std::vector<ArrayD> keep;
  std::vector<const double*> ptrs;
  for (int i = 0; i < s.deforming_count(); ++i) {
    keep.push_back(deforming[i].cast<ArrayD>());
    if (keep.back().size() != 3 * s.deforming_vertex_count(i))
      throw ValidationError("skin '" + s.name() + "': muscle " + std::to_string(i) + " has " +
                            std::to_string(s.deforming_vertex_count(i)) + " vertices");
    ptrs.push_back(keep.back().data());
  }
  py::gil_scoped_release release;
  s.evaluate(f, a.data(), ptrs, skin_pool());
}

}  // namespace

void bind_skin(py::module_& m) {
  m.def("skin_group_names", &group_names, "the sixteen skin groups: root, then the thesis's fifteen");
  m.def("skin_group_index", [](const std::string& n) { return group_index(n); }, py::arg("name"),
        "the group's index (canonical name or the model file's spelling), -1 if none");
  m.def("skin_groups_mask", [](const py::object& names) { return mask_of(names, "groups"); }, py::arg("names"),
        "the bit mask of these group names (ValidationError naming an unknown one)");
  m.def("skin_groups_text", &describe_groups, py::arg("mask"));

  auto params = py::class_<SkinParams>(m, "SkinParams", "The skin's settings (skin_parameters() lists them)")
                    .def(py::init<>())
                    .def("validate", &SkinParams::validate, py::arg("who") = "skin");
  const auto& table = skin_param_table();
  for (size_t i = 0; i < table.size(); ++i) {
    const int k = static_cast<int>(i);
    if (table[i].kind == SkinParamKind::Real)
      params.def_property(table[i].name, [k](const SkinParams& p) { return get_skin_param(p, k); },
                          [k](SkinParams& p, double v) { set_skin_param(p, k, v); }, table[i].doc);
    else
      params.def_property(table[i].name, [k](const SkinParams& p) { return static_cast<int>(get_skin_param(p, k)); },
                          [k](SkinParams& p, int v) { set_skin_param(p, k, v); }, table[i].doc);
  }
  m.def("skin_parameters", [] { return table_list(skin_param_table()); },
        "the skin settings table: one dict per setting, in order");

  py::class_<EllipsoidShape>(m, "EllipsoidShape", "An ellipsoid in its frame: centre (mm), rotation, semi-axes (mm)")
      .def(py::init([](const ArrayD& c, const ArrayD& q, const ArrayD& a) {
             EllipsoidShape s;
             s.centre = to_vec3(c, "centre");
             s.rotation = quat_of(q);
             s.axes = to_vec3(a, "axes");
             return s;
           }),
           py::arg("centre"), py::arg("rotation") = std::vector<double>{1, 0, 0, 0}, py::arg("axes"))
      .def_property("centre", [](const EllipsoidShape& s) { return vec(s.centre); },
                    [](EllipsoidShape& s, const ArrayD& c) { s.centre = to_vec3(c, "centre"); })
      .def_property("rotation", [](const EllipsoidShape& s) { return quat(s.rotation); },
                    [](EllipsoidShape& s, const ArrayD& q) { s.rotation = quat_of(q); }, "quaternion (w, x, y, z)")
      .def_property("axes", [](const EllipsoidShape& s) { return vec(s.axes); },
                    [](EllipsoidShape& s, const ArrayD& a) { s.axes = to_vec3(a, "axes"); });

  py::class_<Primitive>(m, "Primitive", "An ellipsoid or a metaball on a frame, in skin groups")
      .def(py::init<>())
      .def_readwrite("name", &Primitive::name)
      .def_property("kind", [](const Primitive& p) { return std::string(kind_name(p.kind)); },
                    [](Primitive& p, const std::string& k) {
                      if (k == "ellipsoid") p.kind = PrimitiveKind::Ellipsoid;
                      else if (k == "metaball") p.kind = PrimitiveKind::Metaball;
                      else throw ValidationError("primitive '" + p.name + "': kind must be ellipsoid or metaball");
                    })
      .def_property("groups", [](const Primitive& p) { return p.groups; },
                    [](Primitive& p, const py::object& g) { p.groups = mask_of(g, "primitive '" + p.name + "'"); })
      .def_readwrite("frame", &Primitive::frame)
      .def_readwrite("shape", &Primitive::shape)
      .def_readwrite("deformable", &Primitive::deformable)
      .def_readwrite("at_min", &Primitive::at_min)
      .def_readwrite("at_max", &Primitive::at_max)
      .def_readwrite("angle_min", &Primitive::angle_min)
      .def_readwrite("angle_default", &Primitive::angle_default)
      .def_readwrite("angle_max", &Primitive::angle_max)
      .def_readwrite("stiffness", &Primitive::stiffness)
      .def("validate", &Primitive::validate, py::arg("threshold") = 0.6);
  m.def("primitive_shape_at", &shape_at, py::arg("primitive"), py::arg("angle"),
        "the primitive's shape at its reference angle (the interpolation rule of skin/primitive.h)");
  m.def("skin_cast_rays", &cast_rays, py::arg("primitives"), py::arg("origins"), py::arg("rotations"),
        py::arg("threshold"), py::arg("ray_origins"), py::arg("ray_directions"), py::arg("tmax"),
        py::arg("groups") = kAllGroups, "float64 [m]: each ray's outermost hit among the primitives (nan: none)");

  py::class_<SkinLayout>(m, "SkinLayout", "Where the skin's rays are cast from and the fixed mesh they make")
      .def_readonly("vertex_count", &SkinLayout::vertex_count)
      .def_readonly("sample_count", &SkinLayout::sample_count)
      .def_readonly("params", &SkinLayout::params)
      .def_property_readonly("faces", [](const SkinLayout& L) {
        py::array_t<int> f({static_cast<py::ssize_t>(L.faces.size() / 3), py::ssize_t(3)});
        std::copy(L.faces.begin(), L.faces.end(), f.mutable_data());
        return f;
      }, "int32 [m, 3], outward")
      .def_property_readonly("face_pieces", [](const SkinLayout& L) {
        py::array_t<int> f(static_cast<py::ssize_t>(L.face_piece.size()));
        std::copy(L.face_piece.begin(), L.face_piece.end(), f.mutable_data());
        return f;
      }, "int32 [m]: each face's piece (piece_names)")
      .def_property_readonly("tube_names", [](const SkinLayout& L) {
        std::vector<std::string> n;
        for (const Tube& t : L.tubes) n.push_back(t.name);
        return n;
      })
      .def("tube_rows", [](const SkinLayout& L, int t) { return static_cast<int>(L.tubes.at(t).rows.size()); })
      .def("tube_vertices", [](const SkinLayout& L, int t) {
        std::vector<int> v;
        for (int x : L.tubes.at(t).vertex)
          if (x >= 0) v.push_back(x);
        v.push_back(L.tubes.at(t).pole_vertex);
        return v;
      }, py::arg("tube"), "the global vertices a tube's patch tessellates to")
      .def("tube_row_groups", [](const SkinLayout& L, int t) {
        std::vector<GroupMask> g;
        for (const Row& r : L.tubes.at(t).rows) g.push_back(r.groups);
        return g;
      }, py::arg("tube"))
      .def("tube_samples", [](const SkinLayout& L, int t) {
        const Tube& tb = L.tubes.at(t);
        return py::make_tuple(tb.first_sample, static_cast<int>(tb.rows.size()), tb.rays);
      }, py::arg("tube"), "(first sample, rows, rays): the tube's samples are rows x rays from first");
  m.def("skin_piece_names", [] {
    std::vector<std::string> n;
    for (int i = 0; i < static_cast<int>(Piece::Count); ++i) n.push_back(piece_name(static_cast<Piece>(i)));
    return n;
  });
  m.def("build_skin_layout", [](const py::dict& rig, const ArrayD& origins, const ArrayD& rots, const SkinParams& p) {
    return build_layout(rig_of(rig), frames_of(origins, rots), p);
  }, py::arg("rig"), py::arg("origins"), py::arg("rotations"), py::arg("params") = SkinParams(),
     "the skin's layout on the rig's landmarks at rest (frames at the rest pose)");

  py::class_<PySkin>(m, "Skin", "A body's skin: its layout, primitives and the surfaces its rays hit")
      .def(py::init([](const std::string& name, const SkinLayout& L, const std::vector<Primitive>& prims) {
             return PySkin{std::make_shared<Skin>(name, L, prims)};
           }),
           py::arg("name"), py::arg("layout"), py::arg("primitives"))
      .def_property_readonly("name", [](const PySkin& s) { return s.skin->name(); })
      .def_property_readonly("vertex_count", [](const PySkin& s) { return s.skin->vertex_count(); })
      .def_property_readonly("layout", [](const PySkin& s) { return s.skin->layout(); })
      .def("add_rigid_source", [](PySkin& s, const std::string& name, const py::object& groups, int frame,
                                  const ArrayD& V, const ArrayI& F) {
             check_shape(V, 3, "vertices");
             check_faces(F, V.shape(0), "bone '" + name + "'");
             return s.skin->add_rigid_source(name, mask_of(groups, "bone '" + name + "'"), frame, V.data(),
                                             static_cast<int>(V.shape(0)), F.data(), static_cast<int>(F.shape(0)));
           }, py::arg("name"), py::arg("groups"), py::arg("frame"), py::arg("vertices"), py::arg("faces"),
           "a bone: its mesh in the frame's local mm, riding on the frame")
      .def("add_deforming_source", [](PySkin& s, const std::string& name, const py::object& groups, const ArrayD& V,
                                      const ArrayI& F) {
             check_shape(V, 3, "vertices");
             check_faces(F, V.shape(0), "muscle '" + name + "'");
             return s.skin->add_deforming_source(name, mask_of(groups, "muscle '" + name + "'"), V.data(),
                                                 static_cast<int>(V.shape(0)), F.data(), static_cast<int>(F.shape(0)));
           }, py::arg("name"), py::arg("groups"), py::arg("vertices"), py::arg("faces"),
           "a muscle: its surface, world vertices given every frame")
      .def("add_muscle", [](PySkin& s, const std::string& name, const py::object& groups, const muscle::MuscleSystem& sys,
                            int handle) {
             const muscle::Muscle& m = sys.muscle(handle);
             std::vector<double> V;
             if (!sys.shown_nodes(handle).empty()) muscle_world_nodes(sys, handle, V);
             else V.assign(m.positions(), m.positions() + 3 * m.node_count());
             const mesh::Faces& F = m.faces();
             const int i = s.skin->add_deforming_source(name, mask_of(groups, "muscle '" + name + "'"), V.data(),
                                                        m.node_count(), F.data(), static_cast<int>(F.rows()));
             s.muscle_handles.resize(i + 1, -1);
             s.muscle_handles[i] = handle;
             s.muscle_world.resize(i + 1);
             return i;
           }, py::arg("name"), py::arg("groups"), py::arg("system"), py::arg("handle"),
           "a driven muscle of a MuscleSystem: its simulated surface, read from the system every frame")
      .def("set_primitives", [](PySkin& s, const std::vector<Primitive>& p) { s.skin->set_primitives(p); },
           py::arg("primitives"))
      .def("evaluate_scene", [](PySkin& s, const muscle::RigPose& pose, const py::object& angles,
                                const muscle::MuscleSystem& sys) {
             Skin& k = *s.skin;
             std::vector<double> a(k.primitives().size());
             for (size_t i = 0; i < a.size(); ++i) a[i] = k.primitives()[i].angle_default;
             if (!angles.is_none()) {
               const ArrayD arr = angles.cast<ArrayD>();
               if (static_cast<size_t>(arr.size()) != a.size())
                 throw ValidationError("skin '" + k.name() + "': " + std::to_string(a.size()) + " primitives but " +
                                       std::to_string(arr.size()) + " angles");
               std::copy(arr.data(), arr.data() + a.size(), a.begin());
             }
             if (static_cast<int>(s.muscle_handles.size()) != k.deforming_count())
               throw ValidationError("skin '" + k.name() + "': its muscles were not all added from the system");
             FrameSet f;
             f.origin = pose.origin.data();
             f.rot = pose.rot.data();
             f.count = pose.frame_count();
             py::gil_scoped_release release;
             std::vector<const double*> ptrs;
             for (size_t i = 0; i < s.muscle_handles.size(); ++i) {
               muscle_world_nodes(sys, s.muscle_handles[i], s.muscle_world[i]);
               if (static_cast<int>(s.muscle_world[i].size()) != 3 * k.deforming_vertex_count(static_cast<int>(i)))
                 throw ValidationError("skin '" + k.name() + "': a muscle's surface changed; rebuild the skin");
               ptrs.push_back(s.muscle_world[i].data());
             }
             k.evaluate(f, a.data(), ptrs, skin_pool());
           }, py::arg("pose"), py::arg("angles"), py::arg("system"),
           "the frame step with the muscles' surfaces read from the system (after the muscle stage)")
      .def("validate", [](const PySkin& s, int frames) { s.skin->validate(frames); }, py::arg("frame_count"))
      .def("evaluate", [](PySkin& s, const ArrayD& origins, const ArrayD& rots, const py::object& angles,
                          const py::list& deforming) {
             evaluate_frames(*s.skin, frames_of(origins, rots), angles, deforming);
           }, py::arg("origins"), py::arg("rotations"), py::arg("angles") = py::none(), py::arg("deforming") = py::list(),
           "the frame step: angles [primitives] (None: each at its default), deforming: one world vertex array per muscle")
      .def("evaluate_pose", [](PySkin& s, const muscle::RigPose& pose, const py::object& angles, const py::list& deforming) {
             FrameSet f;
             f.origin = pose.origin.data();
             f.rot = pose.rot.data();
             f.count = pose.frame_count();
             evaluate_frames(*s.skin, f, angles, deforming);
           }, py::arg("pose"), py::arg("angles") = py::none(), py::arg("deforming") = py::list())
      .def_property_readonly("vertices", [](const PySkin& s) {
        return xyz_f64(s.skin->vertices().data(), s.skin->vertex_count());
      }, "float64 [n, 3] world mm")
      .def_property_readonly("samples", [](const PySkin& s) {
        return xyz_f64(s.skin->samples().data(), static_cast<py::ssize_t>(s.skin->samples().size() / 3));
      }, "float64 [k, 3]: the contour samples (B-spline control points) this frame")
      .def("write", [](const PySkin& s, py::array out, const py::object& affine) {
             ArrayD A;
             const double* a = nullptr;
             if (!affine.is_none()) {
               A = affine.cast<ArrayD>();
               if (A.size() != 12 && A.size() != 16) throw ValidationError("write: affine must be 3x4 or 4x4");
               a = A.data();
             }
             if (!py::isinstance<py::array_t<float>>(out) || !out.writeable() ||
                 !(out.flags() & py::array::c_style) || out.size() != 3 * s.skin->vertex_count())
               throw ValidationError("skin '" + s.skin->name() + "': the vertex buffer must be a writable C-order "
                                     "float32 array of " + std::to_string(s.skin->vertex_count()) + " x 3");
             s.skin->write(static_cast<float*>(out.mutable_data()), a);
           }, py::arg("out"), py::arg("affine") = py::none())
      .def_property_readonly("misses", [](const PySkin& s) {
        std::vector<std::tuple<int, int, int>> out;
        for (const RowMiss& m : s.skin->misses()) out.emplace_back(m.tube, m.row, m.rays);
        return out;
      }, "[(tube, row, rays)]: the last frame's rays that hit nothing")
      .def("miss_report", [](const PySkin& s) { return s.skin->miss_report(); });

  auto bparams = py::class_<BulgeParams>(m, "BulgeParams", "A bound mesh's settings (bulge_parameters() lists them)")
                     .def(py::init<>())
                     .def("validate", &BulgeParams::validate, py::arg("who") = "bound mesh");
  const auto& btable = bulge_param_table();
  for (size_t i = 0; i < btable.size(); ++i) {
    const int k = static_cast<int>(i);
    bparams.def_property(btable[i].name, [k](const BulgeParams& p) { return get_bulge_param(p, k); },
                         [k](BulgeParams& p, double v) { set_bulge_param(p, k, v); }, btable[i].doc);
  }
  m.def("muscle_shown_nodes", [](const muscle::MuscleSystem& sys, int h) {
    std::vector<double> V;
    if (!sys.shown_nodes(h).empty()) muscle_world_nodes(sys, h, V);
    else V.assign(sys.muscle(h).positions(), sys.muscle(h).positions() + 3 * sys.muscle(h).node_count());
    return xyz_f64(V.data(), static_cast<py::ssize_t>(V.size() / 3));
  }, py::arg("system"), py::arg("handle"), "float64 [nodes, 3]: a driven muscle's grid nodes as last shown, world mm");
  m.def("bulge_parameters", [] { return table_list(bulge_param_table()); },
        "a bound mesh's settings table: one dict per setting, in order");
  py::class_<PyBulge>(m, "BulgeBinding",
                      "A character mesh bound to muscles of a MuscleSystem: per frame, each vertex's displacement "
                      "along its rest normal by the muscles' bulge (see skin/bulge.h)")
      .def(py::init([](const std::string& name, const ArrayD& V, const ArrayD& N, const muscle::MuscleSystem& sys,
                       const std::vector<int>& handles, const py::list& muscle_nodes, const BulgeParams& p,
                       const ArrayD& basis, const ArrayD& rest_normals, const ArrayD& units_per_mm,
                       const py::object& skin_start, const py::object& skin_bone, const py::object& skin_weight,
                       const py::object& bind_bones, const py::object& edges, const py::object& rest_from_bound) {
             check_shape(V, 3, "vertices");
             check_shape(N, 3, "normals");
             check_shape(basis, 3, "basis");
             check_shape(rest_normals, 3, "rest_normals");
             const int nv = static_cast<int>(V.shape(0));
             const std::string who = "bound mesh '" + name + "'";
             if (N.shape(0) != nv || basis.shape(0) != nv || rest_normals.shape(0) != nv ||
                 (units_per_mm.size() != nv && units_per_mm.size() != 1))
               throw ValidationError(who + ": vertices, normals, basis, rest normals and unit factors differ in count");
             if (muscle_nodes.size() != handles.size())
               throw ValidationError(who + ": " + std::to_string(handles.size()) + " muscles but " +
                                     std::to_string(muscle_nodes.size()) + " node arrays");
             std::vector<BulgeMuscle> muscles;
             std::vector<int> node_counts;
             for (size_t mi = 0; mi < handles.size(); ++mi) {
               const int h = handles[mi];
               const muscle::Muscle& mu = sys.muscle(h);
               BulgeMuscle b;
               b.name = mu.name();
               b.slices = mu.rest_grid().slices;
               b.points = mu.rest_grid().points;
               const mesh::Faces& F = mu.faces();
               b.faces.assign(F.data(), F.data() + F.size());
               b.rest_local = mu.model().rest_x;
               const ArrayD X = muscle_nodes[mi].cast<ArrayD>();
               if (X.size() != 3 * mu.node_count())
                 throw ValidationError(who + ": muscle '" + mu.name() + "' has " + std::to_string(mu.node_count()) +
                                       " nodes but its bound nodes hold " + std::to_string(X.size() / 3));
               b.bound.assign(X.data(), X.data() + X.size());
               node_counts.push_back(mu.node_count());
               muscles.push_back(std::move(b));
             }
             auto out = std::make_unique<PyBulge>();
             out->name = name;
             out->handles = handles;
             out->node_counts = node_counts;
             out->basis.assign(basis.data(), basis.data() + basis.size());
             out->normals.assign(rest_normals.data(), rest_normals.data() + rest_normals.size());
             out->units_per_mm.assign(nv, units_per_mm.size() ? units_per_mm.data()[0] : 0.0);
             if (units_per_mm.size() == nv) out->units_per_mm.assign(units_per_mm.data(), units_per_mm.data() + nv);
             out->shift.assign(nv, 0.0);
             out->shift3.assign(3 * static_cast<size_t>(nv), 0.0);
             BulgeSkinning sk;
             if (!skin_start.is_none()) {
               const ArrayI st = skin_start.cast<ArrayI>(), bo = skin_bone.cast<ArrayI>();
               const ArrayD we = skin_weight.cast<ArrayD>(), bb = bind_bones.cast<ArrayD>();
               sk.start.assign(st.data(), st.data() + st.size());
               sk.bone.assign(bo.data(), bo.data() + bo.size());
               sk.weight.assign(we.data(), we.data() + we.size());
               sk.bind.assign(bb.data(), bb.data() + bb.size());
               sk.bones = static_cast<int>(bb.size() / 12);
             }
             std::vector<int> E;
             if (!edges.is_none()) {
               const ArrayI e = edges.cast<ArrayI>();
               E.assign(e.data(), e.data() + e.size());
             }
             if (!rest_from_bound.is_none()) {
               const ArrayD L = rest_from_bound.cast<ArrayD>();
               if (L.size() != 9) throw ValidationError(who + ": rest_from_bound must be 3 x 3");
               std::copy(L.data(), L.data() + 9, out->rest_from_bound);
             }
             // Ride needs the mesh's skinning (the bound stage gives it); a caller that gives none (Bake
             // Shape Keys, addon/muscle/shape_keys.py, today) gets the radial push.
             BulgeParams q = p;
             if (skin_start.is_none()) q.mode = 0;
             py::gil_scoped_release release;
             out->binding = std::make_unique<BulgeBinding>(who, V.data(), N.data(), nv, std::move(muscles), q, skin_pool(),
                                                           std::move(sk), E);
             return out;
           }),
           py::arg("name"), py::arg("vertices"), py::arg("normals"), py::arg("system"), py::arg("handles"),
           py::arg("muscle_nodes"), py::arg("params"), py::arg("basis"), py::arg("rest_normals"),
           py::arg("units_per_mm"), py::arg("skin_start") = py::none(), py::arg("skin_bone") = py::none(),
           py::arg("skin_weight") = py::none(), py::arg("bind_bones") = py::none(), py::arg("edges") = py::none(),
           py::arg("rest_from_bound") = py::none(),
           "vertices/normals float64 [n, 3] and muscle_nodes (per muscle [nodes, 3]) in one space, mm, as they were "
           "at binding (see muscle_shown_nodes); basis/rest_normals [n, 3] in the mesh's rest (object) space, its units; "
           "units_per_mm [n] (or [1]): object units per mm of displacement along each rest normal. Ride (mode 1; "
           "without skin_start the binding pushes, as mode 0): "
           "skin_start [n+1] / skin_bone / skin_weight, the mesh's weights per vertex (CSR, normalized), bind_bones "
           "[bones, 12] each bone's skinning matrix at binding (3x4 row-major, binding space mm), edges [e, 2] the "
           "mesh's edges (the relax), rest_from_bound [3, 3] object units per binding-space mm")
      .def("evaluate_scene", [](PyBulge& b, const muscle::MuscleSystem& sys, const py::object& bound_from_world,
                                const py::object& bones, const py::object& frame, const py::object& start, double dt) {
             for (int h : b.handles)
               if (static_cast<int>(sys.shown_nodes(h).size()) != 3 * sys.muscle(h).node_count())
                 throw ValidationError("bound mesh '" + b.name + "': muscle '" + sys.muscle(h).name() +
                                       "' changed since the binding; bind again");
             if (b.binding->mode() == 1) {
               double T[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
               if (!bound_from_world.is_none()) {
                 const ArrayD t = bound_from_world.cast<ArrayD>();
                 if (t.size() != 16) throw ValidationError("bound mesh '" + b.name + "': bound_from_world must be 4 x 4");
                 std::copy(t.data(), t.data() + 16, T);
               }
               ArrayD bo;
               if (!bones.is_none()) {
                 bo = bones.cast<ArrayD>();
                 if (bo.size() != 12 * b.binding->bone_count())
                   throw ValidationError("bound mesh '" + b.name + "': " + std::to_string(b.binding->bone_count()) +
                                         " bones bound but " + std::to_string(bo.size() / 12) + " matrices given");
               }
               const double* bp = bones.is_none() ? nullptr : bo.data();
               FatTime ft;
               const bool timed = !frame.is_none();
               if (timed) {
                 ft.frame = frame.cast<int>(), ft.start = start.cast<int>(), ft.dt = dt;
                 Eigen::Matrix4d Tm;
                 for (int r = 0; r < 4; ++r)
                   for (int c = 0; c < 4; ++c) Tm(r, c) = T[4 * r + c];
                 const Eigen::Matrix4d Wm = Tm.inverse();  // world mm from binding mm
                 for (int r = 0; r < 3; ++r)
                   for (int c = 0; c < 4; ++c) ft.world[4 * r + c] = Wm(r, c);
               }
               py::gil_scoped_release release;
               b.world.resize(b.handles.size());
               b.world_ptrs.resize(b.handles.size());
               for (size_t i = 0; i < b.handles.size(); ++i) {
                 const std::vector<double>& x = sys.shown_nodes(b.handles[i]);
                 const double* Mw = sys.shown_matrix(b.handles[i]);
                 double C[12];  // binding mm from the muscle's own frame: T x its world matrix
                 for (int r = 0; r < 3; ++r)
                   for (int c = 0; c < 4; ++c)
                     C[4 * r + c] = T[4 * r] * Mw[c] + T[4 * r + 1] * Mw[4 + c] + T[4 * r + 2] * Mw[8 + c] +
                                    (c == 3 ? T[4 * r + 3] : 0.0);
                 std::vector<double>& W = b.world[i];
                 W.resize(x.size());
                 for (size_t j = 0; j < x.size(); j += 3)
                   for (int r = 0; r < 3; ++r)
                     W[j + r] = C[4 * r] * x[j] + C[4 * r + 1] * x[j + 1] + C[4 * r + 2] * x[j + 2] + C[4 * r + 3];
                 b.world_ptrs[i] = W.data();
               }
               b.binding->evaluate_ride(b.world_ptrs, bp, b.shift3.data(), timed ? &ft : nullptr);
               b.along_normals();
               return;
             }
             std::vector<const double*> local;
             for (int h : b.handles) local.push_back(sys.shown_nodes(h).data());
             py::gil_scoped_release release;
             b.binding->evaluate(local, b.shift.data());
           }, py::arg("system"), py::arg("bound_from_world") = py::none(), py::arg("bones") = py::none(),
           py::arg("frame") = py::none(), py::arg("start") = 1, py::arg("dt") = 1.0 / 24.0,
           "the frame step: every vertex's displacement from the muscles as the muscle stage left them. Ride: "
           "bound_from_world (4x4, binding-space mm from world mm) and bones ([bones, 12], each bone's skinning "
           "matrix now; None: as bound); frame (an int), start (the chain's start frame) and dt (seconds per "
           "frame): the fat layer's time (None: no fat this frame)")
      .def("evaluate_nodes", [](PyBulge& b, const py::list& local, const py::object& bones, const py::object& frame,
                                int start, double dt) {
             if (local.size() != b.handles.size())
               throw ValidationError("bound mesh '" + b.name + "': " + std::to_string(b.handles.size()) +
                                     " muscles but " + std::to_string(local.size()) + " node arrays");
             std::vector<ArrayD> keep;
             std::vector<const double*> ptrs;
             for (size_t i = 0; i < local.size(); ++i) {
               keep.push_back(local[i].cast<ArrayD>());
               if (keep.back().size() != static_cast<py::ssize_t>(b.node_counts[i]) * 3)
                 throw ValidationError("bound mesh '" + b.name + "': node array " + std::to_string(i) + " holds " +
                                       std::to_string(keep.back().size() / 3) + " nodes, its muscle " +
                                       std::to_string(b.node_counts[i]));
               ptrs.push_back(keep.back().data());
             }
             ArrayD bo;
             if (!bones.is_none()) {
               bo = bones.cast<ArrayD>();
               if (bo.size() != 12 * b.binding->bone_count())
                 throw ValidationError("bound mesh '" + b.name + "': " + std::to_string(b.binding->bone_count()) +
                                       " bones bound but " + std::to_string(bo.size() / 12) + " matrices given");
             }
             FatTime ft;
             const bool timed = !frame.is_none();
             if (timed) ft.frame = frame.cast<int>(), ft.start = start, ft.dt = dt;
             py::gil_scoped_release release;
             if (b.binding->mode() == 1) {
               b.binding->evaluate_ride(ptrs, bones.is_none() ? nullptr : bo.data(), b.shift3.data(),
                                        timed ? &ft : nullptr);
               b.along_normals();
             } else {
               b.binding->evaluate(ptrs, b.shift.data());
             }
           }, py::arg("local_nodes"), py::arg("bones") = py::none(), py::arg("frame") = py::none(), py::arg("start") = 1,
           py::arg("dt") = 1.0 / 24.0,
           "the frame step from given nodes: per muscle [nodes, 3] (Push: in its rest frame; Ride: in the binding's "
           "space), mm; Ride: bones ([bones, 12] skinning matrices now, None: as bound) and the fat's time as in "
           "evaluate_scene")
      .def("set_maps", [](PyBulge& b, const py::object& strength, const py::object& thickness) {
             const int nv = b.binding->vertex_count();
             ArrayD S, T;
             if (!strength.is_none()) S = strength.cast<ArrayD>();
             if (!thickness.is_none()) T = thickness.cast<ArrayD>();
             if ((!strength.is_none() && S.size() != nv) || (!thickness.is_none() && T.size() != nv))
               throw ValidationError("bound mesh '" + b.name + "': a painted map must hold one value per vertex (" +
                                     std::to_string(nv) + ")");
             b.binding->set_maps(strength.is_none() ? nullptr : S.data(), thickness.is_none() ? nullptr : T.data());
           }, py::arg("strength") = py::none(), py::arg("thickness") = py::none(),
           "painted maps [n] in [0, 1] (None: 1 everywhere): strength scales each vertex's whole displacement, "
           "thickness the fat's lag; drops the kept fat frames")
      .def("fat_state", [](const PyBulge& b, int frame) -> py::object {
             const FatFrame* f = b.binding->fat_frame(frame);
             if (!f) return py::none();
             py::array_t<float> st(static_cast<py::ssize_t>(f->state.size()));
             std::copy(f->state.begin(), f->state.end(), st.mutable_data());
             py::array_t<double> key(static_cast<py::ssize_t>(f->key.size()));
             std::copy(f->key.begin(), f->key.end(), key.mutable_data());
             return py::make_tuple(st, key);
           }, py::arg("frame"), "(state float32 [9 x fat vertices], key float64) of a kept or baked fat frame, or None")
      .def_property_readonly("fat_frames", [](const PyBulge& b) {
             std::vector<int> out;
             for (const auto& kv : b.binding->fat_frames()) out.push_back(kv.first);
             return out;
           }, "the frames the live fat chain keeps")
      .def("set_fat_bake", [](PyBulge& b, const std::vector<int>& frames, const py::array_t<float, py::array::c_style | py::array::forcecast>& states,
                              const ArrayD& keys) {
             const py::ssize_t n = static_cast<py::ssize_t>(frames.size());
             if (n && (states.ndim() != 2 || keys.ndim() != 2 || states.shape(0) != n || keys.shape(0) != n))
               throw ValidationError("bound mesh '" + b.name + "': a fat bake needs one state and one key per frame");
             std::map<int, FatFrame> m;
             for (py::ssize_t i = 0; i < n; ++i) {
               FatFrame f;
               f.state.assign(states.data() + i * states.shape(1), states.data() + (i + 1) * states.shape(1));
               f.key.assign(keys.data() + i * keys.shape(1), keys.data() + (i + 1) * keys.shape(1));
               m[frames[i]] = std::move(f);
             }
             b.binding->set_fat_bake(std::move(m));
           }, py::arg("frames"), py::arg("states"), py::arg("keys"),
           "a fat bake: frames [k], states float32 [k, 9 x fat vertices], keys [k, key size]; shown first")
      .def("clear_fat", [](PyBulge& b) { b.binding->clear_fat(); }, "drops the live fat chain")
      .def_property_readonly("fat_decision", [](const PyBulge& b) { return std::string(fat_decision_name(b.binding->fat_decision())); },
                             "how the fat made the last frame: off, baked, cached, seed, step or rest")
      .def_property_readonly("fat_stale", [](const PyBulge& b) { return b.binding->fat_stale(); },
                             "the last frame came from a fat bake made with other inputs")
      .def_property_readonly("fat_on", [](const PyBulge& b) { return b.binding->fat_on(); })
      .def_property_readonly("fat_vertex_count", [](const PyBulge& b) { return b.binding->fat_vertex_count(); })
      .def("write", [](const PyBulge& b, py::array out, const py::object& basis) {
             const int nv = b.binding->vertex_count();
             if (!py::isinstance<py::array_t<float>>(out) || !out.writeable() ||
                 !(out.flags() & py::array::c_style) || out.size() != 3 * nv)
               throw ValidationError("bound mesh '" + b.name + "': the buffer must be a writable C-order float32 array of " +
                                     std::to_string(nv) + " x 3");
             ArrayF now;
             const float* ref = nullptr;
             if (!basis.is_none()) {
               now = basis.cast<ArrayF>();
               if (now.size() != 3 * nv)
                 throw ValidationError("bound mesh '" + b.name + "': the reference shape holds " +
                                       std::to_string(now.size() / 3) + " vertices, the binding " + std::to_string(nv));
               ref = now.data();
             }
             float* o = static_cast<float*>(out.mutable_data());
             py::gil_scoped_release release;
             if (b.binding->mode() == 1) {
               const double* L = b.rest_from_bound;
               const double* d = b.shift3.data();
               for (int v = 0; v < nv; ++v)
                 for (int r = 0; r < 3; ++r)
                   o[3 * v + r] = static_cast<float>((ref ? ref[3 * v + r] : b.basis[3 * v + r]) + L[3 * r] * d[3 * v] +
                                                     L[3 * r + 1] * d[3 * v + 1] + L[3 * r + 2] * d[3 * v + 2]);
             } else {
               for (int v = 0; v < nv; ++v) {
                 const double s = b.shift[v] * b.units_per_mm[v];
                 for (int k = 0; k < 3; ++k)
                   o[3 * v + k] = static_cast<float>((ref ? ref[3 * v + k] : b.basis[3 * v + k]) + s * b.normals[3 * v + k]);
               }
             }
           }, py::arg("out"), py::arg("basis") = py::none(),
           "the rest-space shape: basis (this frame's reference shape if given, float32 [n, 3]; else the one at "
           "binding) + displacement x rest normal (object space, float32)")
      .def_property_readonly("displacement", [](const PyBulge& b) {
        py::array_t<double> out(static_cast<py::ssize_t>(b.shift.size()));
        std::copy(b.shift.begin(), b.shift.end(), out.mutable_data());
        return out;
      }, "float64 [n]: the last frame's displacement along each rest normal, mm")
      .def_property_readonly("displacement_vectors", [](const PyBulge& b) {
        py::array_t<double> out({static_cast<py::ssize_t>(b.shift3.size() / 3), py::ssize_t(3)});
        std::copy(b.shift3.begin(), b.shift3.end(), out.mutable_data());
        return out;
      }, "float64 [n, 3] Ride: the last frame's rest-space displacement, binding-space axes, mm")
      .def_property_readonly("mode", [](const PyBulge& b) { return b.binding->mode(); })
      .def_property_readonly("vertex_count", [](const PyBulge& b) { return b.binding->vertex_count(); })
      .def_property_readonly("anchored_count", [](const PyBulge& b) { return b.binding->anchored_count(); },
                             "vertices some muscle can move")
      .def_property_readonly("muscle_count", [](const PyBulge& b) { return b.binding->muscle_count(); });

  m.def("mesh_edge_report", [](const ArrayI& F) {
    check_shape(F, 3, "faces");
    // No vertices given: any index from 0 up names one.
    check_faces(F, std::numeric_limits<int>::max(), "mesh_edge_report");
    const mesh::EdgeReport r = mesh::edge_report(F.data(), static_cast<int>(F.shape(0)));
    py::dict d;
    d["edges"] = r.edges;
    d["boundary"] = r.boundary;
    d["non_manifold"] = r.non_manifold;
    d["inconsistent"] = r.inconsistent;
    d["degenerate_faces"] = r.degenerate_faces;
    d["closed"] = r.closed();
    return d;
  }, py::arg("faces"), "edges used once, more than twice, or twice the same way, and degenerate faces");
  m.def("mesh_self_intersections", [](const ArrayD& V, const ArrayI& F, int limit) {
    check_shape(V, 3, "vertices");
    check_faces(F, V.shape(0), "mesh_self_intersections");
    std::vector<std::pair<int, int>> p;
    {
      py::gil_scoped_release release;
      p = mesh::self_intersections(V.data(), static_cast<int>(V.shape(0)), F.data(), static_cast<int>(F.shape(0)), limit);
    }
    py::array_t<int> out({static_cast<py::ssize_t>(p.size()), py::ssize_t(2)});
    for (size_t i = 0; i < p.size(); ++i) {
      out.mutable_data()[2 * i] = p[i].first;
      out.mutable_data()[2 * i + 1] = p[i].second;
    }
    return out;
  }, py::arg("vertices"), py::arg("faces"), py::arg("limit") = 100,
     "int32 [k, 2]: pairs of faces sharing no vertex that cut each other");
}

}  // namespace musclerig::python
