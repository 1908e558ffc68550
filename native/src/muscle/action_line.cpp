#include "musclerig/muscle/action_line.h"

#include <Eigen/Geometry>
#include <Eigen/LU>

#include <algorithm>
#include <cmath>

#include "musclerig/core/errors.h"
#include "musclerig/skeleton/kinematics.h"
#include "musclerig/skeleton/rotation.h"
#include "musclerig/skeleton/skeleton.h"

namespace musclerig::muscle {

Eigen::Vector3d Frames::to_world(int f, const Eigen::Vector3d& local) const {
  return Eigen::Vector3d(origin + 3 * f) + skeleton::load(rot + 9 * f) * local;
}

Frames skeleton_frames(const skeleton::SkeletonState& st) {
  return {st.joint_origin.data(), st.joint_frame.data(), static_cast<int>(st.joint_origin.size() / 3)};
}

void ActionLine::validate(int nframe) const {
  const std::string who = "action line '" + name + "'";
  if (points.size() < 2) throw ValidationError(who + ": needs an origin and an insertion");
  for (size_t i = 0; i < points.size(); ++i) {
    if (points[i].frame < 0 || points[i].frame >= nframe)
      throw ValidationError(who + ": point " + std::to_string(i) + " is attached to frame " +
                            std::to_string(points[i].frame) + ", which does not exist");
    if (!points[i].local.allFinite()) throw ValidationError(who + ": point " + std::to_string(i) + " is not finite");
  }
  if (!(tendon_origin >= 0 && tendon_insertion >= 0) || !std::isfinite(tendon_origin + tendon_insertion))
    throw ValidationError(who + ": tendon lengths must be finite and non-negative");
  if (!std::isfinite(rotation)) throw ValidationError(who + ": rotation is not finite");
  for (const WrapSurface& w : wraps) {
    if (w.frame < 0 || w.frame >= nframe) throw ValidationError(who + ": a wrap surface is attached to a missing frame");
    if (!(w.shape.radius > 0) || !std::isfinite(w.shape.radius))
      throw ValidationError(who + ": a wrap surface radius must be positive");
    if (w.shape.kind == WrapShape::Kind::Cylinder && !(w.shape.axis.norm() > 1e-9))
      throw ValidationError(who + ": a wrap cylinder needs a non-zero axis");
    if (!w.shape.side.allFinite()) throw ValidationError(who + ": a wrap surface's side is not finite");
    if (w.shape.kind == WrapShape::Kind::Cylinder && w.shape.side.squaredNorm() > 0 &&
        w.shape.side.normalized().cross(w.shape.axis.normalized()).norm() < 1e-6)
      throw ValidationError(who + ": a wrap cylinder's side must point away from its axis, not along it");
  }
}

namespace {

WrapShape world_shape(const WrapSurface& w, const Frames& frames) {
  WrapShape s = w.shape;
  const Eigen::Matrix3d R = skeleton::load(frames.rot + 9 * w.frame);
  s.center = frames.to_world(w.frame, w.shape.center);
  s.axis = (R * w.shape.axis).normalized();
  s.side = R * w.shape.side;
  return s;
}

}  // namespace

void evaluate(const ActionLine& line, const Frames& frames, LinePose& out) {
  out.points.clear();
  out.segment_length.clear();
  out.path.clear();
  out.path_arclength.clear();
  for (const Attachment& a : line.points) out.points.push_back(frames.to_world(a.frame, a.local));
  out.path.push_back(out.points.front());
  out.path_arclength.push_back(0.0);
  double total = 0.0;
  for (size_t i = 0; i + 1 < out.points.size(); ++i) {
    const Eigen::Vector3d &P = out.points[i], &Q = out.points[i + 1];
    WrapResult best;
    best.length = (Q - P).norm();
    WrapShape used;
    for (const WrapSurface& w : line.wraps) {
      const WrapShape s = world_shape(w, frames);
      WrapResult r = wrap_segment(P, Q, s);
      if (r.wrapped) {
        best = r;
        used = s;
        break;
      }
    }
    out.segment_length.push_back(best.length);
    const size_t first = out.path.size();
    wrap_path_points(P, Q, used, best, 0.1, out.path);
    // Arclengths of the new path points, scaled so the segment sums to its exact length.
    double s = 0.0;
    for (size_t k = first; k < out.path.size(); ++k) {
      s += (out.path[k] - out.path[k - 1]).norm();
      out.path_arclength.push_back(s);
    }
    const double scale = s > 0 ? best.length / s : 1.0;
    for (size_t k = first; k < out.path.size(); ++k) out.path_arclength[k] = total + out.path_arclength[k] * scale;
    total += best.length;
  }
  out.length = total;
}

std::vector<Eigen::Vector3d> wrap_sides(const ActionLine& line, const Frames& frames) {
  std::vector<Eigen::Vector3d> out;
  std::vector<Eigen::Vector3d> pts;
  for (const Attachment& a : line.points) pts.push_back(frames.to_world(a.frame, a.local));
  for (const WrapSurface& w : line.wraps) {
    WrapShape s = world_shape(w, frames);
    s.side.setZero();  // the side the shorter path takes here
    Eigen::Vector3d side = Eigen::Vector3d::Zero();
    double closest = 1e300;
    for (size_t i = 0; i + 1 < pts.size(); ++i) {
      double clearance = 0.0;
      const Eigen::Vector3d d = wrap_side(pts[i], pts[i + 1], s, &clearance);
      if (wrap_segment(pts[i], pts[i + 1], s).wrapped) {
        side = d;
        break;
      }
      if (clearance < closest) {
        closest = clearance;
        side = d;
      }
    }
    out.push_back(skeleton::load(frames.rot + 9 * w.frame).transpose() * side);
  }
  return out;
}

Eigen::Vector3d LinePose::at(double s, Eigen::Vector3d* tangent) const {
  s = std::clamp(s, 0.0, length);
  size_t k = 1;
  while (k + 1 < path.size() && path_arclength[k] < s) ++k;
  const double a = path_arclength[k - 1], b = path_arclength[k];
  const double t = b > a ? (s - a) / (b - a) : 0.0;
  const Eigen::Vector3d d = path[k] - path[k - 1];
  if (tangent) *tangent = d.norm() > 0 ? Eigen::Vector3d(d.normalized()) : Eigen::Vector3d::UnitZ();
  return path[k - 1] + t * d;
}

void LinePose::belly(const ActionLine& line, Eigen::Vector3d& start, Eigen::Vector3d& end) const {
  double a = line.tendon_origin, b = length - line.tendon_insertion;
  if (b < a) a = b = 0.5 * (a + b);  // tendons longer than the line: a zero-length belly at their meeting point
  start = at(a);
  end = at(b);
}

void LinePose::belly_path(const ActionLine& line, int count, double* out) const {
  double a = line.tendon_origin, b = length - line.tendon_insertion;
  if (b < a) a = b = 0.5 * (a + b);
  for (int k = 0; k < count; ++k) {
    const Eigen::Vector3d p = at(a + (b - a) * k / std::max(count - 1, 1));
    for (int c = 0; c < 3; ++c) out[3 * k + c] = p[c];
  }
}

double moment_arm(const ActionLine& line, const skeleton::Skeleton& sk, const skeleton::SkeletonState& st, int dof) {
  if (dof < 0 || dof >= sk.ndof) throw ValidationError("moment arm: no DOF with index " + std::to_string(dof));
  skeleton::SkeletonState s = st;
  const double h = sk.dof_translation[dof] ? 1e-3 : 1e-6;
  LinePose pose;
  s.q[dof] = st.q[dof] + h;
  skeleton::forward_kinematics(sk, s);
  evaluate(line, skeleton_frames(s), pose);
  const double lp = pose.length;
  s.q[dof] = st.q[dof] - h;
  skeleton::forward_kinematics(sk, s);
  evaluate(line, skeleton_frames(s), pose);
  return -(lp - pose.length) / (2 * h);
}

namespace {

// Per-joint map between instance and template local coordinates: local_instance = M * local_template.
std::vector<Eigen::Matrix3d> instance_maps(const skeleton::Skeleton& sk) {
  const skeleton::SkeletonState zero = skeleton::make_state(sk);
  std::vector<Eigen::Matrix3d> m(sk.njoint);
  for (int j = 0; j < sk.njoint; ++j) {
    const Eigen::Matrix3d L0 = skeleton::load(zero.joint_frame.data() + 9 * j);
    const double* s = sk.joint_region[j] ? sk.upper_scale : sk.lower_scale;
    m[j] = L0.transpose() * Eigen::Vector3d(s[0], s[1], s[2]).asDiagonal() * L0;
  }
  return m;
}

ActionLine transform(const ActionLine& line, const skeleton::Skeleton& sk, bool inverse) {
  line.validate(sk.njoint);
  const auto maps = instance_maps(sk);
  ActionLine out = line;
  const double height = sk.normalization.total_height / sk.template_height;
  const auto map = [&](int frame) -> Eigen::Matrix3d { return inverse ? maps[frame].inverse() : maps[frame]; };
  for (Attachment& a : out.points) a.local = map(a.frame) * a.local;
  for (WrapSurface& w : out.wraps) {
    w.shape.center = map(w.frame) * w.shape.center;
    w.shape.radius = inverse ? w.shape.radius / height : w.shape.radius * height;
  }
  const double k = inverse ? 1.0 / height : height;
  out.tendon_origin *= k;
  out.tendon_insertion *= k;
  return out;
}

}  // namespace

ActionLine to_normalized(const ActionLine& line, const skeleton::Skeleton& sk) { return transform(line, sk, true); }
ActionLine from_normalized(const ActionLine& n, const skeleton::Skeleton& sk) { return transform(n, sk, false); }

}  // namespace musclerig::muscle
