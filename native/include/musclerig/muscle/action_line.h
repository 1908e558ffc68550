// Action lines (thesis section 4.3): a polyline from an origin through control points to an
// insertion, each point fixed in the frame of a skeleton joint (or any rigid frame: the add-on
// passes Blender bones), so the line follows the skeleton. Beyond the thesis: wrap surfaces.
//
// Frames are given as flat arrays: origin [nframe*3] (mm) and rot [nframe*9] (row-major, local to
// world), e.g. SkeletonState::joint_origin / joint_frame.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

#include "musclerig/muscle/wrapping.h"

namespace musclerig::skeleton {
struct Skeleton;
struct SkeletonState;
}  // namespace musclerig::skeleton

namespace musclerig::muscle {

struct Frames {
  const double* origin = nullptr;  // [n*3]
  const double* rot = nullptr;     // [n*9]
  int n = 0;
  Eigen::Vector3d to_world(int frame, const Eigen::Vector3d& local) const;
};

Frames skeleton_frames(const skeleton::SkeletonState& st);

struct Attachment {
  int frame = -1;                                     // joint (or bone) index
  Eigen::Vector3d local = Eigen::Vector3d::Zero();   // mm, in that frame
};

struct WrapSurface {
  int frame = -1;   // the frame it is fixed to
  WrapShape shape;  // centre, axis and side in that frame's local coordinates: a side fixed in
                    // the surface's frame turns with it, so the path keeps to it in every pose
};

struct ActionLine {
  std::string name;
  std::vector<Attachment> points;   // origin, control points..., insertion (at least 2)
  std::vector<WrapSurface> wraps;   // each straight segment wraps around the first surface it enters
  double tendon_origin = 0.0;       // mm of line kept as tendon at the origin end
  double tendon_insertion = 0.0;    // mm at the insertion end
  double rotation = 0.0;            // radians: turns the muscle shape about the line

  // Throws ValidationError naming the line when it has fewer than two points, a frame index out
  // of [0, nframe), non-finite coordinates, negative tendons, a non-positive wrap radius or a
  // cylinder's side along its axis.
  void validate(int nframe) const;
};

// An evaluated line: exact length, per-segment lengths, and a sampled path for drawing and for
// placing points by arclength.
struct LinePose {
  std::vector<Eigen::Vector3d> points;   // the attachment points in world space
  std::vector<double> segment_length;    // [points-1] mm, wrapped where a surface is in the way
  std::vector<Eigen::Vector3d> path;     // polyline through the points and sampled arcs
  std::vector<double> path_arclength;    // [path] mm from the origin
  double length = 0.0;

  // The point at arclength s along the path (clamped to [0, length]) and the unit tangent there.
  Eigen::Vector3d at(double s, Eigen::Vector3d* tangent = nullptr) const;
  // Where the muscle belly starts and ends: at tendon_origin and length - tendon_insertion.
  void belly(const ActionLine& line, Eigen::Vector3d& start, Eigen::Vector3d& end) const;
  // The belly's spine: `count` >= 2 points at equal arclength from its start to its end, out
  // [count*3] mm (through control points and around wraps).
  void belly_path(const ActionLine& line, int count, double* out) const;
};

// Evaluates the line; `out` keeps its capacity between calls.
void evaluate(const ActionLine& line, const Frames& frames, LinePose& out);

// The side each wrap surface is passed on in this pose (WrapShape::side's meaning, in the wrap's
// frame, unit; [wraps]): that of the first segment whose shorter path wraps round it, else of the
// segment passing closest to it; zero where a point is inside it. Evaluated at the rest pose and
// stored as the wraps' sides, it keeps each wrap on its rest side in every pose (a function of the
// pose alone, not of the frames before).
std::vector<Eigen::Vector3d> wrap_sides(const ActionLine& line, const Frames& frames);

// Moment arm about one DOF: -dL/dq (mm per radian; mm per mm for slides), by central differences
// on the skeleton's forward kinematics at `st` (which is left unchanged).
double moment_arm(const ActionLine& line, const skeleton::Skeleton& sk, const skeleton::SkeletonState& st,
                  int dof);

// Normalized form (thesis section 6.2): attachment and wrap positions expressed for the template
// (unit instance), so a muscle set made on one instance transfers to another. `to_normalized`
// undoes the instance's normalization scaling in each joint's zero-pose frame; `from_normalized`
// applies another instance's. Tendon lengths and wrap radii scale with the instance's height.
ActionLine to_normalized(const ActionLine& line, const skeleton::Skeleton& sk);
ActionLine from_normalized(const ActionLine& normalized, const skeleton::Skeleton& sk);

}  // namespace musclerig::muscle
