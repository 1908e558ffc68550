// The skin layer on small, known shapes: contours of analytic primitives, the interpolation rule,
// and the whole skin of a stick figure covered by metaballs (closed, outward, free of
// self-intersections as its elbow and knee bend, its groups keeping a bent arm's halves apart).
#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "musclerig/core/errors.h"
#include "musclerig/core/thread_pool.h"
#include "musclerig/mesh/checks.h"
#include "musclerig/skin/groups.h"
#include "musclerig/skin/layout.h"
#include "musclerig/skin/params.h"
#include "musclerig/skin/primitive.h"
#include "musclerig/skin/skin.h"

using namespace musclerig;
using namespace musclerig::skin;
using Eigen::Matrix3d;
using Eigen::Vector3d;

namespace {

GroupMask G(std::initializer_list<const char*> names) {
  GroupMask m = 0;
  for (const char* n : names) m |= group_bit(group_index(n));
  return m;
}

// ---- a stick figure: one frame per landmark, mm, x right, y forward, z up ------------------------

struct Figure {
  std::vector<std::string> names;
  std::map<std::string, Vector3d> rest;
  int index(const std::string& n) const { return static_cast<int>(std::find(names.begin(), names.end(), n) - names.begin()); }

  Figure() {
    const std::pair<const char*, Vector3d> p[] = {
        {"pelvis", {0, 0, 990}},      {"vl3", {0, -5, 1150}},       {"vt4", {0, -15, 1250}},
        {"vt6", {0, -20, 1460}},      {"vc7", {0, -15, 1520}},      {"vc8", {0, -10, 1565}},
        {"head_top", {0, 0, 1750}},   {"r_shoulder", {160, 0, 1390}}, {"r_elbow", {240, 5, 1120}},
        {"r_wrist", {270, -5, 880}},  {"r_hand", {275, -5, 700}},   {"r_hip", {75, 0, 890}},
        {"r_knee", {80, -10, 480}},   {"r_ankle", {80, -20, 80}},   {"r_toe", {80, 180, 10}}};
    for (const auto& [n, v] : p) {
      names.push_back(n);
      rest[n] = v;
      if (n[0] == 'r' && n[1] == '_') {
        const std::string l = std::string("l_") + (n + 2);
        names.push_back(l);
        rest[l] = Vector3d(-v.x(), v.y(), v.z());
      }
    }
  }

  // Frames at a pose: the elbows and knees bent by rotating the landmarks below them (x axis).
  void frames(double elbow, double knee, std::vector<double>& O, std::vector<double>& R) const {
    std::map<std::string, Vector3d> pos = rest;
    std::map<std::string, Matrix3d> rot;
    for (const auto& n : names) rot[n] = Matrix3d::Identity();
    for (const char* s : {"r_", "l_"}) {
      const std::string side = s;
      const Matrix3d E = Eigen::AngleAxisd(-elbow, Vector3d::UnitX()).toRotationMatrix();
      for (const char* k : {"wrist", "hand"}) {
        pos[side + k] = pos[side + "elbow"] + E * (pos[side + k] - pos[side + "elbow"]);
        rot[side + k] = E;
      }
      rot[side + "elbow"] = E;
      const Matrix3d K = Eigen::AngleAxisd(knee, Vector3d::UnitX()).toRotationMatrix();
      for (const char* k : {"ankle", "toe"}) {
        pos[side + k] = pos[side + "knee"] + K * (pos[side + k] - pos[side + "knee"]);
        rot[side + k] = K;
      }
      rot[side + "knee"] = K;
    }
    O.clear();
    R.clear();
    for (const auto& n : names) {
      for (int k = 0; k < 3; ++k) O.push_back(pos[n][k]);
      for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) R.push_back(rot[n](r, c));
    }
  }

  RigPoint at(const std::string& n) const { return {index(n), Vector3d::Zero()}; }

