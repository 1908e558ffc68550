// Wrap surfaces for action lines (beyond the thesis; what OpenSim and MuJoCo call wrapping).
// Stateless kernels: given a straight segment P -> Q and a surface, the shortest path from P to Q
// that does not enter the surface (and, with a side, keeps to that side of it: OpenSim's
// `quadrant`). Lengths in mm; all positions in one frame.
#pragma once

#include <vector>

#include <Eigen/Core>

namespace musclerig::muscle {

struct WrapShape {
  enum class Kind { Cylinder, Sphere };
  Kind kind = Kind::Cylinder;
  Eigen::Vector3d center = Eigen::Vector3d::Zero();  // a point on the axis (cylinder) or the centre
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();   // cylinder axis (unit); unused for spheres
  double radius = 1.0;                               // mm, > 0
  // The side the path keeps to: a direction from the axis (cylinder) or centre (sphere) toward
  // where the path may pass, in the same frame as `center`; only its part across a cylinder's axis
  // (or in a sphere's plane of P, Q and the centre) counts. Zero: no side, the shorter way each
  // time (which jumps where both ways are equally long: the straight segment over the axis).
  // With a side, the path never passes on the opposite side (the half-line from the axis away
  // from `side` is a wall): when the straight segment would cross it, the path wraps round the
  // allowed side even if it does not touch the surface. The path then moves continuously with P
  // and Q, except when P or Q itself crosses that wall, or enters the surface.
  Eigen::Vector3d side = Eigen::Vector3d::Zero();
};

struct WrapResult {
  bool wrapped = false;  // false: the straight segment does not enter the surface
  double length = 0.0;   // path length (the straight length when not wrapped)
  Eigen::Vector3d t1 = Eigen::Vector3d::Zero();  // where the path meets the surface, from P
  Eigen::Vector3d t2 = Eigen::Vector3d::Zero();  // where it leaves it, toward Q
  double arc_angle = 0.0;  // radians turned on the surface, signed (+ counter-clockwise about the
                           // cylinder axis or the plane normal of P, Q and the sphere centre)
};

// The shortest wrapped path from P to Q around `shape`. When P or Q lies inside the surface the
// segment is left straight (nothing sensible to wrap around). On a cylinder the path is a geodesic:
// straight in the unrolled surface, so its axial advance is proportional to its projected length.
// Without a side the shorter way around is taken; the path changes continuously as P and Q move,
// except where both ways are equally long. With a side (WrapShape::side) the path keeps to it.
WrapResult wrap_segment(const Eigen::Vector3d& P, const Eigen::Vector3d& Q, const WrapShape& shape);

// The side on which the path from P to Q passes `shape` (unit, in the frame of the positions; across
// a cylinder's axis): toward the middle of the arc when it wraps, else toward the straight
// segment's closest point. Zero when P or Q is inside the surface. `clearance`, if given, receives
// how far the straight segment passes outside the surface (mm; negative when it enters it).
// Stored as WrapShape::side (a rest-pose side) it keeps the path on the side it takes here.
Eigen::Vector3d wrap_side(const Eigen::Vector3d& P, const Eigen::Vector3d& Q, const WrapShape& shape,
                          double* clearance = nullptr);

// Appends points along the wrapped path from P (excluded) to Q (included), arcs sampled every
// `max_angle` radians, for drawing and for placing points by arclength.
void wrap_path_points(const Eigen::Vector3d& P, const Eigen::Vector3d& Q, const WrapShape& shape,
                      const WrapResult& r, double max_angle, std::vector<Eigen::Vector3d>& out);

}  // namespace musclerig::muscle
