// The native OpenSim evaluation on tiny models with known answers: a pin joint's frames, a spline
// function, a conditional point, a path over a sphere (tangents and a great-circle arc).
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "musclerig/core/errors.h"
#include "musclerig/osim/model.h"

using namespace musclerig::osim;
using Eigen::Matrix4d;
using Eigen::Vector3d;

namespace {

// Ground and one body on a pin about z, 0.5 m below ground's origin; coordinate 0 turns it.
OsimModel pin_model() {
  OsimModel m;
  m.body_count = 2;
  m.joints.resize(2);
  m.joints[1].parent = 0;
  m.joints[1].X_PF(1, 3) = -0.5;
  m.joints[1].axes.push_back({true, Vector3d::UnitZ(), 0, -1});
  m.defaults = {0.0};
  return m;
}

}  // namespace

TEST(OsimModel, APinTurnsItsBodyAboutZ) {
  OsimModel m = pin_model();
  m.validate();
  std::vector<Matrix4d> X;
  const double q = 0.7;
  body_frames(m, &q, X);
  Matrix4d want = Matrix4d::Identity();
  want.topLeftCorner<3, 3>() = Eigen::AngleAxisd(0.7, Vector3d::UnitZ()).toRotationMatrix();
  want(1, 3) = -0.5;
  EXPECT_LT((X[1] - want).cwiseAbs().maxCoeff(), 1e-15);
}

TEST(OsimModel, SplinesExtendLinearlyAndConditionalPointsSwitch) {
  OsimModel m = pin_model();
  Function f;
  f.kind = FunctionKind::Spline;
  f.x = {0.0, 1.0};
  f.y = {1.0, 3.0};
  f.cb = {2.0, 2.0};
  f.cc = {0.0, 0.0};
  f.cd = {0.0, 0.0};
  m.functions.push_back(f);
  EXPECT_DOUBLE_EQ(evaluate(m, 0, 0.5), 2.0);
  EXPECT_DOUBLE_EQ(evaluate(m, 0, 2.0), 5.0);   // the end slope beyond the last knot
  EXPECT_DOUBLE_EQ(evaluate(m, 0, -1.0), -1.0);
  Muscle mu;
  mu.points.push_back({0, Vector3d(0, 0, 0)});
  PathPoint via{1, Vector3d(0.1, 0, 0)};
  via.condition = 0;
  via.lo = -1.0;
  via.hi = 0.0;
  mu.points.push_back(via);
  mu.points.push_back({1, Vector3d(0, 0, 0)});
  m.muscles.push_back(mu);
  m.validate();
  std::vector<Matrix4d> X;
  double q = -0.5;
  body_frames(m, &q, X);
  const double with_via = path_length(m, 0, X, &q);
  q = 0.5;
  body_frames(m, &q, X);
  EXPECT_NEAR(path_length(m, 0, X, &q), 0.5, 1e-12);  // the via point inactive: straight down
  EXPECT_GT(with_via, 0.5);
}

TEST(OsimModel, APathOverASphereIsTangentsAndAGreatCircleArc) {
  OsimModel m;
  m.body_count = 1;
  m.joints.resize(1);
  m.defaults = {};
  WrapObject s;
  s.kind = WrapKind::Sphere;
  s.radius = 0.05;
  m.wraps.push_back(s);
  Muscle mu;
  const Vector3d a(-0.2, 0.02, 0.0), b(0.2, 0.02, 0.0);
  mu.points.push_back({0, a});
  mu.points.push_back({0, b});
  mu.wraps.push_back({0, -1, -1, WrapMethod::Hybrid});
  m.muscles.push_back(mu);
  m.validate();
  std::vector<Matrix4d> X;
  body_frames(m, nullptr, X);
  std::vector<Vector3d> poly;
  const double L = path_length(m, 0, X, nullptr, &poly, 16);
  // In the plane z = 0: each tangent sqrt(d^2 - R^2), the arc R x the angle between tangent points.
  const double R = 0.05, d = a.norm();
  const double ta = std::acos(R / d);                       // centre angle from an end to its tangent point
  const double between = std::acos(a.normalized().dot(b.normalized()));
  const double arc = R * (between - 2 * ta);
  EXPECT_NEAR(L, 2 * std::sqrt(d * d - R * R) + arc, 1e-12);
  ASSERT_EQ(poly.size(), 2u + 2u + 16u);
  double poly_length = 0.0;
  for (size_t i = 1; i < poly.size(); ++i) poly_length += (poly[i] - poly[i - 1]).norm();
  EXPECT_NEAR(poly_length, L, 1e-12);
  for (size_t i = 1; i + 1 < poly.size(); ++i) EXPECT_GE(poly[i].norm(), R - 1e-12);  // not through the sphere
}

TEST(OsimModel, BadIndicesAreRefused) {
  OsimModel m = pin_model();
  m.joints[1].axes[0].coordinate = 3;
  EXPECT_THROW(m.validate(), musclerig::ValidationError);
}

