// The skin (skin/layout.h, skin/skin.h): the layout built from a rig's landmarks at rest and the
// frame step, on the stick figure of native/tests/skin/test_skin.cpp with everything the bytes
// say changed: landmarks moved (a little, or anywhere), their frames turned and scaled, the
// settings (mostly in range, sometimes not), the primitives' kinds, shapes, groups, frames and
// deformable states, rigid and deforming triangle sources, and two posed frames evaluated.
// Expected ends: a skin, or a ValidationError naming the landmark, setting or primitive.
#include <fuzzer/FuzzedDataProvider.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <map>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "../fuzz_common.h"
#include "musclerig/core/thread_pool.h"
#include "musclerig/mesh/trimesh.h"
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

struct Bytes {
  FuzzedDataProvider& in;
  double real(double scale) {
    switch (in.ConsumeIntegralInRange<int>(0, 31)) {  // no bytes left: 0, a small number
      case 28: return std::numeric_limits<double>::quiet_NaN();
      case 29: return in.ConsumeBool() ? INFINITY : -INFINITY;
      case 30: return in.ConsumeFloatingPoint<double>();
      case 31: return 0.0;
      default: return scale * (in.ConsumeIntegral<int8_t>() / 128.0);
    }
  }
  bool rarely() { return in.ConsumeIntegralInRange<int>(0, 15) == 15; }
};

struct Figure {
  std::vector<std::string> names;
  std::vector<Vector3d> rest;
  int index(const std::string& n) const { return static_cast<int>(std::find(names.begin(), names.end(), n) - names.begin()); }
  const Vector3d& at(const std::string& n) const { return rest[index(n)]; }
  Figure() {
    const std::pair<const char*, Vector3d> p[] = {
        {"pelvis", {0, 0, 990}},      {"vl3", {0, -5, 1150}},       {"vt4", {0, -15, 1250}},
        {"vt6", {0, -20, 1460}},      {"vc7", {0, -15, 1520}},      {"vc8", {0, -10, 1565}},
        {"head_top", {0, 0, 1750}},   {"r_shoulder", {160, 0, 1390}}, {"r_elbow", {240, 5, 1120}},
        {"r_wrist", {270, -5, 880}},  {"r_hand", {275, -5, 700}},   {"r_hip", {75, 0, 890}},
        {"r_knee", {80, -10, 480}},   {"r_ankle", {80, -20, 80}},   {"r_toe", {80, 180, 10}}};
    for (const auto& [n, v] : p) {
      names.push_back(n);
      rest.push_back(v);
      if (n[0] == 'r' && n[1] == '_') {
        names.push_back(std::string("l_") + (n + 2));
        rest.push_back(Vector3d(-v.x(), v.y(), v.z()));
      }
    }
  }
  RigPoint point(const std::string& n, Bytes& b) const {
    RigPoint p{index(n), Vector3d::Zero()};
    if (b.rarely()) p.local = Vector3d(b.real(50), b.real(50), b.real(50));
    if (b.rarely()) p.frame = b.in.ConsumeIntegralInRange<int>(-1, static_cast<int>(names.size()));
    return p;
  }
  SkinRig rig(Bytes& b) const {
    SkinRig r;
    const int spine = b.rarely() ? b.in.ConsumeIntegralInRange<int>(0, 6) : 6;
    const char* sp[] = {"pelvis", "vl3", "vt4", "vt6", "vc7", "vc8"};
    for (int k = 0; k < spine; ++k) r.spine.push_back(point(sp[k], b));
    const GroupMask sg[] = {G({"lower_torso"}), G({"lower_torso"}), G({"upper_torso"}), G({"upper_torso"}), G({"upper_torso"})};
    for (int k = 0; k + 1 < spine; ++k) r.spine_groups.push_back(b.rarely() ? b.in.ConsumeIntegral<GroupMask>() : sg[k]);
    if (b.rarely()) r.spine_groups.resize(b.in.ConsumeIntegralInRange<int>(0, 6));
    r.crotch_groups = b.rarely() ? b.in.ConsumeIntegral<GroupMask>() : G({"hip", "right_upper_leg", "left_upper_leg"});
    r.head_groups = b.rarely() ? b.in.ConsumeIntegral<GroupMask>() : G({"upper_torso"});
    r.head_top = point("head_top", b);
    for (int s = 0; s < 2; ++s) {
      const std::string p = s == 0 ? "r_" : "l_", side = s == 0 ? "right_" : "left_";
      const auto g = [&](const char* n) { return b.rarely() ? b.in.ConsumeIntegral<GroupMask>() : group_bit(group_index(side + n)); };
      auto& a = r.arms[s];
      a.shoulder = point(p + "shoulder", b);
      a.elbow = point(p + "elbow", b);
      a.wrist = point(p + "wrist", b);
      a.hand_tip = point(p + "hand", b);
      a.upper = g("upper_arm");
      a.lower = g("lower_arm");
      a.shoulder_groups = g("shoulder");
      auto& l = r.legs[s];
      l.hip = point(p + "hip", b);
      l.knee = point(p + "knee", b);
      l.ankle = point(p + "ankle", b);
      l.toe_tip = point(p + "toe", b);
      l.upper = g("upper_leg");
      l.lower = g("lower_leg");
      l.foot = g("ankle");
    }
    return r;
  }
  Primitive prim(const std::string& name, const std::string& frame, const Vector3d& centre, const Vector3d& axes,
                 GroupMask groups, const Eigen::Quaterniond& q = Eigen::Quaterniond::Identity()) const {
    Primitive p;
    p.name = name;
    p.groups = groups;
    p.frame = index(frame);
    p.shape.centre = centre - at(frame);
    p.shape.rotation = q;
    p.shape.axes = axes;
    return p;
  }
  Primitive link(const std::string& name, const std::string& a, const std::string& b, double r1, double r2,
                 GroupMask groups, double pad) const {
    const Vector3d A = at(a), B = at(b);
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
      v.push_back(link(p + "foot", p + "ankle", p + "toe", 40, 30, g("ankle"), 40));
    }
    return v;
  }
};

