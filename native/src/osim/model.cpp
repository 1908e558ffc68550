#include "musclerig/osim/model.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>

#include "musclerig/core/errors.h"

namespace musclerig::osim {

using Eigen::Matrix3d;
using Eigen::Matrix4d;
using Eigen::Vector3d;

namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kConditionTolerance = 1e-5;
constexpr double kEps = std::numeric_limits<double>::epsilon();

Vector3d unit(const Vector3d& v, double* norm = nullptr) {
  const double n = v.norm();
  if (norm) *norm = n;
  return n >= kEps ? Vector3d(v / n) : Vector3d::Zero();
}

int sgn(double x) { return x >= 0 ? 1 : -1; }  // SIMM's DSIGN: zero counts as positive

Matrix3d rot(const Vector3d& axis, double angle) {
  return Eigen::AngleAxisd(angle, axis.normalized()).toRotationMatrix();
}

// OpenSim's closest point on a line through `pt` along `dir`, and its parameter in units of |dir|.
Vector3d closest_on_line(const Vector3d& p, const Vector3d& pt, const Vector3d& dir, double& t) {
  double mag, mag2;
  const Vector3d v1 = unit(p - pt, &mag), v2 = unit(dir, &mag2);
  t = v1.dot(v2) * mag;
  const Vector3d out = pt + t * v2;
  t = mag2 > 0 ? t / mag2 : 0.0;
  return out;
}

// The closest points of two lines and their parameters along p1->p2 and p3->p4.
bool intersect_lines(const Vector3d& p1, const Vector3d& p2, const Vector3d& p3, const Vector3d& p4, Vector3d& n12,
                     double& t12, Vector3d& n34, double& t34) {
  double m1, m2;
  const Vector3d v1 = unit(p2 - p1, &m1), v2 = unit(p4 - p3, &m2);
  const Vector3d c = v1.cross(v2);
  const double den = c.squaredNorm();
  if (std::abs(den) < 1e-12) return false;
  Matrix3d M;
  M.row(0) = p3 - p1;
  M.row(1) = v1;
  M.row(2) = c;
  const double t = M.determinant() / den;
  M.row(1) = v2;
  const double s = M.determinant() / den;
  n12 = p1 + s * v1;
  n34 = p3 + t * v2;
  t12 = s / m1;
  t34 = t / m2;
  return true;
}

struct Wrap {
  WrapCode code = WrapCode::NoWrap;
  Vector3d r1 = Vector3d::Zero(), r2 = Vector3d::Zero();
  double length = 0.0;
  std::vector<Vector3d> arc;  // wrap frame, between r1 and r2
};

void sphere_arc(double R, const Vector3d& r1, const Vector3d& r2, double wl, int n, std::vector<Vector3d>& out) {
  const Vector3d n1 = unit(r1), n2 = unit(r2);
  const Vector3d ax = unit(n1.cross(n2));
  double angle = std::acos(std::clamp(n1.dot(n2), -1.0, 1.0));
  if (wl < 0) angle = -(2 * kPi - angle);
  for (int k = 1; k <= n; ++k)
    out.push_back(ax.isZero() ? Vector3d(r1 + (r2 - r1) * k / (n + 1.0)) : Vector3d(R * (rot(ax, angle * k / (n + 1.0)) * n1)));
}

Wrap sphere_wrap(const Vector3d& p1, const Vector3d& p2, const WrapObject& w, int arc) {
  Wrap r;
  const double R = w.radius;
  if (p1.norm() < R || p2.norm() < R) return r.code = WrapCode::Inside, r;
  const Vector3d ri = p1 - p2, mp = -p2;
  const double a = ri.dot(ri), b = -2.0 * mp.dot(ri), c = mp.dot(mp) - R * R;
  const double disc = b * b - 4 * a * c;
  if (disc < 0) return r;
  const double l1 = (-b + std::sqrt(disc)) / (2 * a), l2 = (-b - std::sqrt(disc)) / (2 * a);
  if (!(0 < l1 && l1 < 1) || !(0 < l2 && l2 < 1) || l1 < l2) return r;
  WrapCode code = WrapCode::Wrapped;
  const Vector3d p1p2 = unit(p1 - p2);
  Vector3d hp2 = p1p2.cross(unit(p2));
  if (hp2.norm() < 1e-5) {
    int k;
    p1p2.cwiseAbs().minCoeff(&k);
    hp2 = p1p2.cross(Vector3d::Unit(k));
  }
  const Vector3d n = unit(hp2);
  const auto tangents = [&](const Vector3d& p, Vector3d& ta, Vector3d& tb) {
    const Vector3d y = unit(-p), z = n.cross(y);
    const double ang = std::asin(R / p.norm()), d = p.norm() * std::cos(ang);
    ta = p + d * (std::cos(ang) * y + std::sin(ang) * z);
    tb = p + d * (std::cos(ang) * y - std::sin(ang) * z);
  };
  Vector3d r1a, r1b, r2a, r2b;
  tangents(p1, r1a, r1b);
  tangents(p2, r2a, r2b);
  const Vector3d u1a = unit(r1a), u1b = unit(r1b), u2a = unit(r2a), u2b = unit(r2b);
  const double j1 = u1a.dot(u2a), j2 = u1a.dot(u2b), j3 = u1b.dot(u2a), j4 = u1b.dot(u2b);
  Vector3d t1, t2, o1, o2;
  if (j1 > j2 && j1 > j3 && j1 > j4) t1 = r1a, t2 = r2a, o1 = r1b, o2 = r2b;
  else if (j2 > j3 && j2 > j4) t1 = r1a, t2 = r2b, o1 = r1b, o2 = r2a;
  else if (j3 > j4) t1 = r1b, t2 = r2a, o1 = r1a, o2 = r2b;
  else t1 = r1b, t2 = r2b, o1 = r1a, o2 = r2a;
  bool far = false;
  if (w.sign != 0) {
    const int ax = w.axis, sg = w.sign;
    if (sgn(p1[ax]) == sg || sgn(p2[ax]) == sg) {
      double tt;
      const Vector3d mm = closest_on_line(Vector3d::Zero(), p1, p1p2, tt);
      tt = -tt;
      if (mm.squaredNorm() < R * R && 0.0 < tt && tt < 1.0) code = WrapCode::Mandatory;
      else if (sgn(p1[ax]) != sgn(p2[ax]) && sgn(mm[ax]) != sg) code = WrapCode::Wrapped;
      else return r;
    }
    if (sgn(p1[ax]) != sg || sgn(p2[ax]) != sg) {
      Vector3d axis_v = Vector3d::Zero();
      axis_v[ax] = sg;
      const Vector3d toward = unit(-p1 - p2);
      if (u1a.dot(toward) > u1b.dot(toward)) t1 = r1a, o1 = r1b;
      else t1 = r1b, o1 = r1a;
      if (u2a.dot(toward) > u2b.dot(toward)) t2 = r2a, o2 = r2b;
      else t2 = r2b, o2 = r2a;
      if (unit((t1 - p1) + (t2 - p2)).dot(axis_v) < 0.0) t1 = o1, t2 = o2;
      if ((t1 + t2).dot((t1 - p1) + (t2 - p2)) < 0.0) far = true;
    }
  }
  double angle = std::acos(std::clamp(unit(t1).dot(unit(t2)), -1.0, 1.0));
  if (far) angle = -(2 * kPi - angle);  // as OpenSim (and SIMM before it) takes a far-side wrap
  r.code = code;
  r.r1 = t1;
  r.r2 = t2;
  r.length = R * angle;
  if (arc) sphere_arc(R, t1, t2, r.length, arc, r.arc);
  return r;
}

// OpenSim's spiral on a cylinder about z (WrapCylinder::_make_spiral_path): r1 turned by sense t theta
// about z and moved t axial along it, t from 0 to 1.
Vector3d spiral(const Vector3d& r1, double sense, double theta, double axial, double t) {
  return rot(Vector3d::UnitZ(), sense * t * theta) * r1 + Vector3d(0, 0, t * axial);
}

// The spiral's turn from r1 to r2 about z, signed as OpenSim's (atan2 of the turn's sine and
// cosine), the long way (2 pi - theta) for a long wrap.
double spiral_theta(const Vector3d& r1, const Vector3d& r2, bool long_wrap) {
  const Vector3d uu(r1.x(), r1.y(), 0.0), vv(r2.x(), r2.y(), 0.0);
  const double theta = std::atan2(uu.cross(vv).z(), uu.dot(vv));
  return long_wrap ? 2.0 * kPi - theta : theta;
}

// OpenSim's _adjust_tangent_point: where the line from the path point pt to the tangent point r
// and the spiral's first step from r (toward w) leave the axis at angles more than 0.1 degree apart,
// r slides along the cylinder 1.5 times the way to where the line pt-w meets r's line along z.
bool adjust_tangent_point(const Vector3d& pt, Vector3d& r, const Vector3d& w) {
  const Vector3d dn = Vector3d::UnitZ();
  const Vector3d pr = unit(r - pt), rw = unit(w - r);
  const double alpha = std::acos(pr.dot(dn)), omega = std::acos(rw.dot(dn));  // NaN (no slide) as OpenSim's
  if (!(std::abs(alpha - omega) > 0.1 * kPi / 180.0)) return false;
  double t;
  const Vector3d pa = closest_on_line(pt, r, dn, t), wa = closest_on_line(w, r, dn, t);
  Vector3d n12, n34;
  double t12, t34;
  if (!intersect_lines(pt, w, pa, wa, n12, t12, n34, t34)) return false;
  r += 1.5 * (n34 - r);
  return true;
}

// `single`: the path has one wrap (OpenSim's singleWrap). With more than one, OpenSim samples the
// spiral in 2 mm steps and slides each tangent point along the cylinder until the straight part
// meets the spiral within 0.1 degree (at most 100 times), which changes the tangent points and the
// length; with one (and no visualizer) it takes the tangent points as they are.
Wrap cylinder_wrap(const Vector3d& p1, const Vector3d& p2, double R, double L, int axis, int sign, int arc,
                   bool single) {
  Wrap r;
  const Vector3d dn = Vector3d::UnitZ();
  for (const Vector3d* p : {&p1, &p2})
    if (p->x() * p->x() + p->y() * p->y() < R * R) return r.code = WrapCode::Inside, r;
  Vector3d near12, near00;
  double t12, t00;
  if (!intersect_lines(p1, p2, Vector3d(0, 0, -0.5 * L), Vector3d(0, 0, 0.5 * L), near12, t12, near00, t00)) return r;
  const bool constrained = sign != 0;
  WrapCode code = WrapCode::Wrapped;
  const bool crosses = (near12 - near00).squaredNorm() < R * R && 0.0 < t12 && t12 < 1.0;
  if (!constrained) {
    if (!crosses) return r;
    code = WrapCode::Mandatory;
  }
  const Vector3d p11(0, 0, p1.z()), p22(0, 0, p2.z());
  const auto tangents = [&](const Vector3d& p, const Vector3d& pa, Vector3d& ta, Vector3d& tb) {
    double dist;
    const Vector3d vv = unit(p - pa, &dist);
    const double d = R * (R / dist);
    const Vector3d pp = pa + d * vv;
    const double d2 = std::sqrt(std::max(R * R - d * d, 0.0));
    const Vector3d uu = dn.cross(vv);
    ta = pp + d2 * uu;
    tb = pp - d2 * uu;
    return dist;
  };
  Vector3d r1a, r1b, r2a, r2b, t1, t2;
  const double d1 = tangents(p1, p11, r1a, r1b), d2 = tangents(p2, p22, r2a, r2b);
  bool long_wrap = false, far = false;
  if (constrained) {
    const int ax = axis, sg = sign;
    if (sgn(p1[ax]) == sg || sgn(p2[ax]) == sg) {
      if (crosses) code = WrapCode::Mandatory;
      else if (sgn(p1[ax]) != sgn(p2[ax]) && sgn(near12[ax]) != sg) code = WrapCode::Wrapped;
      else return r;
    }
    const Vector3d m1a = r1a - p11, m1b = r1b - p11, m2a = r2a - p22, m2b = r2b - p22;
    const double alpha = std::acos(std::clamp(m1a.dot(m2b) / (m1a.norm() * m2b.norm()), -1.0, 1.0));
    const double beta = std::acos(std::clamp(m1b.dot(m2a) / (m1b.norm() * m2a.norm()), -1.0, 1.0));
    const auto on = [&](const Vector3d& v) { return sgn(v[ax]) == sg; };
    if (on(r1a) && on(r1b)) {
      if (on(r2a)) t1 = r1b, t2 = r2a, far = !(alpha > beta);
      else t1 = r1a, t2 = r2b, far = alpha > beta;
    } else if (on(r1a)) {
      t1 = r1a, t2 = r2b, far = alpha > beta;
    } else if (on(r1b)) {
      t1 = r1b, t2 = r2a, far = !(alpha > beta);
    } else if (on(r2a)) {
      t1 = r1b, t2 = r2a, far = !(alpha > beta);
    } else if (on(r2b)) {
      t1 = r1a, t2 = r2b, far = alpha > beta;
    } else if (alpha > beta) {
      t1 = r1a, t2 = r2b, far = true;
    } else {
      t1 = r1b, t2 = r2a, far = true;
    }
    if (((t1 - p11) + (t2 - p22)).dot((t1 - p1) + (t2 - p2)) < 0.0) long_wrap = true;
  } else {
    const Vector3d u1a = unit(r1a - p11), u1b = unit(r1b - p11), u2a = unit(r2a - p22), u2b = unit(r2b - p22);
    const double j1 = u1a.dot(u2a), j2 = u1a.dot(u2b), j3 = u1b.dot(u2a), j4 = u1b.dot(u2b);
    if (j1 > j2 && j1 > j3 && j1 > j4) t1 = r1a, t2 = r2a;
    else if (j2 > j3 && j2 > j4) t1 = r1a, t2 = r2b;
    else if (j3 > j4) t1 = r1b, t2 = r2a;
    else t1 = r1b, t2 = r2b;
  }
  // The apex of the wrap on the cylinder, between the two ends' axis points.
  const double t = d1 / (d1 + d2);
  const Vector3d mpt = p1 + t * (p2 - p1);
  double tt;
  const Vector3d axispt = closest_on_line(mpt, Vector3d::Zero(), dn, tt);
  const Vector3d normal = unit(unit(p1 - axispt).cross(unit(p2 - axispt)));
  const Vector3d v1 = unit(dn.cross(normal)), v2 = unit(normal.cross(dn));
  const Vector3d apex1 = axispt + R * v1, apex2 = axispt + R * v2;
  const bool nearer1 = (mpt - apex1).squaredNorm() < (mpt - apex2).squaredNorm();
  const Vector3d apex = far ? (nearer1 ? apex2 : apex1) : (nearer1 ? apex1 : apex2);
  // Slide the tangent points along the cylinder to the plane of p1, p2 and the apex.
  const Vector3d plane = unit(unit(p1 - apex).cross(unit(p2 - apex)));
  const double d = -p1.dot(plane);
  const auto slide = [&](const Vector3d& q, const Vector3d& own, const Vector3d& other) {
    const Vector3d a = q - 10.0 * dn, b = q + 10.0 * dn, vec = b - a;
    const double dp = vec.dot(plane);
    if (std::abs(dp) < 1e-5) return q;
    const double s = (-d - plane.dot(a)) / dp;
    if (s < -1e-5 || s > 1 + 1e-5) return q;
    const Vector3d rp = a + s * vec;
    double u;
    const Vector3d ra = closest_on_line(rp, own, other, u);
    return (ra - other).squaredNorm() < (own - other).squaredNorm() ? rp : q;
  };
  t1 = slide(t1, p11, p22);
  t2 = slide(t2, p22, p11);
  const double half = 0.5 * L;
  if ((t1.z() < -half || t1.z() > half) && (t2.z() < -half || t2.z() > half)) return r;
  const double sense = long_wrap ? -1.0 : 1.0;
  double theta = spiral_theta(t1, t2, long_wrap), axial = t2.z() - t1.z();
  double length = std::hypot(R * theta, axial);
  if (!single) {
    for (int iterations = 0; iterations < 100;) {
      const int n = std::max(static_cast<int>(length / 0.002), 1);
      if (n < 2) break;  // OpenSim adjusts at the spiral's second sample only
      const double t = 1.0 / n;
      const bool a1 = adjust_tangent_point(p1, t1, spiral(t1, sense, theta, axial, t));
      const bool a2 = adjust_tangent_point(p2, t2, spiral(t1, sense, theta, axial, 1.0 - t));
      if (!a1 && !a2) break;
      ++iterations;
      theta = spiral_theta(t1, t2, long_wrap);
      axial = t2.z() - t1.z();
      length = std::hypot(R * theta, axial);
    }
  }
  r.code = code;
  r.r1 = t1;
  r.r2 = t2;
  r.length = length;
  for (int k = 1; k <= arc; ++k) r.arc.push_back(spiral(t1, sense, theta, axial, k / (arc + 1.0)));
  return r;
}

// The point on the line from a (toward b) nearest the circle of radius R round z in z = 0, reached
// downhill from a; and its squared distance to the circle.
Vector3d circle_closest(double R, const Vector3d& a, const Vector3d& b, double& dist) {
  double mag;
  const Vector3d d = unit(b - a, &mag);
  const auto f = [&](double u) {
    const Vector3d x = a + u * d;
    return x.squaredNorm() + R * R - 2 * R * std::hypot(x.x(), x.y());
  };
  double step = 1e-3 * std::max(mag, 1e-6);
  if (f(step) > f(0.0)) step = -step;
  // Downhill in steps of `step` (a thousandth of the segment) for the first few segment lengths, then
  // in doubling steps: a segment tiny against its distance from the circle (points almost together,
  // far from the torus) would otherwise take up to 1e12 steps to reach the bound of 1e3.
  double lo = 0.0, mid = step;
  for (int n = 0; f(mid + step) < f(mid) && std::abs(mid) < 1e3; ++n) {
    lo = mid;
    mid += step;
    if (n >= 4000) step *= 2;
  }
  double hi = mid + step;
  if (lo > hi) std::swap(lo, hi);
  const double g = (std::sqrt(5.0) - 1) / 2;
  for (int i = 0; i < 200 && hi - lo >= 1e-13; ++i) {
    const double x1 = hi - g * (hi - lo), x2 = lo + g * (hi - lo);
    if (f(x1) < f(x2)) hi = x2;
    else lo = x1;
  }
  const double u = 0.5 * (lo + hi);
  dist = std::sqrt(std::max(f(u), 0.0));
  return a + u * d;
}

Wrap torus_wrap(const Vector3d& p1, const Vector3d& p2, const WrapObject& w, int arc, bool single) {
  Wrap r;
  const double R = w.outer;
  double d1, d2;
  const Vector3d a1 = circle_closest(R, p1, p2, d1), a2 = circle_closest(R, p2, p1, d2);
  bool first;
  if (w.sign != 0) {
    const bool ok1 = sgn(a1[w.axis]) == w.sign, ok2 = sgn(a2[w.axis]) == w.sign;
    if (!ok1 && !ok2) return r;
    first = (ok1 && ok2) ? d1 < d2 : ok1;
  } else {
    first = d1 < d2;
  }
  const Vector3d nearp = first ? a1 : a2;
  const Vector3d c = Vector3d(nearp.x(), nearp.y(), 0.0) * R / std::hypot(nearp.x(), nearp.y());
  const Vector3d x_axis = unit(-c), y_axis(0, 0, -1);
  Matrix3d Rm;
  Rm.row(0) = x_axis;
  Rm.row(1) = y_axis;
  Rm.row(2) = x_axis.cross(y_axis);
  Wrap cw = cylinder_wrap(Rm * (p1 - c), Rm * (p2 - c), w.inner, 10000.0, 0, 1, arc, single);
  if (cw.code != WrapCode::Wrapped && cw.code != WrapCode::Mandatory) return r;
  r.code = WrapCode::Wrapped;
  r.r1 = Rm.transpose() * cw.r1 + c;
  r.r2 = Rm.transpose() * cw.r2 + c;
  r.length = cw.length;
  for (const Vector3d& p : cw.arc) r.arc.push_back(Rm.transpose() * p + c);
  return r;
}

Wrap ellipsoid(const Vector3d& p1, const Vector3d& p2, const WrapObject& w, WrapMethod method, int arc) {
  Wrap r;
  EllipsoidWrapResult e = ellipsoid_wrap(p1, p2, w.dims, w.axis, w.sign, method);
  r.code = e.code;
  if (e.code != WrapCode::Wrapped && e.code != WrapCode::Mandatory) return r;
  r.r1 = e.r1;
  r.r2 = e.r2;
  r.length = e.length;
  if (arc && e.surface.size() >= 2) {  // arc points evenly by arclength along OpenSim's surface polyline
    std::vector<double> acc(1, 0.0);
    for (size_t i = 1; i < e.surface.size(); ++i) acc.push_back(acc.back() + (e.surface[i] - e.surface[i - 1]).norm());
    for (int k = 1; k <= arc; ++k) {
      const double s = acc.back() * k / (arc + 1.0);
      size_t i = std::upper_bound(acc.begin(), acc.end(), s) - acc.begin();
      i = std::min(std::max<size_t>(i, 1), e.surface.size() - 1) - 1;
      const double seg = acc[i + 1] - acc[i];
      const double f = seg > 0 ? (s - acc[i]) / seg : 0.0;
      r.arc.push_back(e.surface[i] + f * (e.surface[i + 1] - e.surface[i]));
    }
  } else if (arc) {
    for (int k = 1; k <= arc; ++k) r.arc.push_back(e.r1 + (e.r2 - e.r1) * k / (arc + 1.0));
  }
  return r;
}

Wrap wrap_segment(const Vector3d& p1, const Vector3d& p2, const WrapObject& w, WrapMethod method, int arc,
                  bool single) {
  switch (w.kind) {
    case WrapKind::Sphere: return sphere_wrap(p1, p2, w, arc);
    case WrapKind::Cylinder: return cylinder_wrap(p1, p2, w.radius, w.length, w.axis, w.sign, arc, single);
    case WrapKind::Torus: return torus_wrap(p1, p2, w, arc, single);
    case WrapKind::Ellipsoid: return ellipsoid(p1, p2, w, method, arc);
  }
  return {};
}

// The inner points pushed away from the chord a-b (or pulled toward it) so that the polyline a,
// inner..., b is `length` long.
void fit_length(const Vector3d& a, const Vector3d& b, std::vector<Vector3d>& inner, double length) {
  if (inner.empty() || length <= 0) return;
  const Vector3d d = unit(b - a);
  std::vector<Vector3d> feet;
  for (const Vector3d& p : inner) feet.push_back(a + (p - a).dot(d) * d);
  const auto total = [&](double s) {
    double out = 0.0;
    Vector3d prev = a;
    for (size_t i = 0; i < inner.size(); ++i) {
      const Vector3d p = feet[i] + s * (inner[i] - feet[i]);
      out += (p - prev).norm();
      prev = p;
    }
    return out + (b - prev).norm();
  };
  if (total(0.0) > length) return;
  double lo = 0.0, hi = 1.0;
  while (total(hi) < length && hi < 1e3) hi *= 2;
  for (int i = 0; i < 60; ++i) {
    const double mid = 0.5 * (lo + hi);
    if (total(mid) < length) lo = mid;
    else hi = mid;
  }
  const double s = 0.5 * (lo + hi);
  for (size_t i = 0; i < inner.size(); ++i) inner[i] = feet[i] + s * (inner[i] - feet[i]);
}

Vector3d place(const Matrix4d& X, const Vector3d& p) { return X.topLeftCorner<3, 3>() * p + X.topRightCorner<3, 1>(); }

}  // namespace

