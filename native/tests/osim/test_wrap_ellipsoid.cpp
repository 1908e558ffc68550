// WrapEllipsoid (musclerig/osim/wrap_ellipsoid.h) against the Python implementation it was ported
// from (validated against OpenSim 4.6, since retired), whose answers are recorded here.
//
// kCases: segments in the ellipsoid's frame and the Python's answers, generated once by a script
// calling musclerig.osim_ellipsoid.ellipsoid_wrap: the segments of
// tests/data/opensim/small/wrap_ellipsoid.osim (semi-axes 0.04, 0.025, 0.03 m) gathered as
// tests/osim/test_wrap_ellipsoid.py's own_path does (the muscle's two points taken into the
// wrap's frame at the given theta, <quadrant> and <method> changed as in its VARIANTS), and a few
// of its test_codes_and_contract segments (the same semi-axes, identity frame).
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "musclerig/core/errors.h"
#include "musclerig/osim/wrap_ellipsoid.h"

using namespace musclerig;
using namespace musclerig::osim;
using Eigen::Vector3d;

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
const Vector3d kDims(0.04, 0.025, 0.03);  // m: the committed model's semi-axes

struct Case {
  const char* name;    // "<quadrant> <method> <theta>" (theta "contract": the Python contract test)
  WrapMethod method;
  int axis, sign;      // quadrant (sign 0: all)
  Vector3d p1, p2;     // m, the ellipsoid's frame
  int code;            // the Python's code (0 no wrap, 1 inside, 3 mandatory)
  Vector3d r1, r2;     // the Python's tangent points, m (NaN when not wrapped)
  double length;       // the Python's wrap length, m
  int npts;            // points of the Python's LAST_SURFACE_PATH (0 when not wrapped)
};

