// Contact against rigid colliders (contact.h): facts on tiny meshes, each measured independently
// of the contact code (analytic distances to a cylinder or box, the winding number).
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <map>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <random>
#include <vector>

#include <Eigen/Geometry>

#include "musclerig/core/errors.h"
#include "musclerig/mesh/closest_point.h"
#include "musclerig/mesh/trimesh.h"
#include "musclerig/muscle/contact.h"
#include "musclerig/muscle/muscle.h"
#include "musclerig/muscle/resample.h"
#include "musclerig/muscle/binding.h"
#include "musclerig/muscle/rig.h"
#include "musclerig/muscle/system.h"

using namespace musclerig;
using namespace musclerig::muscle;

namespace {

constexpr double kPi = 3.14159265358979323846;

struct Soup {
  std::vector<double> V;
  std::vector<int> F;
  int nv() const { return static_cast<int>(V.size() / 3); }
  int nf() const { return static_cast<int>(F.size() / 3); }
  void vert(double x, double y, double z) { V.insert(V.end(), {x, y, z}); }
  void tri(int a, int b, int c) { F.insert(F.end(), {a, b, c}); }
};

// An axis-aligned box [lo, hi], outward counter-clockwise, each face split into n x n quads.
Soup box(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi, int n = 1) {
  Soup s;
  for (int axis = 0; axis < 3; ++axis)
    for (int side = 0; side < 2; ++side) {
      const int u = (axis + 1) % 3, v = (axis + 2) % 3;
      const int base = s.nv();
      for (int i = 0; i <= n; ++i)
        for (int j = 0; j <= n; ++j) {
          Eigen::Vector3d p;
          p[axis] = side ? hi[axis] : lo[axis];
          p[u] = lo[u] + (hi[u] - lo[u]) * i / n;
          p[v] = lo[v] + (hi[v] - lo[v]) * j / n;
          s.vert(p[0], p[1], p[2]);
        }
      for (int i = 0; i < n; ++i)
        for (int j = 0; j < n; ++j) {
          const int a = base + i * (n + 1) + j, b = a + n + 1, c = b + 1, d = a + 1;
          // (u, v, axis) is right-handed: counter-clockwise in (u, v) faces +axis.
          if (side) s.tri(a, b, c), s.tri(a, c, d);
          else s.tri(a, c, b), s.tri(a, d, c);
        }
    }
  // Weld the shared edges: the mesh must be closed for the pseudonormals.
  std::vector<int> remap(s.nv());
  Soup w;
  std::map<std::array<long long, 3>, int> index;
  for (int i = 0; i < s.nv(); ++i) {
    const std::array<long long, 3> key{std::llround(s.V[3 * i] * 1e6), std::llround(s.V[3 * i + 1] * 1e6),
                                       std::llround(s.V[3 * i + 2] * 1e6)};
    const auto it = index.find(key);
    if (it != index.end()) {
      remap[i] = it->second;
    } else {
      remap[i] = index[key] = w.nv();
      w.vert(s.V[3 * i], s.V[3 * i + 1], s.V[3 * i + 2]);
    }
  }
  for (int f = 0; f < s.nf(); ++f) w.tri(remap[s.F[3 * f]], remap[s.F[3 * f + 1]], remap[s.F[3 * f + 2]]);
  return w;
}

// A closed cylinder along x, radius r, from -half to half, `seg` segments, `rings` bands.
Soup cylinder_x(double r, double half, int seg, int rings = 1) {
  Soup s;
  for (int k = 0; k <= rings; ++k)
    for (int j = 0; j < seg; ++j) {
      const double a = 2 * kPi * j / seg;
      s.vert(-half + 2 * half * k / rings, r * std::cos(a), r * std::sin(a));
    }
  const int c0 = s.nv();
  s.vert(-half, 0, 0);
  const int c1 = s.nv();
  s.vert(half, 0, 0);
  for (int k = 0; k < rings; ++k)
    for (int j = 0; j < seg; ++j) {
      const int a = k * seg + j, b = k * seg + (j + 1) % seg, c = a + seg, d = b + seg;
      s.tri(a, b, d), s.tri(a, d, c);
    }
  for (int j = 0; j < seg; ++j) {
    s.tri(c0, (j + 1) % seg, j);
    s.tri(c1, rings * seg + j, rings * seg + (j + 1) % seg);
  }
  return s;
}

MuscleParams contact_params(int points = 12, int slices = 12) {
  MuscleParams p;  // the defaults: quasi-static, exact volume, shape goals
  p.points = points;
  p.slices = slices;
  return p;
}

Muscle ellipsoid_muscle(const MuscleParams& p, double length = 120.0, double radius = 20.0) {
  mesh::TriMesh e = mesh::ellipsoid(radius, radius, 0.5 * length, 24, 32);
  mesh::validate_closed(e);
  MuscleGrid g = resample(e, p.slices, p.points, Eigen::Vector3d(0, 0, -0.5 * length), Eigen::Vector3d(0, 0, 0.5 * length));
  return Muscle(g, p, "contact");
}

Eigen::Vector3d at(const double* x, int i) { return {x[3 * i], x[3 * i + 1], x[3 * i + 2]}; }

// Depth of p inside the analytic cylinder along x (radius r, |x| <= half); <= 0 outside.
double cylinder_depth(const Eigen::Vector3d& p, double r, double half) {
  return std::min(r - std::hypot(p[1], p[2]), half - std::abs(p[0]));
}

// Depth of p inside the analytic box; <= 0 outside.
double box_depth(const Eigen::Vector3d& p, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) {
  return std::min((p - lo).minCoeff(), (hi - p).minCoeff());
}

}  // namespace

