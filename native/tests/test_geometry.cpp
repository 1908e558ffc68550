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

TEST(Resample, GridOnAnEllipsoidAndErrorsNamingTheSlice) {
  mesh::TriMesh e = mesh::ellipsoid(10, 15, 50, 20, 24);
  mesh::validate_closed(e);
  MuscleGrid g = resample(e, 7, 8, Eigen::Vector3d(0, 0, -50), Eigen::Vector3d(0, 0, 50));
  EXPECT_EQ(g.node_count(), 58);
  for (int s = 0; s < 7; ++s)
    for (int k = 0; k < 8; ++k) {
      const Eigen::Vector3d p = g.nodes.row(g.node(s, k));
      const double f = p.x() * p.x() / 100 + p.y() * p.y() / 225 + p.z() * p.z() / 2500;
      EXPECT_NEAR(f, 1.0, 0.02);  // on the (polygonized) surface
    }
  try {
    resample(e, 7, 8, Eigen::Vector3d(30, 0, -50), Eigen::Vector3d(30, 0, 50));
    FAIL();
  } catch (const ValidationError& err) {
    EXPECT_NE(std::string(err.what()).find("slice 0"), std::string::npos) << err.what();
  }
  Eigen::Vector3d a, b;
  principal_axis(e, a, b);
  EXPECT_NEAR(std::abs(a.z() - b.z()), 100.0, 1e-6);
}

TEST(Binding, ReproducesTheMeshAtRestAndFollowsTheGrid) {
  mesh::TriMesh e = mesh::ellipsoid(10, 10, 40, 30, 36);
  MuscleGrid g = resample(e, 9, 12, Eigen::Vector3d(0, 0, -40), Eigen::Vector3d(0, 0, 40));
  const mesh::Faces F = grid_faces(g.slices, g.points);
  SurfaceBinding b = bind_surface(g.nodes, F, e.V);
  std::vector<double> nodes(g.nodes.data(), g.nodes.data() + g.nodes.size());
  std::vector<float> out(3 * e.V.rows());
  deform_surface(b, nodes.data(), out.data());
  for (Eigen::Index i = 0; i < e.V.rows(); ++i)
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(out[3 * i + k], e.V(i, k), 1e-4);
  for (size_t i = 0; i < nodes.size(); ++i) nodes[i] += (i % 3 == 0) ? 5.0 : 0.0;  // shift the grid in x
  deform_surface(b, nodes.data(), out.data());
  for (Eigen::Index i = 0; i < e.V.rows(); ++i) EXPECT_NEAR(out[3 * i], e.V(i, 0) + 5.0, 1e-4);
}

TEST(MeshFiles, BrokenMeshesAreNamed) {
  mesh::TriMesh e = mesh::ellipsoid(10, 10, 20, 6, 8);
  const std::string dir = ::testing::TempDir();
  io::write_obj(dir + "/ok.obj", e.V, e.F);
  mesh::TriMesh back = io::read_mesh(dir + "/ok.obj");
  mesh::validate_closed(back);
  EXPECT_EQ(back.F.rows(), e.F.rows());
  mesh::Faces open = e.F.topRows(e.F.rows() - 1);
  io::write_obj(dir + "/open.obj", e.V, open);
  mesh::TriMesh o = io::read_mesh(dir + "/open.obj");
  try {
    mesh::validate_closed(o);
    FAIL();
  } catch (const ValidationError& err) {
    EXPECT_NE(std::string(err.what()).find("not closed"), std::string::npos) << err.what();
    EXPECT_NE(std::string(err.what()).find("open.obj"), std::string::npos) << err.what();
  }
  std::ofstream(dir + "/bad.iv") << "#Inventor V2.1 ascii\nCoordinate3 { point [ 0 0 0, 1 x 0 ] }\n";
  try {
    io::read_mesh(dir + "/bad.iv");
    FAIL();
  } catch (const ParseError& err) {
    EXPECT_EQ(err.line(), 2);
  }
  // A face index far beyond any int (found by fuzzing): an error at its line, not a wrapped index.
  std::ofstream(dir + "/huge.iv") << "#Inventor V2.1 ascii\nCoordinate3 { point [ 0 0 0, 1 0 0, 0 1 0 ] }\n"
                                  << "IndexedFaceSet { coordIndex [ 0, 1,\n 6e123, -1 ] }\n";
  try {
    io::read_mesh(dir + "/huge.iv");
    FAIL();
  } catch (const ParseError& err) {
    EXPECT_EQ(err.line(), 4);
    EXPECT_NE(std::string(err.what()).find("whole numbers"), std::string::npos) << err.what();
  }
  EXPECT_THROW(io::read_mesh(dir + "/missing.obj"), ParseError);
}

