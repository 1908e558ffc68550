// The bound mesh on its grid quads: the rest shape reproduced to rounding, points of the grid's
// bilinear surface carried on it, rigid motions followed rigidly, and a mirrored grid (reflected
// nodes, rays in the reverse order) deforming the reflected mesh into the reflection of the
// deformed mesh, caps and ridges included.
#include <gtest/gtest.h>

#include <cfloat>
#include <cmath>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "musclerig/core/errors.h"
#include "musclerig/mesh/trimesh.h"
#include "musclerig/muscle/binding.h"
#include "musclerig/muscle/resample.h"

using namespace musclerig;
using namespace musclerig::muscle;

namespace {

constexpr int kSlices = 4, kPoints = 6;
constexpr double kPi = 3.14159265358979323846;

// A lumpy, leaning rest grid about z (no symmetry of its own), about 6 mm across and 13 mm long,
// moved by `far` (mm).
MuscleGrid lumpy_grid(const Eigen::Vector3d& far = Eigen::Vector3d::Zero()) {
  MuscleGrid g;
  g.slices = kSlices;
  g.points = kPoints;
  g.nodes.resize(g.node_count(), 3);
  g.nodes.row(0) << 0.4, -0.3, -6.0;
  for (int s = 0; s < kSlices; ++s)
    for (int k = 0; k < kPoints; ++k) {
      const double a = 2 * kPi * k / kPoints + 0.3 + 0.1 * s;
      const double r =
          (2.0 + 0.8 * std::sin(kPi * (s + 1) / (kSlices + 1))) * (1.0 + 0.12 * std::sin(2.3 * k + 1.7 * s));
      g.nodes.row(g.node(s, k)) << 0.2 * s + r * std::cos(a), r * std::sin(a),
          -4.5 + 3.0 * s + 0.3 * std::cos(1.9 * k + s);
    }
  g.nodes.row(g.last()) << -0.2, 0.5, 6.5;
  g.nodes.rowwise() += far.transpose();
  return g;
}

// The grid bent about y, twisted about z (both about the point `far`) and jostled node by node, so
// that its quads are far from flat.
mesh::Vertices bent(const mesh::Vertices& X, const Eigen::Vector3d& far = Eigen::Vector3d::Zero()) {
  mesh::Vertices Y(X.rows(), 3);
  for (Eigen::Index i = 0; i < X.rows(); ++i) {
    const Eigen::Vector3d p = X.row(i).transpose() - far;
    const Eigen::Matrix3d R = (Eigen::AngleAxisd(0.08 * p.z(), Eigen::Vector3d::UnitY()) *
                               Eigen::AngleAxisd(0.05 * p.z(), Eigen::Vector3d::UnitZ()))
                                  .toRotationMatrix();
    const double j = static_cast<double>(i);
    const Eigen::Vector3d jostle(std::sin(3.1 * j), std::cos(1.7 * j + 0.4), std::sin(2.3 * j + 1.1));
    Y.row(i) = (far + R * p + 0.15 * jostle).transpose();
  }
  return Y;
}

// The mirror image across x = 0, as Mirror Muscle makes it: every node reflected, ray 0 kept, the
// rays then turning the other way round the axis (ray k of the mirror is the image of ray -k).
mesh::Vertices mirrored(const MuscleGrid& g, const mesh::Vertices& X) {
  mesh::Vertices Y(X.rows(), 3);
  Y.row(0) = X.row(0);
  Y.row(g.last()) = X.row(g.last());
  for (int s = 0; s < g.slices; ++s)
    for (int k = 0; k < g.points; ++k) Y.row(g.node(s, k)) = X.row(g.node(s, -k));
  Y.col(0) *= -1.0;
  return Y;
}

mesh::Vertices reflected(mesh::Vertices X) {
  X.col(0) *= -1.0;
  return X;
}

Eigen::Vector3d bilinear(const mesh::Vertices& X, const int* q, double u, double v) {
  return (1 - u) * (1 - v) * X.row(q[0]).transpose() + u * (1 - v) * X.row(q[1]).transpose() +
         (1 - u) * v * X.row(q[2]).transpose() + u * v * X.row(q[3]).transpose();
}

// Points near the grid: on random spots of random quads (the caps too), pushed off it in random
// directions (so some lie beyond ridges between quads, or beside the nodes), and beyond both
// extremities; `on` of them exactly on the bilinear surface.
mesh::Vertices points_around(const MuscleGrid& g, int count, int on,
                             std::vector<Eigen::Vector3d>* surface_uv = nullptr) {
  std::mt19937 rng(12345);
  std::uniform_real_distribution<double> unit(0.0, 1.0), side(-1.0, 1.0);
  mesh::Vertices H(count + 4, 3);
  for (int i = 0; i < count; ++i) {
    const int j = static_cast<int>(unit(rng) * (g.slices + 1)) % (g.slices + 1);
    const int k = static_cast<int>(unit(rng) * g.points) % g.points;
    const int q[4] = {j == 0 ? 0 : g.node(j - 1, k), j == 0 ? 0 : g.node(j - 1, k + 1),
                      j == g.slices ? g.last() : g.node(j, k), j == g.slices ? g.last() : g.node(j, k + 1)};
    const double u = 0.05 + 0.9 * unit(rng), v = 0.05 + 0.9 * unit(rng);
    Eigen::Vector3d p = bilinear(g.nodes, q, u, v);
    if (i < on) {
      if (surface_uv) surface_uv->push_back({static_cast<double>(j * g.points + k), u, v});
    } else {
      p += 1.2 * Eigen::Vector3d(side(rng), side(rng), side(rng));
    }
    H.row(i) = p.transpose();
  }
  const Eigen::Vector3d o = g.nodes.row(0), e = g.nodes.row(g.last());
  // Beyond each extremity: one closest to the extremity node itself (equally close to every quad
  // of its cap), one closest to a cap's inside.
  H.row(count) = (o + Eigen::Vector3d(0.15, -0.1, -1.0)).transpose();
  H.row(count + 1) = (o + Eigen::Vector3d(0.5, -0.3, -0.6)).transpose();
  H.row(count + 2) = (e + Eigen::Vector3d(-0.1, 0.12, 0.9)).transpose();
  H.row(count + 3) = (e + Eigen::Vector3d(-0.4, 0.2, 0.5)).transpose();
  return H;
}

std::vector<float> deform(const SurfaceBinding& b, const mesh::Vertices& nodes, const double* affine = nullptr) {
  std::vector<double> x(nodes.data(), nodes.data() + nodes.size());  // RowMajor: node by node
  std::vector<float> out(3 * b.vertex_count, std::numeric_limits<float>::quiet_NaN());
  deform_surface(b, x.data(), out.data(), affine);
  return out;
}

// How far float32 output is beyond two float ulps of a double reference (<= 0: within rounding).
double excess(float got, double want) {
  return std::abs(got - want) - 2.0 * FLT_EPSILON * std::max(std::abs(want), 1e-3);
}

}  // namespace