TEST(ClosestPointTree, SignedDistanceAgreesWithTheBoxAndTheWindingNumber) {
  const Eigen::Vector3d lo(-10, -5, -3), hi(10, 5, 3);
  const Soup b = box(lo, hi, 3);
  mesh::ClosestPointTree t;
  t.build(b.V.data(), b.nv(), b.F.data(), b.nf());
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-14, 14);
  for (int i = 0; i < 2000; ++i) {
    const Eigen::Vector3d p(u(rng), u(rng) * 0.6, u(rng) * 0.5);
    mesh::ClosestPoint cp;
    ASSERT_TRUE(t.closest(p, cp));
    // The exact signed distance of a box.
    const Eigen::Vector3d q = p.cwiseAbs() - hi;
    const double exact = q.cwiseMax(0.0).norm() + std::min(q.maxCoeff(), 0.0);
    EXPECT_NEAR(cp.distance, exact, 1e-9) << p.transpose() << " / " << cp.point.transpose() << " / " << cp.normal.transpose() << " tri " << cp.triangle;
    const double w = t.winding_number(p);
    EXPECT_NEAR(w, exact < 0 ? 1.0 : 0.0, 1e-6);
    EXPECT_NEAR(cp.normal.norm(), 1.0, 1e-12);
    EXPECT_LT((cp.point + cp.distance * cp.normal - p).norm(), 1e-9);
  }
}

TEST(ClosestPointTree, CylinderInsideOutsideNearEdgesAndVertices) {
  const Soup c = cylinder_x(8, 30, 48, 4);
  mesh::ClosestPointTree t;
  t.build(c.V.data(), c.nv(), c.F.data(), c.nf());
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-1, 1);
  int checked = 0;
  for (int i = 0; i < 3000; ++i) {
    const Eigen::Vector3d p(36 * u(rng), 11 * u(rng), 11 * u(rng));
    const double w = t.winding_number(p);
    if (std::abs(w - 0.5) < 0.45) continue;  // on the surface to rounding: either answer
    mesh::ClosestPoint cp;
    ASSERT_TRUE(t.closest(p, cp));
    EXPECT_EQ(cp.distance < 0, w > 0.5) << p.transpose();
    ++checked;
  }
  EXPECT_GT(checked, 2900);
}