double evaluate(const OsimModel& m, int f, double v) {
  const Function& fn = m.functions[f];
  // NaN in, NaN out: no table lookup at NaN (it compares false with every x, so a search would
  // find no interval and read past the table).
  if (std::isnan(v) && fn.kind != FunctionKind::Constant) return std::numeric_limits<double>::quiet_NaN();
  switch (fn.kind) {
    case FunctionKind::Constant: return fn.a;
    case FunctionKind::Linear: return fn.a * v + fn.b;
    case FunctionKind::Multiplier: return fn.a * evaluate(m, fn.inner, v);
    case FunctionKind::Sine: return fn.a * std::sin(fn.b * v + fn.c) + fn.d;
    case FunctionKind::Polynomial: {
      double y = 0.0;
      for (const double k : fn.x) y = y * v + k;
      return y;
    }
    case FunctionKind::Step: {
      if (v <= fn.a) return fn.c;
      if (v >= fn.b) return fn.d;
      const double t = (v - fn.a) / (fn.b - fn.a);
      return fn.c + (fn.d - fn.c) * t * t * t * (10.0 + t * (6.0 * t - 15.0));
    }
    case FunctionKind::PiecewiseConstant: {
      const size_t k = std::upper_bound(fn.x.begin(), fn.x.end(), v) - fn.x.begin();
      return fn.y[std::min(std::max<size_t>(k, 1), fn.y.size()) - 1];
    }
    case FunctionKind::PiecewiseLinear: {
      const auto& x = fn.x;
      const auto& y = fn.y;
      const size_t n = x.size();
      if (v <= x[0]) return y[0] + (v - x[0]) * (y[1] - y[0]) / (x[1] - x[0]);
      if (v >= x[n - 1]) return y[n - 1] + (v - x[n - 1]) * (y[n - 1] - y[n - 2]) / (x[n - 1] - x[n - 2]);
      // Clamped to an interval of the table whatever the search finds (a table whose x does not
      // rise, or holds NaN, is not sorted for it).
      const size_t u = std::upper_bound(x.begin(), x.end(), v) - x.begin();
      const size_t k = std::min(std::max<size_t>(u, 1), n - 1) - 1;
      return y[k] + (v - x[k]) * (y[k + 1] - y[k]) / (x[k + 1] - x[k]);
    }
    case FunctionKind::Spline: {
      const auto& x = fn.x;
      const size_t n = x.size();
      if (v < x[0]) return fn.y[0] + (v - x[0]) * fn.cb[0];
      if (v > x[n - 1]) return fn.y[n - 1] + (v - x[n - 1]) * fn.cb[n - 1];
      size_t k = std::upper_bound(x.begin(), x.end(), v) - x.begin();
      k = std::min(std::max<size_t>(k, 1), n - 1) - 1;
      const double dx = v - x[k];
      return fn.y[k] + dx * (fn.cb[k] + dx * (fn.cc[k] + dx * fn.cd[k]));
    }
  }
  return 0.0;
}