// Frames: each landmark's origin and a rotation (uniform scale allowed), from the bytes.
void frames(const Figure& f, Bytes& b, double bend, std::vector<double>& O, std::vector<double>& R) {
  O.clear();
  R.clear();
  const double scale = b.rarely() ? b.real(4) : 1.0;
  for (size_t i = 0; i < f.names.size(); ++i) {
    Vector3d p = f.rest[i];
    Matrix3d M = Matrix3d::Identity();
    if (b.in.ConsumeIntegralInRange<int>(0, 3) == 3) {
      const Vector3d axis(b.real(1), b.real(1), b.real(1));
      const double n = axis.norm();
      if (n > 0 && std::isfinite(n)) M = Eigen::AngleAxisd(bend * n, axis / n).toRotationMatrix();
      p += Vector3d(b.real(40), b.real(40), b.real(40));
    }
    M *= scale;
    for (int k = 0; k < 3; ++k) O.push_back(p[k]);
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) R.push_back(M(r, c));
  }
}

SkinParams params(Bytes& b) {
  SkinParams p;
  p.rays = b.in.ConsumeIntegralInRange<int>(6, 12);
  p.sections = b.in.ConsumeIntegralInRange<int>(3, 5);
  p.torso_sections = b.in.ConsumeIntegralInRange<int>(16, 26);  // above the head's dome rows + 4
  p.transitions = b.in.ConsumeIntegralInRange<int>(1, 3);
  p.tessellation = b.in.ConsumeIntegralInRange<int>(1, 2);
  p.smoothing = b.in.ConsumeIntegralInRange<int>(0, 4);
  if (b.rarely()) p.ray_length = b.real(2000);
  if (b.rarely()) p.threshold = b.real(3);
  if (b.rarely()) p.joint_zone = b.real(1);
  if (b.rarely()) {  // any one setting, anything: out of range must be refused by name
    const int i = b.in.ConsumeIntegralInRange<int>(0, static_cast<int>(skin_param_table().size()) - 1);
    double v = b.real(300);
    // set_skin_param casts an Int setting's value to int: NaN or a huge value there is undefined
    // (finding skin-1, /tmp/fuzz_findings at the time); kept to what an int holds until it is checked.
    if (skin_param_table()[i].kind == SkinParamKind::Int && !(std::fabs(v) < 1e9)) v = 1e9;
    set_skin_param(p, i, v);
  }
  return p;
}

