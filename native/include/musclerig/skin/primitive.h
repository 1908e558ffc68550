// Volume primitives of Body Builder Plus (thesis 5.2.1, 5.3.2): ellipsoids, which do not blend,
// and metaballs, isosurfaces of an ellipsoidal density that blend with the other metaballs a
// contour samples. Each rides on a frame (a bone) and may be deformable: its shape is given at
// its reference DOF's minimum, default and maximum angles and interpolated between them.
//
// Metaball density (Blender's, so that a Blender metaball element is the primitive's handle): an
// element of stiffness s whose support is the ellipsoid of semi-axes S contributes
// s * (1 - |p'|^2)^3 inside it (p' the point in the support's unit-sphere coordinates) and 0
// outside; the surface is where the sum reaches the threshold T. Alone, an element's surface is
// the ellipsoid of semi-axes S * sqrt(1 - (T/s)^(1/3)): a primitive's `axes` are that surface's
// (what the artist sees when it stands alone), for metaballs and ellipsoids alike.
//
// Interpolation of a deformable primitive (the thesis says only "interpolated"): piecewise cubic
// Hermite in the angle through the three states, C1 at the default (the tangent there is the
// min-to-max chord, zero where the two sides go opposite ways, limited as Fritsch-Carlson do so
// that a monotone parameter stays monotone), each end's tangent the secant of its side. Centre
// and semi-axes interpolate per component, the orientation as a rotation vector relative to the
// default orientation. Outside [min, max] the end states hold.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "musclerig/skin/groups.h"

namespace musclerig::skin {

enum class PrimitiveKind { Ellipsoid, Metaball };
const char* kind_name(PrimitiveKind k);  // "ellipsoid", "metaball"

// An ellipsoid in its frame (mm): centre, orientation (its axes are the rotation's columns) and
// semi-axes along them.
struct EllipsoidShape {
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  Eigen::Quaterniond rotation = Eigen::Quaterniond::Identity();
  Eigen::Vector3d axes = Eigen::Vector3d::Ones();
};

struct Primitive {
  std::string name;
  PrimitiveKind kind = PrimitiveKind::Metaball;
  GroupMask groups = 0;
  int frame = -1;         // the frame it rides on (an index of the frames given to the skin)
  EllipsoidShape shape;   // at the reference angle's default: the only state when not deformable
  bool deformable = false;
  EllipsoidShape at_min, at_max;
  double angle_min = 0.0, angle_default = 0.0, angle_max = 0.0;  // radians of its reference DOF
  double stiffness = 2.0;  // metaball: the element's stiffness s (above the threshold)

  // Throws ValidationError naming the primitive: non-positive or non-finite semi-axes, no group,
  // angles out of order, a metaball whose stiffness does not exceed the threshold.
  void validate(double threshold) const;
};

// The primitive's shape at its reference angle (its default shape when not deformable).
EllipsoidShape shape_at(const Primitive& p, double angle);

// A primitive placed in the world this frame (mm): the unit-sphere map of its ellipsoid
// (p' = to_unit * (p - centre)) for its surface, or for a metaball its support.
struct PlacedPrimitive {
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  Eigen::Matrix3d to_unit = Eigen::Matrix3d::Identity();
  double stiffness = 0.0;  // metaballs
  Eigen::Vector3d lo = Eigen::Vector3d::Zero(), hi = Eigen::Vector3d::Zero();  // world bounds (surface or support)
};

// Places `shape` with the frame's transform (origin, rotation incl. a uniform scale, row-major),
// for a metaball scaling the ellipsoid out to its support under `threshold`.
PlacedPrimitive place(const Primitive& p, const EllipsoidShape& shape, const double* origin, const double* rot,
                      double threshold);

// The ray o + t d (t in (0, tmax]) leaves an ellipsoid at its larger root; false if it does not
// reach it there.
bool ellipsoid_exit(const PlacedPrimitive& e, const Eigen::Vector3d& o, const Eigen::Vector3d& d, double tmax,
                    double& t);

// The metaballs' blended density at p.
double metaball_density(const PlacedPrimitive* const* balls, int count, const Eigen::Vector3d& p);

// The outermost crossing of the blended metaballs' surface (density = threshold) along the ray:
// the largest t in (0, tmax] where the density falls to the threshold going outward. It marches
// inward from the outermost support exit in steps of 1/16 of the shortest support chord the ray
// cuts, then bisects to `tolerance` (mm). If the density still exceeds the threshold at tmax the
// ray ends inside the surface: t = tmax. False when the ray meets no surface.
bool metaball_exit(const PlacedPrimitive* const* balls, int count, double threshold, const Eigen::Vector3d& o,
                   const Eigen::Vector3d& d, double tmax, double& t, double tolerance = 1e-4);

}  // namespace musclerig::skin
