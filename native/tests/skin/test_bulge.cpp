// Bind to Muscles on a tiny grid muscle: a cylinder of slices along z. Vertices over its middle
// move out by its bulge, less farther off and beside it, nothing beyond the reach or behind.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <map>
#include <vector>

#include "musclerig/core/errors.h"
#include "musclerig/core/thread_pool.h"
#include "musclerig/muscle/resample.h"
#include "musclerig/skin/bulge.h"

using namespace musclerig;
using namespace musclerig::skin;

namespace {

constexpr int kSlices = 9, kPoints = 12;
constexpr double kPi = 3.14159265358979323846;

// Radius r(s) per slice s, along z from 0 to 100 mm.
std::vector<double> cylinder(double (*radius)(int)) {
  std::vector<double> x = {0, 0, 0};
  for (int s = 0; s < kSlices; ++s)
    for (int k = 0; k < kPoints; ++k) {
      const double a = 2 * kPi * k / kPoints, z = 100.0 * (s + 1) / (kSlices + 1);
      x.insert(x.end(), {radius(s) * std::cos(a), radius(s) * std::sin(a), z});
    }
  x.insert(x.end(), {0, 0, 100});
  return x;
}

double rest_radius(int) { return 20.0; }
double bulged_radius(int s) { return 20.0 + 3.0 * std::sin(kPi * (s + 1) / (kSlices + 1)); }

BulgeMuscle belly() {
  BulgeMuscle m;
  m.name = "belly";
  m.slices = kSlices;
  m.points = kPoints;
  const mesh::Faces F = muscle::grid_faces(kSlices, kPoints);
  m.faces.assign(F.data(), F.data() + F.size());
  m.rest_local = cylinder(rest_radius);
  m.bound = m.rest_local;
  return m;
}

struct Probe {
  std::vector<double> V, N;
  void add(double x, double y, double z, double nx, double ny, double nz) {
    V.insert(V.end(), {x, y, z});
    N.insert(N.end(), {nx, ny, nz});
  }
};

}  // namespace

TEST(Bulge, VerticesOverTheBellyMoveOutByItsBulgeAndNothingElseMoves) {
  ThreadPool pool(2);
  Probe p;
  p.add(25, 0, 50, 1, 0, 0);     // 5 mm over the middle, facing out: full weight
  p.add(0, 40, 50, 0, 1, 0);     // 20 mm over it: within half the reach, still full
  p.add(0, -50, 50, 0, -1, 0);   // 30 mm: in the falloff
  p.add(80, 0, 50, 1, 0, 0);     // 60 mm: beyond the reach
  p.add(25, 0, 50, -1, 0, 0);    // over it but facing the other way
  p.add(0, 0, 400, 0, 0, 1);     // far from everything
  BulgeParams params;            // reach 40 mm
  BulgeBinding b("bound mesh 'probe'", p.V.data(), p.N.data(), 6, {belly()}, params, pool);
  EXPECT_EQ(b.anchored_count(), 3);
  const std::vector<double> now = cylinder(bulged_radius);
  std::vector<double> out(6, -1.0);
  b.evaluate({now.data()}, out.data());
  EXPECT_NEAR(out[0], 3.0, 0.05);   // the middle slice's bulge (sin(pi/2) = 1)
  EXPECT_NEAR(out[1], 3.0, 0.05);
  const double s = (30.0 - 20.0) / 20.0;
  EXPECT_NEAR(out[2], 3.0 * (1 - s * s) * (1 - s * s), 0.05);
  EXPECT_EQ(out[3], 0.0);
  EXPECT_EQ(out[4], 0.0);
  EXPECT_EQ(out[5], 0.0);
  // At rest nothing moves at all, and strength scales.
  const std::vector<double> rest = cylinder(rest_radius);
  b.evaluate({rest.data()}, out.data());
  for (double v : out) EXPECT_EQ(v, 0.0);
  params.strength = 2;
  BulgeBinding twice("bound mesh 'probe'", p.V.data(), p.N.data(), 6, {belly()}, params, pool);
  twice.evaluate({now.data()}, out.data());
  EXPECT_NEAR(out[0], 6.0, 0.1);
}