TEST(QuadBinding, ReproducesTheRestShapeToRounding) {
  const MuscleGrid g = lumpy_grid(Eigen::Vector3d(0, 250, 1450));
  const mesh::Vertices H = points_around(g, 500, 0);
  const SurfaceBinding b = bind_surface(g, H);
  ASSERT_EQ(b.vertex_count, H.rows());
  const std::vector<float> out = deform(b, g.nodes);
  double worst = -1.0;
  for (Eigen::Index i = 0; i < H.rows(); ++i)
    for (int k = 0; k < 3; ++k) worst = std::max(worst, excess(out[3 * i + k], H(i, k)));
  EXPECT_LE(worst, 0.0);
  // Every vertex is bound to a quad of the grid's surface: coordinates in [0, 1], the corners a
  // band's (or a cap's, its extremity repeated).
  for (int i = 0; i < b.vertex_count; ++i) {
    EXPECT_TRUE(b.uv[2 * i] >= 0.0 && b.uv[2 * i] <= 1.0 && b.uv[2 * i + 1] >= 0.0 && b.uv[2 * i + 1] <= 1.0) << i;
    const int* q = &b.corners[4 * i];
    const bool cap = (q[0] == 0 && q[1] == 0) || (q[2] == g.last() && q[3] == g.last());
    EXPECT_TRUE(cap || (q[0] != q[1] && q[2] != q[3])) << i;
  }
}

TEST(QuadBinding, PointsOfTheSurfaceStayOnItsBentQuads) {
  // A point on a quad's bilinear surface is carried to the same (u, v) of the bent quad, not to a
  // point of either of its triangles; near the origin and far from it.
  for (const Eigen::Vector3d far : {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(0, 250, 1450)}) {
    const MuscleGrid g = lumpy_grid(far);
    std::vector<Eigen::Vector3d> where;
    const mesh::Vertices H = points_around(g, 200, 200, &where);
    const SurfaceBinding b = bind_surface(g, H);
    const mesh::Vertices Y = bent(g.nodes, far);
    const std::vector<float> out = deform(b, Y);
    double worst = -1.0;
    for (int i = 0; i < 200; ++i) {
      const int f = static_cast<int>(where[i][0]), j = f / g.points, k = f % g.points;
      const int q[4] = {j == 0 ? 0 : g.node(j - 1, k), j == 0 ? 0 : g.node(j - 1, k + 1),
                        j == g.slices ? g.last() : g.node(j, k), j == g.slices ? g.last() : g.node(j, k + 1)};
      const Eigen::Vector3d want = bilinear(Y, q, where[i][1], where[i][2]);
      for (int c = 0; c < 3; ++c) worst = std::max(worst, excess(out[3 * i + c], want[c]));
    }
    EXPECT_LE(worst, 0.0) << far.transpose();
  }
}

