// Wraps that do not pop (issue 19, item 6): with a side (fixed, or the rest pose's), a wrapped
// path moves continuously with its end points, also where the straight segment passes over the
// cylinder's axis, where the shorter way round switches sides.
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include <Eigen/Geometry>

#include "musclerig/core/errors.h"
#include "musclerig/muscle/action_line.h"
#include "musclerig/muscle/wrapping.h"

using namespace musclerig::muscle;

namespace {

constexpr double kPi = 3.14159265358979323846;

// A triceps-like elbow in the cylinder's frame (mm): the cylinder round the distal humerus, its
// axis the flexion axis (z); the origin high on the back of the arm; the insertion 22 mm behind the
// elbow on the forearm, which turns about z. Near 96 degrees the straight segment passes over the
// axis. Posterior is -x.
const Eigen::Vector3d kOrigin(-22.0, 280.0, 6.0);
const Eigen::Vector3d kInsertion(-22.0, 0.0, -8.0);
constexpr double kRadius = 14.0;

Eigen::Matrix3d flexion(double degrees) {
  return Eigen::AngleAxisd(degrees * kPi / 180.0, Eigen::Vector3d::UnitZ()).toRotationMatrix();
}

WrapShape cylinder(const Eigen::Vector3d& side) {
  WrapShape s;
  s.kind = WrapShape::Kind::Cylinder;
  s.radius = kRadius;
  s.side = side;
  return s;
}

// Two frames: 0 the humerus (identity), 1 the forearm turned by `degrees` about z.
struct Arm {
  double origin[6] = {0, 0, 0, 0, 0, 0};
  double rot[18];
  explicit Arm(double degrees) {
    const Eigen::Matrix3d I = Eigen::Matrix3d::Identity(), R = flexion(degrees);
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) {
        rot[3 * r + c] = I(r, c);
        rot[9 + 3 * r + c] = R(r, c);
      }
  }
  Frames frames() const { return {origin, rot, 2}; }
};

ActionLine triceps(const Eigen::Vector3d& side) {
  ActionLine line;
  line.name = "triceps";
  line.points = {{0, kOrigin}, {1, kInsertion}};
  WrapSurface w;
  w.frame = 0;
  w.shape = cylinder(side);
  line.wraps = {w};
  return line;
}

// The path sampled at equal fractions of its length (so frames where it is straight and frames
// where it wraps compare point by point).
std::vector<Eigen::Vector3d> samples(const LinePose& pose) {
  std::vector<Eigen::Vector3d> out;
  for (int k = 0; k <= 20; ++k) out.push_back(pose.at(pose.length * k / 20.0));
  return out;
}

struct Sweep {
  double largest_path_jump = 0.0;     // mm, the largest move of a sampled path point in one step
  double largest_length_jump = 0.0;   // mm
  double largest_tangent_jump = 0.0;  // mm, t1 or t2, between steps that both wrap
  int wrapped_steps = 0;
  int sense_flips = 0;                // the arc's turning sense changed between wrapped steps
  bool crossed_axis = false;          // the straight segment passed over the axis during the sweep
  double min_behind = 1e300;          // the least the wrapped arc's middle pointed behind the axis
                                      // (-x; the cosine: below zero, it went round the front)
};

// Flexes the elbow from `from` to `to` degrees in 0.1 degree steps.
Sweep sweep(const ActionLine& line, double from, double to) {
  Sweep out;
  LinePose prev, pose;
  WrapResult prev_wrap;
  double prev_cross = 0.0;
  const int steps = static_cast<int>(std::lround((to - from) / 0.1));
  for (int i = 0; i <= steps; ++i) {
    const double deg = from + (to - from) * i / steps;
    const Arm arm(deg);
    evaluate(line, arm.frames(), pose);
    const Eigen::Vector3d P = pose.points[0], Q = pose.points[1];
    const WrapResult w = wrap_segment(P, Q, line.wraps[0].shape);
    // Which side of the axis the straight segment passes, in the cross-section: the sign of p x q.
    const double cross = P.x() * Q.y() - P.y() * Q.x();
    if (i > 0) {
      if ((cross > 0) != (prev_cross > 0)) out.crossed_axis = true;
      const auto a = samples(prev), b = samples(pose);
      for (size_t k = 0; k < a.size(); ++k) out.largest_path_jump = std::max(out.largest_path_jump, (a[k] - b[k]).norm());
      out.largest_length_jump = std::max(out.largest_length_jump, std::abs(pose.length - prev.length));
      if (w.wrapped && prev_wrap.wrapped) {
        out.largest_tangent_jump =
            std::max({out.largest_tangent_jump, (w.t1 - prev_wrap.t1).norm(), (w.t2 - prev_wrap.t2).norm()});
        if ((w.arc_angle > 0) != (prev_wrap.arc_angle > 0)) ++out.sense_flips;
      }
    }
    if (w.wrapped) {
      ++out.wrapped_steps;
      out.min_behind = std::min(out.min_behind, -wrap_side(P, Q, line.wraps[0].shape).x());
    }
    prev = pose;
    prev_wrap = w;
    prev_cross = cross;
  }
  return out;
}

}  // namespace