TEST(Bulge, TheRigsMotionIsNoBulge) {
  // The same bulge carried by a rigid motion of the muscle's nodes gives the same displacement:
  // slice radii do not see where the muscle is.
  ThreadPool pool(1);
  Probe p;
  p.add(25, 0, 50, 1, 0, 0);
  BulgeBinding b("bound mesh 'probe'", p.V.data(), p.N.data(), 1, {belly()}, BulgeParams(), pool);
  std::vector<double> now = cylinder(bulged_radius), moved = now;
  const double c = std::cos(0.7), sn = std::sin(0.7);
  for (size_t i = 0; i < moved.size(); i += 3) {
    const double x = now[i], y = now[i + 1];
    moved[i] = c * x - sn * y + 300;
    moved[i + 1] = sn * x + c * y - 40;
    moved[i + 2] = now[i + 2] + 10;
  }
  double a = 0, bb = 0;
  b.evaluate({now.data()}, &a);
  b.evaluate({moved.data()}, &bb);
  EXPECT_NEAR(a, bb, 1e-9);
  EXPECT_GT(a, 2.5);
}

TEST(Bulge, BadSettingsAndShapesAreNamed) {
  ThreadPool pool(1);
  Probe p;
  p.add(25, 0, 50, 1, 0, 0);
  BulgeParams params;
  params.reach = 0;
  try {
    BulgeBinding b("bound mesh 'Body'", p.V.data(), p.N.data(), 1, {belly()}, params, pool);
    FAIL();
  } catch (const ValidationError& e) {
    EXPECT_NE(std::string(e.what()).find("bound mesh 'Body': Reach (reach)"), std::string::npos) << e.what();
  }
  BulgeMuscle bad = belly();
  bad.rest_local.pop_back();
  try {
    BulgeBinding b("bound mesh 'Body'", p.V.data(), p.N.data(), 1, {bad}, BulgeParams(), pool);
    FAIL();
  } catch (const ValidationError& e) {
    EXPECT_NE(std::string(e.what()).find("muscle 'belly'"), std::string::npos) << e.what();
  }
}

namespace {
BulgeParams ride_params(double relax = 0.0) {
  BulgeParams p;
  p.mode = 1;
  p.relax = relax;
  return p;
}
}  // namespace

TEST(BulgeRide, TheSkinKeepsItsThicknessOverTheSurfaceAsItIsNow) {
  ThreadPool pool(2);
  Probe p;
  p.add(25, 0, 50, 1, 0, 0);    // 5 mm over the middle
  p.add(0, 40, 50, 0, 1, 0);    // 20 mm over it
  p.add(80, 0, 50, 1, 0, 0);    // beyond the reach
  p.add(0, 0, 400, 0, 0, 1);    // far from everything
  BulgeBinding b("bound mesh 'probe'", p.V.data(), p.N.data(), 4, {belly()}, ride_params(), pool);
  EXPECT_EQ(b.anchored_count(), 2);
  std::vector<double> out(12, -1.0);
  // At rest nothing moves.
  const std::vector<double> rest = cylinder(rest_radius);
  b.evaluate_ride({rest.data()}, nullptr, out.data());
  for (double v : out) EXPECT_NEAR(v, 0.0, 1e-9);
  // Bulged: outward by the surface's outward motion beneath (3 mm at the middle slice; the
  // 12-gon's flat sides under the probe move by 3 cos(15 deg) at least).
  const std::vector<double> now = cylinder(bulged_radius);
  b.evaluate_ride({now.data()}, nullptr, out.data());
  EXPECT_GT(out[0], 2.85);
  EXPECT_LT(out[0], 3.05);
  EXPECT_NEAR(out[1], 0.0, 1e-9);
  EXPECT_NEAR(out[3 * 1 + 1], out[0], 0.1);  // fully followed within half the reach
  for (int k = 6; k < 12; ++k) EXPECT_EQ(out[k], 0.0);
  // The whole muscle 4 mm farther out (a belly that moves toward the skin, no bulge at all): the
  // skin follows by 4 mm, which the radial push cannot see.
  std::vector<double> moved = rest;
  for (size_t i = 0; i < moved.size(); i += 3) moved[i] += 4.0;
  b.evaluate_ride({moved.data()}, nullptr, out.data());
  EXPECT_NEAR(out[0], 4.0, 0.01);  // two Newton steps over the polygon's corner: 5 microns short
}