TEST(Contact, OffByDefaultAndBitIdenticalWithCollidersAtTheDefaults) {
  const Soup c = cylinder_x(8, 40, 32);
  RigidCollider bar(c.V.data(), c.nv(), c.F.data(), c.nf(), "bar");
  for (int mode = 0; mode < 3; ++mode) {
    MuscleParams p = contact_params();
    EXPECT_EQ(p.contact_thickness, 0.0);
    EXPECT_EQ(p.contact_friction, 0.0);
    if (mode > 0) {
      p.mode = SolveMode::Dynamic;
      p.integrator = mode == 1 ? Integrator::RK4 : Integrator::Implicit;
    }
    Muscle plain = ellipsoid_muscle(p), given = ellipsoid_muscle(p);
    given.set_colliders({&bar});
    EXPECT_FALSE(given.contact_enabled());
    MuscleParams on = p;
    on.contact_thickness = 1.0;
    Muscle lonely = ellipsoid_muscle(on);  // a gap but no colliders: off too
    EXPECT_FALSE(lonely.contact_enabled());
    for (int f = 1; f <= 6; ++f) {
      const double z = 60.0 - 2.0 * f;
      for (Muscle* m : {&plain, &given, &lonely}) {
        m->set_belly(Eigen::Vector3d(0.5 * f, 0, -z), Eigen::Vector3d(0, 0.3 * f, z));
        m->step(0.04);
      }
      EXPECT_EQ(0, std::memcmp(plain.local_positions(), given.local_positions(), sizeof(double) * 3 * plain.node_count()));
      EXPECT_EQ(0, std::memcmp(plain.local_positions(), lonely.local_positions(), sizeof(double) * 3 * plain.node_count()));
    }
  }
}

TEST(Contact, ABarThroughTheLineKeepsEveryNodeOutsideAtConstantVolume) {
  const double r = 8.0, half = 40.0, gap = 1.0;
  const Soup c = cylinder_x(r, half, 32, 8);
  RigidCollider bar(c.V.data(), c.nv(), c.F.data(), c.nf(), "bar");
  for (int volume = 0; volume < 2; ++volume) {
    MuscleParams p = contact_params();
    p.volume = volume ? VolumeMode::Exact : VolumeMode::Approx;
    p.contact_thickness = gap;
    Muscle free_m = ellipsoid_muscle(p);
    free_m.step(0.04);
    int inside_before = 0;
    for (int i = 1; i < free_m.node_count() - 1; ++i) inside_before += cylinder_depth(at(free_m.local_positions(), i), r, half) > 0;
    ASSERT_GT(inside_before, 3);  // the bar does pass through the resting muscle

    Muscle m = ellipsoid_muscle(p);
    m.set_colliders({&bar});
    ASSERT_TRUE(m.contact_enabled());
    m.step(0.04);
    const double* x = m.positions();
    double worst = -1e9, worst_w = 0;
    for (int i = 1; i < m.node_count() - 1; ++i) {
      worst = std::max(worst, cylinder_depth(at(x, i), r, half));
      worst_w = std::max(worst_w, bar.winding_number_world(at(x, i)));
    }
    // The polygon is inscribed in the analytic cylinder: nodes at the gap outside the mesh are at
    // least gap - r (1 - cos(pi / 32)) outside the circle.
    EXPECT_LT(worst, 0.5);
    EXPECT_LT(worst, -gap + r * (1 - std::cos(kPi / 32)) + 1e-3);
    EXPECT_LT(worst_w, 0.5);
    if (volume) {
      EXPECT_NEAR(m.volume() / m.rest_volume(), 1.0, 0.01);
    }
    EXPECT_EQ(m.instability_count(), 0);
    const ContactStats& st = m.contact().stats();
    EXPECT_GT(st.in_contact, 0);
    EXPECT_LT(st.max_penetration, 1e-3 * gap + 1e-9);
    std::printf("[contact] bar, volume %s: %d nodes in contact (%d inside without), deepest %.4f mm inside the bar "
                "(negative: outside), winding %.2g, volume %.5f of rest (%.5f without contact), %d iterations "
                "(%d without), %d active-set passes\n",
                volume ? "exact" : "approx", st.in_contact, inside_before, worst, worst_w, m.volume() / m.rest_volume(),
                free_m.volume() / free_m.rest_volume(), m.last_iterations(), free_m.last_iterations(),
                st.constraint_passes);
  }
}