void vary(Primitive& p, Bytes& b, int frames) {
  if (b.rarely()) p.kind = b.in.ConsumeBool() ? PrimitiveKind::Ellipsoid : PrimitiveKind::Metaball;
  if (b.rarely()) p.shape.axes = p.shape.axes.cwiseProduct(Vector3d(b.real(2), b.real(2), b.real(2)));
  if (b.rarely()) p.shape.centre += Vector3d(b.real(100), b.real(100), b.real(100));
  if (b.rarely()) p.shape.rotation = Eigen::Quaterniond(b.real(1), b.real(1), b.real(1), b.real(1));  // maybe not unit
  if (b.rarely()) p.groups = b.in.ConsumeIntegral<GroupMask>();
  if (b.rarely()) p.frame = b.in.ConsumeIntegralInRange<int>(-1, frames);
  if (b.rarely()) p.stiffness = b.real(4);
  if (b.rarely()) {
    p.deformable = true;
    p.at_min = p.shape;
    p.at_max = p.shape;
    p.at_min.axes *= 1.0 + b.real(0.5);
    p.at_max.axes *= 1.0 + b.real(0.5);
    p.at_max.centre += Vector3d(b.real(20), b.real(20), b.real(20));
    p.at_max.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(b.real(3), Vector3d::UnitX()));
    p.angle_min = b.real(2);
    p.angle_default = b.real(2);
    p.angle_max = b.real(2);
  }
}

// A closed ellipsoid mesh as flat arrays, maybe spoiled.
void mesh_arrays(Bytes& b, const Vector3d& centre, std::vector<double>& V, std::vector<int>& F) {
  const mesh::TriMesh m = mesh::ellipsoid(20 + b.real(15), 20 + b.real(15), 60 + b.real(40), 3 + b.in.ConsumeIntegralInRange<int>(0, 4),
                                          4 + b.in.ConsumeIntegralInRange<int>(0, 6));
  V.assign(m.V.data(), m.V.data() + m.V.size());
  for (size_t i = 0; i < V.size(); ++i) V[i] += centre[i % 3];
  F.assign(m.F.data(), m.F.data() + m.F.size());
  if (b.rarely() && !F.empty()) F[b.in.ConsumeIntegralInRange<size_t>(0, F.size() - 1)] = b.in.ConsumeIntegral<int16_t>();
  if (b.rarely() && !V.empty()) V[b.in.ConsumeIntegralInRange<size_t>(0, V.size() - 1)] = b.real(1e4);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static ThreadPool pool(1);
  static Figure base;
  FuzzedDataProvider in(data, size);
  Bytes b{in};
  return fuzz::run_expecting_errors([&] {
    Figure f = base;
    for (auto& p : f.rest)
      if (in.ConsumeIntegralInRange<int>(0, 3) == 3) p += Vector3d(b.real(60), b.real(60), b.real(60));
    const int nframes = static_cast<int>(f.names.size());
    std::vector<double> O, R;
    frames(f, b, 0.0, O, R);
    const FrameSet rest{O.data(), R.data(), nframes};
    const SkinRig rig = f.rig(b);
    SkinLayout layout = build_layout(rig, rest, params(b));
    std::vector<Primitive> prims = f.body();
    for (auto& p : prims) vary(p, b, nframes);
    if (b.rarely()) prims.resize(in.ConsumeIntegralInRange<size_t>(0, prims.size()));
    Skin skin("fuzz", std::move(layout), std::move(prims));
    std::vector<double> V, V2;
    std::vector<int> F, F2;
    if (in.ConsumeBool()) {
      mesh_arrays(b, Vector3d::Zero(), V, F);
      skin.add_rigid_source("bone", b.rarely() ? in.ConsumeIntegral<GroupMask>() : G({"right_upper_arm"}),
                            b.rarely() ? in.ConsumeIntegralInRange<int>(-1, nframes) : f.index("r_shoulder"), V.data(),
                            static_cast<int>(V.size() / 3), F.data(), static_cast<int>(F.size() / 3));
    }
    if (in.ConsumeBool()) {
      mesh_arrays(b, 0.5 * (f.at("r_hip") + f.at("r_knee")), V2, F2);
      skin.add_deforming_source("muscle", G({"right_upper_leg"}), V2.data(), static_cast<int>(V2.size() / 3), F2.data(),
                                static_cast<int>(F2.size() / 3));
    }
    skin.validate(nframes);
    std::vector<double> angles(skin.primitives().size());
    std::vector<const double*> deforming;
    for (int k = 0; k < skin.deforming_count(); ++k) deforming.push_back(V2.data());
    for (int frame = 0; frame < 2; ++frame) {
      for (double& a : angles) a = b.real(3);
      frames(f, b, frame == 0 ? 0.3 : 1.2, O, R);
      const FrameSet now{O.data(), R.data(), nframes};
      for (double& v : V2) v += b.in.ConsumeBool() ? 0.0 : b.real(5);
      skin.evaluate(now, angles.data(), deforming, pool);
      std::vector<float> out(3 * static_cast<size_t>(skin.vertex_count()));
      skin.write(out.data(), nullptr);
      skin.miss_report();
    }
  });
}
