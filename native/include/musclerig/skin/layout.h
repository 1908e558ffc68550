// The skin's layout (thesis 5.2.3, 5.4.4): where every ray is cast from, which samples make each
// B-spline patch, and the fixed mesh they are tessellated into. Built once from the body's
// landmarks at rest; every frame only moves the rays with the rig (skin.h).
//
// The body is five tubes, each a cubic B-spline surface whose control points are ray-cast contour
// samples (rows of rays, star-shaped around the skeleton; periodic around, clamped along):
//   - the torso, from the crotch up the spine to the top of the head (its head rows are the
//     default head), with a hole on each side where an arm joins;
//   - two arms, from the torso's holes down to the fingertips (their last rows are the hands);
//   - two legs, from the crotch down to the toes (their last rows are the feet).
// A limb starts at a junction loop: an arm at the edge of its hole, a leg at its half of the
// torso's bottom ring closed by the crotch seam (a curve of samples under the crotch shared by
// both legs). The limb's first control row is that loop resampled; a few transition rows carry it
// to the limb's first contour (rays from the limb's root joint, blending from toward the loop to
// around the limb); the loop and the limb's first tessellated ring are stitched by a strip of
// triangles. Every tube ends in a pole: one ray along its axis. The mesh is therefore one closed,
// consistently oriented surface with a topology that never changes: pieces meet at shared
// vertices, so it is watertight where they meet.
//
// Contours sample their groups only (groups.h): torso rows by spine region, limb rows by link,
// a row at a joint both links' groups, a junction's transitions the torso's and the limb's.
// Near a joint the contour planes turn from one link's to the next's over the joint zone
// (SkinParams::joint_zone), and a ray never reaches past a neighbouring contour's plane, so
// contours do not cross where a limb bends.
//
// Conventions: positions in mm; a RigPoint rides on a frame of the frames given each evaluation
// (world = origin + rot * local, rot row-major and carrying the rig's uniform scale); rays turn
// counter-clockwise about their contour's normal, which points along the tube (torso: upward,
// limbs: away from the body), ray 0 toward the body's front.
#pragma once

#include <array>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "musclerig/skin/groups.h"
#include "musclerig/skin/params.h"

namespace musclerig::skin {

struct RigPoint {
  int frame = -1;                                       // the frame it rides on
  Eigen::Vector3d local = Eigen::Vector3d::Zero();      // mm in that frame
};

// The body's landmarks, each on a frame. Sides: [0] right, [1] left.
struct SkinRig {
  std::vector<RigPoint> spine;         // pelvis first, then up the spine, the head joint last (>= 2)
  std::vector<GroupMask> spine_groups; // per spine segment (spine.size() - 1): the groups its contours sample
  GroupMask crotch_groups = 0;         // contours below the pelvis (the hip piece)
  GroupMask head_groups = 0;           // contours from the head joint up
  RigPoint head_top;
  struct Arm {
    RigPoint shoulder, elbow, wrist, hand_tip;
    GroupMask upper = 0, lower = 0, shoulder_groups = 0;  // upper arm, forearm and hand, the shoulder (junction)
  };
  struct Leg {
    RigPoint hip, knee, ankle, toe_tip;
    GroupMask upper = 0, lower = 0, foot = 0;  // thigh, shank, foot
  };
  std::array<Arm, 2> arms;
  std::array<Leg, 2> legs;
};

// The frames a layout is built or evaluated with: origin [n*3] mm, rot [n*9] row-major.
struct FrameSet {
  const double* origin = nullptr;
  const double* rot = nullptr;
  int count = 0;
  Eigen::Vector3d point(const RigPoint& p) const;
  Eigen::Matrix3d rotation(int frame) const;  // rot with the scale removed
};

enum class Piece : int { FrontTorso, BackTorso, Hip, Head, RightArm, LeftArm, RightHand, LeftHand,
                         RightLeg, LeftLeg, RightFoot, LeftFoot, Count };
const char* piece_name(Piece p);  // "front_torso", ...

// One contour row of a tube.
struct Row {
  // Loop: the junction loop resampled (no rays). Transition: rays from the limb's root joint,
  // blending from toward the loop to around the first section. Section: a contour on the chain.
  // Cap: rays from a centre on the chain tilted by a latitude toward the tube's end (a dome).
  enum class Kind { Loop, Transition, Section, Cap } kind = Kind::Section;
  int segment = 0;          // Section, Cap: the chain segment it lies on (Cap: of its centre)
  double fraction = 0.0;    // Section, Cap: where along it (0 = its start joint)
  double blend = 0.0;       // Transition: 0 at the loop, 1 at the first section; Cap: latitude (radians)
  GroupMask groups = 0;
  Piece piece = Piece::FrontTorso;  // of the faces above this row (the torso splits front/back by ray)
  unsigned walls = 0;       // bit w: the layout's wall w holds this row's rays back
};

// A plane rays stop at, so that neighbouring body parts meet and never cross: the legs at the
// body's midplane, an arm and the torso's side at the armpit. A point and normal on a frame; a
// ray that starts on the normal's side keeps to it (one that starts across is not held back).
struct Wall {
  RigPoint point;
  Eigen::Vector3d normal_local = Eigen::Vector3d::Zero();  // in point.frame
};

struct Chain {
  std::vector<RigPoint> points;            // joints along the tube
  std::vector<Eigen::Vector3d> ref_local;  // per segment: ray 0's direction in its start point's frame
};

struct Tube {
  std::string name;          // "torso", "right arm", ...
  Chain chain;
  int rays = 0;
  std::vector<double> ray_angle;  // [rays] each ray's angle about its contour's normal from ray 0 (radians)
  std::vector<Row> rows;     // bottom/root first
  RigPoint root;             // limbs: the joint the transition rays start from