TEST(Contact, QuasiStaticFramesAreAFunctionOfTheFrameOnly) {
  const Soup c = cylinder_x(7, 40, 32, 4);
  RigidCollider bar(c.V.data(), c.nv(), c.F.data(), c.nf(), "bar");
  const Soup b = box(Eigen::Vector3d(-30, -30, -30), Eigen::Vector3d(30, 30, 30), 2);
  RigidCollider block(b.V.data(), b.nv(), b.F.data(), b.nf(), "block");
  MuscleParams p = contact_params();
  p.contact_thickness = 1.5;
  Muscle m = ellipsoid_muscle(p);
  m.set_colliders({&bar, &block});
  struct Frame {
    Eigen::Vector3d a, b, bar_t, block_t;
    double turn;
  };
  const Frame A{{0, 0, -60}, {0, 0, 60}, {0, 0, 5}, {48, 0, 0}, 0.2};
  const Frame B{{3, 1, -55}, {-2, 4, 57}, {0, 3, -4}, {45, 2, 0}, -0.3};
  const auto solve = [&](const Frame& f) {
    bar.set_transform(Eigen::AngleAxisd(f.turn, Eigen::Vector3d::UnitZ()).toRotationMatrix(), f.bar_t);
    block.set_transform(Eigen::AngleAxisd(0.5 * f.turn, Eigen::Vector3d::UnitY()).toRotationMatrix(), f.block_t);
    m.set_belly(f.a, f.b);
    m.step(0.04);
    return std::vector<double>(m.local_positions(), m.local_positions() + 3 * m.node_count());
  };
  const std::vector<double> b1 = solve(B);
  EXPECT_GT(m.contact().stats().in_contact, 0);
  const std::vector<double> a1 = solve(A);
  EXPECT_GT(m.contact().stats().in_contact, 0);
  EXPECT_NE(a1, b1);
  const std::vector<double> b2 = solve(B);
  EXPECT_EQ(0, std::memcmp(b1.data(), b2.data(), sizeof(double) * b1.size()));
  // A fresh muscle solving B first gets the same bits (no cached state leaks into a frame).
  Muscle fresh = ellipsoid_muscle(p);
  fresh.set_colliders({&bar, &block});
  fresh.set_belly(B.a, B.b);
  fresh.step(0.04);
  EXPECT_EQ(0, std::memcmp(b1.data(), fresh.local_positions(), sizeof(double) * b1.size()));
  // Only the collider moves: the muscle solves again (not left at rest).
  bar.set_transform(Eigen::Matrix3d::Identity(), Eigen::Vector3d(0, 0, 20));
  m.step(0.04);
  EXPECT_NE(0, std::memcmp(b2.data(), m.local_positions(), sizeof(double) * b2.size()));
}

TEST(Contact, PressedFromOneSideTheMuscleBulgesOnTheOtherAtConstantVolume) {
  const double face = 12.0, gap = 1.0;
  const Eigen::Vector3d lo(face, -40, -70), hi(face + 40, 40, 70);
  const Soup b = box(lo, hi, 4);
  RigidCollider wall(b.V.data(), b.nv(), b.F.data(), b.nf(), "wall");
  MuscleParams p = contact_params(16, 14);
  p.contact_thickness = gap;
  Muscle ref = ellipsoid_muscle(p), m = ellipsoid_muscle(p);
  m.set_colliders({&wall});
  ref.step(0.04);
  m.step(0.04);
  const auto far_side = [](const Muscle& mu) {  // the largest distance from the axis on the -x side
    double r = 0;
    for (int i = 1; i < mu.node_count() - 1; ++i) r = std::max(r, -mu.local_positions()[3 * i]);
    return r;
  };
  const auto near_side = [](const Muscle& mu) {
    double r = 0;
    for (int i = 1; i < mu.node_count() - 1; ++i) r = std::max(r, mu.local_positions()[3 * i]);
    return r;
  };
  double worst = -1e9;
  for (int i = 1; i < m.node_count() - 1; ++i) worst = std::max(worst, box_depth(at(m.positions(), i), lo, hi));
  EXPECT_LT(worst, -gap + 1e-3);
  EXPECT_LE(near_side(m), face - gap + 1e-3);
  EXPECT_GT(near_side(ref), face + 5);
  EXPECT_GT(far_side(m), far_side(ref) + 0.5);
  EXPECT_NEAR(m.volume() / m.rest_volume(), 1.0, 0.01);
  std::printf("[contact] wall at x = %.0f: near side %.3f -> %.3f mm, far side %.3f -> %.3f mm, volume %.5f of rest, "
              "deepest %.4f mm (negative: outside), %d iterations (%d without), %d in contact\n",
              face, near_side(ref), near_side(m), far_side(ref), far_side(m), m.volume() / m.rest_volume(), worst,
              m.last_iterations(), ref.last_iterations(), m.contact().stats().in_contact);
}

