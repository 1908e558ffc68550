#include "musclerig/skeleton/skeleton.h"

#include <cmath>
#include <sstream>

#include "musclerig/core/errors.h"
#include "musclerig/skeleton/rotation.h"
#include "musclerig/skeleton/topology.h"

namespace musclerig::skeleton {
namespace {

constexpr double kPi = 3.14159265358979323846;

int index_of(const std::vector<std::string>& names, std::string_view name) {
  for (size_t i = 0; i < names.size(); ++i)
    if (names[i] == name) return static_cast<int>(i);
  return -1;
}

void check_ratio(const char* name, double v) {
  if (!std::isfinite(v) || v < 0.05 || v > 20.0) {
    std::ostringstream m;
    m << "normalization parameter " << name << " = " << v << " is out of range (0.05 to 20)";
    throw ValidationError(m.str());
  }
}

// Scales a local offset by per-axis BODY factors, measured in the zero-pose frame it is expressed in.
Eigen::Vector3d scale_offset(const Eigen::Matrix3d& frame0, const Eigen::Vector3d& local, const double* s) {
  const Eigen::Vector3d scale(s[0], s[1], s[2]);
  return frame0.transpose() * (scale.asDiagonal() * (frame0 * local));
}

}  // namespace

int Skeleton::joint_index(std::string_view name) const { return index_of(joint_name, name); }
int Skeleton::dof_index(std::string_view name) const { return index_of(dof_name, name); }
int Skeleton::site_index(std::string_view name) const { return index_of(site_name, name); }

int Skeleton::counted_joints() const {
  int n = 0;
  for (uint8_t c : joint_counted) n += c;
  return n;
}

int Skeleton::counted_dofs() const {
  int n = 0;
  for (int j = 0; j < njoint; ++j)
    if (joint_counted[j]) n += joint_dof_num[j];
  return n;
}

Skeleton build_skeleton(const Template& tpl, const JointLimits* limits, const Normalization& norm) {
  Skeleton sk;
  sk.template_name = tpl.name();
  sk.template_height = tpl.total_height();
  const double floor_to_root = tpl.number("floor_to_root");

  // ---- normalization ----
  Normalization n = norm;
  if (n.total_height == 0.0) n.total_height = sk.template_height;
  if (!std::isfinite(n.total_height) || n.total_height < 100.0 || n.total_height > 5000.0) {
    std::ostringstream m;
    m << "normalization parameter total_height = " << n.total_height << " mm is out of range (100 to 5000 mm)";
    throw ValidationError(m.str());
  }
  check_ratio("frontal_ratio", n.frontal_ratio);
  check_ratio("high_lateral_scale", n.high_lateral_scale);
  check_ratio("low_lateral_scale", n.low_lateral_scale);
  check_ratio("spine_ratio", n.spine_ratio);
  if (!(floor_to_root > 0.0 && floor_to_root < sk.template_height))
    throw ValidationError(tpl.file + ": the spine origin (" + std::to_string(floor_to_root) +
                          " mm) must lie between the floor and the total height");
  const double s = n.total_height / sk.template_height;
  const double v_low = s * n.spine_ratio;
  const double v_up = s * (sk.template_height - n.spine_ratio * floor_to_root) / (sk.template_height - floor_to_root);
  if (!(v_up > 0.05 * s)) {
    std::ostringstream m;
    m << "normalization parameter spine_ratio = " << n.spine_ratio
      << " puts the spine origin above the head: the trunk would have no height";
    throw ValidationError(m.str());
  }
  sk.normalization = n;
  const double lower[3] = {s * n.low_lateral_scale, s * n.frontal_ratio, v_low};
  const double upper[3] = {s * n.high_lateral_scale, s * n.frontal_ratio, v_up};
  for (int k = 0; k < 3; ++k) {
    sk.lower_scale[k] = lower[k];
    sk.upper_scale[k] = upper[k];
  }

  // ---- joints and DOFs: the body, then the hands whose digit blocks the template has ----
  std::vector<JointSpec> joints = body_joints();
  std::vector<SiteSpec> sites = body_sites();
  for (int side = 0; side < 2; ++side) {
    if (!tpl.digits[side].present()) continue;
    const std::string name = side == 0 ? "r" : "l";
    for (JointSpec& js : hand_joints(name)) joints.push_back(js);
    for (SiteSpec& ss : hand_sites(name)) sites.push_back(ss);
  }
  // A field of the skeleton section, or of a digit block (where "..._length" is an offset along x).
  const auto field = [&](int section, const std::string& key) -> Eigen::Vector3d {
    if (section < 0) return tpl.vec(key);
    const Value& v = tpl.digits[section].at(key);
    if (key.size() > 7 && key.compare(key.size() - 7, 7, "_length") == 0) return Eigen::Vector3d(v.number, 0, 0);
    return v.vec;
  };
  std::vector<Eigen::Matrix3d> last0, family0;  // zero-pose frames, for scaling offsets
  for (const JointSpec& js : joints) {
    const int j = sk.njoint++;
    const int parent = js.parent.empty() ? -1 : sk.joint_index(js.parent);
    sk.joint_name.push_back(js.name);
    sk.joint_parent.push_back(parent);
    const Eigen::Matrix3d last_p = parent >= 0 ? last0[parent] : Eigen::Matrix3d::Identity();
    const Eigen::Matrix3d family_p = parent >= 0 ? family0[parent] : Eigen::Matrix3d::Identity();

    Eigen::Vector3d off = Eigen::Vector3d::Zero();
    if (js.offset_key == "floor_to_root") {
      off = Eigen::Vector3d(0, 0, floor_to_root);
    } else if (!js.offset_key.empty()) {
      off = field(js.section, js.offset_key);
    }
    off = scale_offset(last_p, off, js.region == Region::Upper ? upper : lower);
    for (int k = 0; k < 3; ++k) sk.joint_offset.push_back(off[k]);

    Eigen::Matrix3d base = Eigen::Matrix3d::Identity();
    const bool family = js.orientation_key.empty() && parent >= 0;
    if (!js.orientation_key.empty()) base = rotation_vector(field(js.section, js.orientation_key));
    double flat[9];
    store(base, flat);
    sk.joint_base.insert(sk.joint_base.end(), flat, flat + 9);
    sk.joint_family.push_back(family ? 1 : 0);
    sk.joint_dof_adr.push_back(sk.ndof);
    sk.joint_dof_num.push_back(static_cast<int>(js.dofs.size()));
    sk.joint_counted.push_back(js.counted ? 1 : 0);
    sk.joint_region.push_back(js.region == Region::Upper ? 1 : 0);

    for (const DofSpec& d : js.dofs) {
      ++sk.ndof;
      sk.dof_name.push_back(d.name);
      sk.dof_joint.push_back(j);
      sk.dof_power.push_back(d.power);
      sk.dof_translation.push_back(d.translation ? 1 : 0);
      double lo = d.translation ? -1000.0 : -kPi, def = 0.0, hi = d.translation ? 1000.0 : kPi;
      if (js.section >= 0) {  // finger DOFs: the .jts may list them; newton's does not
        lo = -kPi / 2;
        hi = kPi / 2;
      }
      const DofLimit* lim = limits ? limits->find(d.name) : nullptr;
      if (limits && !lim && js.section < 0)
        throw ValidationError((limits->file.empty() ? std::string("joint limits") : limits->file) +
                              ": no limits for DOF '" + d.name + "' of joint '" + js.name + "'");
      if (lim) {
        lo = lim->min;
        def = lim->value;
        hi = lim->max;
      }
      sk.dof_min.push_back(lo);
      sk.dof_default.push_back(def);
      sk.dof_max.push_back(hi);
    }
    const Eigen::Matrix3d f = (family ? family_p : last_p) * base;
    family0.push_back(f);
    last0.push_back(f * p_power(js.dofs.back().power));
  }

  // ---- sites ----
  for (const SiteSpec& ss : sites) {
    const int j = sk.joint_index(ss.joint);
    sk.site_name.push_back(ss.name);
    sk.site_joint.push_back(j);
    Eigen::Vector3d off = ss.offset_key.empty() ? Eigen::Vector3d::Zero() : field(ss.section, ss.offset_key);
    off = scale_offset(last0[j], off, ss.region == Region::Upper ? upper : lower);
    for (int k = 0; k < 3; ++k) sk.site_offset.push_back(off[k]);
    double flat[9];
    store(ss.orientation_key.empty() ? Eigen::Matrix3d::Identity()
                                     : rotation_vector(field(ss.section, ss.orientation_key)),
          flat);
    sk.site_rot.insert(sk.site_rot.end(), flat, flat + 9);
    ++sk.nsite;
  }
  return sk;
}

}  // namespace musclerig::skeleton