// Segment names: quadrant, method, theta of the committed model. Branches the Python took:
// "all hybrid -0.6/-0.4/-0.3", "+y/-y hybrid -0.6/-0.4" and the third contract segment: the
// axial-fan blend; "all hybrid 0.0" and the first two contract segments: the axial c1 alone;
// "-y hybrid -0.69/-0.68": the pure fan. Every quadrant case but "+y hybrid -0.6" and "+z axial"
// mirrors c1 (and, with a fan share, pulls it back toward the plane); "-y hybrid -0.68" then goes
// the long way round, with a NaN length (as OpenSim 4.6). "all hybrid -1.0/0.5": no wrap.
const Case kCases[] = {
    {"all hybrid -0.6", WrapMethod::Hybrid, 0, 0,
     {0.0946376002413324, 0.17798198606500787, -0.026289489476159632},
     {-0.1382749972981495, -0.15181655697273883, 0.01886554669141889},
     3, {-0.03579395187091765, 0.010471323336265052, -0.004626930082695737},
     {-0.03704987412745758, 0.008686706333528346, -0.004381738037072599}, 0.00219667767838487, 3},
    {"all hybrid -0.3", WrapMethod::Hybrid, 0, 0,
     {0.0946376002413324, 0.17798198606500787, -0.026289489476159632},
     {-0.08686972162021463, -0.18334774086176733, 0.027769825425901846},
     3, {0.01567642445337119, 0.0030613139493994713, 0.027354477858999367},
     {0.012736646028914295, -0.0027957189824498957, 0.028239920552013}, 0.006634966220233141, 7},
    {"all hybrid 0.0", WrapMethod::Hybrid, 0, 0,
     {0.0946376002413324, 0.17798198606500787, -0.026289489476159632},
     {-0.028098135226787956, -0.19856505462363777, 0.03327782864143761},
     3, {0.03920042129807939, -0.0043289619759629, 0.002939359527180004},
     {0.03899810218241815, -0.00494948164827616, 0.003037888875659324}, 0.0006600649368065674, 2},
    {"all hybrid -1.0", WrapMethod::Hybrid, 0, 0,
     {0.0946376002413324, 0.17798198606500787, -0.026289489476159632},
     {-0.18756727286170588, -0.08944610088837435, 0.0031199734546406067},
     0, {kNaN, kNaN, kNaN},
     {kNaN, kNaN, kNaN}, 0.0, 0},
    {"all hybrid 0.5", WrapMethod::Hybrid, 0, 0,
     {0.0946376002413324, 0.17798198606500787, -0.026289489476159632},
     {0.07186480176483734, -0.18469649819583245, 0.03373084225946557},
     0, {kNaN, kNaN, kNaN},
     {kNaN, kNaN, kNaN}, 0.0, 0},
    {"all hybrid -0.4", WrapMethod::Hybrid, 0, 0,
     {0.0946376002413324, 0.17798198606500787, -0.026289489476159632},
     {-0.10506786172050055, -0.17453899684115806, 0.025145482739055668},
     3, {-0.017610610934175177, 0.0044614663459592455, -0.026398557082233032},
     {-0.020838680195571117, -0.001238291984018894, -0.025564132205495502}, 0.006625089993889795, 7},
    {"-y hybrid -0.4", WrapMethod::Hybrid, 1, -1,
     {0.0946376002413324, 0.17798198606500787, -0.026289489476159632},
     {-0.10506786172050055, -0.17453899684115806, 0.025145482739055668},
     3, {-0.014735166829921044, 0.003748808898613814, -0.02752513753842323},
     {-0.018000500957288643, -0.0020175815625512643, -0.026681122879579786}, 0.006702082840882407, 7},
    {"+y hybrid -0.6", WrapMethod::Hybrid, 1, 1,
     {0.0946376002413324, 0.17798198606500787, -0.026289489476159632},
     {-0.1382749972981495, -0.15181655697273883, 0.01886554669141889},
     3, {-0.03579395187091765, 0.010471323336265052, -0.004626930082695737},
     {-0.03704987412745758, 0.008686706333528346, -0.004381738037072599}, 0.00219667767838487, 3},
    {"+x midpoint -0.6", WrapMethod::Midpoint, 0, 1,
     {0.0946376002413324, 0.17798198606500787, -0.026289489476159632},
     {-0.1382749972981495, -0.15181655697273883, 0.01886554669141889},
     3, {0.039150622625412086, -0.004831024910037283, -0.002055414185265888},
     {0.03152001701314365, -0.015383461102229082, -0.0006085752726192891}, 0.013297284594478837, 14},
    {"+z midpoint -0.4", WrapMethod::Midpoint, 2, 1,
     {0.0946376002413324, 0.17798198606500787, -0.026289489476159632},
     {-0.10506786172050055, -0.17453899684115806, 0.025145482739055668},
     3, {-0.03352586786812206, 0.011397040867500716, 0.008986933252881975},
     {-0.03657991120167516, 0.005998554586223271, 0.009773363705854764}, 0.006275419836576275, 7},
    {"all midpoint -0.2", WrapMethod::Midpoint, 0, 0,
     {0.0946376002413324, 0.17798198606500787, -0.026289489476159632},
     {-0.06784762321202056, -0.19033169777461345, 0.030014277888473814},
     3, {0.03931120112769386, -0.004602468152286269, 0.0004977517182609798},
     {0.03764378040711403, -0.00840762971250482, 0.0010784801723221075}, 0.00420335421048927, 5},
    {"-z axial -0.3", WrapMethod::Axial, 2, -1,
     {0.0946376002413324, 0.17798198606500787, -0.026289489476159632},
     {-0.08686972162021463, -0.18334774086176733, 0.027769825425901846},
     3, {0.010994256759505558, -0.0017230448194791098, -0.028770379687173806},
     {0.007938911819347293, -0.007809599591122352, -0.027869700227439044}, 0.006893264044197189, 7},
    {"-x axial -0.1", WrapMethod::Axial, 0, -1,
     {0.0946376002413324, 0.17798198606500787, -0.026289489476159632},
     {-0.0481916290153432, -0.19542108619081244, 0.03185641429968289},
     3, {-0.03575158535487033, 0.011116658654507398, 0.0017495051803739729},
     {-0.03972088964406317, 0.0010046228537139267, 0.0033270828999783235}, 0.011152351529406477, 11},
    {"all axial 0.0", WrapMethod::Axial, 0, 0,
     {0.0946376002413324, 0.17798198606500787, -0.026289489476159632},
     {-0.028098135226787956, -0.19856505462363777, 0.03327782864143761},
     3, {0.03920042129807939, -0.0043289619759629, 0.002939359527180004},
     {0.03899810218241815, -0.00494948164827616, 0.003037888875659324}, 0.0006600649368065674, 2},
    {"-y hybrid -0.69", WrapMethod::Hybrid, 1, -1,
     {0.0946376002413324, 0.17798198606500787, -0.026289489476159632},
     {-0.15154896035541088, -0.13956271530964207, 0.015644074566397135},
     3, {-0.03589372038798106, 0.010582405597795228, -0.003749119617558905},
     {-0.03596703519631699, 0.010486967520688143, -0.003738693102808738}, 0.00012079817835160988, 2},
    {"-y hybrid -0.68", WrapMethod::Hybrid, 1, -1,
     {0.0946376002413324, 0.17798198606500787, -0.026289489476159632},
     {-0.15013100840309454, -0.14098164991924658, 0.016012859284135726},
     3, {-0.013055681083496676, 0.003343815824725558, -0.028071994817573265},
     {-0.015709370694709925, -7.459498885683981e-05, -0.02758924923788001}, kNaN, 5},
    {"all hybrid contract", WrapMethod::Hybrid, 0, 0,
     {0.01, 0.1, 0.005},
     {0.0, -0.1, -0.005},
     3, {0.011481464075998538, 0.00482343859281831, 0.028147307028650502},
     {0.010879156578737278, -0.007206331841966403, 0.02754341588144438}, 0.01223673214337015, 13},
    {"all hybrid contract", WrapMethod::Hybrid, 0, 0,
     {0.06, 0.002, 0.001},
     {-0.06, 0.001, -0.001},
     3, {0.024988473124665067, 0.019518210253841414, 0.0004164792068817996},
     {-0.025839481052740556, 0.01908023652268488, -0.0004306630241934612}, 0.05257568850585791, 51},
    {"all hybrid contract", WrapMethod::Hybrid, 0, 0,
     {0.05, 0.05, 0.0},
     {-0.05, -0.04, 0.0},
     3, {-0.02173122907008204, 0.02098927955823103, 0.0},
     {-0.03956141651175124, 0.00369207443691724, 0.0}, 0.02577254679263493, 25},
    {"-z hybrid contract", WrapMethod::Hybrid, 2, -1,
     {0.01, 0.1, 0.005},
     {0.0, -0.1, -0.005},
     3, {0.011573437435415944, 0.00675444582583908, -0.027549155702524666},
     {0.01097129497254733, -0.005272649299828974, -0.02814705288167394}, 0.01223350307091381, 13},
    {"-x midpoint contract", WrapMethod::Midpoint, 0, -1,
     {0.01, 0.1, 0.005},
     {0.0, -0.1, -0.005},
     3, {-0.037607423841907704, 0.007555306906215314, 0.004719467275497645},
     {-0.038297946342362985, -0.00638966740073963, 0.004021694272913983}, 0.014445207635238792, 14},
    {"+z axial contract", WrapMethod::Axial, 2, 1,
     {0.05, 0.05, 0.01},
     {-0.05, -0.04, 0.0},
     3, {-0.02013453156098908, 0.01850897052339675, 0.013366812139537389},
     {-0.036842433364522566, 0.0023643871981686494, 0.01133299726447668}, 0.024088772110372435, 24},
    {"-z axial contract", WrapMethod::Axial, 2, -1,
     {0.05, 0.05, 0.01},
     {-0.05, -0.04, 0.0},
     3, {-0.01106774669498846, 0.019224638599909007, -0.017288650152516363},
     {-0.03154452690408254, -0.000222432708442506, -0.018444812711312115}, 0.02949046202909986, 29},
    {"all hybrid contract", WrapMethod::Hybrid, 0, 0,
     {0.01, 0.0, 0.0},
     {0.1, 0.1, 0.0},
     1, {kNaN, kNaN, kNaN},
     {kNaN, kNaN, kNaN}, 0.0, 0},
    {"all hybrid contract", WrapMethod::Hybrid, 0, 0,
     {0.1, 0.1, 0.0},
     {0.1, -0.1, 0.0},
     0, {kNaN, kNaN, kNaN},
     {kNaN, kNaN, kNaN}, 0.0, 0},
};

