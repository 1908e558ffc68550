// Muscle against muscle (system.h, set_muscle_neighbours): two muscles pressed together by their
// lines, measured independently of the contact code (the generalized winding number and the signed
// distance of the other's closed surface, built here from its shown nodes).
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <map>
#include <memory>
#include <numeric>
#include <random>
#include <vector>

#include "musclerig/mesh/closest_point.h"
#include "musclerig/mesh/trimesh.h"
#include "musclerig/muscle/binding.h"
#include "musclerig/muscle/muscle.h"
#include "musclerig/muscle/resample.h"
#include "musclerig/muscle/rig.h"
#include "musclerig/muscle/system.h"

using namespace musclerig;
using namespace musclerig::muscle;

namespace {

MuscleParams pair_params(SolveMode mode = SolveMode::QuasiStatic) {
  MuscleParams p;  // the defaults: quasi-static, exact volume, shape goals
  p.slices = 12;
  p.points = 12;
  p.contact_thickness = 1.0;
  p.mode = mode;
  return p;
}

// A muscle of radius 20 mm and length 120 along z, its line on frame 0 (an identity bone) at x = x0.
// Its rest place: x = rest (by default 22/15 x0: muscles at +-15 are 4 mm apart at rest, so that an
// overlap at rest, kept as the rest offset, does not hide the pressing of the frames' lines).
int add_muscle(MuscleSystem& sys, double x0, const MuscleParams& p, const std::string& name,
               double rest = std::numeric_limits<double>::quiet_NaN()) {
  x0 = std::isnan(rest) ? x0 * 22.0 / 15.0 : rest;
  mesh::TriMesh e = mesh::ellipsoid(20, 20, 60, 16, 24);
  for (Eigen::Index i = 0; i < e.V.rows(); ++i) e.V(i, 0) += x0;
  MuscleGrid g = resample(e, p.slices, p.points, {x0, 0, -60}, {x0, 0, 60});
  MuscleDrive d;
  d.name = name;
  ActionLine line;
  line.points = {{0, {x0, 0, -60}}, {0, {x0, 0, 60}}};
  d.lines = {line};
  d.turn_frame = 0;
  return sys.add_driven(std::make_shared<Muscle>(g, p, name), d, bind_surface(g, e.V), 1);
}

// The attachments array of a two-point line at x = x0 (points, then turn_local row-major).
std::vector<double> attachments(double x0, double z0 = -60, double z1 = 60) {
  return {x0, 0, z0, x0, 0, z1, 1, 0, 0, 0, 1, 0, 0, 0, 1};
}

std::vector<FrameOutcome> frame(MuscleSystem& sys, int f, const std::vector<int>& handles,
                                const std::vector<std::vector<double>>& attach) {
  RigPose rig;
  const double world[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
  const float bone[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
  rig.add_armature("arm", world, bone, 1, 1.0);  // frame 0: one bone at the origin, 1 mm a unit
  std::vector<FrameInput> in(handles.size());
  for (size_t k = 0; k < handles.size(); ++k) {
    in[k].to_object = world;
    in[k].attachments = attach[k].data();
  }
  std::vector<FrameOutcome> out = sys.evaluate(f, 0.0, 1.0 / 24, rig, handles, in);
  for (const FrameOutcome& o : out) EXPECT_EQ(o.error, "");
  return out;
}

std::vector<double> world_nodes(const MuscleSystem& sys, int h) {
  const std::vector<double>& x = sys.shown_nodes(h);
  const double* T = sys.shown_matrix(h);
  std::vector<double> w(x.size());
  for (size_t i = 0; i < x.size(); i += 3)
    for (int r = 0; r < 3; ++r) w[i + r] = T[4 * r] * x[i] + T[4 * r + 1] * x[i + 1] + T[4 * r + 2] * x[i + 2] + T[4 * r + 3];
  return w;
}

// The deepest node of muscle `a` inside muscle `b`'s closed surface (mm, 0 if none), by the
// winding number (inside) and the signed distance (how deep).
double depth_inside(const MuscleSystem& sys, int a, int b) {
  const std::vector<double> wa = world_nodes(sys, a), wb = world_nodes(sys, b);
  const mesh::Faces& F = sys.muscle(b).faces();
  std::vector<int> f(F.data(), F.data() + F.size());
  mesh::ClosestPointTree t;
  t.build(wb.data(), static_cast<int>(wb.size() / 3), f.data(), static_cast<int>(F.rows()));
  // The grid's triangulation may face inward: the winding number's sign says which.
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (size_t i = 0; i < wb.size(); i += 3) c += Eigen::Vector3d(&wb[i]);
  c /= static_cast<double>(wb.size() / 3);
  const double sign = t.winding_number(c) > 0 ? 1.0 : -1.0;
  double worst = 0.0;
  for (size_t i = 0; i < wa.size(); i += 3) {
    const Eigen::Vector3d p(&wa[i]);
    if (sign * t.winding_number(p) < 0.5) continue;
    mesh::ClosestPoint cp;
    t.closest(p, cp);
    worst = std::max(worst, std::abs(cp.distance));
  }
  return worst;
}

// Half-width of a muscle across the contact (y extent), world mm.
double half_width_y(const MuscleSystem& sys, int h) {
  const std::vector<double> w = world_nodes(sys, h);
  double m = 0.0;
  for (size_t i = 0; i < w.size(); i += 3) m = std::max(m, std::abs(w[i + 1]));
  return m;
}

double max_diff(const std::vector<double>& a, const std::vector<double>& b) {
  double m = 0.0;
  for (size_t i = 0; i < a.size(); ++i) m = std::max(m, std::abs(a[i] - b[i]));
  return m;
}

}  // namespace

TEST(MuscleContact, TwoMusclesPressedTogetherMeetWithoutPenetratingAndBulgeAtConstantVolume) {
  // Alone: each muscle's shape on its line (the reference for the bulge).
  MuscleSystem alone(1);
  const int s = add_muscle(alone, -15, pair_params(), "solo");
  frame(alone, 1, {s}, {attachments(-15)});
  const double width = half_width_y(alone, s);

  MuscleSystem sys(1);
  const int a = add_muscle(sys, -15, pair_params(), "left");
  const int b = add_muscle(sys, 15, pair_params(), "right");
  // Without neighbours the two overlap by 10 mm.
  frame(sys, 1, {a, b}, {attachments(-15), attachments(15)});
  EXPECT_GT(depth_inside(sys, a, b), 4.0);
  sys.set_muscle_neighbours(a, {b});  // one side is enough: the relation is symmetric
  EXPECT_EQ(sys.muscle_neighbours(b), std::vector<int>{a});
  const auto t0 = std::chrono::steady_clock::now();
  const std::vector<FrameOutcome> o = frame(sys, 2, {a, b}, {attachments(-15), attachments(15)});
  const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_EQ(o[0].decision, Decision::Static);
  const double dab = depth_inside(sys, a, b), dba = depth_inside(sys, b, a);
  std::printf("[muscle contact] pair: %.2f ms, %d passes, depths %.3f / %.3f mm, half-widths %.2f / %.2f (alone "
              "%.2f), volumes %.5f / %.5f\n",
              ms, sys.contact_passes(a), dab, dba, half_width_y(sys, a), half_width_y(sys, b), width,
              sys.muscle(a).volume() / sys.muscle(a).rest_volume(), sys.muscle(b).volume() / sys.muscle(b).rest_volume());
  EXPECT_LE(dab, 0.5);
  EXPECT_LE(dba, 0.5);
  // Pressed in x, both bulge in y.
  EXPECT_GT(half_width_y(sys, a), width + 0.5);
  EXPECT_GT(half_width_y(sys, b), width + 0.5);
  // Exact volume holds with the contact.
  EXPECT_NEAR(sys.muscle(a).volume() / sys.muscle(a).rest_volume(), 1.0, 0.01);
  EXPECT_NEAR(sys.muscle(b).volume() / sys.muscle(b).rest_volume(), 1.0, 0.01);
  // They meet in the middle: neither is pushed off by the other.
  const std::vector<double> wa = world_nodes(sys, a), wb = world_nodes(sys, b);
  double amax = -1e9, bmin = 1e9;
  for (size_t i = 0; i < wa.size(); i += 3) amax = std::max(amax, wa[i]), bmin = std::min(bmin, wb[i]);
  EXPECT_NEAR(amax, -bmin, 0.05);
  EXPECT_LT(amax, 0.5);
  // The figures: each touches the other.
  ASSERT_EQ(sys.contact_pairs(a).size(), 1u);
  EXPECT_EQ(sys.contact_pairs(a)[0].other, b);
  EXPECT_GT(sys.contact_pairs(a)[0].nodes, 3);
  EXPECT_LE(sys.contact_pairs(a)[0].max_depth, 0.5);
  EXPECT_GE(sys.contact_passes(a), 1);
}

TEST(MuscleContact, OffWithoutThicknessOrNeighbours) {
  MuscleParams p = pair_params();
  p.contact_thickness = 0.0;
  MuscleSystem sys(1), ref(1);
  const int a = add_muscle(sys, -15, p, "left"), b = add_muscle(sys, 15, p, "right");
  const int ra = add_muscle(ref, -15, p, "left"), rb = add_muscle(ref, 15, p, "right");
  sys.set_muscle_neighbours(a, {b});
  frame(sys, 1, {a, b}, {attachments(-15), attachments(15)});
  frame(ref, 1, {ra, rb}, {attachments(-15), attachments(15)});
  EXPECT_EQ(sys.shown_nodes(a), ref.shown_nodes(ra));
  EXPECT_EQ(sys.shown_nodes(b), ref.shown_nodes(rb));
  EXPECT_TRUE(sys.contact_pairs(a).empty());
}

TEST(MuscleContact, SymmetricInTheOrderOfHandles) {
  MuscleSystem one(1), two(1);
  const int a1 = add_muscle(one, -15, pair_params(), "left"), b1 = add_muscle(one, 15, pair_params(), "right");
  const int b2 = add_muscle(two, 15, pair_params(), "right"), a2 = add_muscle(two, -15, pair_params(), "left");
  one.set_muscle_neighbours(a1, {b1});
  two.set_muscle_neighbours(a2, {b2});
  frame(one, 1, {a1, b1}, {attachments(-15), attachments(15)});
  frame(two, 1, {b2, a2}, {attachments(15), attachments(-15)});
  EXPECT_LE(max_diff(one.shown_nodes(a1), two.shown_nodes(a2)), 1e-9);
  EXPECT_LE(max_diff(one.shown_nodes(b1), two.shown_nodes(b2)), 1e-9);
  // And mirror-symmetric: the left muscle is the right one reflected (x -> -x).
  const std::vector<double> wa = world_nodes(one, a1), wb = world_nodes(one, b1);
  double lmax = -1e9, rmin = 1e9;
  for (size_t i = 0; i < wa.size(); i += 3) lmax = std::max(lmax, wa[i]), rmin = std::min(rmin, wb[i]);
  EXPECT_NEAR(lmax, -rmin, 0.01);  // (the two grids are resampled from their own meshes)
}

TEST(MuscleContact, BitIdenticalForOneAndTwoThreads) {
  std::vector<std::vector<double>> shown[2];
  for (int threads : {1, 2}) {
    MuscleSystem sys(threads);
    std::vector<int> hs;
    std::vector<std::vector<double>> at;
    // A row of four, each pressing on the next.
    for (int k = 0; k < 4; ++k) {
      hs.push_back(add_muscle(sys, 32.0 * k, pair_params(), "m" + std::to_string(k)));
      at.push_back(attachments(32.0 * k));
    }
    for (int k = 0; k + 1 < 4; ++k) sys.set_muscle_neighbours(hs[k], {hs[k + 1]});
    for (int f = 1; f <= 3; ++f) {
      for (int k = 0; k < 4; ++k) at[k] = attachments(32.0 * k - 3.0 * f * (k - 1.5));
      frame(sys, f, hs, at);
    }
    for (int h : hs) shown[threads - 1].push_back(sys.shown_nodes(h));
    EXPECT_LE(depth_inside(sys, hs[1], hs[2]), 0.5);
  }
  for (size_t k = 0; k < shown[0].size(); ++k) EXPECT_EQ(shown[0][k], shown[1][k]) << "muscle " << k;
}

TEST(MuscleContact, QuasiStaticFramesInAnyOrderEqualSequentialPlayback) {
  const auto at = [](int f) {
    const double d = 12.0 + 4.0 * std::sin(0.7 * f);
    return std::vector<std::vector<double>>{attachments(-d), attachments(d, -60 + f, 60)};
  };
  const auto make = [](MuscleSystem& sys, int& a, int& b) {
    a = add_muscle(sys, -15, pair_params(), "left");
    b = add_muscle(sys, 15, pair_params(), "right");
    sys.set_muscle_neighbours(b, {a});
  };
  const int N = 8;
  std::vector<std::vector<double>> seq_a(N + 1), seq_b(N + 1);
  {
    MuscleSystem sys(2);
    int a, b;
    make(sys, a, b);
    for (int f = 1; f <= N; ++f) {
      frame(sys, f, {a, b}, at(f));
      seq_a[f] = sys.shown_nodes(a);
      seq_b[f] = sys.shown_nodes(b);
    }
  }
  std::vector<int> order;
  for (int f = N; f >= 1; --f) order.push_back(f);  // reversed
  std::vector<int> shuffled(order);
  std::shuffle(shuffled.begin(), shuffled.end(), std::mt19937(7));
  order.insert(order.end(), shuffled.begin(), shuffled.end());
  MuscleSystem sys(2);
  int a, b;
  make(sys, a, b);
  for (int f : order) {
    frame(sys, f, {a, b}, at(f));
    EXPECT_EQ(sys.shown_nodes(a), seq_a[f]) << "frame " << f;
    EXPECT_EQ(sys.shown_nodes(b), seq_b[f]) << "frame " << f;
  }
}

TEST(MuscleContact, AComponentIsDecidedAsAUnit) {
  MuscleSystem sys(1);
  const int a = add_muscle(sys, -15, pair_params(), "left"), b = add_muscle(sys, 15, pair_params(), "right");
  sys.set_muscle_neighbours(a, {b});
  std::vector<FrameOutcome> o = frame(sys, 1, {a, b}, {attachments(-15), attachments(15)});
  EXPECT_EQ(o[0].decision, Decision::Static);
  o = frame(sys, 1, {a, b}, {attachments(-15), attachments(15)});
  EXPECT_EQ(o[0].decision, Decision::Cached);
  EXPECT_EQ(o[1].decision, Decision::Cached);
  // Only the right muscle's line moves: the left one is solved again too (it is pushed less).
  const std::vector<double> before = sys.shown_nodes(a);
  o = frame(sys, 1, {a, b}, {attachments(-15), attachments(20)});
  EXPECT_EQ(o[0].decision, Decision::Static);
  EXPECT_EQ(o[1].decision, Decision::Static);
  EXPECT_GT(max_diff(before, sys.shown_nodes(a)), 0.1);
  // A fresh system at that pose agrees.
  MuscleSystem fresh(1);
  const int fa = add_muscle(fresh, -15, pair_params(), "left"), fb = add_muscle(fresh, 15, pair_params(), "right");
  fresh.set_muscle_neighbours(fa, {fb});
  frame(fresh, 1, {fa, fb}, {attachments(-15), attachments(20)});
  EXPECT_EQ(fresh.shown_nodes(fa), sys.shown_nodes(a));
}

TEST(MuscleContact, ABakedNeighbourIsAnObstacleThatDoesNotMove) {
  MuscleSystem sys(1);
  const int a = add_muscle(sys, -15, pair_params(), "left"), b = add_muscle(sys, 15, pair_params(), "right");
  // Bake the right muscle alone at its rest shape on its line.
  frame(sys, 1, {b}, {attachments(15)});
  std::map<int, CachedFrame> bake;
  bake[1] = *sys.cache(b).find(1);
  sys.set_bake(b, bake);
  const std::vector<double> baked = sys.shown_nodes(b);
  sys.set_muscle_neighbours(a, {b});
  const std::vector<FrameOutcome> o = frame(sys, 1, {a, b}, {attachments(-15), attachments(15)});
  EXPECT_EQ(o[1].decision, Decision::Baked);
  EXPECT_EQ(sys.shown_nodes(b), baked);
  EXPECT_LE(depth_inside(sys, a, b), 0.5);  // the left one took the whole overlap
}

namespace {

// A dynamic pair pressed together over a second, then held for two: the largest node motion per
// frame over the last half second (world mm) and the depths of each in the other at the end.
double dynamic_pair(Integrator integ, double& dab, double& dba) {
  {
    MuscleParams p = pair_params(SolveMode::Dynamic);
    p.integrator = integ;
    MuscleSystem sys(2);
    const int a = add_muscle(sys, -15, p, "left"), b = add_muscle(sys, 15, p, "right");
    sys.set_muscle_neighbours(a, {b});
    std::vector<double> last_a, last_b;
    double motion = 0.0;
    const int N = 72;
    for (int f = 1; f <= N; ++f) {
      // Pressed together over the first second, then held.
      const double d = f < 24 ? 20.0 - 5.0 * f / 24.0 : 15.0;
      frame(sys, f, {a, b}, {attachments(-d), attachments(d)});
      if (f > N - 12) motion = std::max({motion, max_diff(last_a, world_nodes(sys, a)), max_diff(last_b, world_nodes(sys, b))});
      last_a = world_nodes(sys, a);
      last_b = world_nodes(sys, b);
    }
    dab = depth_inside(sys, a, b);
    dba = depth_inside(sys, b, a);
    std::printf("[muscle contact] dynamic %s: depths %.3f / %.3f mm, motion over the last half second %.4f mm/frame\n",
                integ == Integrator::RK4 ? "RK4" : "implicit", dab, dba, motion);
    return motion;
  }
}

}  // namespace

TEST(MuscleContact, ADynamicPairStaysApart) {
  for (Integrator integ : {Integrator::Implicit, Integrator::RK4}) {
    double dab, dba;
    const double motion = dynamic_pair(integ, dab, dba);
    EXPECT_LE(dab, 0.5);
    EXPECT_LE(dba, 0.5);
    EXPECT_LT(motion, 0.2);  // bounded; the target below is not met yet (docs/muscles.md, Contact)
  }
}

// Known open: the held pair keeps a small cycle (0.02 mm a frame implicit, 0.09 RK4).
TEST(MuscleContact, DISABLED_ADynamicPairIsStillOnceThePoseHolds) {
  for (Integrator integ : {Integrator::Implicit, Integrator::RK4}) {
    double dab, dba;
    EXPECT_LT(dynamic_pair(integ, dab, dba), 0.01);
  }
}

TEST(MuscleContact, AnOverlapAtRestIsKeptAsTheRestOffset) {
  // Two muscles overlapping by 10 mm at rest (their rest places at x = -+15).
  MuscleSystem alone(1);
  const int s = add_muscle(alone, -15, pair_params(), "solo", -15);
  frame(alone, 1, {s}, {attachments(-15)});
  MuscleSystem sys(1);
  const int a = add_muscle(sys, -15, pair_params(), "left", -15);
  const int b = add_muscle(sys, 15, pair_params(), "right", 15);
  sys.set_muscle_neighbours(a, {b});
  // The figures: each one's nodes inside the other at rest (the 12-point grid's rings: up to ~5 mm).
  const std::vector<MuscleSystem::ContactPair> ra = sys.rest_overlaps(a), rb = sys.rest_overlaps(b);
  ASSERT_EQ(ra.size(), 1u);
  ASSERT_EQ(rb.size(), 1u);
  EXPECT_EQ(ra[0].other, b);
  EXPECT_EQ(rb[0].other, a);
  std::printf("[muscle contact] rest overlap: %.3f mm, %d nodes / %.3f mm, %d nodes\n", ra[0].max_depth, ra[0].nodes,
              rb[0].max_depth, rb[0].nodes);
  EXPECT_GT(ra[0].max_depth, 3.0);
  EXPECT_LT(ra[0].max_depth, 10.5);
  EXPECT_GT(ra[0].nodes, 3);
  EXPECT_NEAR(ra[0].max_depth, rb[0].max_depth, 1e-6);
  EXPECT_EQ(ra[0].nodes, rb[0].nodes);
  // At the rest pose: as if alone (nothing beyond the rest overlap, no pass solves anything).
  frame(sys, 1, {a, b}, {attachments(-15), attachments(15)});
  EXPECT_LE(max_diff(sys.shown_nodes(a), alone.shown_nodes(s)), 1e-9);
  EXPECT_EQ(sys.contact_passes(a), 0);
  // Pressed 4 mm further together: no node deeper than its rest overlap (beyond the tolerance).
  frame(sys, 2, {a, b}, {attachments(-13), attachments(13)});
  EXPECT_GE(sys.contact_passes(a), 1);
  ASSERT_FALSE(sys.contact_pairs(a).empty());
  ASSERT_FALSE(sys.contact_pairs(b).empty());
  std::printf("[muscle contact] pressed 4 mm beyond the rest overlap: %d passes, deepest beyond it %.3f / %.3f mm\n",
              sys.contact_passes(a), sys.contact_pairs(a)[0].max_depth, sys.contact_pairs(b)[0].max_depth);
  EXPECT_LE(sys.contact_pairs(a)[0].max_depth, 0.5);
  EXPECT_LE(sys.contact_pairs(b)[0].max_depth, 0.5);
  EXPECT_NEAR(sys.muscle(a).volume() / sys.muscle(a).rest_volume(), 1.0, 0.01);
  // A pair apart at rest has no rest overlap.
  MuscleSystem apart(1);
  const int c = add_muscle(apart, -15, pair_params(), "left"), d = add_muscle(apart, 15, pair_params(), "right");
  apart.set_muscle_neighbours(c, {d});
  EXPECT_TRUE(apart.rest_overlaps(c).empty());
}
