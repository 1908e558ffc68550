// The reverse case of contact (collider_points.h): a collider's vertices inside a muscle's mesh,
// between the mesh's vertices, pushed out. Measured independently: signed distances from a
// ClosestPointTree built afresh on the result, and the winding number.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "musclerig/core/errors.h"
#include "musclerig/mesh/closest_point.h"
#include "musclerig/mesh/trimesh.h"
#include "musclerig/muscle/collider_points.h"
#include "musclerig/muscle/contact.h"

using namespace musclerig;
using namespace musclerig::muscle;
using Eigen::Vector3d;

namespace {

struct Belly {
  std::vector<double> V;
  std::vector<int> F;
  int nv() const { return static_cast<int>(V.size() / 3); }
  int nf() const { return static_cast<int>(F.size() / 3); }
};

Belly ellipsoid_belly() {
  mesh::TriMesh m = mesh::ellipsoid(20, 20, 60, 16, 24);
  Belly b;
  for (Eigen::Index i = 0; i < m.V.rows(); ++i) b.V.insert(b.V.end(), {m.V(i, 0), m.V(i, 1), m.V(i, 2)});
  for (Eigen::Index i = 0; i < m.F.rows(); ++i) b.F.insert(b.F.end(), {m.F(i, 0), m.F(i, 1), m.F(i, 2)});
  return b;
}

// A thin pyramid (a bone's sharp end): its apex `depth` mm inside the belly at the centroid of the
// belly's face f (between the belly's vertices), its 3 mm square base 30 mm out along that face's normal.
std::vector<double> spike(const Belly& b, int f, double depth, std::vector<int>& F) {
  const Vector3d a(&b.V[3 * b.F[3 * f]]), c(&b.V[3 * b.F[3 * f + 1]]), d(&b.V[3 * b.F[3 * f + 2]]);
  const Vector3d n = (c - a).cross(d - a).normalized();
  const Vector3d centre = (a + c + d) / 3.0;
  const Vector3d apex = centre - depth * n, base = centre + 30.0 * n;
  const Vector3d e1 = (c - a).normalized(), e2 = n.cross(e1);
  std::vector<double> V(apex.data(), apex.data() + 3);
  for (int k = 0; k < 4; ++k) {
    const double s = (k == 0 || k == 3) ? -1.5 : 1.5, t = (k < 2) ? -1.5 : 1.5;
    const Vector3d p = base + s * e1 + t * e2;
    V.insert(V.end(), {p[0], p[1], p[2]});
  }
  F = {0, 1, 2, 0, 2, 3, 0, 3, 4, 0, 4, 1, 1, 3, 2, 1, 4, 3};  // turned outward by the collider if need be
  return V;
}

double signed_distance(const Belly& b, const std::vector<double>& X, const Vector3d& p) {
  mesh::ClosestPointTree t;
  t.build(X.data(), b.nv(), b.F.data(), b.nf());
  mesh::ClosestPoint cp;
  t.closest(p, cp);
  return cp.distance;
}

}  // namespace