TEST(WrappingContinuity, ShorterWayPopsWhereTheSegmentPassesOverTheAxis) {
  // The behaviour the side fixes: no side, the path switches to the front of the bone.
  const Sweep s = sweep(triceps(Eigen::Vector3d::Zero()), 60.0, 130.0);
  EXPECT_TRUE(s.crossed_axis);
  EXPECT_GE(s.sense_flips, 1);
  EXPECT_GT(s.largest_path_jump, 10.0);
  EXPECT_LT(s.min_behind, -0.5);  // through the bone, round its front
}

TEST(WrappingContinuity, FixedQuadrantNeverFlipsAndMovesContinuously) {
  for (const Eigen::Vector3d& side : {Eigen::Vector3d(-1, 0, 0), Eigen::Vector3d(-1, -1, 0).normalized(),
                                      Eigen::Vector3d(-1, 0, 0.5)}) {  // only the part across the axis counts
    const Sweep s = sweep(triceps(side), 0.0, 150.0);
    SCOPED_TRACE(side.transpose());
    EXPECT_TRUE(s.crossed_axis);
    EXPECT_GT(s.wrapped_steps, 300);
    EXPECT_EQ(s.sense_flips, 0);
    // Each 0.1 degree step moves the insertion 0.04 mm: nothing on the path may move much more.
    EXPECT_LT(s.largest_path_jump, 0.1);
    EXPECT_LT(s.largest_length_jump, 0.05);
    EXPECT_LT(s.largest_tangent_jump, 0.1);
    EXPECT_GT(s.min_behind, 0.3);  // the wrap stays behind the humerus
  }
}

TEST(WrappingContinuity, RestSideKeepsTheRestPosesSide) {
  ActionLine line = triceps(Eigen::Vector3d::Zero());
  const Arm rest(0.0);
  const std::vector<Eigen::Vector3d> sides = wrap_sides(line, rest.frames());
  ASSERT_EQ(sides.size(), 1u);
  // At rest the line passes 8 mm clear behind the bone: its side is behind (-x), across the axis.
  EXPECT_NEAR(sides[0].x(), -1.0, 1e-9);
  EXPECT_NEAR(sides[0].z(), 0.0, 1e-12);
  line.wraps[0].shape.side = sides[0];
  line.validate(2);
  const Sweep s = sweep(line, 0.0, 150.0);
  EXPECT_TRUE(s.crossed_axis);
  EXPECT_EQ(s.sense_flips, 0);
  EXPECT_LT(s.largest_path_jump, 0.1);
  EXPECT_LT(s.largest_length_jump, 0.05);
  EXPECT_GT(s.min_behind, 0.3);
  // History-free: a frame evaluated alone is the frame evaluated within the sweep.
  LinePose a, b;
  evaluate(line, Arm(96.5).frames(), a);
  evaluate(line, Arm(40.0).frames(), b);
  evaluate(line, Arm(96.5).frames(), b);
  EXPECT_EQ(a.length, b.length);
}

TEST(WrappingContinuity, LeavingTheWrapDoesNotJump) {
  // The insertion slides across in front of a wrap it starts clear of: straight, touching,
  // wrapped, and back to straight, on the allowed side (+y) throughout.
  WrapShape s = cylinder(Eigen::Vector3d(0, 1, 0));
  const Eigen::Vector3d P(-60, 30, 0);
  double prev_len = 0;
  std::vector<Eigen::Vector3d> prev;
  bool was_wrapped = false, was_straight_after = false;
  int transitions = 0;
  double largest = 0, largest_len = 0;
  for (int i = 0; i <= 2000; ++i) {
    const Eigen::Vector3d Q(60, 40 - 0.05 * i, 3);  // y from 40 down to -60: the straight line dips below
    const WrapResult r = wrap_segment(P, Q, s);
    std::vector<Eigen::Vector3d> pts{P};
    wrap_path_points(P, Q, s, r, 0.02, pts);
    // Sampled by arclength along the polyline.
    std::vector<double> acc{0};
    for (size_t k = 1; k < pts.size(); ++k) acc.push_back(acc.back() + (pts[k] - pts[k - 1]).norm());
    std::vector<Eigen::Vector3d> smp;
    for (int k = 0; k <= 20; ++k) {
      const double t = acc.back() * k / 20.0;
      size_t j = 1;
      while (j + 1 < pts.size() && acc[j] < t) ++j;
      const double u = acc[j] > acc[j - 1] ? (t - acc[j - 1]) / (acc[j] - acc[j - 1]) : 0.0;
      smp.push_back(pts[j - 1] + u * (pts[j] - pts[j - 1]));
    }
    if (i > 0) {
      for (size_t k = 0; k < smp.size(); ++k) largest = std::max(largest, (smp[k] - prev[k]).norm());
      largest_len = std::max(largest_len, std::abs(r.length - prev_len));
      if (r.wrapped != was_wrapped) ++transitions;
    }
    if (r.wrapped) EXPECT_LT(r.arc_angle, 0.0) << i;  // from -x over +y to +x: clockwise about z
    was_wrapped = r.wrapped;
    if (!r.wrapped && i > 0 && transitions > 0) was_straight_after = true;
    prev = smp;
    prev_len = r.length;
  }
  EXPECT_GE(transitions, 1);   // it engaged
  EXPECT_FALSE(was_straight_after);  // and below the cylinder the wall keeps it wrapped over +y
  EXPECT_LT(largest, 0.1);
  EXPECT_LT(largest_len, 0.06);
  // Wholly below the cylinder, the straight line crosses the wall: the path goes over the top.
  const WrapResult below = wrap_segment(Eigen::Vector3d(-60, -30, 0), Eigen::Vector3d(60, -40, 0), s);
  EXPECT_TRUE(below.wrapped);
  EXPECT_GT(below.t1.y(), 0.0);
  EXPECT_GT(below.t2.y(), 0.0);
  // The path from the top leaving the wrap: the insertion rises until the line clears it again.
  s.side = Eigen::Vector3d(0, 1, 0);
  EXPECT_FALSE(wrap_segment(P, Eigen::Vector3d(60, 30, 0), s).wrapped);
}