// Fuzz findings osim-2 / osim-3 (docs/fuzzing.md): a piecewise linear function evaluated at NaN read
// y[n], past its table (upper_bound finds no x above NaN). NaN in is NaN out, and a table whose x
// does not rise is still read inside itself.
TEST(OsimModel, FunctionsAtNaNGiveNaNAndStayInTheirTables) {
  OsimModel m = pin_model();
  Function pl;
  pl.kind = FunctionKind::PiecewiseLinear;
  pl.x = {0.0, 1.0};
  pl.y = {0.0, 1.0};
  m.functions.push_back(pl);
  Function pc = pl;
  pc.kind = FunctionKind::PiecewiseConstant;
  m.functions.push_back(pc);
  Function sp = pl;
  sp.kind = FunctionKind::Spline;
  sp.cb = {1.0, 1.0};
  sp.cc = {0.0, 0.0};
  sp.cd = {0.0, 0.0};
  m.functions.push_back(sp);
  Function mul;
  mul.kind = FunctionKind::Multiplier;
  mul.a = 2.0;
  mul.inner = 0;
  m.functions.push_back(mul);
  m.joints[1].axes[0].function = 0;
  m.validate();
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (int f = 0; f < 4; ++f) EXPECT_TRUE(std::isnan(evaluate(m, f, nan))) << "function " << f;
  EXPECT_DOUBLE_EQ(evaluate(m, 0, 0.25), 0.25);
  EXPECT_DOUBLE_EQ(evaluate(m, 3, 0.25), 0.5);
  std::vector<Matrix4d> X;
  const double q[] = {nan};
  body_frames(m, q, X);  // ASan: heap-buffer-overflow here before
  EXPECT_TRUE(std::isnan(X[1](0, 0)));
  // x falling, and NaN inside the table: whatever the search finds, an interval of the table.
  m.functions[0].x = {1.0, nan, 0.0};
  m.functions[0].y = {0.0, 1.0, 2.0};
  for (double v : {0.5, -1.0, 2.0, 1e300}) evaluate(m, 0, v);
}

// Couplers do not make NaN from infinities (0 * inf) or overflow silently: resolve refuses.
TEST(OsimModel, ResolveRefusesCouplersThatMakeNonFiniteValues) {
  OsimModel m = pin_model();
  Function lin;
  lin.kind = FunctionKind::Linear;
  lin.a = 0.0;
  lin.b = 1.0;
  m.functions.push_back(lin);
  m.defaults = {0.0, 0.0};
  m.couplers.push_back({1, 0, 0});
  m.validate();
  double ok[] = {5.0, 0.0};
  resolve(m, ok);
  EXPECT_DOUBLE_EQ(ok[1], 1.0);
  double inf[] = {std::numeric_limits<double>::infinity(), 0.0};
  try {
    resolve(m, inf);
    FAIL() << "resolved to " << inf[1];
  } catch (const musclerig::ValidationError& e) {
    EXPECT_NE(std::string(e.what()).find("coupler 0 makes coordinate 1"), std::string::npos) << e.what();
  }
  double nan[] = {std::numeric_limits<double>::quiet_NaN(), 0.0};
  EXPECT_THROW(resolve(m, nan), musclerig::ValidationError);
  m.functions[0].a = 1e300;
  double big[] = {1e300, 0.0};
  EXPECT_THROW(resolve(m, big), musclerig::ValidationError);
  double arms[1];
  EXPECT_THROW(moment_arms(m, inf, 0, 1e-6, arms), musclerig::ValidationError);
}

// Fuzz finding osim-4 (docs/fuzzing.md): a torus wrap's closest point on a segment was searched
// downhill in steps of a thousandth of the segment: a segment of a micrometre 0.1 m from the torus
// took some 1e8 steps per end (a path length, and a moment arm's two, over ten seconds under ASan).
// The steps double after the first few segment lengths.
TEST(OsimModel, ATorusWrapOfATinySegmentFarAwayEndsQuickly) {
  OsimModel m;
  m.body_count = 1;
  m.joints.resize(1);
  WrapObject t;
  t.kind = WrapKind::Torus;
  t.inner = 0.01;
  t.outer = 0.05;
  m.wraps.push_back(t);
  Muscle mu;
  const Vector3d a(0.2, 0.0, 0.001);
  mu.points.push_back({0, a});
  mu.points.push_back({0, a + Vector3d(-1e-9, 0, 0)});
  mu.wraps.push_back({0, -1, -1, WrapMethod::Hybrid});
  m.muscles.push_back(mu);
  m.validate();
  std::vector<Matrix4d> X;
  body_frames(m, nullptr, X);
  const auto t0 = std::chrono::steady_clock::now();
  const double L = path_length(m, 0, X, nullptr);
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 0.5);
  EXPECT_TRUE(std::isfinite(L));
}
