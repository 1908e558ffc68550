#include "musclerig/muscle/resample.h"

#include <algorithm>
#include <cmath>
#include <vector>
#include <string>

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>

#include "musclerig/core/errors.h"
#include "musclerig/mesh/raycast.h"

namespace musclerig::muscle {
namespace {

constexpr double kPi = 3.14159265358979323846;

}  // namespace

mesh::Faces grid_faces(int slices, int points) {
  const int n_tri = 2 * points + 2 * points * (slices - 1);
  mesh::Faces F(n_tri, 3);
  MuscleGrid g;
  g.slices = slices;
  g.points = points;
  int f = 0;
  for (int k = 0; k < points; ++k) F.row(f++) << 0, g.node(0, k + 1), g.node(0, k);
  for (int s = 0; s + 1 < slices; ++s)
    for (int k = 0; k < points; ++k) {
      F.row(f++) << g.node(s, k), g.node(s, k + 1), g.node(s + 1, k + 1);
      F.row(f++) << g.node(s, k), g.node(s + 1, k + 1), g.node(s + 1, k);
    }
  for (int k = 0; k < points; ++k) F.row(f++) << g.last(), g.node(slices - 1, k), g.node(slices - 1, k + 1);
  return F;
}

mesh::Faces grid_faces_both_diagonals(int slices, int points) {
  const mesh::Faces one = grid_faces(slices, points);
  mesh::Faces F(2 * one.rows(), 3);
  F.topRows(one.rows()) = one;
  MuscleGrid g;
  g.slices = slices;
  g.points = points;
  int f = static_cast<int>(one.rows());
  for (int k = 0; k < points; ++k) F.row(f++) << 0, g.node(0, k + 1), g.node(0, k);
  for (int s = 0; s + 1 < slices; ++s)
    for (int k = 0; k < points; ++k) {
      F.row(f++) << g.node(s, k), g.node(s, k + 1), g.node(s + 1, k);
      F.row(f++) << g.node(s, k + 1), g.node(s + 1, k + 1), g.node(s + 1, k);
    }
  for (int k = 0; k < points; ++k) F.row(f++) << g.last(), g.node(slices - 1, k), g.node(slices - 1, k + 1);
  return F;
}

void principal_axis(const mesh::TriMesh& m, Eigen::Vector3d& origin, Eigen::Vector3d& insertion) {
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  double area = 0.0;
  for (Eigen::Index f = 0; f < m.F.rows(); ++f) {
    const Eigen::Vector3d a = m.V.row(m.F(f, 0)), b = m.V.row(m.F(f, 1)), d = m.V.row(m.F(f, 2));
    const double w = 0.5 * (b - a).cross(d - a).norm();
    c += w * (a + b + d) / 3.0;
    area += w;
  }
  if (!(area > 0)) throw ValidationError("mesh '" + m.name + "': has no area");
  c /= area;
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (Eigen::Index i = 0; i < m.V.rows(); ++i) {
    const Eigen::Vector3d d = m.V.row(i).transpose() - c;
    cov += d * d.transpose();
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(cov);
  Eigen::Vector3d u = es.eigenvectors().col(2);
  // A deterministic sign: the largest component positive.
  Eigen::Index big;
  u.cwiseAbs().maxCoeff(&big);
  if (u[big] < 0) u = -u;
  double lo = 1e300, hi = -1e300;
  for (Eigen::Index i = 0; i < m.V.rows(); ++i) {
    const double t = (m.V.row(i).transpose() - c).dot(u);
    lo = std::min(lo, t);
    hi = std::max(hi, t);
  }
  origin = c + lo * u;
  insertion = c + hi * u;
}

void slice_basis(const Eigen::Vector3d& axis, double rotation, Eigen::Vector3d& e1, Eigen::Vector3d& e2) {
  const Eigen::Vector3d u = axis.normalized();
  Eigen::Index small;
  u.cwiseAbs().minCoeff(&small);
  Eigen::Vector3d w = Eigen::Vector3d::Zero();
  w[small] = 1.0;
  const Eigen::Vector3d a = (w - w.dot(u) * u).normalized();
  const Eigen::Vector3d b = u.cross(a);
  e1 = std::cos(rotation) * a + std::sin(rotation) * b;
  e2 = u.cross(e1);
}

MuscleGrid resample(const mesh::TriMesh& m, int slices, int points, const Eigen::Vector3d& origin,
                    const Eigen::Vector3d& insertion, double rotation) {
  const std::string who = "resampling mesh '" + m.name + "'";
  if (slices < 1 || slices > 1000) throw ValidationError(who + ": slices must be between 1 and 1000");
  if (points < 3 || points > 1000) throw ValidationError(who + ": points per slice must be between 3 and 1000");
  const Eigen::Vector3d axis = insertion - origin;
  if (!(axis.norm() > 1e-9) || !axis.allFinite())
    throw ValidationError(who + ": the action line's origin and insertion coincide");
  MuscleGrid g;
  g.slices = slices;
  g.points = points;
  g.origin = origin;
  g.insertion = insertion;
  g.rotation = rotation;
  g.nodes.resize(g.node_count(), 3);
  g.nodes.row(0) = origin.transpose();
  g.nodes.row(g.last()) = insertion.transpose();
  Eigen::Vector3d e1, e2;
  slice_basis(axis, rotation, e1, e2);
  const double scale = std::max((m.V.colwise().maxCoeff() - m.V.colwise().minCoeff()).norm(), 1e-12);
  std::vector<double> hit_t;
  std::vector<mesh::RayHit> hits_found;
  mesh::TriangleBVH bvh;
  bvh.build(m.V.data(), static_cast<int>(m.V.rows()), m.F.data(), static_cast<int>(m.F.rows()));
  for (int s = 0; s < slices; ++s) {
    const Eigen::Vector3d c = origin + axis * (static_cast<double>(s + 1) / (slices + 1));
    for (int k = 0; k < points; ++k) {
      const double th = 2 * kPi * k / points;
      const Eigen::Vector3d d = std::cos(th) * e1 + std::sin(th) * e2;
      // Hits through a shared edge or vertex are found once per triangle: merge coincident ones.
      hits_found.clear();
      bvh.all_hits(c, d, 1e-9 * scale, hits_found);
      hit_t.clear();
      for (const mesh::RayHit& h : hits_found) hit_t.push_back(h.t);
      std::sort(hit_t.begin(), hit_t.end());
      int hits = 0;
      double best = -1.0, last = -1e300;
      for (double t : hit_t) {
        if (t - last > 1e-7 * scale) ++hits;
        last = t;
        best = t;
      }
      if (hits == 0)
        throw ValidationError(who + ": slice " + std::to_string(s) + ", ray " + std::to_string(k) +
                              ": the ray from the action line misses the mesh (is the line outside it?)");
      if (hits % 2 == 0)
        throw ValidationError(who + ": slice " + std::to_string(s) + ": the action line lies outside the mesh there");
      g.nodes.row(g.node(s, k)) = (c + best * d).transpose();
    }
  }
  return g;
}

}  // namespace musclerig::muscle