  SkinRig rig(bool separate_arm_groups = true) const {
    SkinRig r;
    for (const char* n : {"pelvis", "vl3", "vt4", "vt6", "vc7", "vc8"}) r.spine.push_back(at(n));
    r.spine_groups = {G({"lower_torso"}), G({"lower_torso"}), G({"upper_torso"}), G({"upper_torso"}), G({"upper_torso"})};
    r.crotch_groups = G({"hip", "right_upper_leg", "left_upper_leg"});
    r.head_groups = G({"upper_torso"});
    r.head_top = at("head_top");
    for (int s = 0; s < 2; ++s) {
      const std::string p = s == 0 ? "r_" : "l_", side = s == 0 ? "right_" : "left_";
      auto& a = r.arms[s];
      a.shoulder = at(p + "shoulder");
      a.elbow = at(p + "elbow");
      a.wrist = at(p + "wrist");
      a.hand_tip = at(p + "hand");
      a.upper = group_bit(group_index(side + "upper_arm"));
      a.lower = group_bit(group_index(side + "lower_arm"));
      if (!separate_arm_groups) a.upper = a.lower = a.upper | a.lower;  // as if groups did not exist
      a.shoulder_groups = group_bit(group_index(side + "shoulder"));
      auto& l = r.legs[s];
      l.hip = at(p + "hip");
      l.knee = at(p + "knee");
      l.ankle = at(p + "ankle");
      l.toe_tip = at(p + "toe");
      l.upper = group_bit(group_index(side + "upper_leg"));
      l.lower = group_bit(group_index(side + "lower_leg"));
      l.foot = group_bit(group_index(side + "ankle"));
    }
    return r;
  }

  Primitive prim(const std::string& name, const std::string& frame, const Vector3d& centre, const Vector3d& axes,
                 GroupMask groups, const Eigen::Quaterniond& q = Eigen::Quaterniond::Identity()) const {
    Primitive p;
    p.name = name;
    p.kind = PrimitiveKind::Metaball;
    p.groups = groups;
    p.frame = index(frame);
    p.shape.centre = centre - rest.at(frame);
    p.shape.rotation = q;
    p.shape.axes = axes;
    return p;
  }

  Primitive link(const std::string& name, const std::string& a, const std::string& b, double r1, double r2,
                 GroupMask groups, double pad) const {
    const Vector3d A = rest.at(a), B = rest.at(b);
    return prim(name, a, 0.5 * (A + B), {r1, r2, 0.5 * (B - A).norm() + pad}, groups,
                Eigen::Quaterniond::FromTwoVectors(Vector3d::UnitZ(), B - A));
  }

  std::vector<Primitive> body() const {
    std::vector<Primitive> v = {
        prim("hip", "pelvis", {0, -15, 945}, {160, 105, 110}, G({"hip"})),
        prim("abdomen", "vl3", {0, 0, 1120}, {140, 100, 140}, G({"lower_torso"})),
        prim("chest", "vt4", {0, 0, 1330}, {160, 110, 170}, G({"upper_torso"})),
        prim("neck", "vc7", {0, -10, 1545}, {50, 50, 70}, G({"upper_torso"})),
        prim("head", "vc8", {0, 10, 1665}, {80, 95, 105}, G({"upper_torso"}))};
    for (int s = 0; s < 2; ++s) {
      const std::string p = s == 0 ? "r_" : "l_", side = s == 0 ? "right_" : "left_";
      const double sx = s == 0 ? 1 : -1;
      const auto g = [&](const char* n) { return group_bit(group_index(side + n)); };
      v.push_back(prim(p + "deltoid", p + "shoulder", {sx * 165, 0, 1380}, {55, 60, 65}, g("shoulder")));
      v.push_back(link(p + "upperarm", p + "shoulder", p + "elbow", 45, 48, g("upper_arm"), 10));
      v.push_back(link(p + "forearm", p + "elbow", p + "wrist", 38, 40, g("lower_arm"), 5));
      v.push_back(link(p + "hand", p + "wrist", p + "hand", 22, 45, g("lower_arm"), 0));
      v.push_back(link(p + "thigh", p + "hip", p + "knee", 75, 78, g("upper_leg"), 20));
      v.push_back(link(p + "shank", p + "knee", p + "ankle", 52, 55, g("lower_leg"), 10));
      v.push_back(link(p + "foot", p + "ankle", p + "toe", 40, 30, group_bit(group_index(side + "ankle")), 40));
    }
    return v;
  }
};

