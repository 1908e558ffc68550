#include "musclerig/skin/primitive.h"

#include <algorithm>
#include <cmath>

#include "musclerig/core/errors.h"

namespace musclerig::skin {

namespace {

bool finite_shape(const EllipsoidShape& s) {
  return s.centre.allFinite() && s.axes.allFinite() && s.rotation.coeffs().allFinite() &&
         s.rotation.coeffs().norm() > 1e-9;
}

// Fritsch-Carlson-limited tangent at the middle knot from the two secants and the chord slope.
double middle_tangent(double d0, double d1, double chord) {
  if (d0 * d1 <= 0.0) return 0.0;
  const double limit = 3.0 * std::min(std::abs(d0), std::abs(d1));
  return std::copysign(std::min(std::abs(chord), limit), d0);
}

// Cubic Hermite on [0, 1]: value at s with end values y0, y1 and end slopes (per unit of s) m0, m1.
double hermite(double s, double y0, double y1, double m0, double m1) {
  const double s2 = s * s, s3 = s2 * s;
  return (2 * s3 - 3 * s2 + 1) * y0 + (s3 - 2 * s2 + s) * m0 + (-2 * s3 + 3 * s2) * y1 + (s3 - s2) * m1;
}

Eigen::Vector3d log_map(const Eigen::Quaterniond& q) {
  Eigen::AngleAxisd aa(q.normalized());
  double angle = aa.angle();
  Eigen::Vector3d axis = aa.axis();
  if (angle > M_PI) angle -= 2 * M_PI;
  return axis * angle;
}

Eigen::Quaterniond exp_map(const Eigen::Vector3d& v) {
  const double a = v.norm();
  if (a < 1e-12) return Eigen::Quaterniond::Identity();
  return Eigen::Quaterniond(Eigen::AngleAxisd(a, v / a));
}

}  // namespace

const char* kind_name(PrimitiveKind k) { return k == PrimitiveKind::Ellipsoid ? "ellipsoid" : "metaball"; }

void Primitive::validate(double threshold) const {
  const std::string who = std::string(kind_name(kind)) + " '" + name + "'";
  if (groups == 0) throw ValidationError(who + ": belongs to no skin group; give it one (e.g. right_upper_arm)");
  if (groups & ~kAllGroups) throw ValidationError(who + ": unknown skin group bits");
  const auto check = [&](const EllipsoidShape& s, const char* state) {
    if (!finite_shape(s)) throw ValidationError(who + ": its " + state + " shape has values that are not finite");
    if (!(s.axes.minCoeff() > 0))
      throw ValidationError(who + ": its " + state + " semi-axes must be positive (found " + std::to_string(s.axes[0]) +
                            ", " + std::to_string(s.axes[1]) + ", " + std::to_string(s.axes[2]) + " mm)");
  };
  check(shape, "default");
  if (deformable) {
    check(at_min, "minimum");
    check(at_max, "maximum");
    if (!std::isfinite(angle_min) || !std::isfinite(angle_default) || !std::isfinite(angle_max) ||
        !(angle_min <= angle_default && angle_default <= angle_max) || !(angle_min < angle_max))
      throw ValidationError(who + ": its reference angles must read minimum <= default <= maximum with minimum < "
                                  "maximum (found " + std::to_string(angle_min) + ", " + std::to_string(angle_default) +
                            ", " + std::to_string(angle_max) + " rad)");
  }
  if (kind == PrimitiveKind::Metaball && !(stiffness > threshold) )
    throw ValidationError(who + ": its stiffness " + std::to_string(stiffness) + " must exceed the skin's threshold " +
                          std::to_string(threshold) + " (a weaker metaball is invisible on its own)");
}

EllipsoidShape shape_at(const Primitive& p, double angle) {
  if (!p.deformable) return p.shape;
  const double a0 = p.angle_min, a1 = p.angle_default, a2 = p.angle_max;
  angle = std::clamp(std::isfinite(angle) ? angle : a1, a0, a2);
  const bool low = angle < a1;
  if ((low && a1 - a0 <= 0) || (!low && a2 - a1 <= 0)) return p.shape;
  const EllipsoidShape& A = p.at_min;
  const EllipsoidShape& B = p.shape;
  const EllipsoidShape& C = p.at_max;
  const double h0 = a1 - a0, h1 = a2 - a1;
  // Per component: values at min, default, max; the segment the angle is on.
  const auto interp = [&](double ymin, double ydef, double ymax) {
    const double d0 = h0 > 0 ? (ydef - ymin) / h0 : 0.0, d1 = h1 > 0 ? (ymax - ydef) / h1 : 0.0;
    const double md = h0 > 0 && h1 > 0 ? middle_tangent(d0, d1, (ymax - ymin) / (a2 - a0)) : (h0 > 0 ? d0 : d1);
    if (low) return hermite((angle - a0) / h0, ymin, ydef, d0 * h0, md * h0);
    return hermite((angle - a1) / h1, ydef, ymax, md * h1, d1 * h1);
  };
  EllipsoidShape out;
  const Eigen::Vector3d rmin = log_map(B.rotation.conjugate() * A.rotation);
  const Eigen::Vector3d rmax = log_map(B.rotation.conjugate() * C.rotation);
  Eigen::Vector3d r;
  for (int k = 0; k < 3; ++k) {
    out.centre[k] = interp(A.centre[k], B.centre[k], C.centre[k]);
    out.axes[k] = std::max(1e-6, interp(A.axes[k], B.axes[k], C.axes[k]));
    r[k] = interp(rmin[k], 0.0, rmax[k]);
  }
  out.rotation = (B.rotation * exp_map(r)).normalized();
  return out;
}

PlacedPrimitive place(const Primitive& p, const EllipsoidShape& s, const double* origin, const double* rot,
                      double threshold) {
  const Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>> F(rot);
  const Eigen::Vector3d O(origin[0], origin[1], origin[2]);
  const double scale = std::cbrt(std::abs(F.determinant()));
  const Eigen::Matrix3d Q = F / (scale > 0 ? scale : 1.0);  // the frame's rotation
  Eigen::Vector3d axes = scale * s.axes;
  if (p.kind == PrimitiveKind::Metaball)  // out to the support: its surface alone is the given ellipsoid
    axes /= std::sqrt(std::max(1e-12, 1.0 - std::cbrt(threshold / p.stiffness)));
  PlacedPrimitive out;
  out.centre = O + F * s.centre;
  const Eigen::Matrix3d R = Q * s.rotation.toRotationMatrix();  // world axes of the ellipsoid (columns)
  out.to_unit = axes.cwiseInverse().asDiagonal() * R.transpose();
  out.stiffness = p.kind == PrimitiveKind::Metaball ? p.stiffness : 0.0;
  // Bounds: half-extent along world axis i is the norm of row i of R * diag(axes).
  const Eigen::Matrix3d M = R * axes.asDiagonal();
  for (int i = 0; i < 3; ++i) {
    const double h = M.row(i).norm();
    out.lo[i] = out.centre[i] - h;
    out.hi[i] = out.centre[i] + h;
  }
  return out;
}

namespace {

// q(t) = |to_unit (o + t d - c)|^2 = a t^2 + b t + c0.
struct Quadratic {
  double a, b, c;
  double at(double t) const { return (a * t + b) * t + c; }
};

Quadratic quadratic(const PlacedPrimitive& e, const Eigen::Vector3d& o, const Eigen::Vector3d& d) {
  const Eigen::Vector3d u = e.to_unit * (o - e.centre), v = e.to_unit * d;
  return {v.squaredNorm(), 2.0 * u.dot(v), u.squaredNorm()};
}

// The roots of q(t) = 1 (t0 <= t1); false when the line misses the unit sphere.
bool unit_roots(const Quadratic& q, double& t0, double& t1) {
  if (!(q.a > 0)) return false;
  const double disc = q.b * q.b - 4.0 * q.a * (q.c - 1.0);
  if (disc < 0) return false;
  const double s = std::sqrt(disc);
  t0 = (-q.b - s) / (2.0 * q.a);
  t1 = (-q.b + s) / (2.0 * q.a);
  return true;
}

}  // namespace

bool ellipsoid_exit(const PlacedPrimitive& e, const Eigen::Vector3d& o, const Eigen::Vector3d& d, double tmax,
                    double& t) {
  double t0, t1;
  if (!unit_roots(quadratic(e, o, d), t0, t1) || t1 <= 0.0) return false;
  t = std::min(t1, tmax);
  return true;
}

double metaball_density(const PlacedPrimitive* const* balls, int count, const Eigen::Vector3d& p) {
  double f = 0.0;
  for (int i = 0; i < count; ++i) {
    const double q = 1.0 - (balls[i]->to_unit * (p - balls[i]->centre)).squaredNorm();
    if (q > 0) f += balls[i]->stiffness * q * q * q;
  }
  return f;
}

bool metaball_exit(const PlacedPrimitive* const* balls, int count, double threshold, const Eigen::Vector3d& o,
                   const Eigen::Vector3d& d, double tmax, double& t, double tolerance) {
  // Each ball's density along the ray is s (1 - q(t))^3 on its support interval: sum them there.
  constexpr int kMax = 64;
  Quadratic q[kMax];
  double stiff[kMax];
  int n = 0;
  double hi = 0.0, chord = tmax;
  for (int i = 0; i < count && n < kMax; ++i) {
    const Quadratic qi = quadratic(*balls[i], o, d);
    double t0, t1;
    if (!unit_roots(qi, t0, t1) || t1 <= 0.0 || t0 >= tmax) continue;
    q[n] = qi;
    stiff[n] = balls[i]->stiffness;
    ++n;
    hi = std::max(hi, std::min(t1, tmax));
    chord = std::min(chord, std::min(t1, tmax) - std::max(t0, 0.0));
  }
  if (n == 0) return false;
  const auto density = [&](double s) {
    double f = 0.0;
    for (int i = 0; i < n; ++i) {
      const double w = 1.0 - q[i].at(s);
      if (w > 0) f += stiff[i] * w * w * w;
    }
    return f;
  };
  if (density(hi) >= threshold) {  // the ray ends inside the surface
    t = hi;
    return true;
  }
  const double step = std::max(chord / 16.0, 1e-3);
  double outside = hi;
  for (double s = hi - step;; s -= step) {
    const double at = std::max(s, 0.0);
    if (density(at) >= threshold) {
      double inside = at;  // bisect between inside (density >= T) and outside
      while (outside - inside > tolerance) {
        const double mid = 0.5 * (inside + outside);
        (density(mid) >= threshold ? inside : outside) = mid;
      }
      t = 0.5 * (inside + outside);
      return true;
    }
    if (at <= 0.0) return false;
    outside = at;
  }
}

}  // namespace musclerig::skin
