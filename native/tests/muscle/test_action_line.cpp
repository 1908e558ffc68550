// Action lines: wrapping, moment arms, the normalized form.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>

#include "musclerig/core/errors.h"
#include "musclerig/io/mesh_io.h"
#include "musclerig/io/mms_io.h"
#include "musclerig/io/template_io.h"
#include "musclerig/mesh/trimesh.h"
#include "musclerig/muscle/action_line.h"
#include "musclerig/muscle/binding.h"
#include "musclerig/muscle/resample.h"
#include "musclerig/muscle/system.h"
#include "musclerig/muscle/wrapping.h"
#include "musclerig/skeleton/kinematics.h"
#include "musclerig/skeleton/rotation.h"

using namespace musclerig;
using namespace musclerig::muscle;

namespace {
constexpr double kPi = 3.14159265358979323846;
const std::string kSamples = MUSCLERIG_SAMPLES_DIR;

// Length of the shortest path from P to Q around a cylinder of radius r on the z axis, computed
// independently: unrolled, the 2D length is the two tangent lengths plus the arc between the
// tangent points, and the axial rise adds in quadrature.
double cylinder_path(const Eigen::Vector3d& P, const Eigen::Vector3d& Q, double r) {
  const double dp = std::hypot(P.x(), P.y()), dq = std::hypot(Q.x(), Q.y());
  const double tp = std::sqrt(dp * dp - r * r), tq = std::sqrt(dq * dq - r * r);
  double between = std::abs(std::atan2(P.y(), P.x()) - std::atan2(Q.y(), Q.x()));
  if (between > kPi) between = 2 * kPi - between;
  const double arc = between - std::acos(r / dp) - std::acos(r / dq);
  const double flat = tp + tq + r * std::max(arc, 0.0);
  return std::hypot(flat, Q.z() - P.z());
}

}  // namespace

TEST(Wrapping, CylinderPathHasTheAnalyticLength) {
  WrapShape s;
  s.kind = WrapShape::Kind::Cylinder;
  s.radius = 15.0;
  for (double angle : {0.0, 0.15, 0.3, 0.45, 0.6}) {  // the insertion swings round as a joint turns
    const Eigen::Vector3d P(-40, 1, -5);
    const Eigen::Vector3d Q(40 * std::cos(angle), -40 * std::sin(angle) - 1, 12);
    WrapResult r = wrap_segment(P, Q, s);
    ASSERT_TRUE(r.wrapped) << angle;
    EXPECT_NEAR(r.length, cylinder_path(P, Q, 15.0), 1e-9) << angle;
    // The tangent points lie on the surface.
    EXPECT_NEAR(std::hypot(r.t1.x(), r.t1.y()), 15.0, 1e-9);
    EXPECT_NEAR(std::hypot(r.t2.x(), r.t2.y()), 15.0, 1e-9);
    std::vector<Eigen::Vector3d> pts{P};
    wrap_path_points(P, Q, s, r, 0.05, pts);
    double len = 0;
    for (size_t i = 1; i < pts.size(); ++i) len += (pts[i] - pts[i - 1]).norm();
    EXPECT_NEAR(len, r.length, 0.01 * r.length);
    for (const auto& p : pts) EXPECT_GE(std::hypot(p.x(), p.y()), 15.0 - 0.1);
  }
}

TEST(Wrapping, StraightWhenClearAndContinuousAtContact) {
  WrapShape s;
  s.radius = 10.0;
  const Eigen::Vector3d P(-40, 12, 0), Q(40, 12, 0);  // passes 2 mm clear
  EXPECT_FALSE(wrap_segment(P, Q, s).wrapped);
  EXPECT_DOUBLE_EQ(wrap_segment(P, Q, s).length, 80.0);
  const Eigen::Vector3d P2(-40, 9.999, 0), Q2(40, 9.999, 0);  // just grazing: almost straight
  EXPECT_NEAR(wrap_segment(P2, Q2, s).length, 80.0, 1e-3);
}