struct Built {
  SkinLayout layout;
  std::unique_ptr<Skin> skin;
};

Built build(const Figure& f, bool separate_arm_groups = true, SkinParams params = SkinParams()) {
  std::vector<double> O, R;
  f.frames(0, 0, O, R);
  const FrameSet rest{O.data(), R.data(), static_cast<int>(f.names.size())};
  Built b;
  b.layout = build_layout(f.rig(separate_arm_groups), rest, params);
  b.skin = std::make_unique<Skin>("figure", b.layout, f.body());
  b.skin->validate(rest.count);
  return b;
}

const std::vector<double>& pose(Skin& s, const Figure& f, double elbow, double knee, ThreadPool& pool) {
  std::vector<double> O, R;
  f.frames(elbow, knee, O, R);
  const FrameSet fs{O.data(), R.data(), static_cast<int>(f.names.size())};
  s.evaluate(fs, nullptr, {}, pool);
  return s.vertices();
}

double volume(const std::vector<double>& V, const std::vector<int>& F) {
  double v = 0;
  for (size_t f = 0; f < F.size(); f += 3) {
    const Vector3d a(&V[3 * F[f]]), b(&V[3 * F[f + 1]]), c(&V[3 * F[f + 2]]);
    v += a.dot(b.cross(c)) / 6.0;
  }
  return v;
}

// The generalized winding number of the mesh about p: about 1 inside a closed surface, 0 outside.
double winding(const std::vector<double>& V, const std::vector<int>& F, const Vector3d& p) {
  double w = 0;
  for (size_t f = 0; f < F.size(); f += 3) {
    const Vector3d a = Vector3d(&V[3 * F[f]]) - p, b = Vector3d(&V[3 * F[f + 1]]) - p, c = Vector3d(&V[3 * F[f + 2]]) - p;
    const double la = a.norm(), lb = b.norm(), lc = c.norm();
    w += 2 * std::atan2(a.dot(b.cross(c)), la * lb * lc + a.dot(b) * lc + b.dot(c) * la + c.dot(a) * lb);
  }
  return w / (4 * M_PI);
}

}  // namespace

// ---- groups, settings, primitives ---------------------------------------------------------------

TEST(SkinGroups, NamesAndTheModelFilesSpellings) {
  ASSERT_EQ(group_names().size(), 16u);
  EXPECT_EQ(group_names()[0], "root");
  EXPECT_EQ(group_index("right_upper_arm"), kRightUpperArm);
  EXPECT_EQ(group_index("r_arm_upper"), kRightUpperArm);  // Figure 5.10
  EXPECT_EQ(group_index("L_ARM_UPPER"), kLeftUpperArm);
  EXPECT_EQ(group_index("left_ankle"), kLeftAnkle);       // Figure 5.9
  EXPECT_EQ(group_index("l_shoulder"), kLeftShoulder);
  EXPECT_EQ(group_index("elbow"), -1);
  EXPECT_EQ(describe_groups(G({"hip", "upper_torso"})), "upper_torso, hip");
}

TEST(SkinParams, OutOfRangeNamedByItsKey) {
  SkinParams p;
  p.rays = 2;
  try {
    p.validate("skin 'Body'");
    FAIL();
  } catch (const ValidationError& e) {
    EXPECT_NE(std::string(e.what()).find("skin 'Body': rays = 2 is out of range (6 to 128)"), std::string::npos) << e.what();
  }
  EXPECT_GE(find_skin_param("torso_sections"), 0);
  EXPECT_EQ(find_skin_param("no such"), -1);
}

