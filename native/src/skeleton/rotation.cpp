#include "musclerig/skeleton/rotation.h"

#include <cmath>

#include <Eigen/Geometry>

namespace musclerig::skeleton {

Eigen::Matrix3d rotation_vector(const Eigen::Vector3d& v) {
  const double angle = v.norm();
  if (angle < 1e-15) return Eigen::Matrix3d::Identity();
  return Eigen::AngleAxisd(angle, v / angle).toRotationMatrix();
}

Eigen::Matrix3d p_power(int k) {
  k = ((k % 3) + 3) % 3;
  Eigen::Matrix3d p;
  // Columns are the images of e_x, e_y, e_z.
  p << 0, 0, 1,
       1, 0, 0,
       0, 1, 0;
  if (k == 0) return Eigen::Matrix3d::Identity();
  if (k == 1) return p;
  return p * p;
}

int power_axis(int power) {
  static const int axis[3] = {2, 0, 1};
  return axis[((power % 3) + 3) % 3];
}

Eigen::Matrix3d axis_rotation(int power, double angle) {
  const double c = std::cos(angle), s = std::sin(angle);
  Eigen::Matrix3d r;
  switch (power_axis(power)) {
    case 0: r << 1, 0, 0, 0, c, -s, 0, s, c; break;
    case 1: r << c, 0, s, 0, 1, 0, -s, 0, c; break;
    default: r << c, -s, 0, s, c, 0, 0, 0, 1; break;
  }
  return r;
}

void store(const Eigen::Matrix3d& m, double* out9) {
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) out9[3 * r + c] = m(r, c);
}

Eigen::Matrix3d load(const double* in9) {
  Eigen::Matrix3d m;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) m(r, c) = in9[3 * r + c];
  return m;
}

}  // namespace musclerig::skeleton
