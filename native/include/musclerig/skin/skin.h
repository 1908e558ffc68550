// The skin of one body: its layout (layout.h), its volume primitives (primitive.h) and the
// surfaces its rays hit (bones riding rigidly on frames, muscles deforming every frame), and the
// frame step that casts every ray and tessellates the B-spline patches into one vertex buffer.
//
// A frame's skin is a function of that frame's frames, reference angles and muscle surfaces only
// (no history), so live playback, bakes and renders show the same skin.
//
// A ray's sample is the outermost surface it crosses within its reach among the sources of its
// contour's groups: the exit of an ellipsoid, of a bone or muscle mesh, or of the blended
// metaballs' isosurface. A ray that crosses nothing takes its distance from its row's nearest
// hits (or from the row before); the frame's misses are reported (misses(), miss_report()).
#pragma once

#include <string>
#include <utility>
#include <vector>

#include "musclerig/core/thread_pool.h"
#include "musclerig/mesh/raycast.h"
#include "musclerig/skin/layout.h"
#include "musclerig/skin/primitive.h"

namespace musclerig::skin {

// A triangle mesh a skin's rays hit: rigid on a frame (a bone: vertices in the frame's local mm)
// or deforming (a muscle: world vertices given every frame).
struct TriangleSource {
  std::string name;
  GroupMask groups = 0;
  bool rigid = true;
  int frame = -1;                 // rigid: the frame it rides on
  std::vector<double> vertices;   // [n*3] local (rigid) or this frame's world (deforming) mm
  std::vector<int> faces;         // [m*3]
  mesh::TriangleBVH bvh;
  Eigen::Vector3d lo_local = Eigen::Vector3d::Zero(), hi_local = Eigen::Vector3d::Zero();
  // This frame: bounds in the world, and (rigid) the frame's transform and its inverse.
  Eigen::Vector3d lo = Eigen::Vector3d::Zero(), hi = Eigen::Vector3d::Zero();
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  Eigen::Matrix3d inverse = Eigen::Matrix3d::Identity();
};

// The outermost surface along o + t d, t in (0, tmax], among the primitives (placed this frame)
// and meshes whose groups meet `groups`; false when the ray crosses none.
bool outermost_hit(const std::vector<Primitive>& primitives, const std::vector<PlacedPrimitive>& placed,
                   const std::vector<TriangleSource>& rigid, const std::vector<TriangleSource>& deforming,
                   double threshold, const Eigen::Vector3d& o, const Eigen::Vector3d& d, double tmax, GroupMask groups,
                   double& t);

struct RowMiss {
  int tube = 0, row = 0, rays = 0;  // rays of that row that hit nothing
};

class Skin {
 public:
  Skin(std::string name, SkinLayout layout, std::vector<Primitive> primitives);
  const std::string& name() const { return name_; }
  const SkinLayout& layout() const { return layout_; }
  const std::vector<Primitive>& primitives() const { return primitives_; }
  int vertex_count() const { return layout_.vertex_count; }
  // New shapes or settings for the same primitives (the artist edited one); validated first.
  void set_primitives(std::vector<Primitive> primitives);

  // Adds a mesh (vertices [nv*3] mm, faces [nf*3]); returns its index among the deforming sources
  // (deforming) or the rigid ones. Throws ValidationError naming it for an empty or bad mesh.
  int add_rigid_source(const std::string& name, GroupMask groups, int frame, const double* V, int nv, const int* F,
                       int nf);
  int add_deforming_source(const std::string& name, GroupMask groups, const double* V, int nv, const int* F, int nf);
  int deforming_count() const { return static_cast<int>(deforming_.size()); }
  int deforming_vertex_count(int i) const { return static_cast<int>(deforming_.at(i).vertices.size() / 3); }

  // Throws ValidationError naming the skin and the group when a group its contours sample has
  // nothing in it (no primitive, bone or muscle), or a primitive's frame does not exist.
  void validate(int frame_count) const;

  // The frame step: `angles` [primitives] each primitive's reference angle (radians; ignored for
  // rigid ones), `deforming` one world vertex array per deforming source. Allocates nothing after
  // the first frame.
  void evaluate(const FrameSet& frames, const double* angles, const std::vector<const double*>& deforming,
                ThreadPool& pool);

  const std::vector<double>& vertices() const { return vertices_; }  // [vertex_count*3] world mm
  const std::vector<double>& samples() const { return samples_; }    // [sample_count*3] world mm
  // The vertices into `out` [vertex_count*3] float32, through `affine` (3x4 row-major) or as they are.
  void write(float* out, const double* affine) const;
  const std::vector<RowMiss>& misses() const { return misses_; }
  // "right arm: 3 of 16 rays on contour 5 (groups right_upper_arm, root) hit nothing", or "".
  std::string miss_report() const;

 private:
  struct Contour {  // a row's rays this frame
    Eigen::Vector3d origin, normal, ref;
  };
  void place_primitives(const FrameSet& frames, const double* angles);
  void update_sources(const FrameSet& frames, const std::vector<const double*>& deforming);
  void chain_now(int tube, const FrameSet& frames);
  Contour section_contour(int tube, const Row& row) const;
  void cast_row(int tube, int row, const FrameSet& frames);
  void cast_transition(int tube, int row);
  // Per ray, a leg's junction samples advance from the loop to its first contour along the leg
  // (never behind the straight blend between them, never back): a flexed hip creases its
  // junction instead of folding it over.
  void order_transitions(int tube);
  double joint_limit(int tube, const Row& row, const Eigen::Vector3d& o, const Eigen::Vector3d& d, double tmax) const;
  double wall_limit(unsigned walls, const Eigen::Vector3d& o, const Eigen::Vector3d& d, double tmax) const;
  void fill_misses(int tube);
  void tessellate(int tube);
  void seam_step(const FrameSet& frames);
  void smooth_junctions();
  bool outermost(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double tmax, GroupMask groups, double& t) const;

  std::string name_;
  SkinLayout layout_;
  std::vector<Primitive> primitives_;
  std::vector<TriangleSource> rigid_, deforming_;
  // This frame.
  std::vector<PlacedPrimitive> placed_;
  struct ChainNow {
    std::vector<Eigen::Vector3d> P, a, ref;  // points, segment directions, segment ray-0 directions
    std::vector<double> L;
  };
  std::vector<ChainNow> chains_;
  std::vector<std::vector<Contour>> contours_;  // per tube, per row
  std::vector<double> samples_, vertices_;
  std::vector<double> hit_t_;                   // [samples] distance along the ray, -1 = missed
  std::vector<char> hit_;                       // [samples] 1 = the ray hit
  std::vector<Eigen::Vector3d> dir_;            // [samples] the ray's direction
  std::vector<Eigen::Vector3d> root_;           // [tubes] limbs: the root joint this frame
  std::vector<Eigen::Vector3d> wall_point_, wall_normal_;  // [walls] this frame's
  std::vector<double> wall_scale_;
  std::vector<double> reach_scale_;             // [tubes] the rig's scale at the tube
  std::vector<std::pair<int, int>> section_jobs_;  // (tube, row) of every contour on the skeleton
  std::vector<std::vector<RowMiss>> tube_misses_;
  std::vector<RowMiss> misses_;
  std::vector<double> smooth_scratch_;
  std::vector<std::vector<double>> loop_scratch_;  // [limbs] the loop resampled, [rays*3]
};

}  // namespace musclerig::skin
