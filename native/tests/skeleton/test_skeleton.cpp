#include <gtest/gtest.h>

#include <cmath>

#include "musclerig/core/errors.h"
#include "musclerig/io/template_io.h"
#include "musclerig/skeleton/kinematics.h"
#include "musclerig/skeleton/skeleton.h"
#include "musclerig/skeleton/topology.h"

using namespace musclerig;
using namespace musclerig::skeleton;

namespace {

const std::string kSamples = MUSCLERIG_SAMPLES_DIR;

struct Newton : ::testing::Test {
  Template tpl = io::read_template(kSamples + "/newton.tpl");
  JointLimits lim = io::read_joint_limits(kSamples + "/newton.jts");
  Skeleton sk = build_skeleton(tpl, &lim);
  SkeletonState st = make_state(sk);

  Eigen::Vector3d joint(const char* name) const {
    const int j = sk.joint_index(name);
    EXPECT_GE(j, 0) << name;
    return Eigen::Vector3d(st.joint_origin.data() + 3 * j);
  }
  Eigen::Vector3d site(const char* name) const {
    const int s = sk.site_index(name);
    EXPECT_GE(s, 0) << name;
    return Eigen::Vector3d(st.site_pos.data() + 3 * s);
  }
  void pose(const char* dof, double value) {
    set_dof(sk, st, dof, value);
    forward_kinematics(sk, st);
  }
};

}  // namespace

TEST_F(Newton, HasTheThesisCounts) {
  EXPECT_EQ(sk.counted_joints(), 31);
  EXPECT_EQ(sk.counted_dofs(), 62);
  EXPECT_EQ(static_cast<int>(body_dof_names().size()), 75 + 2 * 19);  // the .jts DOFs and the hands
  EXPECT_EQ(static_cast<int>(lim.dofs.size()), 75);
}

TEST_F(Newton, ZeroPoseIsAStandingHuman) {
  EXPECT_NEAR(site("head_top").z(), 1749.790039, 0.01);
  EXPECT_NEAR(joint("pelvic").z(), 991.672302, 1e-6);
  for (const char* side : {"r_", "l_"}) {
    const std::string s = side;
    const double hip = joint((s + "hip").c_str()).z(), knee = joint((s + "knee").c_str()).z();
    EXPECT_GT(hip - knee, 400.0);
    EXPECT_LT(hip - knee, 420.0);
    EXPECT_LT(joint((s + "ankle").c_str()).z(), knee - 350.0);
    for (const char* foot : {"heel_extr", "toe_base", "toe_extr"})
      EXPECT_LT(std::abs(site((s + foot).c_str()).z()), 7.0) << s << foot;
    // Arms hang at the sides: wrist below elbow below shoulder, outside the hips.
    EXPECT_LT(joint((s + "wrist").c_str()).z(), joint((s + "elbow").c_str()).z() - 200);
    EXPECT_LT(joint((s + "elbow").c_str()).z(), joint((s + "shoulder").c_str()).z() - 200);
    EXPECT_GT(std::abs(joint((s + "wrist").c_str()).x()), std::abs(joint((s + "hip").c_str()).x()) + 100);
  }
  EXPECT_GT(joint("r_hip").x(), 0.0);  // x points to the body's right
  EXPECT_GT(site("vision").y(), site("head_origin").y() + 50.0);  // eyes look to the front (+y)
}

TEST_F(Newton, LeftAndRightMirror) {
  for (const char* name : {"hip", "knee", "ankle", "subtalar", "mid_foot", "toe", "clav", "scap", "shoulder",
                           "elbow", "wrist"}) {
    Eigen::Vector3d r = joint((std::string("r_") + name).c_str()), l = joint((std::string("l_") + name).c_str());
    EXPECT_NEAR(r.x(), -l.x(), 0.002) << name;
    EXPECT_NEAR(r.y(), l.y(), 0.002) << name;
    EXPECT_NEAR(r.z(), l.z(), 0.002) << name;
  }
}

