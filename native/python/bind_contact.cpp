// Contact (muscle/contact.h): rigid colliders, the system's colliders and which muscles keep out of
// them, which muscles may touch each other, and the figures of the last contact solve. Batch queries run without the GIL.
#include <Eigen/Dense>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "arrays.h"
#include "bindings.h"
#include "musclerig/muscle/contact.h"
#include "musclerig/muscle/system.h"

namespace musclerig::python {
namespace {

using namespace musclerig::muscle;

std::shared_ptr<RigidCollider> make_collider(const ArrayD& V, const ArrayI& F, const std::string& name) {
  check_shape(V, 3, "collider vertices");
  const std::string who = "collider '" + name + "'";
  check_faces(F, V.shape(0), who);
  return std::make_shared<RigidCollider>(V.data(), static_cast<int>(V.shape(0)), F.data(), static_cast<int>(F.shape(0)),
                                         name);
}

Eigen::Matrix3d rotation_of(const ArrayD& R, const std::string& who) {
  if (R.size() != 9) throw ValidationError(who + ": the rotation must be a 3x3 matrix");
  Eigen::Matrix3d M;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) M(r, c) = R.data()[3 * r + c];
  return M;
}

// (points [k, 3] world mm) -> (closest [k, 3], normals [k, 3], signed distances [k]; negative inside).
py::tuple closest_points(const RigidCollider& c, const ArrayD& P) {
  check_shape(P, 3, "points");
  const py::ssize_t k = P.shape(0);
  py::array_t<double> cp({k, py::ssize_t(3)}), nr({k, py::ssize_t(3)}), d(k);
  double *o = cp.mutable_data(), *n = nr.mutable_data(), *dd = d.mutable_data();
  const double* p = P.data();
  {
    py::gil_scoped_release release;
    mesh::ClosestPoint q;
    for (py::ssize_t i = 0; i < k; ++i) {
      c.closest_world(Eigen::Vector3d(p[3 * i], p[3 * i + 1], p[3 * i + 2]), q);
      for (int r = 0; r < 3; ++r) {
        o[3 * i + r] = q.point[r];
        n[3 * i + r] = q.normal[r];
      }
      dd[i] = q.distance;
    }
  }
  return py::make_tuple(cp, nr, d);
}

py::array_t<double> winding_numbers(const RigidCollider& c, const ArrayD& P) {
  check_shape(P, 3, "points");
  const py::ssize_t k = P.shape(0);
  py::array_t<double> w(k);
  double* o = w.mutable_data();
  const double* p = P.data();
  py::gil_scoped_release release;
  for (py::ssize_t i = 0; i < k; ++i) o[i] = c.winding_number_world(Eigen::Vector3d(p[3 * i], p[3 * i + 1], p[3 * i + 2]));
  return w;
}

py::dict stats_dict(const ContactStats& s) {
  py::dict d;
  d["colliders_near"] = s.colliders_near;
  d["in_contact"] = s.in_contact;
  d["constraint_passes"] = s.constraint_passes;
  d["queries"] = s.queries;
  d["max_penetration"] = s.max_penetration;
  d["max_depth"] = s.max_depth;
  return d;
}

}  // namespace

