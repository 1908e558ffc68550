// The muscle in its line's frame: rigid motion and scale carried exactly, shape goals on the
// current line, quasi-static solves without history, states that replay bit for bit, jiggle.
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include <Eigen/Geometry>

#include "musclerig/core/errors.h"
#include "musclerig/io/mms_io.h"
#include "musclerig/mesh/trimesh.h"
#include "musclerig/muscle/muscle.h"
#include "musclerig/muscle/resample.h"

using namespace musclerig;
using namespace musclerig::muscle;

namespace {

MuscleParams thick_params(SolveMode mode) {
  MuscleParams p = thesis_params();  // the thesis's model
  p.slices = 10;
  p.points = 12;
  p.time_step = 0.01;
  p.elasticity_h = 2;
  p.elasticity_v = 5;
  p.curvature_h = 2;
  p.curvature_v = 5;
  p.total_mass = 20;
  p.damping = 3;
  p.shape_stiffness = 50;
  p.mode = mode;
  return p;
}

Muscle make(const MuscleParams& p) {
  mesh::TriMesh e = mesh::ellipsoid(20, 20, 60, 24, 32);
  return Muscle(resample(e, p.slices, p.points, {0, 0, -60}, {0, 0, 60}), p, "frame");
}

// A line of `count` points from a to b, bowed sideways by `bow` mm at its middle.
std::vector<double> line(const Eigen::Vector3d& a, const Eigen::Vector3d& b, int count = 9, double bow = 0.0) {
  std::vector<double> out;
  const Eigen::Vector3d side = (b - a).unitOrthogonal();
  for (int k = 0; k < count; ++k) {
    const double t = static_cast<double>(k) / (count - 1);
    const Eigen::Vector3d p = a + t * (b - a) + bow * std::sin(M_PI * t) * side;
    out.insert(out.end(), {p[0], p[1], p[2]});
  }
  return out;
}

std::vector<double> moved(const std::vector<double>& pts, const Eigen::Matrix3d& R, const Eigen::Vector3d& t,
                          double s) {
  std::vector<double> out(pts.size());
  for (size_t k = 0; k < pts.size(); k += 3) {
    const Eigen::Vector3d p = t + s * R * Eigen::Vector3d(pts[k], pts[k + 1], pts[k + 2]);
    for (int c = 0; c < 3; ++c) out[k + c] = p[c];
  }
  return out;
}

double max_diff(const double* a, const double* b, int n) {
  double d = 0;
  for (int i = 0; i < n; ++i) d = std::max(d, std::abs(a[i] - b[i]));
  return d;
}

}  // namespace

TEST(MuscleFrame, ShapeGoalsOnTheRestLineAreTheRestShape) {
  Muscle m = make(thick_params(SolveMode::Dynamic));
  const auto pts = line({0, 0, -60}, {0, 0, 60});
  m.set_line(pts.data(), 9);
  m.reset();
  for (int i = 0; i < m.node_count(); ++i)
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(m.shape_goals()[3 * i + c], m.rest_grid().nodes(i, c), 1e-9);
}

TEST(MuscleFrame, RigidMotionAndScaleOfTheLineAreCarriedExactly) {
  for (SolveMode mode : {SolveMode::Dynamic, SolveMode::QuasiStatic}) {
    Muscle still = make(thick_params(mode)), carried = make(thick_params(mode));
    const Eigen::Matrix3d R = Eigen::AngleAxisd(1.1, Eigen::Vector3d(0.3, -0.5, 0.8).normalized()).toRotationMatrix();
    const Eigen::Vector3d t(700, -300, 950);
    for (int f = 0; f < 30; ++f) {
      // The line shortens by 30% and bows by 15 mm; the carried one also travels, turns and grows.
      const double d = 18.0 * std::min(1.0, f / 15.0);
      const auto pts = line({0, 0, -60 + d}, {0, 0, 60 - d}, 9, d * 15.0 / 18.0);
      const Eigen::Matrix3d Rf = Eigen::AngleAxisd(0.05 * f, Eigen::Vector3d::UnitZ()).toRotationMatrix() * R;
      const auto far = moved(pts, Rf, t * f / 30.0, 2.0);
      still.set_line(pts.data(), 9);
      carried.set_line(far.data(), 9, Rf, 2.0);
      if (f == 0) {
        still.reset();
        carried.reset();
      }
      still.step(1.0 / 24);
      carried.step(1.0 / 24);
      ASSERT_LT(max_diff(still.local_positions(), carried.local_positions(), 3 * still.node_count()), 1e-9) << f;
    }
    // The world positions are the still ones moved, turned and scaled by the rig.
    const Eigen::Matrix3d Rf = Eigen::AngleAxisd(0.05 * 29, Eigen::Vector3d::UnitZ()).toRotationMatrix() * R;
    for (int i = 0; i < still.node_count(); ++i) {
      const Eigen::Vector3d p(still.positions() + 3 * i), q(carried.positions() + 3 * i);
      EXPECT_LT((t * 29 / 30.0 + 2.0 * Rf * p - q).norm(), 1e-6) << i;
    }
    EXPECT_GT(still.mid_slice_area() / still.rest_mid_slice_area(), 1.2);  // 30% shorter: it bulged
  }
}

