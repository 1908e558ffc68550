// Ray casting through the BVH against brute force, on one mesh and on several in one tree.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "musclerig/mesh/raycast.h"
#include "musclerig/mesh/trimesh.h"

using namespace musclerig;
using namespace musclerig::mesh;

namespace {

std::vector<double> brute_hits(const TriMesh& m, const Eigen::Vector3d& o, const Eigen::Vector3d& d) {
  std::vector<double> t;
  for (Eigen::Index f = 0; f < m.F.rows(); ++f) {
    const double h = ray_triangle(o, d, m.V.row(m.F(f, 0)), m.V.row(m.F(f, 1)), m.V.row(m.F(f, 2)));
    if (h > 1e-9) t.push_back(h);
  }
  std::sort(t.begin(), t.end());
  return t;
}

}  // namespace

TEST(Raycast, EveryHitOfTheBruteForceAndOnlyThose) {
  TriMesh m = ellipsoid(20, 30, 60, 24, 32);
  TriangleBVH bvh;
  bvh.build(m.V.data(), static_cast<int>(m.V.rows()), m.F.data(), static_cast<int>(m.F.rows()));
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<RayHit> hits;
  for (int r = 0; r < 500; ++r) {
    const Eigen::Vector3d o(80 * u(rng), 80 * u(rng), 80 * u(rng));
    const Eigen::Vector3d d = Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized();
    hits.clear();
    bvh.all_hits(o, d, 1e-9, hits);
    std::vector<double> got;
    for (const RayHit& h : hits) got.push_back(h.t);
    std::sort(got.begin(), got.end());
    ASSERT_EQ(got, brute_hits(m, o, d)) << "ray " << r;
    RayHit nearest, farthest;
    ASSERT_EQ(bvh.nearest(o, d, 1e-9, nearest), !got.empty());
    ASSERT_EQ(bvh.farthest(o, d, 1e-9, farthest), !got.empty());
    if (!got.empty()) {
      EXPECT_EQ(nearest.t, got.front());
      EXPECT_EQ(farthest.t, got.back());
    }
  }
}

TEST(Raycast, ManyMeshesInOneTreeAndARefitAfterTheyMove) {
  // Two ellipsoids side by side, owners 0 and 1; then the second moves 100 mm and the tree is refitted.
  TriMesh a = ellipsoid(10, 10, 20, 12, 16), b = ellipsoid(10, 10, 20, 12, 16);
  const int na = static_cast<int>(a.V.rows());
  std::vector<double> V;
  std::vector<int> F, owner;
  for (const TriMesh* m : {&a, &b}) {
    const int base = static_cast<int>(V.size() / 3);
    const double shift = m == &b ? 50.0 : 0.0;
    for (Eigen::Index i = 0; i < m->V.rows(); ++i) V.insert(V.end(), {m->V(i, 0) + shift, m->V(i, 1), m->V(i, 2)});
    for (Eigen::Index f = 0; f < m->F.rows(); ++f) {
      F.insert(F.end(), {m->F(f, 0) + base, m->F(f, 1) + base, m->F(f, 2) + base});
      owner.push_back(m == &b ? 1 : 0);
    }
  }
  TriangleBVH bvh;
  bvh.build(V.data(), static_cast<int>(V.size() / 3), F.data(), static_cast<int>(F.size() / 3), owner.data());
  RayHit h;
  ASSERT_TRUE(bvh.nearest({-100, 0, 0}, {1, 0, 0}, 0, h));
  EXPECT_EQ(h.owner, 0);
  EXPECT_NEAR(h.t, 90.0, 0.5);
  ASSERT_TRUE(bvh.farthest({-100, 0, 0}, {1, 0, 0}, 0, h));
  EXPECT_EQ(h.owner, 1);
  EXPECT_NEAR(h.t, 160.0, 0.5);
  for (size_t i = 3 * na; i < V.size(); i += 3) V[i] += 100.0;  // the second mesh moves on
  bvh.refit(V.data());
  ASSERT_TRUE(bvh.farthest({-100, 0, 0}, {1, 0, 0}, 0, h));
  EXPECT_NEAR(h.t, 260.0, 0.5);
  EXPECT_FALSE(bvh.nearest({-100, 0, 0}, {-1, 0, 0}, 0, h));  // pointing away
}

TEST(Raycast, BoundedFarthestKeepsTheHitInsideTheRangeAndSharesTheBest) {
  // Two shells: a ray from the centre crosses the inner at 20 and the outer at 40.
  TriMesh inner = ellipsoid(20, 20, 20, 24, 32), outer = ellipsoid(40, 40, 40, 24, 32);
  TriangleBVH a, b;
  a.build(inner.V.data(), static_cast<int>(inner.V.rows()), inner.F.data(), static_cast<int>(inner.F.rows()));
  b.build(outer.V.data(), static_cast<int>(outer.V.rows()), outer.F.data(), static_cast<int>(outer.F.rows()));
  const Eigen::Vector3d o(0.3, -0.2, 0.1), d = Eigen::Vector3d(1, 0.4, 0.2).normalized();
  RayHit h;
  double best = 0.0;
  EXPECT_FALSE(b.farthest(o, d, 1e-9, 30.0, best, h));  // the outer shell is beyond the range
  ASSERT_TRUE(a.farthest(o, d, 1e-9, 30.0, best, h));
  EXPECT_NEAR(best, 20.0, 0.5);
  // A shared best beyond a mesh's last hit skips it; the outer shell then raises it.
  const double inner_hit = best;
  EXPECT_FALSE(a.farthest(o, d, 1e-9, 100.0, best = 25.0, h));
  best = inner_hit;
  ASSERT_TRUE(b.farthest(o, d, 1e-9, 100.0, best, h));
  EXPECT_NEAR(best, 40.0, 1.0);
  // The same as brute force over many rays and ranges.
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1.0, 1.0), len(5.0, 60.0);
  for (int r = 0; r < 300; ++r) {
    const Eigen::Vector3d ro(10 * u(rng), 10 * u(rng), 10 * u(rng));
    const Eigen::Vector3d rd = Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized();
    const double tmax = len(rng);
    double want = -1;
    for (double t : brute_hits(outer, ro, rd))
      if (t <= tmax) want = std::max(want, t);
    double got = 0.0;
    const bool found = b.farthest(ro, rd, 1e-9, tmax, got, h);
    ASSERT_EQ(found, want > 0) << r;
    if (found) EXPECT_NEAR(got, want, 1e-9);
  }
}