void OsimModel::validate() const {
  const int nf = static_cast<int>(functions.size()), nq = static_cast<int>(defaults.size());
  const auto fn_ok = [&](int f) { return f >= -1 && f < nf; };
  if (body_count < 1) throw ValidationError("OpenSim model: no bodies (ground is body 0)");
  if (static_cast<int>(joints.size()) != body_count) throw ValidationError("OpenSim model: one joint per body");
  // Every function's data is what its evaluation reads; multipliers end in a function that is none.
  for (int i = 0; i < nf; ++i) {
    const Function& f = functions[i];
    const size_t n = f.x.size();
    const std::string who = "OpenSim model: function " + std::to_string(i);
    switch (f.kind) {
      case FunctionKind::Constant:
      case FunctionKind::Linear:
      case FunctionKind::Sine:
        break;
      case FunctionKind::Polynomial:
        if (n < 1) throw ValidationError(who + ": a polynomial needs at least 1 coefficient");
        break;
      case FunctionKind::Step:
        if (!(f.b > f.a)) throw ValidationError(who + ": a step's end must come after its start");
        break;
      case FunctionKind::PiecewiseConstant:
        if (n < 1 || f.y.size() != n) throw ValidationError(who + ": needs as many y as x values, at least 1");
        break;
      case FunctionKind::PiecewiseLinear:
        if (n < 2 || f.y.size() != n) throw ValidationError(who + ": needs as many y as x values, at least 2");
        break;
      case FunctionKind::Spline:
        if (n < 2 || f.y.size() != n || f.cb.size() != n || f.cc.size() != n || f.cd.size() != n)
          throw ValidationError(who + ": a spline needs x, y and coefficients of one length, at least 2");
        break;
      case FunctionKind::Multiplier: {
        int g = i;
        for (int steps = 0; g >= 0 && g < nf && functions[g].kind == FunctionKind::Multiplier; ++steps) {
          if (steps > nf) throw ValidationError(who + ": multipliers multiply each other in a loop");
          g = functions[g].inner;
        }
        break;
      }
      default:
        throw ValidationError(who + ": unknown kind " + std::to_string(static_cast<int>(f.kind)));
    }
  }
  for (int b = 1; b < body_count; ++b) {
    if (joints[b].parent < 0 || joints[b].parent >= b)
      throw ValidationError("OpenSim model: body " + std::to_string(b) + "'s parent comes after it");
    for (const Axis& a : joints[b].axes)
      if (a.coordinate < -1 || a.coordinate >= nq || !fn_ok(a.function))
        throw ValidationError("OpenSim model: a joint axis names a coordinate or function out of range");
  }
  for (const Function& f : functions)
    if (f.kind == FunctionKind::Multiplier && (f.inner < 0 || f.inner >= nf))
      throw ValidationError("OpenSim model: a multiplier multiplies no function");
  for (const Coupler& c : couplers)
    if (c.dependent < 0 || c.dependent >= nq || c.independent < 0 || c.independent >= nq || c.function < 0 ||
        c.function >= nf)
      throw ValidationError("OpenSim model: a coupler names a coordinate or function out of range");
  for (const Muscle& mu : muscles) {
    if (mu.points.size() < 2) throw ValidationError("OpenSim model: muscle '" + mu.name + "' has fewer than 2 points");
    for (const PathWrap& pw : mu.wraps)
      if (static_cast<int>(pw.method) < 0 || static_cast<int>(pw.method) > 2)
        throw ValidationError("OpenSim model: muscle '" + mu.name + "' names an unknown wrap method");
    for (const PathPoint& p : mu.points) {
      if (p.body < 0 || p.body >= body_count || p.condition >= nq)
        throw ValidationError("OpenSim model: muscle '" + mu.name + "' has a point out of range");
      for (int k = 0; k < 3; ++k)
        if (p.moving && (p.moving_coordinate[k] >= nq || !fn_ok(p.moving_function[k]) || p.moving_function[k] < 0))
          throw ValidationError("OpenSim model: muscle '" + mu.name + "' has a moving point out of range");
    }
    for (const PathWrap& pw : mu.wraps)
      if (pw.object < 0 || pw.object >= static_cast<int>(wraps.size()))
        throw ValidationError("OpenSim model: muscle '" + mu.name + "' wraps over an object out of range");
  }
  for (const WrapObject& w : wraps) {
    if (w.body < 0 || w.body >= body_count) throw ValidationError("OpenSim model: a wrap object's body is out of range");
    if (static_cast<int>(w.kind) < 0 || static_cast<int>(w.kind) > 3 || w.axis < 0 || w.axis > 2 || w.sign < -1 ||
        w.sign > 1)
      throw ValidationError("OpenSim model: a wrap object's kind, axis or sign is out of range");
  }
}

