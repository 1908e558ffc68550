// Small rotation helpers shared by the skeleton layer. Matrices are Eigen::Matrix3d (column-major
// in memory; the flat skeleton arrays store them row-major, see skeleton.h).
#pragma once

#include <Eigen/Core>

namespace musclerig::skeleton {

// Rodrigues: the rotation by |v| radians about v / |v| (identity for |v| < 1e-15).
Eigen::Matrix3d rotation_vector(const Eigen::Vector3d& v);
// P^k, P the 120-degree turn about (1,1,1) with P e_x = e_y; k taken modulo 3 (negative allowed).
Eigen::Matrix3d p_power(int k);
// Turn by `angle` about the base axis of power k: z for 0, x for 1, y for 2.
Eigen::Matrix3d axis_rotation(int power, double angle);
// Index (0 x, 1 y, 2 z) of the base axis of power k.
int power_axis(int power);

// Row-major flat storage.
void store(const Eigen::Matrix3d& m, double* out9);
Eigen::Matrix3d load(const double* in9);

}  // namespace musclerig::skeleton