TEST(Wrapping, SphereGreatCircle) {
  WrapShape s;
  s.kind = WrapShape::Kind::Sphere;
  s.radius = 10.0;
  const Eigen::Vector3d P(-20, 0, 0), Q(20, 0, 0);  // straight through the centre: half way round
  WrapResult r = wrap_segment(P, Q, s);
  ASSERT_TRUE(r.wrapped);
  const double t = std::sqrt(400.0 - 100.0);
  EXPECT_NEAR(r.length, 2 * t + 10.0 * (kPi - 2 * std::acos(0.5)), 1e-9);
}

TEST(ActionLine, MomentArmIsMinusTheLengthDerivative) {
  skeleton::Template tpl = io::read_template(kSamples + "/newton.tpl");
  skeleton::JointLimits lim = io::read_joint_limits(kSamples + "/newton.jts");
  skeleton::Skeleton sk = skeleton::build_skeleton(tpl, &lim);
  skeleton::SkeletonState st = skeleton::make_state(sk);
  // A biceps-like line: from the shoulder frame to 30 mm in front of the forearm.
  ActionLine line;
  line.name = "biceps";
  const int shoulder = sk.joint_index("r_shoulder"), elbow = sk.joint_index("r_elbow");
  line.points = {{shoulder, Eigen::Vector3d(0, 0, 0)}, {elbow, Eigen::Vector3d(0, 0, 0)}};
  // Place the insertion 40 mm forward of the elbow, in BODY coordinates.
  const Eigen::Matrix3d L = skeleton::load(st.joint_frame.data() + 9 * elbow);
  line.points[1].local = L.transpose() * Eigen::Vector3d(0, 40, -30);
  LinePose pose;
  const int flex = sk.dof_index("r_elbow_flexion");
  double prev = 0;
  for (double q : {0.3, 0.8, 1.4}) {
    st.q[flex] = q;
    skeleton::forward_kinematics(sk, st);
    evaluate(line, skeleton_frames(st), pose);
    const double arm = moment_arm(line, sk, st, flex);
    EXPECT_GT(arm, 0.0);  // flexing the elbow shortens a biceps
    st.q[flex] = q + 1e-4;
    skeleton::forward_kinematics(sk, st);
    LinePose p2;
    evaluate(line, skeleton_frames(st), p2);
    EXPECT_NEAR(arm, -(p2.length - pose.length) / 1e-4, 1e-2);
    if (prev) EXPECT_LT(pose.length, prev);
    prev = pose.length;
  }
}

TEST(ActionLine, NormalizedFormTransfersToAnotherInstance) {
  skeleton::Template tpl = io::read_template(kSamples + "/newton.tpl");
  skeleton::JointLimits lim = io::read_joint_limits(kSamples + "/newton.jts");
  skeleton::Skeleton base = skeleton::build_skeleton(tpl, &lim);
  skeleton::Normalization n;
  n.total_height = 1900;
  skeleton::Skeleton tall = skeleton::build_skeleton(tpl, &lim, n);
  ActionLine line;
  line.name = "thigh";
  line.points = {{base.joint_index("r_hip"), Eigen::Vector3d(0, 0, 50)},
                 {base.joint_index("r_knee"), Eigen::Vector3d(0, 0, 0)}};
  line.tendon_origin = 20;
  ActionLine moved = from_normalized(to_normalized(line, base), tall);
  LinePose a, b;
  skeleton::SkeletonState sa = skeleton::make_state(base), sb = skeleton::make_state(tall);
  evaluate(line, skeleton_frames(sa), a);
  evaluate(moved, skeleton_frames(sb), b);
  EXPECT_NEAR(b.length / a.length, 1900 / 1749.790039, 1e-6);
  EXPECT_NEAR(moved.tendon_origin, 20 * 1900 / 1749.790039, 1e-9);
}