void resolve(const OsimModel& m, double* q) {
  for (size_t i = 0; i < m.couplers.size(); ++i) {
    const Coupler& c = m.couplers[i];
    const double v = q[c.independent], out = evaluate(m, c.function, v);
    // An infinite or NaN value, or one a function turns into one (0 * inf, a slope times 1e300), is
    // refused here rather than carried into the frames as NaN.
    if (!std::isfinite(out))
      throw ValidationError("OpenSim model: coupler " + std::to_string(i) + " makes coordinate " +
                            std::to_string(c.dependent) + " " + std::to_string(out) + " from coordinate " +
                            std::to_string(c.independent) + " = " + std::to_string(v));
    q[c.dependent] = out;
  }
}

void body_frames(const OsimModel& m, const double* q, std::vector<Matrix4d>& X) {
  X.resize(m.body_count);
  X[0].setIdentity();
  for (int b = 1; b < m.body_count; ++b) {
    const Joint& j = m.joints[b];
    Matrix3d R = Matrix3d::Identity();
    Vector3d p = Vector3d::Zero();
    for (const Axis& a : j.axes) {
      const double v = a.coordinate >= 0 ? q[a.coordinate] : 0.0;
      const double amount = a.function >= 0 ? evaluate(m, a.function, v) : v;
      if (a.rotation) R = R * rot(a.axis, amount);
      else p += amount * a.axis;
    }
    Matrix4d FM = Matrix4d::Identity();
    FM.topLeftCorner<3, 3>() = R;
    FM.topRightCorner<3, 1>() = p;
    X[b] = X[j.parent] * j.X_PF * FM * j.X_MB;
  }
}