TEST(Primitive, InterpolationHitsTheThreeStatesAndIsSmoothAtTheDefault) {
  Primitive p;
  p.name = "biceps fat";
  p.groups = G({"right_upper_arm"});
  p.deformable = true;
  p.angle_min = 0.0;
  p.angle_default = 0.5;
  p.angle_max = 2.0;
  p.at_min.axes = {30, 30, 80};
  p.shape.axes = {32, 31, 76};
  p.at_max.axes = {45, 40, 60};
  p.at_min.centre = {0, 0, 0};
  p.shape.centre = {1, 0, 2};
  p.at_max.centre = {5, 0, 10};
  p.at_max.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(0.6, Vector3d::UnitX()));
  for (const auto& [a, want] : {std::pair{0.0, &p.at_min}, std::pair{0.5, &p.shape}, std::pair{2.0, &p.at_max}}) {
    const EllipsoidShape s = shape_at(p, a);
    EXPECT_LT((s.axes - want->axes).norm(), 1e-12) << a;
    EXPECT_LT((s.centre - want->centre).norm(), 1e-12) << a;
    EXPECT_LT(s.rotation.angularDistance(want->rotation), 1e-9) << a;
  }
  // C1 at the default: one-sided slopes agree.
  const double h = 1e-6;
  for (int k = 0; k < 3; ++k) {
    const double left = (shape_at(p, 0.5).axes[k] - shape_at(p, 0.5 - h).axes[k]) / h;
    const double right = (shape_at(p, 0.5 + h).axes[k] - shape_at(p, 0.5).axes[k]) / h;
    EXPECT_NEAR(left, right, 1e-3) << k;
  }
  // Monotone where the states are, and held outside [min, max].
  double last = 0;
  for (double a = 0; a <= 2.0; a += 0.01) {
    const double c = shape_at(p, a).centre.z();
    EXPECT_GE(c, last - 1e-12);
    last = c;
  }
  EXPECT_LT((shape_at(p, -1).axes - p.at_min.axes).norm(), 1e-12);
  EXPECT_LT((shape_at(p, 9).axes - p.at_max.axes).norm(), 1e-12);
}

TEST(Primitive, BadOnesAreRefusedByName) {
  Primitive p;
  p.name = "belly";
  EXPECT_THROW(p.validate(0.6), ValidationError);  // no group
  p.groups = G({"lower_torso"});
  p.shape.axes = {10, -1, 10};
  try {
    p.validate(0.6);
    FAIL();
  } catch (const ValidationError& e) {
    EXPECT_NE(std::string(e.what()).find("metaball 'belly': its default semi-axes must be positive"), std::string::npos);
  }
  p.shape.axes = {10, 10, 10};
  p.stiffness = 0.5;
  EXPECT_THROW(p.validate(0.6), ValidationError);
}

TEST(Primitive, AnEllipsoidsContourIsItsAnalyticCrossSection) {
  // On a frame moved, turned and scaled by 1.5; the ellipsoid turned in it.
  Primitive p;
  p.name = "e";
  p.kind = PrimitiveKind::Ellipsoid;
  p.groups = G({"hip"});
  p.frame = 0;
  p.shape.centre = {10, -5, 20};
  p.shape.axes = {30, 50, 80};
  p.shape.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(0.7, Vector3d(1, 2, 3).normalized()));
  const Matrix3d Q = Eigen::AngleAxisd(-0.4, Vector3d(0, 1, 1).normalized()).toRotationMatrix();
  const Matrix3d F = 1.5 * Q;
  double rot[9], origin[3] = {100, 200, 300};
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) rot[3 * r + c] = F(r, c);
  const PlacedPrimitive e = place(p, p.shape, origin, rot, 0.6);
  const Vector3d centre = Vector3d(origin[0], origin[1], origin[2]) + F * p.shape.centre;
  const Matrix3d axes = Q * p.shape.rotation.toRotationMatrix();
  const Vector3d o = centre + Vector3d(5, -3, 8);
  for (int j = 0; j < 64; ++j) {  // a star of rays in one plane, as a contour casts them
    const double th = 2 * M_PI * j / 64;
    const Vector3d d = std::cos(th) * Vector3d(1, 0, 0) + std::sin(th) * Vector3d(0, 0.6, 0.8);
    double t;
    ASSERT_TRUE(ellipsoid_exit(e, o, d, 1e4, t));
    const Vector3d q = axes.transpose() * (o + t * d - centre);
    const Vector3d s = 1.5 * p.shape.axes;
    EXPECT_NEAR((q.cwiseQuotient(s)).squaredNorm(), 1.0, 1e-12) << j;
  }
}

