// Wrap surfaces for action lines (beyond the thesis; what OpenSim and MuJoCo call wrapping).
// Stateless kernels: given a straight segment P -> Q and a surface, the shortest path from P to Q
// that does not enter the surface. Lengths in mm; all positions in one frame.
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
// The shorter way around is taken; the path changes continuously as P and Q move, except where both
// ways are equally long.
WrapResult wrap_segment(const Eigen::Vector3d& P, const Eigen::Vector3d& Q, const WrapShape& shape);

// Appends points along the wrapped path from P (excluded) to Q (included), arcs sampled every
// `max_angle` radians, for drawing and for placing points by arclength.
void wrap_path_points(const Eigen::Vector3d& P, const Eigen::Vector3d& Q, const WrapShape& shape,
                      const WrapResult& r, double max_angle, std::vector<Eigen::Vector3d>& out);

}  // namespace musclerig::muscle
