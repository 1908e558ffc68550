#include "musclerig/skeleton/kinematics.h"

#include <algorithm>
#include <cmath>

#include "musclerig/core/errors.h"
#include "musclerig/skeleton/rotation.h"

namespace musclerig::skeleton {

SkeletonState make_state(const Skeleton& sk) {
  SkeletonState st;
  st.q.assign(sk.ndof, 0.0);
  st.joint_origin.assign(3 * sk.njoint, 0.0);
  st.joint_basis.assign(9 * sk.njoint, 0.0);
  st.joint_family.assign(9 * sk.njoint, 0.0);
  st.joint_frame.assign(9 * sk.njoint, 0.0);
  st.dof_frame.assign(9 * sk.ndof, 0.0);
  st.site_pos.assign(3 * sk.nsite, 0.0);
  st.site_frame.assign(9 * sk.nsite, 0.0);
  forward_kinematics(sk, st);
  return st;
}

void forward_kinematics(const Skeleton& sk, SkeletonState& st) {
  for (int j = 0; j < sk.njoint; ++j) {
    const int p = sk.joint_parent[j];
    Eigen::Vector3d o_p = Eigen::Vector3d::Zero();
    Eigen::Matrix3d last_p = Eigen::Matrix3d::Identity(), family_p = Eigen::Matrix3d::Identity();
    if (p >= 0) {
      o_p = Eigen::Vector3d(st.joint_origin.data() + 3 * p);
      last_p = load(st.joint_frame.data() + 9 * p);
      family_p = load(st.joint_family.data() + 9 * p);
    }
    Eigen::Vector3d o = o_p + last_p * Eigen::Vector3d(sk.joint_offset.data() + 3 * j);
    const Eigen::Matrix3d basis = (sk.joint_family[j] ? family_p : last_p) * load(sk.joint_base.data() + 9 * j);
    Eigen::Matrix3d f = basis;
    const int a = sk.joint_dof_adr[j], n = sk.joint_dof_num[j];
    for (int d = a; d < a + n; ++d) {
      if (sk.dof_translation[d]) {
        o += f.col(power_axis(sk.dof_power[d])) * st.q[d];
      } else {
        f = f * axis_rotation(sk.dof_power[d], st.q[d]);
      }
      store(f * p_power(sk.dof_power[d]), st.dof_frame.data() + 9 * d);
    }
    const Eigen::Matrix3d last = f * p_power(sk.dof_power[a + n - 1]);
    for (int k = 0; k < 3; ++k) st.joint_origin[3 * j + k] = o[k];
    store(basis, st.joint_basis.data() + 9 * j);
    store(f, st.joint_family.data() + 9 * j);
    store(last, st.joint_frame.data() + 9 * j);
  }
  for (int s = 0; s < sk.nsite; ++s) {
    const int j = sk.site_joint[s];
    const Eigen::Matrix3d last = load(st.joint_frame.data() + 9 * j);
    const Eigen::Vector3d pos =
        Eigen::Vector3d(st.joint_origin.data() + 3 * j) + last * Eigen::Vector3d(sk.site_offset.data() + 3 * s);
    for (int k = 0; k < 3; ++k) st.site_pos[3 * s + k] = pos[k];
    store(last * load(sk.site_rot.data() + 9 * s), st.site_frame.data() + 9 * s);
  }
}

std::vector<int> clamp_to_limits(const Skeleton& sk, double* q) {
  std::vector<int> changed;
  for (int d = 0; d < sk.ndof; ++d) {
    double v = q[d];
    if (!std::isfinite(v)) {
      v = sk.dof_default[d];
    } else {
      v = std::clamp(v, sk.dof_min[d], sk.dof_max[d]);
    }
    if (v != q[d] || !std::isfinite(q[d])) {
      q[d] = v;
      changed.push_back(d);
    }
  }
  return changed;
}

}  // namespace musclerig::skeleton

namespace musclerig::skeleton {

void set_dof(const Skeleton& sk, SkeletonState& st, std::string_view name, double value) {
  const int d = sk.dof_index(name);
  if (d < 0) throw ValidationError("unknown DOF '" + std::string(name) + "' (see the skeleton's dof names)");
  if (!std::isfinite(value)) throw ValidationError("DOF '" + std::string(name) + "': value is not finite");
  st.q[d] = value;
}

}  // namespace musclerig::skeleton