TEST(Primitive, AMetaballPairsContourIsTheIsosurfaceFoundByBisection) {
  Primitive a, b;
  a.name = "a";
  b.name = "b";
  a.groups = b.groups = G({"hip"});
  a.frame = b.frame = 0;
  a.shape.centre = {0, 0, 0};
  a.shape.axes = {40, 30, 60};
  b.shape.centre = {55, 10, 20};
  b.shape.axes = {35, 35, 50};
  b.shape.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(0.5, Vector3d::UnitZ()));
  b.stiffness = 3.0;
  const double T = 0.6, origin[3] = {0, 0, 0}, rot[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
  const PlacedPrimitive pa = place(a, a.shape, origin, rot, T), pb = place(b, b.shape, origin, rot, T);
  const PlacedPrimitive* balls[2] = {&pa, &pb};
  // Alone, a metaball's surface is its given ellipsoid.
  double t;
  ASSERT_TRUE(metaball_exit(balls, 1, T, Vector3d::Zero(), Vector3d(0, 0, -1), 500, t));
  EXPECT_NEAR(t, 60.0, 1e-3);
  // The pair: against an independent search (fine march from far out, then bisection).
  const auto reference = [&](const Vector3d& o, const Vector3d& d) {
    double prev = 400;
    for (double s = 400; s > 0; s -= 0.01) {
      if (metaball_density(balls, 2, o + s * d) >= T) {
        double in = s, out = prev;
        for (int i = 0; i < 100; ++i) {
          const double m = 0.5 * (in + out);
          (metaball_density(balls, 2, o + m * d) >= T ? in : out) = m;
        }
        return 0.5 * (in + out);
      }
      prev = s;
    }
    return -1.0;
  };
  const Vector3d o(25, 5, 8);
  for (int j = 0; j < 48; ++j) {
    const double th = 2 * M_PI * j / 48;
    const Vector3d d(std::cos(th), std::sin(th) * 0.8, std::sin(th) * 0.6);
    const double want = reference(o, d.normalized());
    ASSERT_GT(want, 0) << j;
    ASSERT_TRUE(metaball_exit(balls, 2, T, o, d.normalized(), 400, t)) << j;
    EXPECT_NEAR(t, want, 1e-3) << j;
  }
}

// ---- the whole skin -----------------------------------------------------------------------------

TEST(Skin, ClosedOutwardAndFreeOfSelfIntersectionsAsTheElbowsAndKneesBend) {
  const Figure f;
  Built b = build(f);
  const std::vector<int>& F = b.layout.faces;
  const mesh::EdgeReport r = mesh::edge_report(F.data(), static_cast<int>(F.size() / 3));
  EXPECT_TRUE(r.closed()) << r.boundary << " boundary, " << r.non_manifold << " non-manifold, " << r.inconsistent
                          << " inconsistent edges, " << r.degenerate_faces << " degenerate faces";
  ThreadPool pool(2);
  for (const auto& [elbow, knee] : {std::pair{0.0, 0.0}, std::pair{2.6, 0.0}, std::pair{0.0, 2.3}, std::pair{1.3, 1.2}}) {
    const std::vector<double>& V = pose(*b.skin, f, elbow, knee, pool);
    EXPECT_TRUE(b.skin->misses().empty()) << b.skin->miss_report();
    EXPECT_GT(volume(V, F), 3e7) << elbow << " " << knee;  // tens of litres, outward
    const auto cuts = mesh::self_intersections(V.data(), b.layout.vertex_count, F.data(), static_cast<int>(F.size() / 3));
    EXPECT_TRUE(cuts.empty()) << cuts.size() << " pairs of faces cut each other at elbow " << elbow << ", knee " << knee;
  }
}