TEST(QuadBinding, FollowsRigidMotionsRigidly) {
  const MuscleGrid g = lumpy_grid();
  const mesh::Vertices H = points_around(g, 500, 0);
  const SurfaceBinding b = bind_surface(g, H);
  const Eigen::Matrix3d R =
      Eigen::AngleAxisd(1.1, Eigen::Vector3d(0.3, -0.5, 0.8).normalized()).toRotationMatrix();
  const Eigen::Vector3d t(4.0, -2.5, 1.0);
  mesh::Vertices Y(g.nodes.rows(), 3);
  for (Eigen::Index i = 0; i < Y.rows(); ++i) Y.row(i) = (R * g.nodes.row(i).transpose() + t).transpose();
  const std::vector<float> out = deform(b, Y);
  double worst = -1.0;
  for (Eigen::Index i = 0; i < H.rows(); ++i) {
    const Eigen::Vector3d want = R * H.row(i).transpose() + t;
    for (int k = 0; k < 3; ++k) worst = std::max(worst, excess(out[3 * i + k], want[k]));
  }
  EXPECT_LE(worst, 0.0);
  // And the affine map is applied in the same pass: here the motion's inverse, giving the rest.
  double inv[12];
  const Eigen::Matrix3d Rt = R.transpose();
  const Eigen::Vector3d ti = -(Rt * t);
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) inv[4 * r + c] = Rt(r, c);
    inv[4 * r + 3] = ti[r];
  }
  const std::vector<float> back = deform(b, Y, inv);
  double far = 0.0;
  for (Eigen::Index i = 0; i < H.rows(); ++i)
    for (int k = 0; k < 3; ++k) far = std::max(far, std::abs(back[3 * i + k] - H(i, k)));
  EXPECT_LT(far, 1e-5);
}

TEST(QuadBinding, AMirroredGridDeformsTheReflectedMeshIntoTheReflection) {
  // Near the origin, and where a muscle of a body is, a metre and a half from it (the mirror plane
  // x = 0 still through the grid's middle).
  for (const Eigen::Vector3d far : {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(0, 250, 1450)}) {
    const MuscleGrid g = lumpy_grid(far);
    MuscleGrid m = g;
    m.nodes = mirrored(g, g.nodes);
    const mesh::Vertices H = points_around(g, 800, 100);
    const SurfaceBinding b = bind_surface(g, H), bm = bind_surface(m, reflected(H));
    const mesh::Vertices Y = bent(g.nodes, far);
    const std::vector<float> out = deform(b, Y), out_m = deform(bm, mirrored(g, Y));
    double worst = -1.0, moved = 0.0;
    for (Eigen::Index i = 0; i < H.rows(); ++i)
      for (int k = 0; k < 3; ++k) {
        const double want = (k == 0 ? -1.0 : 1.0) * static_cast<double>(out[3 * i + k]);
        worst = std::max(worst, excess(out_m[3 * i + k], want));
        moved = std::max(moved, std::abs(out[3 * i + k] - H(i, k)));
      }
    EXPECT_GT(moved, 0.5) << far.transpose();  // mm: the bend moved the mesh
    EXPECT_LE(worst, 0.0) << far.transpose();  // float32 rounding: within two ulps
  }
}

TEST(QuadBinding, BadInputIsRefusedByName) {
  const MuscleGrid g = lumpy_grid();
  mesh::Vertices H = points_around(g, 10, 0);
  H(7, 1) = std::numeric_limits<double>::quiet_NaN();
  try {
    bind_surface(g, H);
    FAIL();
  } catch (const ValidationError& e) {
    EXPECT_NE(std::string(e.what()).find("vertex 7"), std::string::npos) << e.what();
  }
  MuscleGrid short_grid = g;
  short_grid.nodes.conservativeResize(g.node_count() - 1, 3);
  EXPECT_THROW(bind_surface(short_grid, points_around(g, 10, 0)), ValidationError);
  MuscleGrid two_points = g;
  two_points.points = 2;
  EXPECT_THROW(bind_surface(two_points, points_around(g, 10, 0)), ValidationError);
}