  std::vector<int> loop;     // limbs: the junction loop's vertices (global), ordered as the tube's rays
  int first_sample = 0;      // rows * rays contour samples, then the pole sample
  int pole_sample = 0;
  // Tessellation: tess_rows x tess_cols grid (periodic around), then the pole vertex.
  int tess_rows = 0, tess_cols = 0;
  std::vector<int> vertex;   // [tess_rows * tess_cols] global vertex index, or -1 (inside a hole)
  int pole_vertex = -1;
  std::vector<int> along_row;       // [tess_rows * 4] control rows of each tessellated row
  std::vector<double> along_weight;  // [tess_rows * 4]
  std::vector<int> around_ray;      // [tess_cols * 4]
  std::vector<double> around_weight; // [tess_cols * 4]
};

struct SkinLayout {
  SkinParams params;
  std::vector<Tube> tubes;   // torso, right arm, left arm, right leg, left leg
  std::vector<Wall> walls;   // rows name theirs in Row::walls
  // The crotch seam: its rays (from `seam_origin` in the pelvis frame, turning from front to back
  // through down in the body's midplane), its tessellated vertices between the torso's front and
  // back bottom vertices, and their B-spline weights over [front vertex, samples..., back vertex].
  RigPoint seam_origin;
  int seam_frame = -1;                          // whose rotation turns the seam's directions
  std::vector<Eigen::Vector3d> seam_dir_local;  // per seam ray, in seam_frame
  Eigen::Vector3d seam_up_local = Eigen::Vector3d::UnitZ();  // the body's up, in seam_frame
  GroupMask seam_groups = 0;
  int seam_first_sample = 0;
  int seam_front_vertex = -1, seam_back_vertex = -1;
  std::vector<int> seam_vertex;                 // interior vertices, front to back
  std::vector<int> seam_control;                // [seam_vertex * 4] indices into [front, samples, back]
  std::vector<double> seam_weight;              // [seam_vertex * 4]
  // The bands where limbs meet the torso, smoothed after tessellation (Taubin, params.smoothing
  // passes): the band's vertices and each one's neighbours (CSR).
  std::vector<int> smooth_vertex;
  std::vector<int> smooth_start;      // [smooth_vertex + 1]
  std::vector<int> smooth_neighbour;
  int sample_count = 0;
  int vertex_count = 0;
  std::vector<int> faces;                       // [triangles * 3], outward
  std::vector<int> face_piece;                  // [triangles] Piece
};

// Builds the layout on the rig's landmarks at rest (frames at the rest pose). Throws
// ValidationError naming the landmark or the setting that makes no body.
SkinLayout build_layout(const SkinRig& rig, const FrameSet& rest, const SkinParams& params);

// Cubic B-spline weights, for the layout and its tests: the 4 control indices and weights at
// parameter u of a clamped curve over n control points (u in [0, n - 3]) and of a periodic one
// over n points (u in [0, n)).
void clamped_basis(int n, double u, int* index, double* weight);
void periodic_basis(int n, double u, int* index, double* weight);

}  // namespace musclerig::skin