TEST(ColliderPoints, ABonesEndBetweenTheVerticesIsPushedOutToTheGap) {
  const Belly b = ellipsoid_belly();
  const int f = b.nf() / 2 + 5;  // a face near the equator
  std::vector<int> SF;
  const std::vector<double> SV = spike(b, f, 5.0, SF);
  RigidCollider bone(SV.data(), 5, SF.data(), 6, "spike");
  const Vector3d apex(SV.data());
  // Before: the apex is 5 mm in (to the face's plane; a little less to the curved surface), and no
  // belly vertex is in the spike, so node or vertex contact can not see it.
  std::vector<double> X = b.V;
  EXPECT_LT(signed_distance(b, X, apex), -4.0);
  mesh::ClosestPoint cp;
  for (int i = 0; i < b.nv(); ++i) {
    ASSERT_TRUE(bone.closest_world(Vector3d(&X[3 * i]), cp));
    EXPECT_GT(cp.distance, 0.0);
  }
  const double gap = 1.0;
  const auto T = make_surface_topology(b.V.data(), b.nv(), b.F.data(), b.nf(), "belly");
  ColliderPointStats st;
  const int moved = push_collider_points_out(*T, X.data(), {&bone}, gap, 4, true, &st);
  EXPECT_GT(moved, 0);
  EXPECT_LE(moved, 12);  // a local dent
  EXPECT_EQ(st.points_pushed, 1);
  EXPECT_NEAR(st.max_depth, -signed_distance(b, b.V, apex), 1e-9);
  EXPECT_EQ(st.max_after, 0.0);
  // After: every spike vertex at least the gap outside the belly (independently measured), and
  // the belly's vertices still outside the spike.
  for (int k = 0; k < 5; ++k) EXPECT_GT(signed_distance(b, X, Vector3d(&SV[3 * k])), gap - 1e-6) << k;
  mesh::ClosestPointTree check;
  check.build(X.data(), b.nv(), b.F.data(), b.nf());
  EXPECT_LT(check.winding_number(apex), 0.5);
  for (int i = 0; i < b.nv(); ++i) {
    ASSERT_TRUE(bone.closest_world(Vector3d(&X[3 * i]), cp));
    EXPECT_GT(cp.distance, -1e-9) << i;
  }
  // A dent, not a new shape: the vertices move by at most the depth and the gap (and a little for
  // the sides of the spike), the volume by about 1% (0.989 measured: a 6 mm dent of 12 vertices).
  double most = 0.0;
  for (int i = 0; i < b.nv(); ++i) most = std::max(most, (Vector3d(&X[3 * i]) - Vector3d(&b.V[3 * i])).norm());
  EXPECT_LT(most, 5.0 + gap + 2.0);
  mesh::Vertices V0(b.nv(), 3), V1(b.nv(), 3);
  mesh::Faces FF(b.nf(), 3);
  for (int i = 0; i < b.nv(); ++i)
    for (int k = 0; k < 3; ++k) V0(i, k) = b.V[3 * i + k], V1(i, k) = X[3 * i + k];
  for (int i = 0; i < b.nf(); ++i)
    for (int k = 0; k < 3; ++k) FF(i, k) = b.F[3 * i + k];
  EXPECT_NEAR(mesh::enclosed_volume(V1, FF) / mesh::enclosed_volume(V0, FF), 1.0, 0.015);
}

TEST(ColliderPoints, AColliderAwayOrMovedAwayChangesNothing) {
  const Belly b = ellipsoid_belly();
  std::vector<int> SF;
  const std::vector<double> SV = spike(b, b.nf() / 2 + 5, 5.0, SF);
  RigidCollider bone(SV.data(), 5, SF.data(), 6, "spike");
  bone.set_transform(Eigen::Matrix3d::Identity(), Vector3d(200, 0, 0));  // far away: untouched
  const auto T = make_surface_topology(b.V.data(), b.nv(), b.F.data(), b.nf(), "belly");
  std::vector<double> X = b.V;
  ColliderPointStats st;
  EXPECT_EQ(push_collider_points_out(*T, X.data(), {&bone}, 1.0, 4, true, &st), 0);
  EXPECT_EQ(X, b.V);
  EXPECT_EQ(st.points_pushed, 0);
  // Placed by its transform: the same spike turned about the belly's axis and moved back in is
  // found there (the collider's vertices are read in its own frame and placed).
  const Eigen::Matrix3d R = Eigen::AngleAxisd(0.7, Vector3d::UnitZ()).toRotationMatrix();
  bone.set_transform(R, Vector3d::Zero());
  EXPECT_GT(push_collider_points_out(*T, X.data(), {&bone}, 1.0, 4, true, &st), 0);
  EXPECT_GT(st.max_depth, 4.0);
  EXPECT_EQ(st.max_after, 0.0);
  EXPECT_GT(signed_distance(b, X, R * Vector3d(SV.data())), 1.0 - 1e-6);
}

TEST(ColliderPoints, BadMeshesAreNamed) {
  const Belly b = ellipsoid_belly();
  std::vector<int> F = b.F;
  F[7] = b.nv();
  try {
    make_surface_topology(b.V.data(), b.nv(), F.data(), b.nf(), "vas_int_r");
    FAIL();
  } catch (const ValidationError& e) {
    EXPECT_NE(std::string(e.what()).find("vas_int_r"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("face 2"), std::string::npos);
  }
  EXPECT_THROW(make_surface_topology(b.V.data(), 3, b.F.data(), 1, "tiny"), ValidationError);
}