TEST_F(Newton, DofSignsFollowTheThesis) {
  const Eigen::Vector3d knee0 = joint("r_knee"), lknee0 = joint("l_knee");
  pose("r_hip_flexion", 0.8);
  EXPECT_GT(joint("r_knee").y(), knee0.y() + 100);  // forward
  EXPECT_GT(joint("r_knee").z(), knee0.z() + 50);   // and up
  pose("r_hip_flexion", 0.0);

  const Eigen::Vector3d ankle0 = joint("r_ankle");
  pose("r_knee_flexion", -1.2);
  EXPECT_LT(joint("r_ankle").y(), ankle0.y() - 200);  // the shank swings backward
  pose("r_knee_flexion", 0.0);

  pose("r_hip_abduct", 0.3);
  pose("l_hip_abduct", 0.3);
  EXPECT_LT(joint("r_knee").x(), knee0.x() - 50);  // both legs move to the body's left (-x)
  EXPECT_LT(joint("l_knee").x(), lknee0.x() - 50);
  pose("r_hip_abduct", 0.0);
  pose("l_hip_abduct", 0.0);

  for (const char* side : {"r_", "l_"}) {
    const std::string s = side;
    const auto dir = [&] { return site((s + "toe_extr").c_str()).x() - site((s + "heel_extr").c_str()).x(); };
    const double before = dir();
    pose((s + "hip_twisting").c_str(), 0.5);
    EXPECT_GT(dir(), before + 50) << s;  // the foot turns to the body's right
    pose((s + "hip_twisting").c_str(), 0.0);
  }

  const Eigen::Vector3d elbow0 = joint("r_elbow");
  pose("r_shoulder_flexion", 1.2);
  EXPECT_GT(joint("r_elbow").y(), elbow0.y() + 150);  // the arm rises forward
  EXPECT_GT(joint("r_elbow").z(), elbow0.z() + 100);
}

TEST_F(Newton, GlobalPositioningMovesTheWholeBody) {
  const Eigen::Vector3d top0 = site("head_top");
  pose("tr_frontal", 100.0);
  EXPECT_NEAR((site("head_top") - top0 - Eigen::Vector3d(0, 100, 0)).norm(), 0.0, 1e-9);
}

TEST_F(Newton, ClampingReportsTheClampedDofs) {
  const int knee = sk.dof_index("r_knee_flexion"), hip = sk.dof_index("r_hip_flexion");
  st.q[knee] = 1.0;  // max 0.1
  st.q[hip] = 0.5;   // inside
  st.q[sk.dof_index("vl1_tilt")] = std::nan("");
  std::vector<int> changed = clamp_to_limits(sk, st.q.data());
  ASSERT_EQ(changed.size(), 2u);
  EXPECT_EQ(changed[0], knee);
  EXPECT_DOUBLE_EQ(st.q[knee], 0.1);
  EXPECT_DOUBLE_EQ(st.q[hip], 0.5);
  EXPECT_DOUBLE_EQ(st.q[sk.dof_index("vl1_tilt")], 0.0);
}

TEST_F(Newton, NormalizationScalesTheInstance) {
  Normalization n;
  n.total_height = 1900.0;
  Skeleton tall = build_skeleton(tpl, &lim, n);
  SkeletonState ts = make_state(tall);
  EXPECT_NEAR(ts.site_pos[3 * tall.site_index("head_top") + 2], 1900.0, 0.01);

  n.spine_ratio = 1.1;  // longer legs, same height
  Skeleton leggy = build_skeleton(tpl, &lim, n);
  SkeletonState ls = make_state(leggy);
  EXPECT_NEAR(ls.site_pos[3 * leggy.site_index("head_top") + 2], 1900.0, 0.01);
  EXPECT_NEAR(ls.joint_origin[3 * leggy.joint_index("pelvic") + 2], 991.672302 * 1900.0 / 1749.790039 * 1.1, 0.01);

  Normalization wide;
  wide.low_lateral_scale = 1.2;
  Skeleton w = build_skeleton(tpl, &lim, wide);
  SkeletonState ws = make_state(w);
  EXPECT_NEAR(ws.joint_origin[3 * w.joint_index("r_hip")], 1.2 * joint("r_hip").x(), 0.01);
  EXPECT_NEAR(ws.joint_origin[3 * w.joint_index("r_shoulder")], joint("r_shoulder").x(), 0.01);
}