void bind_contact(py::module_& m) {
  py::class_<RigidCollider, std::shared_ptr<RigidCollider>>(
      m, "RigidCollider", "A closed triangle mesh (its rest frame, mm) moved rigidly: world = R q + t")
      .def(py::init(&make_collider), py::arg("vertices"), py::arg("faces"), py::arg("name") = "collider",
           "vertices float64 [n, 3] mm, faces int32 [m, 3]; ValidationError for empty, non-finite, bad indices or no volume; a mesh not closed or not manifold is taken with a warning")
      .def_property_readonly("name", &RigidCollider::name)
      .def_property_readonly("warning", &RigidCollider::warning,
                             "\"\" for a closed manifold mesh; else its defects (boundary or non-manifold edges): "
                             "inside/outside is approximate near them")
      .def_property_readonly("triangle_count", [](const RigidCollider& c) { return c.tree().triangle_count(); })
      .def("set_transform", [](RigidCollider& c, const ArrayD& R, const ArrayD& t) {
             c.set_transform(rotation_of(R, "collider '" + c.name() + "'"), to_vec3(t, "translation"));
           }, py::arg("rotation"), py::arg("translation"), "R [3, 3] (a rotation), t [3] mm")
      .def_property_readonly("rotation", [](const RigidCollider& c) {
             py::array_t<double> R({py::ssize_t(3), py::ssize_t(3)});
             for (int r = 0; r < 3; ++r)
               for (int k = 0; k < 3; ++k) R.mutable_data()[3 * r + k] = c.rotation()(r, k);
             return R;
           })
      .def_property_readonly("translation", [](const RigidCollider& c) {
             return xyz_f64(c.translation().data(), 1).reshape({3});
           })
      .def("closest_points", &closest_points, py::arg("points"),
           "(closest [k, 3], outward normals [k, 3], signed distances [k], negative inside) for world points [k, 3] mm")
      .def("winding_numbers", &winding_numbers, py::arg("points"),
           "generalized winding numbers at world points [k, 3] mm (1 inside, 0 outside): an independent inside test");

  auto cls = py::reinterpret_borrow<py::class_<MuscleSystem>>(m.attr("MuscleSystem"));
  cls.def("add_collider", &MuscleSystem::add_collider, py::arg("collider"),
          "keeps a RigidCollider for the system's life; returns its id")
      .def_property_readonly("collider_count", &MuscleSystem::collider_count)
      .def("collider", [](const MuscleSystem& s, int id) { return &s.collider(id); }, py::arg("id"),
           py::return_value_policy::reference_internal)
      .def("set_collider_transform", [](MuscleSystem& s, int id, const ArrayD& R, const ArrayD& t) {
             s.set_collider_transform(id, rotation_of(R, "collider " + std::to_string(id)), to_vec3(t, "translation"));
           }, py::arg("id"), py::arg("rotation"), py::arg("translation"),
           "where collider `id` is this frame (R [3, 3], t [3] mm); between frames only")
      .def("set_muscle_colliders", &MuscleSystem::set_muscle_colliders, py::arg("handle"), py::arg("ids"),
           "the colliders muscle `handle` keeps out of (its CONTACT THICKNESS > 0 turns contact on)")
      .def("set_muscle_neighbours", &MuscleSystem::set_muscle_neighbours, py::arg("handle"), py::arg("handles"),
           "the driven muscles muscle `handle` may touch (made symmetric: neighbours when either lists the "
           "other); its CONTACT THICKNESS > 0 turns muscle-against-muscle contact on")
      .def("muscle_neighbours", &MuscleSystem::muscle_neighbours, py::arg("handle"),
           "its neighbours, the symmetric relation, sorted handles")
      .def("contact_pairs", [](const MuscleSystem& s, int h) {
             py::list out;
             for (const MuscleSystem::ContactPair& p : s.contact_pairs(h)) out.append(py::make_tuple(p.other, p.max_depth, p.nodes));
             return out;
           }, py::arg("handle"),
           "[(other handle, max depth mm, nodes in contact)]: per neighbour touched at the last evaluate, the "
           "deepest of this muscle's nodes inside it (world mm) and its nodes within the gap")
      .def("rest_overlaps", [](MuscleSystem& s, int h) {
             py::list out;
             for (const auto& p : s.rest_overlaps(h)) out.append(py::make_tuple(p.other, p.max_depth, p.nodes));
             return out;
           }, py::arg("handle"),
           "per neighbour whose rest surface this muscle's rest shape overlaps: (other handle, deepest node mm, "
           "nodes inside); such overlap is kept as the rest offset, not pushed apart")
      .def("contact_passes", &MuscleSystem::contact_passes, py::arg("handle"),
           "the contact passes its group took at the last evaluate (0: none needed)")
      .def_property_readonly_static("contact_max_passes", [](py::object) { return MuscleSystem::kContactPasses; })
      .def_property_readonly_static("contact_tolerance", [](py::object) { return MuscleSystem::kContactTolerance; });

  auto mcls = py::reinterpret_borrow<py::class_<Muscle, std::shared_ptr<Muscle>>>(m.attr("Muscle"));
  mcls.def_property_readonly("contact_enabled", &Muscle::contact_enabled)
      .def_property_readonly("contact_stats", [](const Muscle& mu) { return stats_dict(mu.contact().stats()); },
                             "figures of the last contact solve: colliders_near, in_contact, constraint_passes, "
                             "queries, max_penetration and max_depth (world mm)");
}

}  // namespace musclerig::python