TEST(Contact, DynamicStepsKeepNodesOutside) {
  const double r = 8.0, half = 40.0, gap = 1.0;
  const Soup c = cylinder_x(r, half, 32, 8);
  RigidCollider bar(c.V.data(), c.nv(), c.F.data(), c.nf(), "bar");
  for (int integ = 0; integ < 2; ++integ)
    for (double friction : {0.0, 0.8}) {
      MuscleParams p = contact_params();
      p.mode = SolveMode::Dynamic;
      p.integrator = integ ? Integrator::Implicit : Integrator::RK4;
      p.contact_thickness = gap;
      p.contact_friction = friction;
      Muscle m = ellipsoid_muscle(p);
      m.set_colliders({&bar});
      double worst = -1e9;
      for (int f = 0; f < 24; ++f) {
        bar.set_transform(Eigen::Matrix3d::Identity(), Eigen::Vector3d(0, 0, 0.5 * f - 6));  // sweeps along the line
        m.step(1.0 / 24);
        for (int i = 1; i < m.node_count() - 1; ++i) {
          const double w = bar.winding_number_world(at(m.positions(), i));
          if (w > 0.5) {
            mesh::ClosestPoint cp;
            bar.closest_world(at(m.positions(), i), cp);
            ADD_FAILURE() << "frame " << f << " node " << i << " at " << at(m.positions(), i).transpose() << " inside, "
                          << cp.distance << " from the surface";
          }
          worst = std::max(worst, w);
        }
      }
      bar.set_transform(Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero());
      EXPECT_LT(worst, 0.5) << integ << " " << friction;
      EXPECT_NEAR(m.volume() / m.rest_volume(), 1.0, 0.01);
      EXPECT_EQ(m.instability_count(), 0);
      EXPECT_LT(m.contact().stats().max_penetration, 1e-4);  // RK4 keeps positions in float32
      std::printf("[contact] dynamic %s, friction %.1f: largest winding number of a node %.2g, volume %.5f of rest, "
                  "%.2g mm past the gap\n",
                  integ ? "implicit" : "rk4", friction, worst, m.volume() / m.rest_volume(),
                  m.contact().stats().max_penetration);
    }
}

