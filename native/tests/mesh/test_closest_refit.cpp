// ClosestPointTree::refit (contact passes, system.cpp): a tree built on one shape and refit to
// another answers as a tree built on the other.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "musclerig/mesh/closest_point.h"
#include "musclerig/mesh/trimesh.h"

using namespace musclerig;

TEST(ClosestPointRefit, ARefitTreeAnswersAsATreeBuiltOnTheNewShape) {
  const mesh::TriMesh e = mesh::ellipsoid(20, 15, 60, 12, 16);
  const int nv = static_cast<int>(e.V.rows()), nf = static_cast<int>(e.F.rows());
  std::vector<double> rest(3 * nv), moved(3 * nv);
  std::vector<int> faces(3 * nf);
  for (int i = 0; i < nv; ++i)
    for (int k = 0; k < 3; ++k) rest[3 * i + k] = e.V(i, k);
  for (int f = 0; f < nf; ++f)
    for (int k = 0; k < 3; ++k) faces[3 * f + k] = e.F(f, k);
  // Bent, squashed and moved: the refit boxes must hold every triangle where it went.
  for (int i = 0; i < nv; ++i) {
    const double x = rest[3 * i], y = rest[3 * i + 1], z = rest[3 * i + 2];
    moved[3 * i] = 1.3 * x + 0.004 * z * z + 40.0;
    moved[3 * i + 1] = 0.7 * y - 5.0;
    moved[3 * i + 2] = z + 0.2 * x;
  }
  mesh::ClosestPointTree refit, fresh;
  refit.build(rest.data(), nv, faces.data(), nf);
  refit.refit(moved.data());
  fresh.build(moved.data(), nv, faces.data(), nf);
  EXPECT_EQ(refit.lo(), fresh.lo());
  EXPECT_EQ(refit.hi(), fresh.hi());
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  int inside = 0;
  for (int q = 0; q < 2000; ++q) {
    const Eigen::Vector3d p(40 + 40 * u(rng), -5 + 25 * u(rng), 80 * u(rng));
    mesh::ClosestPoint a, b;
    ASSERT_TRUE(refit.closest(p, a));
    ASSERT_TRUE(fresh.closest(p, b));
    EXPECT_NEAR(a.distance, b.distance, 1e-9) << q;
    EXPECT_LE((a.point - b.point).norm(), 1e-9) << q;
    EXPECT_GT(a.normal.dot(b.normal), 1.0 - 1e-9) << q;
    inside += a.distance < 0;
    // Bounded queries agree too.
    mesh::ClosestPoint c;
    EXPECT_EQ(refit.closest_within(p, 3.0, c), fresh.closest_within(p, 3.0, b)) << q;
  }
  EXPECT_GT(inside, 100);  // the samples test both sides
  EXPECT_NEAR(refit.winding_number(Eigen::Vector3d(40, -5, 0)), 1.0, 1e-9);
}