double path_length(const OsimModel& m, int mi, const std::vector<Matrix4d>& X, const double* q,
                   std::vector<Vector3d>* polyline, int arc) {
  const Muscle& mu = m.muscles[mi];
  struct Entry {
    Vector3d pos;
    int index;       // in the path point set, -1 for wrap points
    int wrap = -1;   // the wrap object of a wrap point
    int pathwrap = -1;  // the muscle's PathWrap that placed a wrap point
    int slot = -1;      // a wrap point's slot in `seen` (2 per PathWrap)
    double length = 0.0;
    std::vector<Vector3d> arc;
  };
  std::vector<Entry> pts;
  std::vector<char> active(mu.points.size(), 0);
  for (size_t i = 0; i < mu.points.size(); ++i) {
    const PathPoint& p = mu.points[i];
    if (p.condition >= 0) {
      const double v = q[p.condition];
      if (!(p.lo - kConditionTolerance <= v && v <= p.hi + kConditionTolerance)) continue;
    }
    Vector3d local = p.local;
    if (p.moving)
      for (int k = 0; k < 3; ++k)
        local[k] = evaluate(m, p.moving_function[k], p.moving_coordinate[k] >= 0 ? q[p.moving_coordinate[k]] : 0.0);
    pts.push_back({place(X[p.body], local), static_cast<int>(i)});
    active[i] = 1;
  }
  // Where OpenSim's lengths see a wrap point: Point::getLocationInGround caches a point's place in
  // ground the first time it is asked for in a realization, and setting a wrap point's location again
  // (a later round placing that wrap's tangent points anew) does not clear it. So the straight parts
  // of the length (calcLengthAfterPathComputation, calcPathLengthChange) see each wrap point where it
  // was when first measured, while the wraps themselves (wrapPathSegment, which reads the point's
  // location in its body) see where it is now. A path with one wrap measures its points once.
  std::vector<Vector3d> seen(2 * mu.wraps.size());
  std::vector<char> was_seen(2 * mu.wraps.size(), 0);
  const auto ground = [&](const Entry& e) -> Vector3d {
    if (e.slot < 0) return e.pos;
    if (!was_seen[e.slot]) seen[e.slot] = e.pos, was_seen[e.slot] = 1;
    return seen[e.slot];
  };
  const auto total = [&]() {
    double out = 0.0;
    for (size_t k = 1; k < pts.size(); ++k) {
      const Entry &a = pts[k - 1], &b = pts[k];
      out += (a.wrap >= 0 && a.wrap == b.wrap) ? b.length : (ground(a) - ground(b)).norm();
    }
    return out;
  };
  // OpenSim's GeometryPath::applyWrapObjects. Each PathWrap in turn (the PathWrapSet's order, but
  // for the swap below) takes its own tangent points out of the current path, which still holds the
  // other wraps' tangent points as path points, and tries every segment between the first and the
  // last active path point of its range (but one between two tangent points of one wrap object): the
  // first mandatory wrap, else the wrap that lengthens its segment least; its two tangent points go
  // into the path. With two wraps or more this is repeated (at most 8 times) until the path's length
  // changes by less than 0.5 mm from one round to the next: OpenSim's own stopping rule, so where
  // it stops before the wraps settle, so does this.
  const int n_points = static_cast<int>(mu.points.size());
  const int n_wraps = static_cast<int>(mu.wraps.size());
  const bool single = n_wraps == 1;
  const int passes = n_wraps < 2 ? 1 : 8;
  std::vector<int> order(n_wraps);
  for (int i = 0; i < n_wraps; ++i) order[i] = i;
  std::vector<WrapCode> result(n_wraps, WrapCode::NoWrap);
  const auto remove_wrap = [&](int pw_index) {
    pts.erase(std::remove_if(pts.begin(), pts.end(), [&](const Entry& e) { return e.pathwrap == pw_index; }), pts.end());
  };
  double last = std::numeric_limits<double>::infinity();
  bool stop = false;
  for (int pass = 0; pass < passes && n_wraps > 0 && !stop; ++pass) {
    for (int i = 0; i < n_wraps && !stop; ++i) {
      result[i] = WrapCode::NoWrap;
      const int pwi = order[i];
      const PathWrap& pw = mu.wraps[pwi];
      const WrapObject& w = m.wraps[pw.object];
      remove_wrap(pwi);
      if (!w.active) continue;
      const int lo = pw.start < 1 ? 0 : pw.start - 1, hi = pw.end < 1 ? n_points - 1 : pw.end - 1;
      int first = -1, last_pt = -1;
      for (int k = lo; k <= hi && k < n_points; ++k)
        if (active[k]) { first = k; break; }
      for (int k = std::min(hi, n_points - 1); k >= lo; --k)
        if (active[k]) { last_pt = k; break; }
      int start = -1, end = -1;
      for (size_t k = 0; k < pts.size(); ++k) {
        if (first >= 0 && pts[k].index == first) start = static_cast<int>(k);
        if (last_pt >= 0 && pts[k].index == last_pt) end = static_cast<int>(k);
      }
      // OpenSim returns from the whole wrapping here (no active point in the range): the wraps
      // after this one, and the later rounds, are not applied.
      if (start < 0 || end < 0) {
        stop = true;
        break;
      }
      const Matrix4d Xw = X[w.body] * w.X;
      const Matrix3d Rw = Xw.topLeftCorner<3, 3>();
      const Vector3d tw = Xw.topRightCorner<3, 1>();
      int best_k = -1;
      Wrap best;
      double best_change = std::numeric_limits<double>::infinity();
      for (int k = start; k < end; ++k) {
        const Entry &a = pts[k], &b = pts[k + 1];
        if (a.wrap >= 0 && a.wrap == b.wrap) continue;
        Wrap r = wrap_segment(Rw.transpose() * (a.pos - tw), Rw.transpose() * (b.pos - tw), w, pw.method, arc, single);
        result[i] = r.code;  // OpenSim keeps the last segment's answer
        if (r.code == WrapCode::Mandatory) {
          best = std::move(r);
          best_k = k;
          break;
        }
        if (r.code == WrapCode::Wrapped) {
          const Vector3d g1 = Rw * r.r1 + tw, g2 = Rw * r.r2 + tw;
          const Vector3d ga = ground(a), gb = ground(b);
          const double change = (ga - g1).norm() + r.length + (g2 - gb).norm() - (ga - gb).norm();
          if (change < best_change) {
            best_change = change;
            best = std::move(r);
            best_k = k;
          }
        }
      }
      if (best_k >= 0) {
        Entry e1{Rw * best.r1 + tw, -1, pw.object, pwi, 2 * pwi, 0.0, {}};
        Entry e2{Rw * best.r2 + tw, -1, pw.object, pwi, 2 * pwi + 1, best.length, {}};
        for (const Vector3d& p : best.arc) e2.arc.push_back(Rw * p + tw);
        pts.insert(pts.begin() + best_k + 1, {std::move(e1), std::move(e2)});
      }
    }
    if (stop) break;
    const double length = total();
    if (std::abs(length - last) < 0.0005) break;
    last = length;
    // After the first round of two wraps or more: if the first wrapped nothing and a point of the
    // path lay inside the second, OpenSim takes the second before the first from then on (and
    // takes the first's tangent points out of the path).
    if (pass == 0 && n_wraps > 1 && result[0] == WrapCode::NoWrap && result[1] == WrapCode::Inside) {
      order[0] = 1;
      order[1] = 0;
      remove_wrap(0);
    }
  }
  const double length = total();
  if (polyline) {  // the points where the length sees them (so the polyline is as long as the path)
    polyline->clear();
    for (size_t k = 0; k < pts.size(); ++k) {
      if (k > 0 && pts[k].wrap >= 0 && pts[k - 1].wrap == pts[k].wrap && !pts[k].arc.empty()) {
        std::vector<Vector3d> inner = pts[k].arc;
        fit_length(ground(pts[k - 1]), ground(pts[k]), inner, pts[k].length);
        polyline->insert(polyline->end(), inner.begin(), inner.end());
      }
      polyline->push_back(ground(pts[k]));
    }
  }
  return length;
}