bool same_or_both_nan(double a, double b, double tol) {
  if (std::isnan(a) || std::isnan(b)) return std::isnan(a) && std::isnan(b);
  return std::abs(a - b) <= tol;
}

double polyline_length(const std::vector<Vector3d>& pts) {
  double s = 0.0;
  for (size_t i = 1; i < pts.size(); ++i) s += (pts[i] - pts[i - 1]).norm();
  return s;
}

double ellipsoid_function(const Vector3d& x) { return x.cwiseQuotient(kDims).squaredNorm() - 1.0; }

}  // namespace

TEST(OsimEllipsoid, AgreesWithThePythonOnModelSegments) {
  double worst = 0.0;
  int wrapped = 0, no_wrap = 0, inside = 0, nan = 0;
  for (const Case& c : kCases) {
    SCOPED_TRACE(c.name);
    const EllipsoidWrapResult r = ellipsoid_wrap(c.p1, c.p2, kDims, c.axis, c.sign, c.method);
    ASSERT_EQ(static_cast<int>(r.code), c.code);
    ASSERT_EQ(static_cast<int>(r.surface.size()), c.npts);
    if (r.code != WrapCode::Mandatory) {
      EXPECT_EQ(r.length, 0.0);
      EXPECT_TRUE(r.r1.array().isNaN().all() && r.r2.array().isNaN().all());
      (r.code == WrapCode::Inside ? inside : no_wrap) += 1;
      continue;
    }
    ++wrapped;
    EXPECT_TRUE(same_or_both_nan(r.length, c.length, 1e-9)) << r.length << " vs " << c.length;
    for (int k = 0; k < 3; ++k) {
      EXPECT_NEAR(r.r1[k], c.r1[k], 1e-9);
      EXPECT_NEAR(r.r2[k], c.r2[k], 1e-9);
    }
    if (std::isnan(c.length)) {
      ++nan;
      continue;
    }
    worst = std::max({worst, std::abs(r.length - c.length), (r.r1 - c.r1).cwiseAbs().maxCoeff(),
                      (r.r2 - c.r2).cwiseAbs().maxCoeff()});
  }
  EXPECT_GT(wrapped, 10);
  EXPECT_GT(no_wrap, 2);
  EXPECT_GE(inside, 1);
  EXPECT_EQ(nan, 1);
  std::printf("[ OsimEllipsoid ] %d wrapped (%d NaN), %d no wrap, %d inside; worst |C++ - Python| %.3g m\n",
              wrapped, nan, no_wrap, inside, worst);
}