TEST(MuscleFrame, TheBellyFollowsABentLine) {
  Muscle m = make(thick_params(SolveMode::QuasiStatic));
  const auto pts = line({0, 0, -55}, {0, 0, 55}, 17, 20.0);
  m.set_line(pts.data(), 17);
  m.step(1.0 / 24);
  const MuscleGrid& g = m.rest_grid();
  for (int s = 0; s < g.slices; ++s) {
    Eigen::Vector3d c = Eigen::Vector3d::Zero();
    for (int k = 0; k < g.points; ++k) c += Eigen::Vector3d(m.positions() + 3 * g.node(s, k));
    c /= g.points;
    // The nearest point of the bowed line at that height.
    double best = 1e9;
    for (size_t k = 0; k + 3 < pts.size(); k += 3) {
      const Eigen::Vector3d a(pts[k], pts[k + 1], pts[k + 2]), b(pts[k + 3], pts[k + 4], pts[k + 5]);
      const double u = std::clamp((c - a).dot(b - a) / (b - a).squaredNorm(), 0.0, 1.0);
      best = std::min(best, (a + u * (b - a) - c).norm());
    }
    EXPECT_LT(best, 2.0) << "slice " << s;  // radius 20 mm: within a tenth of it
  }
}

TEST(MuscleFrame, QuasiStaticSolvesHaveNoHistory) {
  Muscle direct = make(thick_params(SolveMode::QuasiStatic)), wandering = make(thick_params(SolveMode::QuasiStatic));
  const auto target = line({0, 0, -45}, {0, 0, 50}, 9, 8.0);
  for (int f = 0; f < 12; ++f) {  // the other one gets there by a detour, in steps
    const auto pts = line({0, 0, -60.0 + 3 * f}, {0, 0, 60.0 - 4 * f}, 9, -2.0 * f);
    wandering.set_line(pts.data(), 9);
    wandering.set_activation(0.05 * f);
    wandering.step(1.0 / 24);
  }
  wandering.set_line(target.data(), 9);
  wandering.set_activation(0.3);
  wandering.step(1.0 / 24);
  direct.set_line(target.data(), 9);
  direct.set_activation(0.3);
  direct.step(1.0 / 24);
  EXPECT_EQ(max_diff(direct.positions(), wandering.positions(), 3 * direct.node_count()), 0.0);  // bit for bit
  EXPECT_GT(direct.last_iterations(), 0);
}

TEST(MuscleFrame, AStateReplaysBitForBit) {
  MuscleParams p = thick_params(SolveMode::Dynamic);
  p.jiggle = 0.5;
  Muscle m = make(p);
  std::vector<double> saved(m.state_size()), after(3 * m.node_count());
  const auto at = [](int f) {
    const Eigen::Matrix3d R = Eigen::AngleAxisd(0.1 * f, Eigen::Vector3d::UnitY()).toRotationMatrix();
    return moved(line({0, 0, -60.0 + f}, {0, 0, 60.0 - f}), R, Eigen::Vector3d(10.0 * f * f, 0, 0), 1.0);
  };
  for (int f = 0; f < 20; ++f) {
    const auto pts = at(f);
    m.set_line(pts.data(), 9);
    m.step(1.0 / 24);
    if (f == 9) m.get_state(saved.data());
  }
  std::copy(m.positions(), m.positions() + after.size(), after.begin());
  m.set_state(saved.data());
  for (int f = 10; f < 20; ++f) {
    const auto pts = at(f);
    m.set_line(pts.data(), 9);
    m.step(1.0 / 24);
  }
  EXPECT_EQ(max_diff(m.positions(), after.data(), static_cast<int>(after.size())), 0.0);
  std::vector<double> bad(m.state_size(), std::nan(""));
  EXPECT_THROW(m.set_state(bad.data()), ValidationError);
}

