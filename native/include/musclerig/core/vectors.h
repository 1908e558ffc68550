// Small vector helpers the layers share (the skin's frames along its limbs, the wrap planes).
#pragma once

#include <cmath>

#include <Eigen/Core>

namespace musclerig {

// v / |v|, or `fallback` where v is (numerically) zero.
inline Eigen::Vector3d normalized_or(const Eigen::Vector3d& v, const Eigen::Vector3d& fallback) {
  const double n = v.norm();
  return n > 1e-12 ? Eigen::Vector3d(v / n) : fallback;
}

// A unit vector perpendicular to n (n need not be unit; it must not be zero).
inline Eigen::Vector3d any_perpendicular(const Eigen::Vector3d& n) {
  const Eigen::Vector3d a = std::abs(n.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
  return n.cross(a).normalized();
}

// The unit direction of v's part in the plane normal to the unit n (any in-plane direction if none).
inline Eigen::Vector3d in_plane(const Eigen::Vector3d& v, const Eigen::Vector3d& n) {
  return normalized_or(v - v.dot(n) * n, any_perpendicular(n));
}

}  // namespace musclerig
