// OpenSim's WrapEllipsoid (4.6's WrapEllipsoid::wrapLine), ported from MuscleRig's first, Python
// implementation (validated against OpenSim 4.6, retired once this port agreed with it to 1e-14 m):
// the same algorithm, constants, iteration rules and stateless choices, step by step. For the method ("hybrid", "midpoint", "axial"), the quadrant rule, the tangent-point search and the
// surface path; in short:
//
//   1. everything is scaled by factor = 3 / (a + b + c);
//   2. no wrap if an end is inside (Inside), the ends are seen from the centre in the same
//      direction, or the straight line does not enter and leave the ellipsoid between the ends;
//   3. a surface point c1 fixes the wrapping plane through p1, p2 and c1 (by the method; with a
//      quadrant, a c1 on the wrong side is mirrored across the quadrant's plane);
//   4. the tangent points by OpenSim's damped Gauss-Newton search from c1;
//   5. the surface path: the plane's section from r1 to r2 as a polyline of ~1 mm segments (at most
//      499), redone the long way round when, with a quadrant, it leaves a tangent point backwards.
//
// Stateless: where OpenSim would keep the previous wrap's c1 (a failed Newton projection of the
// midpoint or pure-fan c1), the projection is finished by bisection on the same equation instead.
// NaN as OpenSim: where OpenSim's arithmetic gives NaN (acos of a rounded dot product beyond +-1, a
// sampling ray that misses the ellipsoid), the wrap length is NaN with code Mandatory; no exception.
//
// The hot path allocates nothing but the result's `surface` vector (reserved once, to its size).
#pragma once

#include <limits>
#include <vector>

#include <Eigen/Core>

namespace musclerig::osim {

// OpenSim's WrapAction values, shared with the other wrap kinds' header (which may define them
// first under the same guard).
#ifndef MUSCLERIG_OSIM_WRAP_CODES
#define MUSCLERIG_OSIM_WRAP_CODES
enum class WrapCode { NoWrap = 0, Inside = 1, Wrapped = 2, Mandatory = 3 };
enum class WrapMethod { Hybrid = 0, Midpoint = 1, Axial = 2 };
#endif

struct EllipsoidWrapResult {
  // NoWrap: the line misses the ellipsoid (or meets it outside the segment, or the ends are seen
  // from the centre in one direction); Inside: an end is inside the ellipsoid; Mandatory: the
  // segment wraps (the ellipsoid never answers Wrapped, as OpenSim's).
  WrapCode code = WrapCode::NoWrap;
  // Tangent points (first: on p1's side, second: on p2's), the ellipsoid's frame, metres.
  // NaN unless code == Mandatory.
  Eigen::Vector3d r1 = Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
  Eigen::Vector3d r2 = Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
  // Length of the surface path from r1 to r2 (metres; the length of `surface`): 0 unless wrapped,
  // NaN where OpenSim gives NaN.
  double length = 0.0;
  // The surface path's polyline [r1, ..., r2] (2 to 500 points), the ellipsoid's frame, metres;
  // empty unless code == Mandatory. 
  std::vector<Eigen::Vector3d> surface;
};

// OpenSim's WrapEllipsoid::wrapLine for the segment p1-p2 over the ellipsoid
// (x/a)^2 + (y/b)^2 + (z/c)^2 = 1.
//   p1, p2: the segment's ends in the ellipsoid's frame (centred, axes along its semi-axes), metres;
//   dims: the semi-axes (a, b, c), metres, all > 0;
//   quadrant_axis: 0/1/2 (x/y/z), used only when quadrant_sign != 0;
//   quadrant_sign: -1 or +1 for the half-space of that sign on quadrant_axis, 0 for "all";
//   method: OpenSim's <method> (Hybrid is its default).
// Throws musclerig::ValidationError when a semi-axis is not > 0 , the sign
// is not -1/0/+1, or (sign != 0) the axis is not 0/1/2.
EllipsoidWrapResult ellipsoid_wrap(const Eigen::Vector3d& p1, const Eigen::Vector3d& p2,
                                   const Eigen::Vector3d& dims, int quadrant_axis, int quadrant_sign,
                                   WrapMethod method);

namespace detail {
// OpenSim's findClosestPoint (Graphics Gems IV): the point of the ellipsoid with semi-axes a, b, c
// nearest p (any units), written to *out. special_axis 0/1/2: solved in the cross-section normal
// to that axis (keeping p's coordinate on it); -1: so too for a p within 2e-13 of a coordinate
// plane, else Newton on the 3-d secular equation (64 steps to |f| < 1e-9). Returns false (and
// leaves *out alone) when Newton does not converge, unless `robust`: then the root is found by
// bisection. Exposed for tests.
bool closest_point_on_ellipsoid(double a, double b, double c, const Eigen::Vector3d& p,
                                int special_axis, bool robust, Eigen::Vector3d* out);
}  // namespace detail

}  // namespace musclerig::osim