TEST(BulgeRide, ABellyThatSlidesCarriesTheBumpAndTheRelaxSmoothsIt) {
  ThreadPool pool(2);
  // A row of skin vertices along the belly, 5 mm over it, as a strip (edges along z).
  Probe p;
  std::vector<int> edges;
  const int rows = 41;
  for (int i = 0; i < rows; ++i) {
    p.add(25, 0, 10 + 2.0 * i, 1, 0, 0);
    if (i) edges.insert(edges.end(), {i - 1, i});
  }
  auto bump_at = [](double z0) {
    std::vector<double> x = {0, 0, 0};
    for (int s = 0; s < kSlices; ++s)
      for (int k = 0; k < kPoints; ++k) {
        const double a = 2 * kPi * k / kPoints, z = 100.0 * (s + 1) / (kSlices + 1) + (z0 - 50);
        const double r = 20.0 + 4.0 * std::exp(-std::pow((z - z0) / 12.0, 2));
        x.insert(x.end(), {r * std::cos(a), r * std::sin(a), z});
      }
    x.insert(x.end(), {0, 0, 100});
    x[x.size() - 1] += z0 - 50;
    x[2] += z0 - 50;
    return x;
  };
  auto peak = [&](const std::vector<double>& out) {
    int best = 0;
    for (int i = 0; i < rows; ++i)
      if (out[3 * i] > out[3 * best]) best = i;
    return p.V[3 * best + 2];
  };
  std::vector<double> out(3 * rows);
  BulgeBinding b("bound mesh 'strip'", p.V.data(), p.N.data(), rows, {belly()}, ride_params(0.5), pool, {}, edges);
  const std::vector<double> here = bump_at(40), there = bump_at(60);
  b.evaluate_ride({here.data()}, nullptr, out.data());
  const double z0 = peak(out), h0 = out[3 * ((static_cast<int>(z0) - 10) / 2)];
  b.evaluate_ride({there.data()}, nullptr, out.data());
  const double z1 = peak(out);
  EXPECT_GE(z1 - z0, 15.0) << z0 << " -> " << z1;
  EXPECT_GT(h0, 2.5);
  // Relaxed: no step between neighbours larger than the unrelaxed field's.
  std::vector<double> raw(3 * rows);
  BulgeBinding r("bound mesh 'strip'", p.V.data(), p.N.data(), rows, {belly()}, ride_params(0.0), pool, {}, edges);
  r.evaluate_ride({there.data()}, nullptr, raw.data());
  double step_raw = 0, step_relaxed = 0;
  for (int i = 1; i < rows; ++i) {
    step_raw = std::max(step_raw, std::abs(raw[3 * i] - raw[3 * i - 3]));
    step_relaxed = std::max(step_relaxed, std::abs(out[3 * i] - out[3 * i - 3]));
  }
  EXPECT_LT(step_relaxed, step_raw);
}

TEST(BulgeRide, TheMeshsOwnSkinningIsUndone) {
  // One bone turning the vertex and the muscle alike by 90 degrees about z: the muscle's surface
  // is where it was relative to the vertex, so nothing moves; the bulged one pushes the vertex
  // out along its rest normal (x), not along the turned one.
  ThreadPool pool(1);
  Probe p;
  p.add(25, 0, 50, 1, 0, 0);
  BulgeSkinning sk;
  sk.start = {0, 1};
  sk.bone = {0};
  sk.weight = {1.0};
  sk.bones = 1;
  sk.bind = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0};
  BulgeBinding b("bound mesh 'probe'", p.V.data(), p.N.data(), 1, {belly()}, ride_params(), pool, sk);
  const double turn[12] = {0, -1, 0, 10, 1, 0, 0, 0, 0, 0, 1, 0};
  auto turned = [&](std::vector<double> x) {
    for (size_t i = 0; i < x.size(); i += 3) {
      const double a = x[i], c = x[i + 1];
      x[i] = -c + 10, x[i + 1] = a;
    }
    return x;
  };
  double out[3];
  const std::vector<double> rest = turned(cylinder(rest_radius)), bulged = turned(cylinder(bulged_radius));
  b.evaluate_ride({rest.data()}, turn, out);
  for (double v : out) EXPECT_NEAR(v, 0.0, 1e-9);
  b.evaluate_ride({bulged.data()}, turn, out);
  EXPECT_GT(out[0], 2.85);
  EXPECT_NEAR(out[1], 0.0, 1e-9);
}

