// OpenSim's WrapEllipsoid, ported line by line from MuscleRig's first, Python implementation (itself
// following OpenSim 4.6's WrapEllipsoid.cpp): the function names, the constants and the order of
// the arithmetic follow it, so the two agreed to rounding.
#include "musclerig/osim/wrap_ellipsoid.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include <Eigen/Geometry>
#include <Eigen/LU>

#include "musclerig/core/errors.h"

namespace musclerig::osim {

namespace {

using Eigen::Matrix4d;
using Eigen::Vector3d;
using Eigen::Vector4d;

constexpr double kEllipsoidTiny = 1e-8;    // calc_tangent_point's convergence: squared residual
constexpr double kMuBlendMin = 0.7073;     // hybrid: at or below, 100 % fan
constexpr double kMuBlendMax = 0.9;        // hybrid: at or above, 100 % axial
constexpr int kNumFanSamples = 300;        // fan: chord samples 1 .. 298 of 300
constexpr double kSvBoundaryBlend = 0.3;   // hybrid: the axial share fades over the chord's ends
constexpr double kSegmentLength = 0.001;   // m: the surface polyline's segment length
constexpr int kMaxSegments = 499;
constexpr double kRoundoffError = 2e-13;   // SIMM's EQUAL_WITHIN_ERROR
constexpr double kEps = std::numeric_limits<double>::epsilon();
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kPi = 3.141592653589793;  // Python's math.pi

// IEEE semantics throughout (no -ffast-math): a / 0 is +-inf or NaN, sqrt and acos of an argument
// out of their domain are NaN, as the Python's _div, _sqrt and _acos.

bool near_zero(double x) { return std::abs(x) <= kRoundoffError; }

int dsign(double x) { return x >= 0.0 ? 1 : -1; }  // SIMM's DSIGN: zero counts as positive

// v normalised, or zero when shorter than machine epsilon (OpenSim's NormalizeOrZero).
Vector3d unit(const Vector3d& v) {
  const double n = std::sqrt(v.dot(v));
  if (n >= kEps) return v / n;
  return Vector3d::Zero();
}

double sq(double x) { return x * x; }

// ---- nearest points (Graphics Gems IV, as OpenSim) --------------------------------------------

// The point (x, y) of the ellipse (x/a)^2 + (y/b)^2 = 1 nearest (u, v); the last Newton iterate
// is returned even unconverged, as OpenSim does.
void closest_point_on_ellipse(double a, double b, double u, double v, double& x, double& y) {
  const double a2 = a * a, b2 = b * b;
  const bool near_x = near_zero(u), near_y = near_zero(v);
  if (near_x && near_y) {
    if (a < b) {
      x = u < 0.0 ? -a : a;
      y = v;
    } else {
      x = u;
      y = v < 0.0 ? -b : b;
    }
    return;
  }
  if (near_x) {
    if (a >= b || std::abs(v) >= b - a2 / b) {
      x = u;
      y = v >= 0 ? b : -b;
      return;
    }
    y = b2 * v / (b2 - a2);
    x = a * std::sqrt(std::abs(1 - sq(y / b)));
    return;
  }
  if (near_y) {
    if (b >= a || std::abs(u) >= a - b2 / a) {
      x = u >= 0 ? a : -a;
      y = v;
      return;
    }
    x = a2 * u / (a2 - b2);
    y = b * std::sqrt(std::abs(1 - sq(x / a)));
    return;
  }
  const double a2u2 = a2 * u * u, b2v2 = b2 * v * v;
  double t = sq(u / a) + sq(v / b) < 1.0 ? 0.0 : std::max(a, b) * std::hypot(u, v);
  double P = 0.0, Q = 0.0;
  for (int it = 0; it < 64; ++it) {
    P = t + a2;
    Q = t + b2;
    const double f = P * P * Q * Q - a2u2 * Q * Q - b2v2 * P * P;
    if (std::abs(f) < 1e-9) break;
    t -= f / (2.0 * (P * Q * (P + Q) - a2u2 * Q - b2v2 * P));
  }
  x = a2 * u / P;
  y = b2 * v / Q;
}

// The root t of sum(k_i / (t + a_i^2)^2) = 1 that gives the nearest surface point, by bisection.
double secular_root(double a2u2, double b2v2, double c2w2, double a2, double b2, double c2,
                    bool inside) {
  auto g = [&](double t) {
    return a2u2 / sq(t + a2) + b2v2 / sq(t + b2) + c2w2 / sq(t + c2) - 1.0;
  };
  const double lo = -std::min({a2, b2, c2});
  double hi = inside ? 0.0 : 1.0;
  while (!inside && g(hi) > 0.0) hi *= 2.0;
  double lo_t = lo + 1e-300;
  for (int it = 0; it < 200; ++it) {
    const double mid = 0.5 * (lo_t + hi);
    if (mid == lo_t || mid == hi) break;
    if (g(mid) > 0.0)
      lo_t = mid;
    else
      hi = mid;
  }
  return 0.5 * (lo_t + hi);
}

bool closest_point(const Vector3d& a, const Vector3d& p, Vector3d& out, int special_axis = -1,
                   bool robust = false) {
  return detail::closest_point_on_ellipsoid(a[0], a[1], a[2], p, special_axis, robust, &out);
}

// ---- the wrapping plane's c1 ------------------------------------------------------------------

struct PlanePoint {
  Vector3d c1;
  bool has_fan = false;    // the Python's fan_weight is not None
  double fan_weight = 0.0;
  double t_best = 0.0;     // the axial crossing's parameter on r1 -> r2
};

PlanePoint plane_point(const Vector3d& r1, const Vector3d& r2, const Vector3d& p1p2, const Vector3d& a,
                       WrapMethod method) {
  PlanePoint out;
  const Vector3d r1r2 = r2 - r1;
  if (method == WrapMethod::Midpoint) {
    const Vector3d sv = r1 + 0.5 * r1r2;
    closest_point(a, sv, out.c1, -1, true);
    out.t_best = 0.5;
    return out;
  }
  const Vector3d mu = unit(p1p2).cwiseAbs();
  Vector3d t;
  Vector3d t_c1[3];
  for (int i = 0; i < 3; ++i) {
    t[i] = -r1[i] / r1r2[i];  // where the line crosses each coordinate plane
    const Vector3d t_sv = r1 + t[i] * r1r2;
    closest_point(a, t_sv, t_c1[i], i);  // a special axis always answers
  }
  int best = 0;
  for (int i = 1; i < 3; ++i)
    if (mu[i] > mu[best]) best = i;
  double mub = mu[best];
  const double tb = t[best];
  out.t_best = tb;
  if (method == WrapMethod::Axial) {
    out.c1 = t_c1[best];
    return out;
  }
  // hybrid
  Vector3d c1 = t_c1[best];  // the Python's c1 (None when mub <= kMuBlendMin: then unused)
  if (mub > kMuBlendMin) {
    double s = 1.0;
    if (tb < 0.0 || tb > 1.0)
      s = 0.0;
    else if (tb < kSvBoundaryBlend)
      s = tb / kSvBoundaryBlend;
    else if (tb > 1.0 - kSvBoundaryBlend)
      s = (1.0 - tb) / kSvBoundaryBlend;
    if (s < 1.0) mub = kMuBlendMin + s * (mub - kMuBlendMin);
  }
  if (mub >= kMuBlendMax) {
    out.c1 = c1;
    return out;
  }
  // The fan: the mean direction from chord points to their nearest surface points.
  const Vector3d mid = r1 + 0.5 * r1r2;
  Vector3d blade = t_c1[0];  // OpenSim's scratch slot: kept when a projection fails
  Vector3d total = Vector3d::Zero();
  for (int i = 1; i < kNumFanSamples - 1; ++i) {
    const Vector3d sv = r1 + (static_cast<double>(i) / kNumFanSamples) * r1r2;
    closest_point(a, sv, blade);  // left alone when Newton fails
    total += unit(blade - sv);
  }
  const Vector3d fan = mid + unit(total);
  out.has_fan = true;
  if (mub <= kMuBlendMin) {
    // OpenSim keeps the previous wrap's c1 when this projection fails: finished by bisection.
    closest_point(a, fan, out.c1, -1, true);
    out.fan_weight = 1.0;
    return out;
  }
  const double tt = (mub - kMuBlendMin) / (kMuBlendMax - kMuBlendMin);
  Vector3d fan_c1 = t_c1[1];  // OpenSim's scratch slot t_c1[1] when the projection fails
  closest_point(a, fan, fan_c1);
  const Vector3d blend = tt * c1 + (1.0 - tt) * fan_c1;
  out.c1 = c1;
  closest_point(a, blend, out.c1);  // c1 when it fails
  out.fan_weight = 1.0 - tt;
  return out;
}

// OpenSim's quadrant rule for a c1 on the wrong side of the quadrant's plane: false when c1 is on
// the right side already; else c1 mirrored (and, with a fan share, pulled back toward the plane)
// and the tangent searches' start point, the mirrored c1.
bool apply_quadrant(const PlanePoint& pp, int axis, int sign, const Vector3d& a, Vector3d& c1,
                    Vector3d& start) {
  const Vector3d& c = pp.c1;
  if (dsign(c[axis]) == sign) return false;
  Vector3d flipped = c;
  flipped[axis] = -flipped[axis];
  // An axial c1 is only mirrored (OpenSim's test for "no fan weight yet" is never true).
  if (!pp.has_fan || pp.fan_weight <= 0.0) {
    c1 = flipped;
    start = flipped;
    return true;
  }
  const double w = std::min(pp.fan_weight, 1.0);
  Vector3d pulled = flipped;
  pulled[axis] += w * (0.5 * (c[axis] + flipped[axis]) - flipped[axis]);
  c1 = pulled;
  closest_point(a, pulled, c1);  // pulled when it fails
  start = flipped;
  return true;
}

// ---- tangent points ---------------------------------------------------------------------------

Vector4d tangent_residuals(const Vector3d& r, double d, const Vector3d& p, const Vector3d& a2,
                           const Vector3d& vs, double vs4) {
  const Vector3d n = (2.0 * r).cwiseQuotient(a2);
  const double e1 = r[0] * r[0] / a2[0] + r[1] * r[1] / a2[1] + r[2] * r[2] / a2[2] - 1.0;
  return Vector4d(vs.dot(r) + vs4, e1, n.dot(r) + d, n.dot(p) + d);
}

// The point of the (scaled, centred) ellipsoid in the plane vs.x + vs4 = 0 whose tangent line
// reaches p, searched from r by OpenSim's damped Gauss-Newton iteration.
Vector3d calc_tangent_point(double pe, Vector3d r, const Vector3d& p, const Vector3d& a,
                            const Vector3d& vs, double vs4) {
  if (std::abs(pe) < 0.0001) return p;
  const Vector3d a2 = a.cwiseProduct(a);
  double d = -((2.0 * r).cwiseQuotient(a2)).dot(r);
  Vector4d ee = tangent_residuals(r, d, p, a2, vs, vs4);
  double ssq = ee.dot(ee), ssqo = ssq;
  double alpha = 0.01;
  const Vector3d up = unit(p);  // p - m, m being the centre
  for (int iter = 0; iter < 50; ++iter) {
    if (!(ssq > kEllipsoidTiny)) break;
    Matrix4d D;  // D(i, j) = d ee[j] / d (r0, r1, r2, d)[i]
    D.block<3, 1>(0, 0) = vs;
    D.block<3, 1>(0, 1) = (2.0 * r).cwiseQuotient(a2);
    D.block<3, 1>(0, 2) = (4.0 * r).cwiseQuotient(a2);
    D.block<3, 1>(0, 3) = (2.0 * p).cwiseQuotient(a2);
    D.row(3) << 0.0, 0.0, 1.0, 1.0;
    const double pcos = unit(p - r).dot(up);
    const double dd = pcos > 0.1 ? 1.0 - std::pow(pcos, 100.0) : 1.0;
    const Vector4d v = -(D * ee);
    Matrix4d DD = D * D.transpose();
    const Vector4d diag = DD.diagonal();
    Vector4d vt = Vector4d::Zero();
    int k = 0;
    while (ssq >= ssqo && k < 1000) {  // raise the damping until a step lowers the residual
      DD.diagonal() = diag * (1.0 + alpha);
      const Eigen::PartialPivLU<Matrix4d> lu(DD);
      bool singular = false;
      for (int i = 0; i < 4; ++i)
        if (lu.matrixLU()(i, i) == 0.0) singular = true;
      if (singular)  // exactly singular (only with NaN input): as SimTK, NaN
        vt.setConstant(kNaN);
      else
        vt = dd * (lu.inverse() * v) / 16.0;
      r += vt.head<3>();
      d += vt[3];
      ee = tangent_residuals(r, d, p, a2, vs, vs4);
      ssqo = ssq;
      ssq = ee.dot(ee);
      alpha *= 4.0;
      ++k;
    }
    alpha /= 8.0;
    double fakt = 0.5;
    k = 0;
    while (ssq <= ssqo && k < 1000) {  // then lengthen the step while it keeps lowering it
      fakt *= 2.0;
      r += vt.head<3>() * fakt;
      d += vt[3] * fakt;
      ee = tangent_residuals(r, d, p, a2, vs, vs4);
      ssqo = ssq;
      ssq = ee.dot(ee);
      ++k;
    }
    r -= vt.head<3>() * fakt;
    d -= vt[3] * fakt;
    ee = tangent_residuals(r, d, p, a2, vs, vs4);
    ssq = ssqo = ee.dot(ee);
  }
  return r;
}

// ---- the surface path -------------------------------------------------------------------------

// The surface path from r1 to r2 in the plane vs.x + vs4 = 0 (scaled coordinates) into pts
// ([r1, ..., r2]); returns its length (scaled). Rays from a0, the plane's point on the axis most
// normal to it, turned evenly from a0->r1 to a0->r2 (the long way round if far_side).
double distance_on_ellipsoid(const Vector3d& r1, const Vector3d& r2, const Vector3d& a, const Vector3d& vs,
                             double vs4, bool far_side, double factor, std::vector<Vector3d>& pts) {
  pts.clear();
  const double chord = (r1 - r2).norm();
  const double segments = chord / factor / kSegmentLength;
  // chord / factor < SEGMENT_LENGTH: the chord. A NaN chord (only from NaN tangent points, where
  // the Python's int() would raise) gives the chord too: NaN.
  if (chord / factor < kSegmentLength || std::isnan(segments)) {
    pts.reserve(2);
    pts.push_back(r1);
    pts.push_back(r2);
    return chord;
  }
  const int n = segments >= kMaxSegments ? kMaxSegments : static_cast<int>(segments);
  pts.reserve(static_cast<size_t>(n) + 1);
  int k = 0;
  for (int i = 1; i < 3; ++i)
    if (std::abs(vs[i]) > std::abs(vs[k])) k = i;
  Vector3d a0 = Vector3d::Zero();
  a0[k] = -vs4 / vs[k];
  const Vector3d ar1 = unit(r1 - a0), ar2 = unit(r2 - a0);
  const double phi0 = std::acos(ar1.dot(ar2));
  const double dphi = far_side ? -(2.0 * kPi - phi0) / n : phi0 / n;
  const Vector3d z = unit(ar1.cross(ar2));
  const Vector3d y = z.cross(ar1);
  const Vector3d f2 = a0.cwiseQuotient(a);
  const double cc = f2.dot(f2) - 1.0;
  pts.push_back(r1);
  for (int i = 1; i < n; ++i) {
    const double phi = i * dphi;
    const Vector3d ray = std::cos(phi) * ar1 + std::sin(phi) * y;
    const Vector3d f1 = ray.cwiseQuotient(a);
    const double aa = f1.dot(f1), bb = 2.0 * f1.dot(f2);
    const double mu = (-bb + std::sqrt(bb * bb - 4.0 * aa * cc)) / (2.0 * aa);
    pts.push_back(a0 + mu * ray);
  }
  pts.push_back(r2);
  double length = 0.0;
  for (size_t i = 1; i < pts.size(); ++i) length += (pts[i] - pts[i - 1]).norm();
  return length;
}

}  // namespace

namespace detail {

bool closest_point_on_ellipsoid(double a, double b, double c, const Vector3d& p, int special_axis,
                                bool robust, Vector3d* out) {
  const double u = p[0], v = p[1], w = p[2];
  if (special_axis < 0) {
    double best = std::numeric_limits<double>::infinity();
    const double dims[3] = {a, b, c};
    for (int i = 0; i < 3; ++i) {
      if (near_zero(p[i])) {
        const double s = dims[i == 0 ? 1 : 0] + dims[i == 2 ? 1 : 2];  // the other two, in order
        if (best > s) {
          special_axis = i;
          best = s;
        }
      }
    }
  }
  if (special_axis == 0) {
    double y, z;
    closest_point_on_ellipse(b, c, v, w, y, z);
    *out = Vector3d(u, y, z);
    return true;
  }
  if (special_axis == 1) {
    double z, x;
    closest_point_on_ellipse(c, a, w, u, z, x);
    *out = Vector3d(x, v, z);
    return true;
  }
  if (special_axis == 2) {
    double x, y;
    closest_point_on_ellipse(a, b, u, v, x, y);
    *out = Vector3d(x, y, w);
    return true;
  }
  const double a2 = a * a, b2 = b * b, c2 = c * c;
  const double a2u2 = a2 * u * u, b2v2 = b2 * v * v, c2w2 = c2 * w * w;
  const bool inside = sq(u / a) + sq(v / b) + sq(w / c) < 1.0;
  double t = inside ? 0.0 : std::max({a, b, c}) * std::sqrt(u * u + v * v + w * w);
  for (int it = 0; it < 64; ++it) {
    const double P = t + a2, Q = t + b2, R = t + c2;
    const double f = P * P * Q * Q * R * R - a2u2 * Q * Q * R * R - b2v2 * P * P * R * R -
                     c2w2 * P * P * Q * Q;
    if (std::abs(f) < 1e-9) {
      *out = Vector3d(a2 * u / P, b2 * v / Q, c2 * w / R);
      return true;
    }
    const double fp = 2.0 * (P * Q * R * (Q * R + P * R + P * Q) - a2u2 * Q * R * (Q + R) -
                             b2v2 * P * R * (P + R) - c2w2 * P * Q * (P + Q));
    t -= f / fp;
  }
  if (!robust) return false;
  t = secular_root(a2u2, b2v2, c2w2, a2, b2, c2, inside);
  *out = Vector3d(a2 * u / (t + a2), b2 * v / (t + b2), c2 * w / (t + c2));
  return true;
}

}  // namespace detail

EllipsoidWrapResult ellipsoid_wrap(const Vector3d& p1_in, const Vector3d& p2_in, const Vector3d& dims,
                                   int quadrant_axis, int quadrant_sign, WrapMethod method) {
  if (!(dims[0] > 0.0 && dims[1] > 0.0 && dims[2] > 0.0))
    throw ValidationError("WrapEllipsoid: dimensions must be 3 positive semi-axes, got (" +
                          std::to_string(dims[0]) + ", " + std::to_string(dims[1]) + ", " +
                          std::to_string(dims[2]) + ")");
  if (quadrant_sign < -1 || quadrant_sign > 1)
    throw ValidationError("WrapEllipsoid: quadrant sign must be -1, 0 or +1, got " +
                          std::to_string(quadrant_sign));
  if (quadrant_sign != 0 && (quadrant_axis < 0 || quadrant_axis > 2))
    throw ValidationError("WrapEllipsoid: quadrant axis must be 0, 1 or 2, got " +
                          std::to_string(quadrant_axis));
  if (method != WrapMethod::Hybrid && method != WrapMethod::Midpoint && method != WrapMethod::Axial)
    throw ValidationError("WrapEllipsoid: method must be hybrid, midpoint or axial");

  EllipsoidWrapResult res;
  const double factor = 3.0 / (dims[0] + dims[1] + dims[2]);
  const Vector3d p1 = p1_in * factor, p2 = p2_in * factor, a = dims * factor;
  const double p1e = sq(p1[0] / a[0]) + sq(p1[1] / a[1]) + sq(p1[2] / a[2]) - 1.0;
  const double p2e = sq(p2[0] / a[0]) + sq(p2[1] / a[1]) + sq(p2[2] / a[2]) - 1.0;
  if (p1e < -0.0001 || p2e < -0.0001) {
    res.code = WrapCode::Inside;
    return res;
  }
  if (std::abs(unit(p1).dot(unit(p2)) - 1.0) < 0.0001) return res;  // the ends seen as one
  const Vector3d p1p2 = p1 - p2;
  const Vector3d f1 = p1p2.cwiseQuotient(a), f2 = p2.cwiseQuotient(a);
  const double aa = f1.dot(f1), bb = 2.0 * f1.dot(f2), cc = f2.dot(f2) - 1.0;
  const double disc = bb * bb - 4.0 * aa * cc;
  if (disc < 0.0) return res;
  const double l1 = (-bb + std::sqrt(disc)) / (2.0 * aa), l2 = (-bb - std::sqrt(disc)) / (2.0 * aa);
  if (!(0.0 < l1 && l1 < 1.0) || !(0.0 < l2 && l2 < 1.0)) return res;
  Vector3d r1 = p2 + l1 * p1p2, r2 = p2 + l2 * p1p2;  // where the line enters and leaves

  const PlanePoint pp = plane_point(r1, r2, p1p2, a, method);
  Vector3d c1 = pp.c1;
  // Tangent searches start at c1, but for "axial" only when its crossing lies within the chord.
  if (method != WrapMethod::Axial || (0.0 < pp.t_best && pp.t_best < 1.0)) r1 = r2 = c1;
  if (quadrant_sign != 0) {
    Vector3d moved_c1, start;
    if (apply_quadrant(pp, quadrant_axis, quadrant_sign, a, moved_c1, start)) {
      c1 = moved_c1;
      r1 = r2 = start;
    }
  }
  const Vector3d vs = unit(p1p2.cross(p1 - c1));
  const double vs4 = -vs.dot(c1);
  r1 = calc_tangent_point(p1e, r1, p1, a, vs, vs4);
  r2 = calc_tangent_point(p2e, r2, p2, a, vs, vs4);
  std::vector<Vector3d>& pts = res.surface;
  double length = distance_on_ellipsoid(r1, r2, a, vs, vs4, false, factor, pts);
  if (quadrant_sign != 0 && pts.size() > 2) {
    // A path leaving a tangent point backwards (toward its end) is the wrong way round.
    if (unit(p1 - r1).dot(unit(pts[1] - r1)) > 0.0 ||
        unit(p2 - r2).dot(unit(pts[pts.size() - 2] - r2)) > 0.0)
      length = distance_on_ellipsoid(r1, r2, a, vs, vs4, true, factor, pts);
  }
  for (Vector3d& q : pts) q /= factor;
  res.code = WrapCode::Mandatory;
  res.r1 = r1 / factor;
  res.r2 = r2 / factor;
  res.length = length / factor;
  return res;
}

}  // namespace musclerig::osim