TEST(MmsFiles, ReadWriteAndErrorsWithLineNumbers) {
  const std::string fig =
      ".IV FILE NAME = triceps_longhead.iv\nTIME STEP FOR THE SIMULATION = 0.4\nDEGREE OF SUBDIVISION IN X = 8\n"
      "DEGREE OF SUBDIVISION IN Y = 7\nELASTICITY CONSTANT (H) = 0.0\nELASTICITY CONSTANT (V) = 5.0\n"
      "CURVATURE CONSTANT (H) = 0.0\nCURVATURE CONSTANT (V) = 5.0\nTOTAL MASS = 16.0\nDAMPING = 0.5\n"
      "LENGTH STEPSIZE = 0.5\n";
  MuscleParams p = io::parse_mms(fig, "t.mms");
  EXPECT_EQ(p.mesh_file, "triceps_longhead.iv");
  EXPECT_EQ(p.points, 8);
  EXPECT_EQ(p.slices, 7);
  EXPECT_DOUBLE_EQ(p.total_mass, 16.0);
  EXPECT_EQ(io::write_mms(p), fig);
  struct Bad {
    std::string text;
    int line;
    const char* fragment;
  } bad[] = {
      {fig + "COLOR = red\n", 12, "unknown key"},
      {".IV FILE NAME = a.iv\nTOTAL MASS = heavy\n", 2, "needs a number"},
      {".IV FILE NAME = a.iv\nDAMPING 0.5\n", 2, "KEY = value"},
      {".IV FILE NAME = a.iv\nDEGREE OF SUBDIVISION IN X = 7.5\n", 2, "whole number"},
      {".IV FILE NAME = a.iv\nTOTAL MASS = 1\nTOTAL MASS = 2\n", 3, "twice"},
      {".IV FILE NAME = a.iv\nTOTAL MASS = -3\n", 2, "out of range"},
      {"TOTAL MASS = 3\n", 1, ".IV FILE NAME"},
  };
  for (const Bad& b : bad) {
    try {
      io::parse_mms(b.text, "bad.mms");
      ADD_FAILURE() << b.text;
    } catch (const ParseError& e) {
      EXPECT_EQ(e.line(), b.line) << e.what();
      EXPECT_NE(std::string(e.what()).find(b.fragment), std::string::npos) << e.what();
    }
  }
}

TEST(MuscleSystem, BitIdenticalAcrossRunsAndThreadCounts) {
  const auto run = [](int threads) {
    MuscleSystem sys(threads);
    for (int m = 0; m < 6; ++m) {
      mesh::TriMesh e = mesh::ellipsoid(8 + m, 9, 40 + 3 * m, 16, 20);
      MuscleParams p = thesis_params();  // the thesis's model
      p.points = 8;
      p.slices = 7;
      p.elasticity_h = 1;
      p.time_step = 0.02;
      p.integrator = m % 2 ? Integrator::Implicit : Integrator::RK4;
      p.volume = m % 3 == 0 ? VolumeMode::Exact : VolumeMode::Approx;
      MuscleGrid g = resample(e, 7, 8, Eigen::Vector3d(0, 0, -40 - 3 * m), Eigen::Vector3d(0, 0, 40 + 3 * m));
      sys.add(std::make_unique<Muscle>(g, p));
    }
    std::vector<double> out;
    for (int f = 0; f < 30; ++f) {
      for (int m = 0; m < sys.size(); ++m) {
        const MuscleGrid& g = sys.muscle(m).rest_grid();
        const double s = 1.0 - 0.01 * f;
        sys.muscle(m).set_belly(g.origin * s, g.insertion * s + Eigen::Vector3d(0.2 * f, 0, 0));
      }
      sys.step(1.0 / 24);
    }
    for (int m = 0; m < sys.size(); ++m)
      out.insert(out.end(), sys.muscle(m).positions(), sys.muscle(m).positions() + 3 * sys.muscle(m).node_count());
    return out;
  };
  const std::vector<double> a = run(1), b = run(1), c = run(2), d = run(4);
  EXPECT_EQ(a, b);
  EXPECT_EQ(a, c);
  EXPECT_EQ(a, d);
}