namespace {
// A probe over the belly skinned to one bone that slides along y: moving at 100 mm/s for
// `moving` frames, then held. Returns each frame's displacement of the probe (rest space, mm).
struct FatRun {
  std::vector<std::array<double, 3>> out;
  std::vector<FatDecision> decisions;
};
BulgeSkinning one_bone(int nv = 2) {  // every vertex on bone 0
  BulgeSkinning sk;
  for (int v = 0; v <= nv; ++v) sk.start.push_back(v);
  sk.bone.assign(nv, 0);
  sk.weight.assign(nv, 1.0);
  sk.bones = 1;
  sk.bind = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0};
  return sk;
}
double slide(int frame, int moving) { return 100.0 / 24.0 * std::min(std::max(frame - 1, 0), moving); }
void frame_inputs(int frame, int moving, std::vector<double>& nodes, double bone[12], bool bulged = false) {
  const double y = slide(frame, moving);
  nodes = cylinder(bulged ? bulged_radius : rest_radius);
  for (size_t i = 0; i < nodes.size(); i += 3) nodes[i + 1] += y;
  const double b[12] = {1, 0, 0, 0, 0, 1, 0, y, 0, 0, 1, 0};
  std::copy(b, b + 12, bone);
}
}  // namespace

TEST(BulgeFat, TheRigStoppedTheJiggleIsBoundedAndDecays) {
  ThreadPool pool(2);
  Probe p;
  p.add(25, 0, 50, 1, 0, 0);
  p.add(0, 0, 400, 0, 0, 1);  // far from every muscle: never moves
  BulgeParams fat = ride_params();
  fat.fat = 1.0;
  BulgeBinding b("bound mesh 'probe'", p.V.data(), p.N.data(), 2, {belly()}, fat, pool, one_bone());
  BulgeBinding r("bound mesh 'probe'", p.V.data(), p.N.data(), 2, {belly()}, ride_params(), pool, one_bone());
  ASSERT_TRUE(b.fat_on());
  ASSERT_FALSE(r.fat_on());
  const int moving = 12, frames = 12 + 48;
  std::vector<double> nodes, out(6), ride(6);
  double bone[12];
  double peak = 0, last_step = 1e9;
  int settled = -1;
  std::array<double, 3> prev{};
  for (int f = 1; f <= frames; ++f) {
    frame_inputs(f, moving, nodes, bone);
    FatTime t{f, 1, 1.0 / 24.0};
    b.evaluate_ride({nodes.data()}, bone, out.data(), &t);
    EXPECT_EQ(b.fat_decision(), f == 1 ? FatDecision::Seed : FatDecision::Step);
    r.evaluate_ride({nodes.data()}, bone, ride.data(), &t);
    for (int k = 3; k < 6; ++k) EXPECT_EQ(out[k], 0.0);  // no muscle within reach: nothing, exactly
    const double lag = std::hypot(out[0] - ride[0], out[1] - ride[1], out[2] - ride[2]);
    if (f > moving + 1) {
      peak = std::max(peak, lag);
      const double step = std::hypot(out[0] - prev[0], out[1] - prev[1], out[2] - prev[2]);
      if (step < 0.01 && settled < 0) settled = f;
      if (step >= 0.01) settled = -1;
      last_step = step;
    }
    prev = {out[0], out[1], out[2]};
  }
  // The stop throws the fat forward: a real overshoot, bounded by the limit and by the motion.
  EXPECT_GT(peak, 0.5);
  EXPECT_LT(peak, fat.fat_limit);
  EXPECT_LT(peak, 100.0 / (2 * kPi * fat.fat_frequency) * 1.01);  // at most the speed over the frequency
  // Settled (below 0.01 mm per frame, for good) within a second (24 frames) of the stop.
  ASSERT_GT(settled, 0);
  EXPECT_LE(settled - (moving + 1), 24) << "settled at frame " << settled;
  EXPECT_LT(last_step, 1e-3);
}