TEST(OsimEllipsoid, SurfacePolylineIsThePathOfLengthLength) {
  for (const Case& c : kCases) {
    if (c.code != 3 || std::isnan(c.length)) continue;
    SCOPED_TRACE(c.name);
    const EllipsoidWrapResult r = ellipsoid_wrap(c.p1, c.p2, kDims, c.axis, c.sign, c.method);
    ASSERT_GE(r.surface.size(), 2u);
    EXPECT_EQ(r.surface.front(), r.r1);
    EXPECT_EQ(r.surface.back(), r.r2);
    EXPECT_NEAR(polyline_length(r.surface), r.length, 1e-12 * (1.0 + r.length));
    // the tangent points (to the search's tolerance) and the sampled points on the surface
    EXPECT_NEAR(ellipsoid_function(r.r1), 0.0, 1e-3);
    EXPECT_NEAR(ellipsoid_function(r.r2), 0.0, 1e-3);
    for (size_t i = 1; i + 1 < r.surface.size(); ++i)
      EXPECT_NEAR(ellipsoid_function(r.surface[i]), 0.0, 1e-9) << i;
    // about 1 mm segments
    if (r.surface.size() > 2)
      EXPECT_EQ(r.surface.size() - 1,
                static_cast<size_t>(std::min(499.0, std::floor((r.r2 - r.r1).norm() / 0.001))));
    // the straight chord is shorter, a half-turn round the largest semi-axis longer
    EXPECT_LE((r.r2 - r.r1).norm(), r.length + 1e-15);  // equal (to rounding) for a chord
    EXPECT_LT(r.length, 3.141592653589793 * 0.04);
  }
}

