// The rig as the muscles see it in one frame, and how each muscle's line is driven by it.
//
// RigPose: the frames action lines ride on, read from Blender in bulk: per armature its world
// matrix and all its pose bones' matrices (armature space) in one array, plus free frames (objects
// that are not bones, e.g. an animated empty). Frame world transform: origin [3] mm, rot [9]
// row-major (it keeps the armature's scale, so points given in bone-local mm land in world mm).
//
// MuscleDrive: a muscle's shape-driving action lines on those frames, and where its turn and scale
// are measured: the spine (the belly's path, averaged over the lines), the rig's turn since binding
// (the rotation of the first line's origin point) and the armature's scale since binding.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

#include "musclerig/muscle/action_line.h"

namespace musclerig::muscle {

struct RigPose {
  std::vector<double> origin;          // [frames*3] world mm
  std::vector<double> rot;             // [frames*9] row-major
  std::vector<double> armature_scale;  // [armatures] uniform world scale of each armature
  std::vector<std::string> armature_error;  // [armatures] "" or why its muscles cannot follow it
  std::vector<int> first_frame;        // [armatures] index of its first bone's frame

  int frame_count() const { return static_cast<int>(origin.size() / 3); }
  Frames frames() const { return {origin.data(), rot.data(), frame_count()}; }
  void clear();
  // Appends an armature: `world` 4x4 row-major (Blender units), `pose` the pose bones' matrices
  // [bones*16] column by column, as Blender's foreach_get("matrix") hands them out, `mm` mm per
  // Blender unit. Returns the armature's index. A non-uniform world scale is recorded, not thrown:
  // only the muscles on that armature stop.
  int add_armature(const std::string& name, const double* world, const float* pose, int bones, double mm);
  // Appends a free frame from a 4x4 row-major world matrix; returns its frame index.
  int add_frame(const double* world, double mm);
};

struct MuscleDrive {
  std::string name;                 // the muscle's, for messages
  std::vector<ActionLine> lines;    // the shape-driving lines, on RigPose frames (mm)
  int armature = 0;                 // whose scale the muscle follows
  double rest_scale = 1.0;          // that armature's scale at binding
  int turn_frame = 0;               // the frame of the first line's origin point
  Eigen::Matrix3d turn_local = Eigen::Matrix3d::Identity();  // that point's rotation in its frame
  Eigen::Matrix3d rest_turn = Eigen::Matrix3d::Identity();   // and its world rotation at binding
  int spine_points = 33;            // samples along each line's belly

  // Throws ValidationError naming the muscle for lines that do not fit the pose.
  void validate(const RigPose& pose) const;
  // Where the points sit in their frames, as one flat array the add-on reads from its empties each
  // frame: per line, each point's local position [3] (mm), then each wrap's centre [3] (mm) and
  // axis [3]; last, turn_local [9] row-major.
  int attachment_size() const;
  void set_attachments(const double* a);
};

// One evaluation of a drive: its spine and turn, and the key a cached frame is matched with.
struct DriveValue {
  std::vector<double> spine;        // [spine_points*3] world mm
  Eigen::Matrix3d turn = Eigen::Matrix3d::Identity();
  double scale = 1.0;
  std::vector<double> key;          // spine, turn, scale and activation: what a frame is made with
};

// Evaluates a drive on a pose (scratch: a LinePose reused between calls). Throws ValidationError
// naming the muscle (and the armature) when it cannot be followed.
// `paths`, if given, receives each line's sampled path (mm, [k*3] per line) for drawing.
void evaluate_drive(const MuscleDrive& d, const RigPose& pose, double activation, DriveValue& out, LinePose& scratch,
                    std::vector<std::vector<double>>* paths = nullptr);

// The rotation of a 3x3 matrix that may carry scale or shear (polar decomposition).
Eigen::Matrix3d rotation_part(const Eigen::Matrix3d& m);

// Keys within `tolerance` of each other (mm and radians alike) make the same frame.
constexpr double kDriveTolerance = 1e-4;
bool same_key(const std::vector<double>& a, const std::vector<double>& b, double tolerance = kDriveTolerance);

}  // namespace musclerig::muscle