TEST_F(Newton, AbsurdParametersAreRejectedByName) {
  Normalization n;
  n.spine_ratio = 2.5;
  EXPECT_THROW(build_skeleton(tpl, &lim, n), ValidationError);
  n = {};
  n.frontal_ratio = -1;
  try {
    build_skeleton(tpl, &lim, n);
    FAIL();
  } catch (const ValidationError& e) {
    EXPECT_NE(std::string(e.what()).find("frontal_ratio"), std::string::npos);
  }
  JointLimits partial = lim;
  partial.dofs.pop_back();
  try {
    build_skeleton(tpl, &partial, {});
    FAIL();
  } catch (const ValidationError& e) {
    EXPECT_NE(std::string(e.what()).find("virtual_floor"), std::string::npos);
  }
}

TEST_F(Newton, TemplateRoundTripsThroughText) {
  Template again = io::parse_template(io::write_template(tpl), "again.tpl");
  for (size_t i = 0; i < tpl.skeleton.values.size(); ++i) {
    EXPECT_EQ(again.skeleton.values[i].vec, tpl.skeleton.values[i].vec) << i;
    EXPECT_EQ(again.skeleton.values[i].number, tpl.skeleton.values[i].number) << i;
    EXPECT_EQ(again.skeleton.values[i].comment, tpl.skeleton.values[i].comment) << i;
  }
  for (int d = 0; d < kDigitBlockCount; ++d) {
    ASSERT_TRUE(again.digits[d].present()) << digit_block_name(d);
    EXPECT_EQ(again.digits[d].values.back().number, tpl.digits[d].values.back().number);
  }
  EXPECT_EQ(io::write_template(again), io::write_template(tpl));
  JointLimits lim2 = io::parse_joint_limits(io::write_joint_limits(lim), "again.jts");
  EXPECT_EQ(io::write_joint_limits(lim2), io::write_joint_limits(lim));
}

TEST_F(Newton, HandsComeOnTopAndMirror) {
  EXPECT_EQ(sk.counted_joints(), 31);  // the hands are not among the thesis's 31
  EXPECT_EQ(sk.njoint, 35 + 2 * 19);
  EXPECT_EQ(sk.ndof, 75 + 2 * 19);
  const std::vector<const char*> tips = {"pinky_tip", "ring_tip", "middle_tip", "index_tip", "thumb_tip"};
  for (const char* t : tips) {
    const Eigen::Vector3d r = site((std::string("r_") + t).c_str()), l = site((std::string("l_") + t).c_str());
    // Built from their own numbers, the two hands mirror to a few millimetres.
    EXPECT_LT((Eigen::Vector3d(-r.x(), r.y(), r.z()) - l).norm(), 6.0) << t;
    // Fingertips hang below the wrist, within a hand's length of it.
    const Eigen::Vector3d w = joint("r_wrist");
    EXPECT_LT(r.z(), w.z() - 50.0) << t;
    EXPECT_LT((r - w).norm(), 220.0) << t;
  }
  // Flexing a finger moves its tip, not the others'.
  const Eigen::Vector3d index0 = site("r_index_tip"), pinky0 = site("r_pinky_tip");
  pose("r_index_fl1_flexion", 1.0);
  EXPECT_GT((site("r_index_tip") - index0).norm(), 30.0);
  EXPECT_LT((site("r_pinky_tip") - pinky0).norm(), 1e-9);
  // Finger DOFs absent from the .jts get default limits; a template without hands has none.
  EXPECT_DOUBLE_EQ(sk.dof_max[sk.dof_index("r_index_fl1_flexion")], 3.14159265358979323846 / 2);
  Template no_hands = tpl;
  no_hands.digits[kRightHand].values.clear();
  no_hands.digits[kLeftHand].values.clear();
  EXPECT_EQ(build_skeleton(no_hands, &lim).njoint, 35);
}
