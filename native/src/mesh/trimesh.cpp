#include "musclerig/mesh/trimesh.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <utility>

#include <Eigen/Geometry>

#include "musclerig/core/errors.h"

namespace musclerig::mesh {

double enclosed_volume(const Vertices& V, const Faces& F) {
  double v = 0.0;
  for (Eigen::Index f = 0; f < F.rows(); ++f) {
    const Eigen::Vector3d a = V.row(F(f, 0)), b = V.row(F(f, 1)), c = V.row(F(f, 2));
    v += a.dot(b.cross(c));
  }
  return v / 6.0;
}

void validate_closed(TriMesh& m) {
  const std::string who = "mesh '" + m.name + "'";
  if (m.V.rows() < 4 || m.F.rows() < 4)
    throw ValidationError(who + ": too small to enclose a volume (" + std::to_string(m.V.rows()) + " vertices, " +
                          std::to_string(m.F.rows()) + " faces)");
  if (!m.V.allFinite()) throw ValidationError(who + ": has non-finite vertex coordinates");
  const int nv = static_cast<int>(m.V.rows());
  std::map<std::pair<int, int>, int> edge_use;  // undirected edge -> count
  std::map<std::pair<int, int>, int> directed;
  double scale = (m.V.colwise().maxCoeff() - m.V.colwise().minCoeff()).norm();
  for (Eigen::Index f = 0; f < m.F.rows(); ++f) {
    for (int k = 0; k < 3; ++k)
      if (m.F(f, k) < 0 || m.F(f, k) >= nv)
        throw ValidationError(who + ": face " + std::to_string(f) + " uses vertex " + std::to_string(m.F(f, k)) +
                              " of " + std::to_string(nv));
    const Eigen::Vector3d a = m.V.row(m.F(f, 0)), b = m.V.row(m.F(f, 1)), c = m.V.row(m.F(f, 2));
    if ((b - a).cross(c - a).norm() <= 1e-12 * scale * scale)
      throw ValidationError(who + ": face " + std::to_string(f) + " is degenerate (zero area)");
    for (int k = 0; k < 3; ++k) {
      int i = m.F(f, k), j = m.F(f, (k + 1) % 3);
      ++directed[{i, j}];
      ++edge_use[{std::min(i, j), std::max(i, j)}];
    }
  }
  int boundary = 0, nonmanifold = 0;
  for (const auto& [e, n] : edge_use) {
    if (n == 1) ++boundary;
    if (n > 2) ++nonmanifold;
  }
  if (nonmanifold)
    throw ValidationError(who + ": not manifold: " + std::to_string(nonmanifold) + " edges are shared by more than two faces");
  if (boundary)
    throw ValidationError(who + ": not closed: " + std::to_string(boundary) + " boundary edges (a muscle shape must be a closed surface)");
  for (const auto& [e, n] : directed)
    if (n > 1)
      throw ValidationError(who + ": faces are inconsistently oriented around edge " + std::to_string(e.first) + "-" +
                            std::to_string(e.second));
  double vol = enclosed_volume(m.V, m.F);
  if (vol < 0) {
    m.F.col(1).swap(m.F.col(2));
    vol = -vol;
  }
  if (!(vol > 1e-9 * scale * scale * scale)) throw ValidationError(who + ": encloses no volume");
}

TriMesh ellipsoid(double a, double b, double c, int rings, int segments) {
  if (!(a > 0 && b > 0 && c > 0) || !std::isfinite(a + b + c))
    throw ValidationError("ellipsoid: semi-axes must be positive and finite");
  if (rings < 2 || segments < 3) throw ValidationError("ellipsoid: needs at least 2 rings and 3 segments");
  TriMesh m;
  m.name = "ellipsoid";
  const int nv = 2 + (rings - 1) * segments;
  m.V.resize(nv, 3);
  m.V.row(0) << 0, 0, -c;
  const double pi = 3.14159265358979323846;
  for (int r = 1; r < rings; ++r) {
    const double th = pi * r / rings;  // from the -z pole
    for (int s = 0; s < segments; ++s) {
      const double ph = 2 * pi * s / segments;
      m.V.row(1 + (r - 1) * segments + s) << a * std::sin(th) * std::cos(ph), b * std::sin(th) * std::sin(ph),
          -c * std::cos(th);
    }
  }
  m.V.row(nv - 1) << 0, 0, c;
  std::vector<Eigen::Vector3i> faces;
  const auto ring = [&](int r, int s) { return 1 + (r - 1) * segments + ((s % segments) + segments) % segments; };
  for (int s = 0; s < segments; ++s) faces.emplace_back(0, ring(1, s + 1), ring(1, s));
  for (int r = 1; r < rings - 1; ++r)
    for (int s = 0; s < segments; ++s) {
      faces.emplace_back(ring(r, s), ring(r, s + 1), ring(r + 1, s + 1));
      faces.emplace_back(ring(r, s), ring(r + 1, s + 1), ring(r + 1, s));
    }
  for (int s = 0; s < segments; ++s) faces.emplace_back(nv - 1, ring(rings - 1, s), ring(rings - 1, s + 1));
  m.F.resize(static_cast<Eigen::Index>(faces.size()), 3);
  for (size_t i = 0; i < faces.size(); ++i) m.F.row(static_cast<Eigen::Index>(i)) = faces[i].transpose();
  if (enclosed_volume(m.V, m.F) < 0) m.F.col(1).swap(m.F.col(2));
  return m;
}

}  // namespace musclerig::mesh
