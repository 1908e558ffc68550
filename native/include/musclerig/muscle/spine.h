// A belly's spine: a polyline through the belly along its action line, with arclengths and
// smoothed unit tangents, sampled at any arclength. The muscle keeps the spine at rest (its rest
// shape is laid out along it) and the spine of the current frame (its shape goals follow it).
#pragma once

#include <vector>

#include <Eigen/Core>

namespace musclerig::muscle {

struct Spine {
  std::vector<double> points;    // [K*3] mm
  std::vector<double> arclength; // [K] from the first point
  std::vector<double> tangent;   // [K*3] unit: central differences, one-sided at the ends
  int count = 0;

  double length() const { return count ? arclength[count - 1] : 0.0; }
  // Sets it from K >= 2 points [K*3]; `fallback` is the tangent of coincident points. Allocates
  // only when K changes.
  void set(const double* pts, int K, const Eigen::Vector3d& fallback);
  // The point and unit tangent at arclength s (clamped to [0, length]).
  void at(double s, Eigen::Vector3d& point, Eigen::Vector3d& unit_tangent, const Eigen::Vector3d& fallback) const;
};

}  // namespace musclerig::muscle
