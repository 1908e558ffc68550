// Contact on the grid's surface, not only its nodes (contact.h, set_grid): a collider thinner than
// the node spacing pressed into the muscle between its nodes. Measured on a fine mesh bound to the
// grid (binding.h) the way the add-on shows it: its vertices' depth inside the collider before
// surface_contact's projection, and its volume after it, against the mesh's rest volume.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <vector>

#include "musclerig/mesh/trimesh.h"
#include "musclerig/mesh/volume.h"
#include "musclerig/muscle/binding.h"
#include "musclerig/muscle/contact.h"
#include "musclerig/muscle/muscle.h"
#include "musclerig/muscle/resample.h"
#include "musclerig/muscle/surface_contact.h"

using namespace musclerig;
using namespace musclerig::muscle;

namespace {

constexpr double kPi = 3.14159265358979323846;

// A closed cylinder along z at (cx, 0), radius r, z0..z1, `seg` segments (flat ends: a sharp rim).
void cylinder_z(double cx, double r, double z0, double z1, int seg, int rings, std::vector<double>& V,
                std::vector<int>& F) {
  for (int k = 0; k <= rings; ++k)
    for (int j = 0; j < seg; ++j) {
      const double a = 2 * kPi * j / seg;
      V.insert(V.end(), {cx + r * std::cos(a), r * std::sin(a), z0 + (z1 - z0) * k / rings});
    }
  const int c0 = static_cast<int>(V.size() / 3);
  V.insert(V.end(), {cx, 0.0, z0});
  const int c1 = c0 + 1;
  V.insert(V.end(), {cx, 0.0, z1});
  for (int k = 0; k < rings; ++k)
    for (int j = 0; j < seg; ++j) {
      const int a = k * seg + j, b = k * seg + (j + 1) % seg, c = a + seg, d = b + seg;
      F.insert(F.end(), {a, b, d, a, d, c});
    }
  for (int j = 0; j < seg; ++j) {
    F.insert(F.end(), {c0, (j + 1) % seg, j});
    F.insert(F.end(), {c1, rings * seg + j, rings * seg + (j + 1) % seg});
  }
}

struct Figures {
  double grid_volume = 0, mesh_volume = 0, dip = 0, node_depth = 0, ms = 0;
  int moved = 0, samples_active = 0, passes = 0;
};

// The capsule case of the add-on's test (tests/muscle/test_contact_in_blender.py): a muscle 50 mm
// across, 12 rays (13 mm apart) and 10 slices (about 20 mm apart), beside a cylinder 24 mm across
// whose axis is `offset` mm from the muscle's line (so it runs 25 + 12 - offset mm in), its end
// inside the muscle's length. Exact volume, gap 0.5 mm.
Figures capsule_case(int subdivisions, double offset, bool dynamic = false) {
  const double gap = 0.5, length = 200.0;
  mesh::TriMesh e = mesh::ellipsoid(25, 25, 0.5 * length, 64, 96);
  MuscleParams p;
  p.points = 12;
  p.slices = 10;
  p.contact_thickness = gap;
  if (dynamic) p.mode = SolveMode::Dynamic, p.integrator = Integrator::Implicit;
  MuscleGrid g = resample(e, p.slices, p.points, Eigen::Vector3d(0, 0, -0.5 * length), Eigen::Vector3d(0, 0, 0.5 * length));
  Muscle m(g, p, "faces");
  std::vector<double> CV;
  std::vector<int> CF;
  cylinder_z(offset, 12.0, -40.0, 160.0, 32, 8, CV, CF);
  RigidCollider cap(CV.data(), static_cast<int>(CV.size() / 3), CF.data(), static_cast<int>(CF.size() / 3), "capsule");
  m.set_colliders({&cap});
  // Until Muscle passes its grid to its contact (muscle.cpp), the test does.
  const_cast<MuscleContact&>(m.contact()).set_grid(p.slices, p.points, subdivisions);
  const auto t0 = std::chrono::steady_clock::now();
  m.step(dynamic ? 1.0 / 24 : 0.04);
  for (int k = 0; dynamic && k < 11; ++k) m.step(1.0 / 24);
  Figures f;
  f.ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  f.grid_volume = m.volume() / m.rest_volume();
  f.node_depth = m.contact().stats().max_depth;
  f.samples_active = m.contact().stats().samples_active;
  f.passes = m.contact().stats().constraint_passes;
  EXPECT_EQ(m.instability_count(), 0);
  const SurfaceBinding b = bind_surface(g, e.V);
  std::vector<float> out(3 * b.vertex_count);
  deform_surface(b, m.local_positions(), out.data());
  mesh::ClosestPoint cp;
  for (int i = 0; i < b.vertex_count; ++i) {
    const Eigen::Vector3d q(out[3 * i], out[3 * i + 1], out[3 * i + 2]);
    if (cap.closest_world(q, cp) && cp.distance < 0 && -cp.distance > f.dip) {
      f.dip = -cp.distance;
    }
  }
  const double I[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
  f.moved = deform_surface_outside(b, m.local_positions(), out.data(), nullptr, I, {&cap}, gap);
  std::vector<double> xd(out.begin(), out.end());
  f.mesh_volume = mesh::surface_volume(e.F, xd.data()) / mesh::surface_volume(e.F, e.V.data());
  return f;
}

}  // namespace

TEST(ContactFaces, SamplesCoverEveryQuadOnce) {
  MuscleContact c;
  std::vector<unsigned char> free(2 + 4 * 6, 1);
  free.front() = free.back() = 0;
  c.init(static_cast<int>(free.size()), free);
  EXPECT_EQ(c.sample_count(), 0);
  c.set_grid(4, 6, 2);
  // m = 2: per quad its centre and two edge midpoints; the origin cap band has no row -1 edge (3 - 2
  // + ... ): bands 1..4 give 3 each, band 0 gives its v = 1/2 points (2 each).
  EXPECT_EQ(c.sample_count(), 6 * (2 + 3 * 4));
  c.set_grid(4, 6, 1);
  EXPECT_EQ(c.sample_count(), 0);
  c.set_grid(4, 7, 2);  // does not match the node count: none
  EXPECT_EQ(c.sample_count(), 0);
}

TEST(ContactFaces, AThinCapsuleBetweenTheNodesNoLongerDentsTheBoundMesh) {
  for (double offset : {30.0, 27.0}) {
    const Figures nodes = capsule_case(1, offset), faces = capsule_case(2, offset), fine = capsule_case(3, offset);
    for (const auto& [name, f] : {std::pair<const char*, Figures>{"nodes only", nodes}, {"m = 2", faces}, {"m = 3", fine}})
      std::printf("[contact faces] offset %.0f mm, %-10s: grid volume %.5f, mesh volume %.4f after the projection, "
                  "deepest mesh vertex %.2f mm inside before it (%d moved), deepest node/sample %.3f mm inside, %d samples "
                  "held, %d passes, %.2f ms\n",
                  offset, name, f.grid_volume, f.mesh_volume, f.dip, f.moved, f.node_depth, f.samples_active, f.passes,
                  f.ms);
    // m = 3 (the default): the mesh's dip before its own projection a third of the nodes-only one
    // or less, its volume after it within 0.3% (nodes only: 0.5 and 1.4%).
    EXPECT_NEAR(fine.grid_volume, 1.0, 1e-4);
    EXPECT_LT(fine.dip, std::max(0.35 * nodes.dip, 0.6));
    EXPECT_LT(std::abs(fine.mesh_volume - 1.0), 0.003);
    EXPECT_LT(std::abs(fine.mesh_volume - 1.0), std::abs(nodes.mesh_volume - 1.0));
    EXPECT_LT(fine.node_depth, 1e-6);
    EXPECT_GT(fine.samples_active, 0);
    EXPECT_LT(std::abs(faces.mesh_volume - 1.0), std::abs(nodes.mesh_volume - 1.0));
  }
}

TEST(ContactFaces, DynamicStepsKeepTheSamplesOutsideToo) {
  const Figures nodes = capsule_case(1, 27.0, true), fine = capsule_case(3, 27.0, true);
  std::printf("[contact faces] dynamic (implicit), offset 27 mm: nodes only: mesh volume %.4f, dip %.2f mm; m = 3: "
              "mesh volume %.4f, dip %.2f mm, deepest node/sample %.2g mm inside\n",
              nodes.mesh_volume, nodes.dip, fine.mesh_volume, fine.dip, fine.node_depth);
  EXPECT_LT(fine.node_depth, 1e-4);
  EXPECT_LT(fine.dip, nodes.dip);
  EXPECT_NEAR(fine.grid_volume, 1.0, 0.01);
}

// Timings (printed): the bench's case (tools/bench.py contact_collider_sizes): a 482-node
// quasi-static muscle (20 points x 24 slices) pressed by an ellipsoid of about 1k, 10k and 100k
// triangles into its side, nodes only and with the surface samples.
TEST(ContactFaces, Timings) {
  mesh::TriMesh e = mesh::ellipsoid(20, 18, 60, 24, 32);
  MuscleParams p;
  p.points = 20;
  p.slices = 24;
  p.contact_thickness = 0.5;
  MuscleGrid g = resample(e, p.slices, p.points, Eigen::Vector3d(0, 0, -60), Eigen::Vector3d(0, 0, 60));
  for (int size : {1000, 10000, 100000}) {
    const int segments = std::max(8, static_cast<int>(std::lround(std::sqrt(size / 2.0))));
    const int rings = std::max(4, size / (2 * segments));
    mesh::TriMesh c = mesh::ellipsoid(15, 15, 40, rings, segments);
    c.V.col(0).array() += 30.0;
    RigidCollider col(c.V.data(), static_cast<int>(c.V.rows()), c.F.data(), static_cast<int>(c.F.rows()), "ellipsoid");
    double ms[2];
    for (int m = 0; m < 2; ++m) {
      Muscle mu(g, p, "bench");
      mu.set_colliders({&col});
      const_cast<MuscleContact&>(mu.contact()).set_grid(p.slices, p.points, m ? 3 : 1);
      std::vector<double> t;
      for (int f = 0; f < 7; ++f) {
        col.set_transform(Eigen::Matrix3d::Identity(), Eigen::Vector3d(0, 0, 0.1 * f));  // solved again
        const auto t0 = std::chrono::steady_clock::now();
        mu.step(0.04);
        t.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
      }
      std::sort(t.begin() + 1, t.end());
      ms[m] = t[4];
      std::printf("  m %d: passes %d queries %lld iterations %d samples held %d\n", m, mu.contact().stats().constraint_passes,
                  mu.contact().stats().queries, mu.last_iterations(), mu.contact().stats().samples_active);
      EXPECT_LT(mu.contact().stats().max_depth, 1e-6);
    }
    std::printf("[contact faces] 482-node muscle against %d triangles: %.2f ms nodes only, %.2f ms with the surface "
                "samples\n", static_cast<int>(c.F.rows()), ms[0], ms[1]);
  }
}