TEST(BulgeFat, OffItIsRideExactlyAndPaintedZeroDoesNotMove) {
  ThreadPool pool(2);
  Probe p;
  p.add(25, 0, 50, 1, 0, 0);
  p.add(25, 0, 52, 1, 0, 0);
  BulgeParams fat = ride_params();
  fat.fat = 1.0;
  BulgeBinding b("bound mesh 'probe'", p.V.data(), p.N.data(), 2, {belly()}, fat, pool, one_bone());
  BulgeBinding off("bound mesh 'probe'", p.V.data(), p.N.data(), 2, {belly()}, ride_params(), pool, one_bone());
  BulgeBinding r("bound mesh 'probe'", p.V.data(), p.N.data(), 2, {belly()}, ride_params(), pool, one_bone());
  const double strength[2] = {0.0, 1.0};
  b.set_maps(strength, nullptr);
  std::vector<double> nodes, out(6), o2(6), ride(6);
  double bone[12];
  for (int f = 1; f <= 20; ++f) {
    frame_inputs(f, 10, nodes, bone, f > 5);  // bulging too
    FatTime t{f, 1, 1.0 / 24.0};
    b.evaluate_ride({nodes.data()}, bone, out.data(), &t);
    off.evaluate_ride({nodes.data()}, bone, o2.data(), &t);  // fat 0: the clock is ignored
    r.evaluate_ride({nodes.data()}, bone, ride.data());
    EXPECT_EQ(off.fat_decision(), FatDecision::Off);
    for (int k = 0; k < 6; ++k) EXPECT_EQ(o2[k], ride[k]);
    for (int k = 0; k < 3; ++k) EXPECT_EQ(out[k], 0.0);  // painted 0: not moved at all
  }
}

TEST(BulgeFat, AFrameIsAFunctionOfTheFrame) {
  ThreadPool pool(2);
  Probe p;
  p.add(25, 0, 50, 1, 0, 0);
  BulgeParams fat = ride_params();
  fat.fat = 1.0;
  BulgeBinding b("bound mesh 'probe'", p.V.data(), p.N.data(), 1, {belly()}, fat, pool, one_bone(1));
  std::vector<double> nodes;
  double bone[12];
  std::map<int, std::array<double, 3>> played;
  double out[3];
  auto at = [&](BulgeBinding& x, int f) {
    frame_inputs(f, 10, nodes, bone);
    FatTime t{f, 1, 1.0 / 24.0};
    x.evaluate_ride({nodes.data()}, bone, out, &t);
    return std::array<double, 3>{out[0], out[1], out[2]};
  };
  for (int f = 1; f <= 30; ++f) played[f] = at(b, f);
  // Scrubbing back shows the kept frames, exactly.
  for (int f : {20, 3, 14, 30}) {
    EXPECT_EQ(at(b, f), played[f]);
    EXPECT_EQ(b.fat_decision(), FatDecision::Cached);
  }
  // A bake of the kept states, in a fresh binding (a reopened file): the same, in any order.
  std::map<int, FatFrame> bake;
  for (int f = 1; f <= 30; ++f) bake[f] = *b.fat_frame(f);
  BulgeBinding again("bound mesh 'probe'", p.V.data(), p.N.data(), 1, {belly()}, fat, pool, one_bone(1));
  EXPECT_NE(at(again, 17), played[17]);  // a jump ahead without the bake: no jiggle invented
  EXPECT_EQ(again.fat_decision(), FatDecision::Rest);
  again.set_fat_bake(bake);
  for (int f : {17, 30, 1, 12}) {
    EXPECT_EQ(at(again, f), played[f]);
    EXPECT_EQ(again.fat_decision(), FatDecision::Baked);
  }
  EXPECT_FALSE(again.fat_stale());
  // Replayed from the start in a fresh binding: bit for bit.
  BulgeBinding replay("bound mesh 'probe'", p.V.data(), p.N.data(), 1, {belly()}, fat, pool, one_bone(1));
  for (int f = 1; f <= 30; ++f) EXPECT_EQ(at(replay, f), played[f]);
}