// Timings (printed, not asserted): one quasi-static solve of a ~500-node muscle on a line
// shortened by 10%, without colliders, with a bar through it and with a wall pressing 8 mm into
// one side, the colliders of about 1k, 10k and 100k triangles.
TEST(Contact, Timings) {
  MuscleParams p = contact_params(24, 20);
  p.contact_thickness = 1.0;
  Muscle m = ellipsoid_muscle(p);
  const auto time_solves = [&](int reps) {
    double best = 1e30;
    for (int r = 0; r < reps; ++r) {
      m.set_belly(Eigen::Vector3d(0, 0, -54 + 0.01 * (r % 2)), Eigen::Vector3d(0, 0, 54));
      const auto t0 = std::chrono::steady_clock::now();
      m.step(0.04);
      const auto t1 = std::chrono::steady_clock::now();
      best = std::min(best, std::chrono::duration<double, std::milli>(t1 - t0).count());
    }
    return best;
  };
  const double none = time_solves(9);
  std::printf("[contact] %d nodes, no colliders: %.3f ms per solve, %d iterations\n", m.node_count(), none,
              m.last_iterations());
  for (int target : {1000, 10000, 100000}) {
    const int seg = static_cast<int>(std::sqrt(target / 2.0 * 4)), rings = std::max(1, target / (2 * seg));
    const int n = static_cast<int>(std::round(std::sqrt(target / 12.0)));
    const Soup c = cylinder_x(8, 40, seg, rings);
    const Soup w = box(Eigen::Vector3d(12, -40, -70), Eigen::Vector3d(52, 40, 70), n);
    for (int kind = 0; kind < 2; ++kind) {
      const Soup& s = kind ? w : c;
      const auto b0 = std::chrono::steady_clock::now();
      RigidCollider col(s.V.data(), s.nv(), s.F.data(), s.nf(), kind ? "wall" : "bar");
      const auto b1 = std::chrono::steady_clock::now();
      col.set_transform(Eigen::Matrix3d::Identity(), Eigen::Vector3d(0, 500, 0));  // far away: the broad phase alone
      m.set_colliders({&col});
      const double far = time_solves(5);
      col.set_transform(Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero());
      const double with = time_solves(5);
      const ContactStats& st = m.contact().stats();
      std::printf("[contact] %s of %d triangles (tree built in %.1f ms): %.3f ms per solve far away, %.3f ms in contact "
                  "(%d iterations, %d nodes in contact, %d active-set passes, %lld queries, %.2g mm past the gap, "
                  "volume %.6f)\n",
                  kind ? "wall" : "bar", col.tree().triangle_count(),
                  std::chrono::duration<double, std::milli>(b1 - b0).count(), far, with, m.last_iterations(),
                  st.in_contact, st.constraint_passes, st.queries, st.max_penetration, m.volume() / m.rest_volume());
      m.set_colliders({});
    }
  }
}

namespace {

// Bone frames of a still armature of two bones along z (Blender units = m), column by column.
std::vector<float> still_pose() {
  std::vector<float> out(32, 0.0f);
  for (int b = 0; b < 2; ++b)
    for (int k = 0; k < 4; ++k) out[16 * b + 5 * k] = 1.0f;
  out[16 + 14] = 0.3f;  // bone 1's head at z = 0.3
  return out;
}

}  // namespace