TEST(MuscleFrame, JiggleSwingsWithTheRigsAccelerationAndDiesAway) {
  MuscleParams p = thick_params(SolveMode::Dynamic);
  p.jiggle = 1.0;
  Muscle m = make(p), calm = make(thick_params(SolveMode::Dynamic));
  double during = 0, after = 0;
  for (int f = 0; f < 72; ++f) {
    // The line travels 1 m along x in half a second, starting and stopping at once.
    const double x = 1000.0 * std::clamp((f - 6) / 12.0, 0.0, 1.0);
    const auto pts = moved(line({0, 0, -60}, {0, 0, 60}), Eigen::Matrix3d::Identity(), {x, 0, 0}, 1.0);
    for (Muscle* mu : {&m, &calm}) {
      mu->set_line(pts.data(), 9);
      mu->step(1.0 / 24);
    }
    const double d = max_diff(m.local_positions(), calm.local_positions(), 3 * m.node_count());
    if (f < 24) during = std::max(during, d);       // moving (it stops at frame 18)
    if (f >= 42) after = std::max(after, d);        // a second after it stopped
  }
  EXPECT_GT(during, 1.0);   // it swung
  EXPECT_LT(after, 0.1);    // and a second later it is back on its line (within 0.1 mm)
  EXPECT_LT(max_diff(calm.local_positions(), calm.shape_goals(), 3 * calm.node_count()), 1.0);  // no jiggle: no swing
}

TEST(MuscleFrame, BadLinesAndAbsurdNewParametersAreNamed) {
  Muscle m = make(thick_params(SolveMode::Dynamic));
  const double one[3] = {0, 0, 0};
  EXPECT_THROW(m.set_line(one, 1), ValidationError);
  const auto pts = line({0, 0, -60}, {0, 0, 60});
  EXPECT_THROW(m.set_line(pts.data(), 9, 2.0 * Eigen::Matrix3d::Identity()), ValidationError);
  EXPECT_THROW(m.set_line(pts.data(), 9, Eigen::Matrix3d::Identity(), -1.0), ValidationError);
  MuscleParams p = thick_params(SolveMode::Dynamic);
  p.jiggle = 2;
  try {
    p.validate("muscle 'x'");
    FAIL();
  } catch (const ValidationError& e) {
    EXPECT_NE(std::string(e.what()).find("JIGGLE = 2 is out of range"), std::string::npos);
  }
  // Quasi-static with nothing to hold the nodes: refused with the remedy.
  MuscleParams loose = thick_params(SolveMode::QuasiStatic);
  loose.shape_stiffness = loose.elasticity_v = loose.curvature_v = loose.fiber_stiffness = 0;
  Muscle l = make(loose);
  l.set_line(pts.data(), 9);
  EXPECT_THROW(l.step(0.04), ValidationError);
}

TEST(MuscleFrame, NewKeysRoundTripThroughMms) {
  MuscleParams p = thick_params(SolveMode::QuasiStatic);
  p.mesh_file = "m.obj";
  p.jiggle = 0.25;
  const MuscleParams q = io::parse_mms(io::write_mms(p), "p.mms");
  EXPECT_EQ(q.mode, SolveMode::QuasiStatic);
  EXPECT_DOUBLE_EQ(q.shape_stiffness, 50);
  EXPECT_DOUBLE_EQ(q.jiggle, 0.25);
  EXPECT_NE(io::write_mms(p).find("MODE = quasi-static"), std::string::npos);
  EXPECT_THROW(io::parse_mms(".IV FILE NAME = m.obj\nMODE = sleepy\n", "bad.mms"), ParseError);
}
