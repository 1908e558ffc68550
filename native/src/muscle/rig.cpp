#include "musclerig/muscle/rig.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include <Eigen/LU>
#include <Eigen/SVD>

#include "musclerig/core/errors.h"

namespace musclerig::muscle {
namespace {

constexpr double kUniformScale = 1.001;  // largest ratio of a uniform scale's axes

void push_frame(RigPose& p, const Eigen::Matrix4d& world, double mm) {
  for (int k = 0; k < 3; ++k) p.origin.push_back(world(k, 3) * mm);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) p.rot.push_back(world(r, c));
}

}  // namespace

void RigPose::clear() {
  origin.clear();
  rot.clear();
  armature_scale.clear();
  armature_error.clear();
  first_frame.clear();
}

int RigPose::add_armature(const std::string& name, const double* world, const float* pose, int bones, double mm) {
  Eigen::Matrix4d W;
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) W(r, c) = world[4 * r + c];
  const Eigen::Vector3d sv = Eigen::JacobiSVD<Eigen::Matrix3d>(W.topLeftCorner<3, 3>()).singularValues();
  std::string error;
  if (!W.allFinite() || !(sv.minCoeff() > 0)) {
    error = "armature '" + name + "' has a degenerate or non-finite transform";
  } else if (sv.maxCoeff() / sv.minCoeff() > kUniformScale) {
    const auto axis = [&](int c) {
      char buf[32];
      const double v = std::round(W.col(c).head<3>().norm() * 1e4) / 1e4;
      std::snprintf(buf, sizeof buf, v == std::floor(v) ? "%.1f" : "%g", v);
      return std::string(buf);
    };
    error = "armature '" + name + "' has a non-uniform scale (" + axis(0) + ", " + axis(1) + ", " + axis(2) +
            "): muscles scale with their rig only uniformly; give it the same scale on X, Y and Z (Object > "
            "Transform > Scale)";
  }
  armature_scale.push_back(std::cbrt(std::abs(W.topLeftCorner<3, 3>().determinant())));
  armature_error.push_back(error);
  first_frame.push_back(frame_count());
  for (int b = 0; b < bones; ++b) {
    Eigen::Matrix4d P;
    for (int c = 0; c < 4; ++c)  // column by column
      for (int r = 0; r < 4; ++r) P(r, c) = pose[16 * b + 4 * c + r];
    push_frame(*this, W * P, mm);
  }
  return static_cast<int>(armature_scale.size()) - 1;
}

int RigPose::add_frame(const double* world, double mm) {
  Eigen::Matrix4d W;
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) W(r, c) = world[4 * r + c];
  push_frame(*this, W, mm);
  return frame_count() - 1;
}

Eigen::Matrix3d rotation_part(const Eigen::Matrix3d& m) {
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(m, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d U = svd.matrixU();
  Eigen::Matrix3d R = U * svd.matrixV().transpose();
  if (R.determinant() < 0) {
    U.col(2) *= -1;
    R = U * svd.matrixV().transpose();
  }
  return R;
}

void MuscleDrive::validate(const RigPose& pose) const {
  const std::string who = "muscle '" + name + "'";
  if (lines.empty()) throw ValidationError(who + ": needs an action line with an origin and an insertion");
  if (armature < 0 || armature >= static_cast<int>(pose.armature_scale.size()))
    throw ValidationError(who + ": its armature is not in the pose");
  if (turn_frame < 0 || turn_frame >= pose.frame_count()) throw ValidationError(who + ": its origin's frame is missing");
  if (!(rest_scale > 0) || !std::isfinite(rest_scale)) throw ValidationError(who + ": its rest scale must be positive");
  if (spine_points < 2) throw ValidationError(who + ": its spine needs at least two points");
  for (const ActionLine& l : lines) l.validate(pose.frame_count());
}

int MuscleDrive::attachment_size() const {
  int n = 9;
  for (const ActionLine& l : lines) n += 3 * static_cast<int>(l.points.size()) + 6 * static_cast<int>(l.wraps.size());
  return n;
}

void MuscleDrive::set_attachments(const double* a) {
  for (ActionLine& l : lines) {
    for (Attachment& p : l.points) {
      p.local = Eigen::Vector3d(a[0], a[1], a[2]);
      a += 3;
    }
    for (WrapSurface& w : l.wraps) {
      w.shape.center = Eigen::Vector3d(a[0], a[1], a[2]);
      w.shape.axis = Eigen::Vector3d(a[3], a[4], a[5]);
      a += 6;
    }
  }
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) turn_local(r, c) = a[3 * r + c];
}

void evaluate_drive(const MuscleDrive& d, const RigPose& pose, double activation, DriveValue& out, LinePose& scratch,
                    std::vector<std::vector<double>>* paths) {
  const std::string& arm_error = pose.armature_error.at(d.armature);
  if (!arm_error.empty()) throw ValidationError(arm_error);
  const int K = d.spine_points;
  out.spine.assign(3 * K, 0.0);
  std::vector<double>& spine = out.spine;
  thread_local std::vector<double> path;
  path.resize(3 * K);
  const Frames frames = pose.frames();
  if (paths) paths->resize(d.lines.size());
  for (size_t l = 0; l < d.lines.size(); ++l) {
    const ActionLine& line = d.lines[l];
    evaluate(line, frames, scratch);
    if (paths) {
      std::vector<double>& p = (*paths)[l];
      p.resize(3 * scratch.path.size());
      for (size_t k = 0; k < scratch.path.size(); ++k)
        for (int c = 0; c < 3; ++c) p[3 * k + c] = scratch.path[k][c];
    }
    scratch.belly_path(line, K, path.data());
    for (int i = 0; i < 3 * K; ++i) spine[i] += path[i];
  }
  for (double& v : spine) v /= static_cast<double>(d.lines.size());
  Eigen::Matrix3d R;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) R(r, c) = pose.rot[9 * d.turn_frame + 3 * r + c];
  out.turn = rotation_part(R * d.turn_local) * d.rest_turn.transpose();
  out.scale = pose.armature_scale[d.armature] / d.rest_scale;
  out.key.assign(spine.begin(), spine.end());
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) out.key.push_back(out.turn(r, c));
  out.key.push_back(out.scale);
  out.key.push_back(activation);
  for (double v : out.key)
    if (!std::isfinite(v)) throw ValidationError("muscle '" + d.name + "': an action-line point is not at a finite position");
}

bool same_key(const std::vector<double>& a, const std::vector<double>& b, double tolerance) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i)
    if (!(std::abs(a[i] - b[i]) <= tolerance)) return false;
  return true;
}

}  // namespace musclerig::muscle