TEST(OsimEllipsoid, CodesAndContract) {
  // an end inside
  EXPECT_EQ(ellipsoid_wrap(Vector3d(0.01, 0, 0), Vector3d(0.1, 0.1, 0), kDims, 0, 0, WrapMethod::Hybrid).code,
            WrapCode::Inside);
  EXPECT_EQ(ellipsoid_wrap(Vector3d(0.1, 0.1, 0), Vector3d(0.0, 0.01, 0.0), kDims, 1, -1, WrapMethod::Axial).code,
            WrapCode::Inside);
  // misses; the ends seen from the centre as one; the line meets it beyond the segment
  EXPECT_EQ(ellipsoid_wrap(Vector3d(0.1, 0.1, 0), Vector3d(0.1, -0.1, 0), kDims, 0, 0, WrapMethod::Hybrid).code,
            WrapCode::NoWrap);
  EXPECT_EQ(ellipsoid_wrap(Vector3d(0.1, 0, 0), Vector3d(0.2, 0, 0), kDims, 0, 0, WrapMethod::Hybrid).code,
            WrapCode::NoWrap);
  EXPECT_EQ(ellipsoid_wrap(Vector3d(0.1, 0.1, 0), Vector3d(0.2, 0.1, 0.01), kDims, 0, 0, WrapMethod::Midpoint).code,
            WrapCode::NoWrap);
  const EllipsoidWrapResult none =
      ellipsoid_wrap(Vector3d(0.1, 0.1, 0), Vector3d(0.1, -0.1, 0), kDims, 0, 0, WrapMethod::Hybrid);
  EXPECT_TRUE(none.surface.empty());
  EXPECT_EQ(none.length, 0.0);
  // stateless: the same answer, bit for bit, whatever came before
  const Vector3d p1(0.01, 0.1, 0.005), p2(0.0, -0.1, -0.005);
  const EllipsoidWrapResult first = ellipsoid_wrap(p1, p2, kDims, 0, 0, WrapMethod::Hybrid);
  ellipsoid_wrap(kCases[0].p1, kCases[0].p2, kDims, 1, -1, WrapMethod::Hybrid);
  const EllipsoidWrapResult again = ellipsoid_wrap(p1, p2, kDims, 0, 0, WrapMethod::Hybrid);
  EXPECT_EQ(first.code, WrapCode::Mandatory);
  EXPECT_EQ(again.length, first.length);
  EXPECT_EQ(again.r1, first.r1);
  EXPECT_EQ(again.surface, first.surface);
  // bad input
  EXPECT_THROW(ellipsoid_wrap(p1, p2, Vector3d(0.04, 0.0, 0.03), 0, 0, WrapMethod::Hybrid), ValidationError);
  EXPECT_THROW(ellipsoid_wrap(p1, p2, Vector3d(0.04, kNaN, 0.03), 0, 0, WrapMethod::Hybrid), ValidationError);
  EXPECT_THROW(ellipsoid_wrap(p1, p2, kDims, 3, 1, WrapMethod::Hybrid), ValidationError);
  EXPECT_THROW(ellipsoid_wrap(p1, p2, kDims, 0, 2, WrapMethod::Hybrid), ValidationError);
  EXPECT_THROW(ellipsoid_wrap(p1, p2, kDims, 0, 0, static_cast<WrapMethod>(7)), ValidationError);
  EXPECT_NO_THROW(ellipsoid_wrap(p1, p2, kDims, 9, 0, WrapMethod::Hybrid));  // axis unused for "all"
}

