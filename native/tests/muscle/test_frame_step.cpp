// The frame step: bone frames read as Blender hands them out, drives on them, the time rules of
// the frame cache, bakes ahead of live frames, and the bound mesh deformed into the object's space.
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include <Eigen/Geometry>

#include "musclerig/mesh/trimesh.h"
#include "musclerig/muscle/binding.h"
#include "musclerig/muscle/frame_cache.h"
#include "musclerig/muscle/resample.h"
#include "musclerig/muscle/rig.h"
#include "musclerig/muscle/system.h"

using namespace musclerig;
using namespace musclerig::muscle;

namespace {

// An armature of two bones along z (Blender units = m): bone 0 at the origin, bone 1 at z = 0.3,
// bent by `elbow` about x; pose matrices column by column, as foreach_get("matrix") gives them.
std::vector<float> pose(double elbow) {
  std::vector<float> out(32, 0.0f);
  const Eigen::Matrix4d b0 = Eigen::Matrix4d::Identity();
  Eigen::Matrix4d b1 = Eigen::Matrix4d::Identity();
  b1.topLeftCorner<3, 3>() = Eigen::AngleAxisd(elbow, Eigen::Vector3d::UnitX()).toRotationMatrix();
  b1(2, 3) = 0.3;
  for (int b = 0; b < 2; ++b)
    for (int c = 0; c < 4; ++c)
      for (int r = 0; r < 4; ++r) out[16 * b + 4 * c + r] = static_cast<float>((b ? b1 : b0)(r, c));
  return out;
}

struct Scene {
  MuscleSystem system{1};
  int handle = -1;
  int vertices = 0;
  Scene() {
    MuscleParams p;  // the add-on's defaults: quasi-static
    p.slices = 8;
    p.points = 8;
    mesh::TriMesh e = mesh::ellipsoid(15, 15, 120, 16, 24);
    for (Eigen::Index i = 0; i < e.V.rows(); ++i) e.V(i, 2) += 150.0;  // from z = 30 mm to 270 mm
    MuscleGrid g = resample(e, 8, 8, {0, 0, 30}, {0, 0, 270});
    SurfaceBinding b = bind_surface(g, e.V);
    vertices = b.vertex_count;
    MuscleDrive d;
    d.name = "m";
    ActionLine line;
    line.points = {{0, {0, 0, 30}}, {1, {0, 0, -30}}};  // on bone 0, and on bone 1 30 mm below its head
    d.lines = {line};
    d.turn_frame = 0;
    handle = system.add_driven(std::make_shared<Muscle>(g, p, "m"), d, b, 1);
  }
  FrameOutcome frame(int f, double elbow, std::vector<float>* out = nullptr, double x = 0.0) {
    RigPose rig;
    double world[16] = {1, 0, 0, x, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
    const std::vector<float> bones = pose(elbow);
    rig.add_armature("arm", world, bones.data(), 2, 1000.0);
    FrameInput in;
    const double to_object[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
    in.to_object = to_object;
    if (out) {
      out->assign(3 * vertices, 0.0f);
      in.out = out->data();
    }
    return system.evaluate(f, 0.0, 1.0 / 24, rig, {handle}, {in})[0];
  }
};

}  // namespace

TEST(FrameStep, BoneFramesCarryThePointsAndTheMuscleRidesWithTheArmature) {
  Scene s;
  std::vector<float> here, there;
  ASSERT_EQ(s.frame(1, 0.0, &here).error, "");
  ASSERT_EQ(s.frame(2, 0.0, &there, 2.0).error, "");  // the armature moved 2 m along x
  for (int i = 0; i < s.vertices; ++i) {
    EXPECT_NEAR(there[3 * i] - here[3 * i], 2000.0, 1e-3) << i;  // mm: carried exactly
    EXPECT_NEAR(there[3 * i + 2], here[3 * i + 2], 1e-3);
  }
}

TEST(FrameStep, QuasiStaticFramesAreSolvedInAnyOrderAndKeptOnce) {
  Scene s;
  std::vector<float> a, b, again;
  EXPECT_EQ(s.frame(7, 0.6, &a).decision, Decision::Static);
  EXPECT_EQ(s.frame(3, 0.2, &b).decision, Decision::Static);
  EXPECT_EQ(s.frame(3, 0.2, &again).decision, Decision::Cached);  // handlers firing again
  EXPECT_EQ(b, again);
  std::vector<float> a2;
  s.frame(7, 0.6, &a2);
  EXPECT_EQ(a, a2);  // the same frame solved again: the same bits
  EXPECT_EQ(s.system.cache(s.handle).frames().size(), 1u);
}

TEST(FrameStep, ABakeGoesAheadOfLiveFramesAndIsStaleWhenTheRigDiffers) {
  Scene s;
  std::vector<float> baked, live;
  s.frame(4, 0.5, &baked);
  const CachedFrame kept = *s.system.cache(s.handle).find(4);
  s.system.set_bake(s.handle, {{4, kept}});
  FrameOutcome o = s.frame(4, 0.5, &live);
  EXPECT_EQ(o.decision, Decision::Baked);
  EXPECT_FALSE(o.bake_stale);
  EXPECT_EQ(baked, live);
  o = s.frame(4, 0.9, &live);  // the animator changed the elbow: the bake is shown, and stale
  EXPECT_EQ(o.decision, Decision::Baked);
  EXPECT_TRUE(o.bake_stale);
  EXPECT_EQ(baked, live);
}

TEST(FrameStep, AnArmatureThatCannotBeFollowedStopsOnlyItsMuscles) {
  Scene s;
  RigPose rig;
  const double squashed[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 2, 0, 0, 0, 0, 1};
  const std::vector<float> bones = pose(0.0);
  rig.add_armature("arm", squashed, bones.data(), 2, 1000.0);
  FrameInput in;
  const FrameOutcome o = s.system.evaluate(1, 0.0, 1.0 / 24, rig, {s.handle}, {in})[0];
  EXPECT_NE(o.error.find("armature 'arm' has a non-uniform scale (1.0, 1.0, 2.0)"), std::string::npos) << o.error;
}