void shown_points(const OsimModel& m, int mi, const std::vector<Matrix4d>& X, const double* q,
                  std::vector<Vector3d>& out) {
  const Muscle& mu = m.muscles[mi];
  const int n = static_cast<int>(mu.points.size());
  const auto active = [&](int i) {
    const PathPoint& p = mu.points[i];
    if (p.condition < 0) return true;
    const double v = q[p.condition];
    return p.lo - kConditionTolerance <= v && v <= p.hi + kConditionTolerance;
  };
  const auto at = [&](int i) {
    const PathPoint& p = mu.points[i];
    Vector3d local = p.local;
    if (p.moving)
      for (int k = 0; k < 3; ++k)
        local[k] = evaluate(m, p.moving_function[k], p.moving_coordinate[k] >= 0 ? q[p.moving_coordinate[k]] : 0.0);
    return place(X[p.body], local);
  };
  out.resize(n);
  for (int i = 0; i < n; ++i) {
    int j = i;
    if (!active(i)) {
      j = -1;
      for (int k = i - 1; k >= 0 && j < 0; --k)
        if (active(k)) j = k;
      for (int k = i + 1; k < n && j < 0; ++k)
        if (active(k)) j = k;
      if (j < 0) j = i;
    }
    out[i] = at(j);
  }
}

void moment_arms(const OsimModel& m, const double* q, int coordinate, double step, double* out) {
  if (coordinate < 0 || coordinate >= static_cast<int>(m.defaults.size()))
    throw ValidationError("OpenSim model: no coordinate " + std::to_string(coordinate));
  std::vector<double> up(q, q + m.defaults.size()), down = up;
  up[coordinate] += step;
  down[coordinate] -= step;
  resolve(m, up.data());
  resolve(m, down.data());
  std::vector<Matrix4d> Xu, Xd;
  body_frames(m, up.data(), Xu);
  body_frames(m, down.data(), Xd);
  for (size_t i = 0; i < m.muscles.size(); ++i)
    out[i] = -(path_length(m, static_cast<int>(i), Xu, up.data()) - path_length(m, static_cast<int>(i), Xd, down.data())) /
             (2 * step);
}

}  // namespace musclerig::osim