TEST(Contact, TheFrameStepSolvesAgainWhenAColliderMovesAndNotOtherwise) {
  MuscleSystem system(1);
  MuscleParams p;
  p.slices = 10;
  p.points = 12;
  p.contact_thickness = 1.0;
  mesh::TriMesh e = mesh::ellipsoid(15, 15, 120, 16, 24);
  for (Eigen::Index i = 0; i < e.V.rows(); ++i) e.V(i, 2) += 150.0;  // from z = 30 mm to 270 mm
  MuscleGrid g = resample(e, p.slices, p.points, {0, 0, 30}, {0, 0, 270});
  MuscleDrive d;
  d.name = "m";
  ActionLine line;
  line.points = {{0, {0, 0, 30}}, {1, {0, 0, -30}}};
  d.lines = {line};
  d.turn_frame = 0;
  const int h = system.add_driven(std::make_shared<Muscle>(g, p, "m"), d, bind_surface(g, e.V), 1);
  const Soup b = box(Eigen::Vector3d(8, -30, 110), Eigen::Vector3d(40, 30, 190), 2);
  const int wall = system.add_collider(std::make_shared<RigidCollider>(b.V.data(), b.nv(), b.F.data(), b.nf(), "wall"));
  system.set_muscle_colliders(h, {wall});
  const auto frame = [&](int f) {
    RigPose rig;
    const double world[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
    const std::vector<float> bones = still_pose();
    rig.add_armature("arm", world, bones.data(), 2, 1000.0);
    FrameInput in;
    in.to_object = world;
    const FrameOutcome o = system.evaluate(f, 0.0, 1.0 / 24, rig, {h}, {in})[0];
    EXPECT_EQ(o.error, "");
    return o.decision;
  };
  const auto max_x = [&] {
    const std::vector<double>& x = system.shown_nodes(h);
    double m = -1e9;
    for (size_t i = 0; i < x.size(); i += 3)
      if (x[i + 2] > 112 && x[i + 2] < 188) m = std::max(m, x[i]);  // beside the wall
    return m;
  };
  EXPECT_EQ(frame(1), Decision::Static);
  const std::vector<double> pressed = system.shown_nodes(h);
  EXPECT_LT(max_x(), 7.0 + 1e-3);
  EXPECT_EQ(frame(1), Decision::Cached);  // nothing moved
  system.set_collider_transform(wall, Eigen::Matrix3d::Identity(), Eigen::Vector3d(100, 0, 0));
  EXPECT_EQ(frame(1), Decision::Static);  // the collider moved: solved again
  EXPECT_GT(max_x(), 12.0);
  system.set_collider_transform(wall, Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero());
  frame(1);
  EXPECT_EQ(pressed, system.shown_nodes(h));
}

TEST(Contact, TheGapIsInWorldMillimetresOnATurnedScaledRig) {
  // The whole scene turned, moved and scaled by 1.5: the muscle (its line, turn and scale) and the
  // bar (its transform, its mesh scaled by the caller). The gap stays 1 world mm.
  const double s = 1.5, r = 8.0 * s, half = 40.0 * s, gap = 1.0;
  const Soup c = cylinder_x(r, half, 32, 8);
  RigidCollider bar(c.V.data(), c.nv(), c.F.data(), c.nf(), "bar");
  const Eigen::Matrix3d R = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  const Eigen::Vector3d t(100, -50, 30);
  bar.set_transform(R, t);
  MuscleParams p = contact_params();
  p.contact_thickness = gap;
  Muscle m = ellipsoid_muscle(p);
  m.set_colliders({&bar});
  const Eigen::Vector3d a = t + R * Eigen::Vector3d(0, 0, -60 * s), b = t + R * Eigen::Vector3d(0, 0, 60 * s);
  const double line[6] = {a[0], a[1], a[2], b[0], b[1], b[2]};
  m.set_line(line, 2, R, s);
  m.step(0.04);
  double worst = -1e9;
  for (int i = 1; i < m.node_count() - 1; ++i)
    worst = std::max(worst, cylinder_depth(R.transpose() * (at(m.positions(), i) - t), r, half));
  EXPECT_LT(worst, -gap + r * (1 - std::cos(kPi / 32)) + 1e-3);
  EXPECT_GT(worst, -gap - 0.2);  // touching: the gap, not more
  EXPECT_NEAR(m.volume() / m.rest_volume(), 1.0, 0.01);
}

TEST(Contact, CollidersAreTurnedOutward) {
  Soup b = box(Eigen::Vector3d(-5, -5, -5), Eigen::Vector3d(5, 5, 5), 2);
  {
    RigidCollider c(b.V.data(), b.nv(), b.F.data(), b.nf(), "closed");
    EXPECT_EQ(c.warning(), "");
  }
  Soup flipped = b;
  for (int f = 0; f < flipped.nf(); ++f) std::swap(flipped.F[3 * f + 1], flipped.F[3 * f + 2]);
  RigidCollider c(flipped.V.data(), flipped.nv(), flipped.F.data(), flipped.nf(), "flipped");
  mesh::ClosestPoint cp;
  ASSERT_TRUE(c.closest_world(Eigen::Vector3d(1, 2, 3), cp));
  EXPECT_NEAR(cp.distance, -2.0, 1e-12);  // inside, 2 mm from the face z = 5
  ASSERT_TRUE(c.closest_world(Eigen::Vector3d(1, 2, 8), cp));
  EXPECT_NEAR(cp.distance, 3.0, 1e-12);
}

TEST(Contact, AColliderWithAHoleBuildsWithAWarningAndKeepsItsInside) {
  Soup b = box(Eigen::Vector3d(-5, -5, -5), Eigen::Vector3d(5, 5, 5), 2);
  Soup open = b;
  open.F.resize(open.F.size() - 3);  // one triangle missing: 3 boundary edges
  for (int inside_out = 0; inside_out < 2; ++inside_out) {
    Soup s = open;
    if (inside_out)
      for (int f = 0; f < s.nf(); ++f) std::swap(s.F[3 * f + 1], s.F[3 * f + 2]);
    RigidCollider c(s.V.data(), s.nv(), s.F.data(), s.nf(), "open");
    EXPECT_NE(c.warning().find("not closed: 3 boundary edges"), std::string::npos) << c.warning();
    EXPECT_NE(c.warning().find("approximate"), std::string::npos);
    mesh::ClosestPoint cp;
    ASSERT_TRUE(c.closest_world(Eigen::Vector3d(0.5, -1, 0.3), cp));
    EXPECT_LT(cp.distance, -3.0);  // well inside
    ASSERT_TRUE(c.closest_world(Eigen::Vector3d(-3, 1, 0.5), cp));
    EXPECT_NEAR(cp.distance, -2.0, 1e-12);
    ASSERT_TRUE(c.closest_world(Eigen::Vector3d(1, 2, 8), cp));
    EXPECT_GT(cp.distance, 2.9);  // outside, even over the hole's side
  }
  // Half of its faces in a mixed orientation: turned to agree across the manifold edges.
  Soup mixed = open;
  for (int f = 0; f < mixed.nf(); f += 2) std::swap(mixed.F[3 * f + 1], mixed.F[3 * f + 2]);
  RigidCollider c(mixed.V.data(), mixed.nv(), mixed.F.data(), mixed.nf(), "mixed");
  mesh::ClosestPoint cp;
  ASSERT_TRUE(c.closest_world(Eigen::Vector3d(-3, 1, 0.5), cp));
  EXPECT_NEAR(cp.distance, -2.0, 1e-12);
  EXPECT_NE(c.warning().find("not closed"), std::string::npos);
}

TEST(Contact, ANonManifoldColliderBuildsWithAWarning) {
  // Two boxes sharing one edge's triangle fan: a fin triangle on an edge of the box makes it shared by three.
  Soup b = box(Eigen::Vector3d(-5, -5, -5), Eigen::Vector3d(5, 5, 5), 1);
  // The box's first face's edge (F[0], F[1]) gets a third face: a fin outward.
  const int a = b.F[0], e = b.F[1];
  b.vert(-20, -20, -20);
  b.tri(a, e, b.nv() - 1);
  RigidCollider c(b.V.data(), b.nv(), b.F.data(), b.nf(), "fin");
  EXPECT_NE(c.warning().find("not manifold: 1 edges"), std::string::npos) << c.warning();
  mesh::ClosestPoint cp;
  ASSERT_TRUE(c.closest_world(Eigen::Vector3d(1, 2, 3), cp));
  EXPECT_NEAR(cp.distance, -2.0, 1e-12);
}

TEST(Contact, CollidersWithNoVolumeOrBadDataAreRefused) {
  Soup sheet;  // a flat open square of 4 triangles: no volume
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 2; ++j) sheet.vert(i, j, 0);
  sheet.tri(0, 2, 1), sheet.tri(1, 2, 3), sheet.tri(2, 4, 3), sheet.tri(3, 4, 5);
  EXPECT_THROW(RigidCollider(sheet.V.data(), sheet.nv(), sheet.F.data(), sheet.nf(), "sheet"), ValidationError);
  Soup tet;  // 3 faces
  tet.vert(0, 0, 0), tet.vert(1, 0, 0), tet.vert(0, 1, 0), tet.vert(0, 0, 1);
  tet.tri(0, 2, 1), tet.tri(0, 1, 3), tet.tri(1, 2, 3);
  EXPECT_THROW(RigidCollider(tet.V.data(), tet.nv(), tet.F.data(), tet.nf(), "tet"), ValidationError);
  Soup b = box(Eigen::Vector3d(-5, -5, -5), Eigen::Vector3d(5, 5, 5), 1);
  Soup bad = b;
  bad.F[4] = 99;
  EXPECT_THROW(RigidCollider(bad.V.data(), bad.nv(), bad.F.data(), bad.nf(), "bad"), ValidationError);
  Soup nan = b;
  nan.V[2] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(RigidCollider(nan.V.data(), nan.nv(), nan.F.data(), nan.nf(), "nan"), ValidationError);
}
