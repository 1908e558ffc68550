#include "musclerig/muscle/wrapping.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Geometry>

#include "musclerig/core/vectors.h"

namespace musclerig::muscle {
namespace {

// 2D circle of radius r at the origin: tangent points from p (outside), the one on the
// counter-clockwise (+1) or clockwise (-1) side as seen going from p around the circle.
Eigen::Vector2d tangent_point(const Eigen::Vector2d& p, double r, int side) {
  const double d = p.norm();
  const double a = std::acos(std::clamp(r / d, -1.0, 1.0));
  const double base = std::atan2(p.y(), p.x());
  const double ang = base + side * a;
  return {r * std::cos(ang), r * std::sin(ang)};
}

double ccw_angle(const Eigen::Vector2d& from, const Eigen::Vector2d& to) {  // in [0, 2pi)
  double a = std::atan2(to.y(), to.x()) - std::atan2(from.y(), from.x());
  const double two_pi = 2 * 3.14159265358979323846;
  while (a < 0) a += two_pi;
  while (a >= two_pi) a -= two_pi;
  return a;
}

// Segment a->b (2D) passes closer than r to the origin, with both ends outside.
bool segment_hits_circle(const Eigen::Vector2d& a, const Eigen::Vector2d& b, double r) {
  const Eigen::Vector2d d = b - a;
  const double len2 = d.squaredNorm();
  double t = len2 > 0 ? -a.dot(d) / len2 : 0.0;
  t = std::clamp(t, 0.0, 1.0);
  return (a + t * d).norm() < r;
}

struct Plane2D {  // an orthonormal frame for the 2D problem
  Eigen::Vector3d origin, e1, e2, n;
  Eigen::Vector2d to2d(const Eigen::Vector3d& p) const { return {(p - origin).dot(e1), (p - origin).dot(e2)}; }
  Eigen::Vector3d to3d(const Eigen::Vector2d& q, double h = 0.0) const { return origin + q.x() * e1 + q.y() * e2 + h * n; }
};

// The 2D wrap: returns projected path length and the tangent points; side chosen shortest.
struct Wrap2D {
  bool wrapped = false;
  double len2d = 0.0;
  Eigen::Vector2d t1, t2;
  double arc = 0.0;  // signed: + counter-clockwise
};

Wrap2D wrap_circle(const Eigen::Vector2d& p, const Eigen::Vector2d& q, double r) {
  Wrap2D w;
  w.len2d = (q - p).norm();
  if (p.norm() <= r || q.norm() <= r || !segment_hits_circle(p, q, r)) return w;
  double best = 1e300;
  for (int side : {+1, -1}) {
    // Leaving P on one side of the circle means arriving at it along the direction `side`.
    const Eigen::Vector2d a = tangent_point(p, r, side);
    const Eigen::Vector2d b = tangent_point(q, r, -side);
    const double ang = side > 0 ? ccw_angle(a, b) : ccw_angle(b, a);
    const double len = (a - p).norm() + r * ang + (q - b).norm();
    if (len < best) {
      best = len;
      w.t1 = a;
      w.t2 = b;
      w.arc = side * ang;
    }
  }
  w.wrapped = true;
  w.len2d = best;
  return w;
}

Plane2D plane_for(const Eigen::Vector3d& P, const Eigen::Vector3d& Q, const WrapShape& s) {
  Plane2D pl;
  pl.origin = s.center;
  if (s.kind == WrapShape::Kind::Cylinder) {
    pl.n = s.axis.normalized();
    pl.e1 = any_perpendicular(pl.n);
  } else {
    Eigen::Vector3d n = (P - s.center).cross(Q - s.center);
    if (n.norm() < 1e-12 * (P - s.center).norm() * (Q - s.center).norm() + 1e-300) n = any_perpendicular(Q - P);
    pl.n = n.normalized();
    pl.e1 = (P - s.center).normalized();
  }
  pl.e2 = pl.n.cross(pl.e1);
  return pl;
}

}  // namespace

WrapResult wrap_segment(const Eigen::Vector3d& P, const Eigen::Vector3d& Q, const WrapShape& s) {
  WrapResult r;
  r.length = (Q - P).norm();
  const Plane2D pl = plane_for(P, Q, s);
  const Eigen::Vector2d p = pl.to2d(P), q = pl.to2d(Q);
  const Wrap2D w = wrap_circle(p, q, s.radius);
  if (!w.wrapped) return r;
  r.wrapped = true;
  r.arc_angle = w.arc;
  if (s.kind == WrapShape::Kind::Sphere) {
    r.length = w.len2d;
    r.t1 = pl.to3d(w.t1);
    r.t2 = pl.to3d(w.t2);
  } else {
    const double hp = (P - s.center).dot(pl.n), hq = (Q - s.center).dot(pl.n);
    const double dh = hq - hp;
    r.length = std::sqrt(w.len2d * w.len2d + dh * dh);
    const double s1 = (w.t1 - p).norm() / w.len2d, s2 = ((w.t1 - p).norm() + s.radius * std::abs(w.arc)) / w.len2d;
    r.t1 = pl.to3d(w.t1, hp + s1 * dh);
    r.t2 = pl.to3d(w.t2, hp + s2 * dh);
  }
  return r;
}

void wrap_path_points(const Eigen::Vector3d& P, const Eigen::Vector3d& Q, const WrapShape& s, const WrapResult& r,
                      double max_angle, std::vector<Eigen::Vector3d>& out) {
  if (!r.wrapped) {
    out.push_back(Q);
    return;
  }
  const Plane2D pl = plane_for(P, Q, s);
  const Eigen::Vector2d a = pl.to2d(r.t1);
  const double ang = r.arc_angle;
  const double ha = (r.t1 - s.center).dot(pl.n), hb = (r.t2 - s.center).dot(pl.n);
  const int n = std::max(1, static_cast<int>(std::ceil(std::abs(ang) / max_angle)));
  out.push_back(r.t1);
  const double a0 = std::atan2(a.y(), a.x());
  for (int k = 1; k <= n; ++k) {
    const double t = static_cast<double>(k) / n;
    const double th = a0 + t * ang;
    const double h = s.kind == WrapShape::Kind::Cylinder ? ha + t * (hb - ha) : 0.0;
    out.push_back(pl.to3d(Eigen::Vector2d(s.radius * std::cos(th), s.radius * std::sin(th)), h));
  }
  out.push_back(Q);
}

}  // namespace musclerig::muscle