TEST(OsimEllipsoid, NaNWhereThePythonAndOpenSimGiveNaN) {
  // Quadrant -y, hybrid, theta -0.68 on the committed model: the wrapping plane barely cuts the
  // ellipsoid and the long-way path's sampling rays miss it (the Python's test_nan_where_opensim_
  // gives_nan); theta -0.69 wraps with a finite length.
  const Case* nan_case = nullptr;
  const Case* next = nullptr;
  for (const Case& c : kCases) {
    if (std::string(c.name) == "-y hybrid -0.68") nan_case = &c;
    if (std::string(c.name) == "-y hybrid -0.69") next = &c;
  }
  ASSERT_TRUE(nan_case && next);
  const EllipsoidWrapResult r = ellipsoid_wrap(nan_case->p1, nan_case->p2, kDims, 1, -1, WrapMethod::Hybrid);
  EXPECT_EQ(r.code, WrapCode::Mandatory);
  EXPECT_TRUE(std::isnan(r.length));
  EXPECT_EQ(r.surface.size(), 5u);
  EXPECT_TRUE(r.r1.allFinite() && r.r2.allFinite());
  const EllipsoidWrapResult ok = ellipsoid_wrap(next->p1, next->p2, kDims, 1, -1, WrapMethod::Hybrid);
  EXPECT_TRUE(std::isfinite(ok.length));
  EXPECT_NEAR(ok.length, next->length, 1e-9);
}

TEST(OsimEllipsoid, ClosestPointAndItsRobustFallback) {
  const double a = 1.2, b = 0.8, c = 1.0;
  const Vector3d abc(a, b, c);
  // Far away, Newton's |f| < 1e-9 is out of reach in 64 steps: no answer (OpenSim keeps its old
  // output); robust: bisection, on the surface along its normal from p.
  const Vector3d p(300.0, 200.0, 100.0);
  Vector3d x = Vector3d::Constant(7.0);
  EXPECT_FALSE(detail::closest_point_on_ellipsoid(a, b, c, p, -1, false, &x));
  EXPECT_EQ(x, Vector3d::Constant(7.0));
  ASSERT_TRUE(detail::closest_point_on_ellipsoid(a, b, c, p, -1, true, &x));
  EXPECT_NEAR(x.cwiseQuotient(abc).squaredNorm(), 1.0, 1e-9);
  const Vector3d n = x.cwiseQuotient(abc.cwiseProduct(abc)).normalized();
  EXPECT_LT(n.cross((p - x).normalized()).norm(), 1e-9);
  // Near points: Newton converges, and the bisection finds the same point.
  for (const Vector3d& q : {Vector3d(1.5, -0.3, 0.7), Vector3d(0.2, 0.1, -0.3), Vector3d(-1.9, 1.1, 0.4)}) {
    Vector3d xn, xr;
    ASSERT_TRUE(detail::closest_point_on_ellipsoid(a, b, c, q, -1, false, &xn));
    ASSERT_TRUE(detail::closest_point_on_ellipsoid(a, b, c, q, -1, true, &xr));
    EXPECT_NEAR(xn.cwiseQuotient(abc).squaredNorm(), 1.0, 1e-9);
    EXPECT_LT((xn - xr).norm(), 1e-9);
  }
}

TEST(OsimEllipsoid, TimePerCallOfAFanCase) {
  // "-y hybrid -0.69": the pure fan (298 projections) and two tangent searches.
  const Case* fan = nullptr;
  for (const Case& c : kCases)
    if (std::string(c.name) == "-y hybrid -0.69") fan = &c;
  ASSERT_TRUE(fan);
  constexpr int kCalls = 1000;
  double sink = 0.0;
  const auto t0 = std::chrono::steady_clock::now();
  for (int i = 0; i < kCalls; ++i) {
    const EllipsoidWrapResult r = ellipsoid_wrap(fan->p1, fan->p2, kDims, fan->axis, fan->sign, fan->method);
    sink += r.length;
  }
  const double us =
      std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count() / kCalls;
  EXPECT_NEAR(sink / kCalls, fan->length, 1e-9);
  std::printf("[ OsimEllipsoid ] fan-technique case: %.2f us per call (mean of %d)\n", us, kCalls);
  RecordProperty("us_per_call", std::to_string(us));
}
