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
  Eigen::Vector3d dir3d(const Eigen::Vector2d& q) const { return q.x() * e1 + q.y() * e2; }
};

// The 2D wrap: returns projected path length and the tangent points.
struct Wrap2D {
  bool wrapped = false;
  double len2d = 0.0;
  Eigen::Vector2d t1, t2;
  double arc = 0.0;  // signed: + counter-clockwise
};

// No side: the shorter way round, when the segment enters the circle.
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

// A side `d` (unit, 2D): the shortest path from p to q in the plane less the disc and the wall, the
// half-line from the disc toward -d. Angles are measured counter-clockwise from the wall, in
// [0, 2pi), so the path turns from p's angle to q's without crossing it: counter-clockwise when
// q's is larger. Seen from the centre, the straight segment covers |fq - fp| (it cannot cross the
// wall when that is below pi) and each end sees the circle over acos(r/|end|) either side of its
// own angle: the path wraps by what the first exceeds the two, and its tangent points meet where
// that reaches zero, so it leaves and joins the circle continuously.
Wrap2D wrap_circle_sided(const Eigen::Vector2d& p, const Eigen::Vector2d& q, double r, const Eigen::Vector2d& d) {
  Wrap2D w;
  w.len2d = (q - p).norm();
  const double np = p.norm(), nq = q.norm();
  if (np <= r || nq <= r) return w;
  const Eigen::Vector2d wall = -d;
  const double fp = ccw_angle(wall, p), fq = ccw_angle(wall, q);
  const double ap = std::acos(std::clamp(r / np, -1.0, 1.0)), aq = std::acos(std::clamp(r / nq, -1.0, 1.0));
  const double sweep = fq - fp;
  const double arc = std::abs(sweep) - ap - aq;
  if (!(arc > 0)) return w;
  const int sense = sweep >= 0 ? +1 : -1;
  w.t1 = tangent_point(p, r, sense);
  w.t2 = tangent_point(q, r, -sense);
  w.arc = sense * arc;
  w.len2d = std::sqrt(std::max(np * np - r * r, 0.0)) + r * arc + std::sqrt(std::max(nq * nq - r * r, 0.0));
  w.wrapped = true;
  return w;
}

bool has_side(const WrapShape& s) { return s.side.allFinite() && s.side.squaredNorm() > 0; }

Plane2D plane_for(const Eigen::Vector3d& P, const Eigen::Vector3d& Q, const WrapShape& s) {
  Plane2D pl;
  pl.origin = s.center;
  if (s.kind == WrapShape::Kind::Cylinder) {
    pl.n = s.axis.normalized();
    pl.e1 = any_perpendicular(pl.n);
  } else {
    Eigen::Vector3d n = (P - s.center).cross(Q - s.center);
    const double tiny = 1e-12 * (P - s.center).norm() * (Q - s.center).norm() + 1e-300;
    // P, Q and the centre in a line: with a side, the plane that holds it; else any.
    if (n.norm() < tiny && has_side(s)) n = (P - s.center).cross(s.side);
    if (n.norm() < tiny) n = any_perpendicular(Q - P);
    pl.n = n.normalized();
    pl.e1 = normalized_or(P - s.center, any_perpendicular(pl.n));
  }
  pl.e2 = pl.n.cross(pl.e1);
  return pl;
}

// The side in the plane (unit), or zero when there is none or it lies across the plane.
Eigen::Vector2d side_in(const Plane2D& pl, const WrapShape& s) {
  if (!has_side(s)) return Eigen::Vector2d::Zero();
  const Eigen::Vector2d d(s.side.dot(pl.e1), s.side.dot(pl.e2));
  return d.norm() > 1e-9 * s.side.norm() ? Eigen::Vector2d(d.normalized()) : Eigen::Vector2d::Zero();
}

Wrap2D wrap_2d(const Plane2D& pl, const Eigen::Vector2d& p, const Eigen::Vector2d& q, const WrapShape& s) {
  const Eigen::Vector2d d = side_in(pl, s);
  return d.squaredNorm() > 0 ? wrap_circle_sided(p, q, s.radius, d) : wrap_circle(p, q, s.radius);
}

}  // namespace

WrapResult wrap_segment(const Eigen::Vector3d& P, const Eigen::Vector3d& Q, const WrapShape& s) {
  WrapResult r;
  r.length = (Q - P).norm();
  const Plane2D pl = plane_for(P, Q, s);
  const Eigen::Vector2d p = pl.to2d(P), q = pl.to2d(Q);
  const Wrap2D w = wrap_2d(pl, p, q, s);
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

Eigen::Vector3d wrap_side(const Eigen::Vector3d& P, const Eigen::Vector3d& Q, const WrapShape& s, double* clearance) {
  const Plane2D pl = plane_for(P, Q, s);
  const Eigen::Vector2d p = pl.to2d(P), q = pl.to2d(Q);
  const Eigen::Vector2d d = q - p;
  const double len2 = d.squaredNorm();
  const double t = len2 > 0 ? std::clamp(-p.dot(d) / len2, 0.0, 1.0) : 0.0;
  const Eigen::Vector2d c = p + t * d;  // the straight segment's closest point to the axis
  if (clearance) *clearance = c.norm() - s.radius;
  if (p.norm() <= s.radius || q.norm() <= s.radius) return Eigen::Vector3d::Zero();
  const Wrap2D w = wrap_2d(pl, p, q, s);
  if (w.wrapped) {
    const double mid = std::atan2(w.t1.y(), w.t1.x()) + 0.5 * w.arc;
    return pl.dir3d(Eigen::Vector2d(std::cos(mid), std::sin(mid)));
  }
  return c.norm() > 0 ? Eigen::Vector3d(pl.dir3d(c / c.norm())) : Eigen::Vector3d::Zero();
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