TEST(Skin, GroupsKeepABentArmsHalvesApart) {
  const Figure f;
  ThreadPool pool(2);
  // Elbow fully bent: a point in the bend, midway between the upper arm's and the forearm's
  // middles, stays outside the skin (no contour bridges the bend).
  {
    std::vector<double> O, R;
    f.frames(2.0, 0, O, R);
    const Vector3d S(&O[3 * f.index("r_shoulder")]), E(&O[3 * f.index("r_elbow")]), W(&O[3 * f.index("r_wrist")]);
    const Vector3d gap = 0.5 * (0.5 * (S + E) + 0.5 * (E + W));
    Built b = build(f);
    const double w = winding(pose(*b.skin, f, 2.0, 0, pool), b.layout.faces, gap);
    EXPECT_LT(std::abs(w), 0.05) << "the bend is covered: winding " << w;
  }
  // A contour samples its own groups only: a forearm blob pressed against the biceps (as the
  // forearm's flexors are at full flexion) leaves the upper arm's skin exactly where it was; with
  // one group for the whole arm the upper arm's contours wrap it.
  const auto upper_arm_vertices = [&](bool separate, bool blob) {
    std::vector<double> O, R;
    f.frames(0, 0, O, R);
    const FrameSet rest{O.data(), R.data(), static_cast<int>(f.names.size())};
    const SkinLayout L = build_layout(f.rig(separate), rest, SkinParams());
    std::vector<Primitive> prims = f.body();
    if (blob)
      prims.push_back(f.prim("flexors", "r_elbow", {265, 40, 1250}, {30, 30, 40}, G({"right_lower_arm"})));
    Skin s("Body", L, prims);
    s.evaluate(rest, nullptr, {}, pool);
    // The right arm's vertices on its upper arm: tube 1, rows above the elbow.
    std::vector<double> out;
    const Tube& arm = L.tubes[1];
    for (int i = 1; i < arm.tess_rows / 3; ++i)
      for (int j = 0; j < arm.tess_cols; ++j) {
        const int v = arm.vertex[i * arm.tess_cols + j];
        out.insert(out.end(), &s.vertices()[3 * v], &s.vertices()[3 * v] + 3);
      }
    return out;
  };
  EXPECT_EQ(upper_arm_vertices(true, false), upper_arm_vertices(true, true));
  const std::vector<double> a = upper_arm_vertices(false, false), b = upper_arm_vertices(false, true);
  double moved = 0;
  for (size_t i = 0; i < a.size(); ++i) moved = std::max(moved, std::abs(a[i] - b[i]));
  EXPECT_GT(moved, 5.0) << "without groups the blob should push the upper arm's skin out";
}

TEST(Skin, AFrameIsAFunctionOfItsPoseOnlyWhateverTheThreads) {
  const Figure f;
  Built b = build(f);
  ThreadPool one(1), two(2);
  const std::vector<double> a = pose(*b.skin, f, 1.0, 0.5, one);
  pose(*b.skin, f, 2.0, 1.5, two);  // another frame between
  const std::vector<double> c = pose(*b.skin, f, 1.0, 0.5, two);
  EXPECT_EQ(a, c);
}

TEST(Skin, AGroupWithNothingInItAndRaysThatHitNothingAreSaid) {
  const Figure f;
  std::vector<double> O, R;
  f.frames(0, 0, O, R);
  const FrameSet rest{O.data(), R.data(), static_cast<int>(f.names.size())};
  const SkinLayout L = build_layout(f.rig(), rest, SkinParams());
  std::vector<Primitive> prims = f.body();
  prims.erase(std::remove_if(prims.begin(), prims.end(), [](const Primitive& p) { return p.name == "l_forearm" || p.name == "l_hand"; }),
              prims.end());
  Skin s("Body", L, prims);
  try {
    s.validate(rest.count);
    FAIL() << "an empty group passed";
  } catch (const ValidationError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("skin 'Body': the left arm's contour"), std::string::npos) << m;
    EXPECT_NE(m.find("left_lower_arm"), std::string::npos) << m;
    EXPECT_NE(m.find("nothing in them"), std::string::npos) << m;
  }
  // Evaluated anyway (the add-on stops it; here to see the report): those rays hit nothing.
  ThreadPool pool(1);
  s.evaluate(rest, nullptr, {}, pool);
  EXPECT_FALSE(s.misses().empty());
  EXPECT_NE(s.miss_report().find("left arm: "), std::string::npos) << s.miss_report();
  EXPECT_NE(s.miss_report().find("(groups left_lower_arm) hit nothing"), std::string::npos) << s.miss_report();
  // A primitive on a frame that is not there.
  prims = f.body();
  prims[0].frame = 999;
  Skin t("Body", L, prims);
  EXPECT_THROW(t.validate(rest.count), ValidationError);
}