TEST(WrappingContinuity, SidedPathIsTheShorterOneOnItsSide) {
  // Where the shorter way round is on the allowed side, the side changes nothing.
  int compared = 0;
  for (int i = 0; i < 400; ++i) {
    const double a = 0.7 * i, b = 1.3 * i + 2.0;
    const Eigen::Vector3d P(40 * std::cos(a), 40 * std::sin(a), 5 * std::sin(3 * a));
    const Eigen::Vector3d Q(25 * std::cos(b + kPi), 25 * std::sin(b + kPi), -7.0);
    WrapShape free = cylinder(Eigen::Vector3d::Zero());
    const WrapResult r0 = wrap_segment(P, Q, free);
    if (!r0.wrapped) continue;
    const Eigen::Vector3d side = wrap_side(P, Q, free);
    ASSERT_NEAR(side.norm(), 1.0, 1e-9);
    WrapShape sided = cylinder(side);
    const WrapResult r1 = wrap_segment(P, Q, sided);
    ASSERT_TRUE(r1.wrapped);
    EXPECT_NEAR(r1.length, r0.length, 1e-9);
    EXPECT_NEAR((r1.t1 - r0.t1).norm(), 0.0, 1e-9);
    EXPECT_NEAR((r1.t2 - r0.t2).norm(), 0.0, 1e-9);
    // The other side: longer, turning the other way.
    sided.side = -side;
    const WrapResult r2 = wrap_segment(P, Q, sided);
    ASSERT_TRUE(r2.wrapped);
    EXPECT_GE(r2.length, r0.length - 1e-9);
    EXPECT_LT(r2.arc_angle * r0.arc_angle, 0.0);
    ++compared;
  }
  EXPECT_GT(compared, 100);
}

TEST(WrappingContinuity, SphereWithASideKeepsItThroughTheCentre) {
  // A segment in the z = 0 plane sweeping across a sphere's centre: the shorter way switches from
  // +y to -y; with side +y the path stays over +y and moves continuously.
  WrapShape s;
  s.kind = WrapShape::Kind::Sphere;
  s.radius = 10.0;
  for (const bool sided : {false, true}) {
    s.side = sided ? Eigen::Vector3d(0, 1, 0) : Eigen::Vector3d::Zero();
    WrapResult prev;
    double largest = 0.0;
    for (int i = 0; i <= 400; ++i) {
      const Eigen::Vector3d P(-30, -2, 0), Q(30, -2 + 0.02 * i, 0);  // the segment passes the centre at i = 200
      const WrapResult r = wrap_segment(P, Q, s);
      ASSERT_TRUE(r.wrapped);
      if (sided) EXPECT_GT(r.t1.y(), 0.0);
      if (i > 0) largest = std::max({largest, (r.t1 - prev.t1).norm(), (r.t2 - prev.t2).norm()});
      prev = r;
    }
    if (sided) {
      EXPECT_LT(largest, 0.05);
    } else {
      EXPECT_GT(largest, 5.0);  // the shorter way pops
    }
  }
}

TEST(WrappingContinuity, ValidateRejectsASideAlongTheAxis) {
  ActionLine line = triceps(Eigen::Vector3d(0, 0, 2));
  EXPECT_THROW(line.validate(2), musclerig::ValidationError);
  line.wraps[0].shape.side = Eigen::Vector3d(0, 0, std::nan(""));
  EXPECT_THROW(line.validate(2), musclerig::ValidationError);
  line.wraps[0].shape.side = Eigen::Vector3d(1, 0, 2);
  EXPECT_NO_THROW(line.validate(2));
}
