// Many muscles, in parallel across muscles. Each muscle's work reads and writes only its own
// state, so results are bit-identical whatever the thread count or schedule.
//
// The frame step (`evaluate`) is the one way a frame is made, live, in a bake and in a render:
// for every muscle, in parallel: its drive on the rig's pose (RigPose: bone frames in bulk) -> the
// time rules' decision (FrameCache; a bake takes precedence) -> the state shown (restored, stepped
// or solved) -> the bound mesh deformed into the caller's vertex buffer, in the object's space.
// The per-frame states stay here, in each muscle's cache; a bake is those states.
#pragma once

#include <map>
#include <memory>
#include <string>
#include <vector>

#include "musclerig/core/thread_pool.h"
#include "musclerig/muscle/binding.h"
#include "musclerig/muscle/frame_cache.h"
#include "musclerig/muscle/muscle.h"
#include "musclerig/muscle/rig.h"

namespace musclerig::muscle {

// One mesh to deform: a binding, its grid's node positions [grid_nodes*3] (mm), the output
// [vertex_count*3] float32, and an optional 3x4 row-major affine applied to each vertex.
struct DeformJob {
  const SurfaceBinding* binding = nullptr;
  const double* nodes = nullptr;
  float* out = nullptr;
  const double* affine = nullptr;
};

// One muscle's inputs to a frame: its activation, the map of world mm to its object's local
// space (4x4 row-major), and the vertex buffer to fill (float32 [vertex_count*3]; null: none).
struct FrameInput {
  double activation = 0.0;
  const double* to_object = nullptr;
  float* out = nullptr;
  const double* attachments = nullptr;  // MuscleDrive::set_attachments' array, or null: unchanged
};

// What became of one muscle's frame.
struct FrameOutcome {
  Decision decision = Decision::Rest;
  std::string error;        // "" when shown; else why not (the buffer is left untouched)
  bool bake_stale = false;  // a baked frame made with another drive
};

class MuscleSystem {
 public:
  explicit MuscleSystem(int threads = 0);
  ~MuscleSystem();
  MuscleSystem(const MuscleSystem&) = delete;
  MuscleSystem& operator=(const MuscleSystem&) = delete;
  // A muscle stepped by hand (step, step_some, deform); returns its handle.
  int add(std::shared_ptr<Muscle> m);
  // A muscle driven by the rig, with its bound mesh and its frame cache from `start_frame`.
  int add_driven(std::shared_ptr<Muscle> m, MuscleDrive drive, SurfaceBinding binding, int start_frame);
  void remove(int handle);
  bool has(int handle) const;
  int size() const;  // muscles present
  Muscle& muscle(int handle);
  const Muscle& muscle(int handle) const;
  void set_threads(int threads);
  int threads() const { return pool_->size(); }
  int total_particles() const;

  // ---- the frame step ----
  // Evaluates frame `frame` (+ `frac` toward the next, for motion-blur subframes between baked
  // frames) of the driven muscles `handles`, dt seconds after the frame before.
  std::vector<FrameOutcome> evaluate(int frame, double frac, double dt, const RigPose& pose,
                                     const std::vector<int>& handles, const std::vector<FrameInput>& inputs);
  // Frames in a row a muscle may be reset as unstable before it stops with the remedy.
  int unstable_frames = 3;
  // The kept frames of a driven muscle (what a bake saves), and a bake to show ahead of them.
  const FrameCache& cache(int handle) const;
  void set_bake(int handle, std::map<int, CachedFrame> frames);
  void clear_bake(int handle);
  // Keeps `state` (flat MuscleState) as the live frame `frame`, made with drive `key`: the frame a
  // dynamic chain continues from when a bake is made in chunks (the next frame steps from it).
  void seed_frame(int handle, int frame, const std::vector<double>& state, const std::vector<double>& key);
  bool has_bake(int handle) const;
  // What a driven muscle showed at its last evaluation: grid nodes in the rest frame [n*3] and
  // the world matrix (4x4 row-major, world mm from rest-frame mm).
  const std::vector<double>& shown_nodes(int handle) const;
  const double* shown_matrix(int handle) const;
  void replace_drive(int handle, MuscleDrive drive);
  int vertex_count(int handle) const;     // of a driven muscle's bound mesh
  // Each shape-driving line's path at the last evaluation (mm, [k*3] per line), for drawing.
  const std::vector<std::vector<double>>& shown_paths(int handle) const;
  int attachment_size(int handle) const;  // of its drive (MuscleDrive::set_attachments)

  // ---- by hand ----
  void step(double dt);
  // Steps only the muscles with these handles (in parallel); the others are left untouched.
  // Returns one message per entry of `which`: "" where the muscle stepped, else why it could not
  // (one muscle's failure never stops the others).
  std::vector<std::string> step_some(double dt, const std::vector<int>& which);
  // Deforms every job's mesh, in parallel across jobs (each writes only its own output).
  void deform(const std::vector<DeformJob>& jobs);

  // ---- rigid colliders (contact.h) ----
  // Kept for the system's life (ids from 0); muscles given them by id. Move them between frames,
  // never during evaluate/step. A driven muscle's frame key includes its colliders' transforms,
  // so a cached frame is not shown once a collider it touches has moved.
  int add_collider(std::shared_ptr<RigidCollider> collider);
  int collider_count() const { return static_cast<int>(colliders_.size()); }
  const RigidCollider& collider(int id) const;
  void set_collider_transform(int id, const Eigen::Matrix3d& R, const Eigen::Vector3d& t);
  // The colliders a muscle keeps out of (ids; empty: none). Contact needs its CONTACT THICKNESS > 0.
  void set_muscle_colliders(int handle, const std::vector<int>& ids);

  // ---- muscle against muscle (docs/muscles.md, Contact) ----
  // The driven muscles `handle` may touch (the caller filters them by collision groups). The
  // relation is made symmetric: two muscles are neighbours when either lists the other. A muscle
  // keeps its CONTACT THICKNESS (> 0: on) outside its neighbours; a neighbour with thickness 0, or
  // baked, is an obstacle that does not move for it.
  // In evaluate, after every muscle's own step (in parallel, rigid colliders included), the
  // neighbours whose world boxes meet form groups; each group takes up to kContactPasses Jacobi
  // passes: every non-baked member with a thickness is solved again (quasi-static: from its state of
  // this frame's own solve or previous pass, a few iterations; dynamic: its nodes projected) against
  // its neighbours' surfaces of the previous pass, each first "yielded": its nodes within the solved
  // muscle's gap moved half the way out (none for an obstacle), so two muscles meet in the middle.
  // A group stops when no node of a member is more than kContactTolerance mm inside another member,
  // or when every pair still beyond it has stalled (a pass changed its excess by less than 5%).
  // Everything is per group and per muscle, so the result is the same for any thread count and any
  // order of handles.
  // Caches: the neighbours of one component (neighbour relation among the handles evaluated) are
  // decided as a unit: each member's frame key holds a digest of all the members' drive keys (and
  // bakes), and if any member must be solved, every non-baked member with a thickness is solved
  // again from its own frame's inputs.
  static constexpr int kContactPasses = 4;
  static constexpr double kContactTolerance = 0.02;  // world mm
  // A pair is solved again only when a node is more than this inside the gap (the rest offset
  // counted): nodes left at (or just inside) their allowance by the last pass do not count.
  static constexpr double kContactBand = 0.05;  // world mm
  void set_muscle_neighbours(int handle, const std::vector<int>& handles);
  const std::vector<int>& muscle_neighbours(int handle) const;  // the symmetric relation, sorted
  // Per neighbour touched at the last evaluation: its handle, the deepest of this muscle's nodes
  // inside it (world mm, >= 0), and this muscle's nodes within the gap of it (or inside).
  struct ContactPair {
    int other = -1;
    double max_depth = 0.0;
    int nodes = 0;
  };
  const std::vector<ContactPair>& contact_pairs(int handle) const;
  int contact_passes(int handle) const;  // the passes its group took at the last evaluation (0: none)
  // Overlaps at rest are kept as the rest offset: per neighbour pair and node, the node's signed
  // distance to the neighbour's rest surface (both at their rest shapes, in their rest frames;
  // measured once, on first use) sets an allowance: a node closer than the gap at rest (inside it,
  // or within the gap) may come that close without being in contact, its constraint plane and the
  // neighbour's yielded surface moved inward by (gap - rest distance). So the rest pose has no
  // contact; nodes beyond the gap at rest keep the full rule. contact_pairs' depth is then the
  // depth beyond the rest overlap. rest_overlaps: per neighbour whose rest surface holds nodes of
  // this muscle at rest, its handle, the deepest of them (mm) and how many.
  std::vector<ContactPair> rest_overlaps(int handle);

 private:
  struct Slot;
  Slot& slot(int handle);
  const Slot& slot(int handle) const;
  void prepare_one(Slot& s, const RigPose& pose, const FrameInput& in);
  void run_one(Slot& s, int frame, double frac, double dt, const FrameInput& in, FrameOutcome& out);
  void finish_one(Slot& s, int frame, const FrameInput& in, FrameOutcome& out);
  void plan_contact(int frame, const std::vector<int>& handles, const std::vector<FrameOutcome>& out);
  void run_contact_passes(double dt, const std::vector<int>& handles, std::vector<FrameOutcome>& out);
  void symmetrize_neighbours();
  static void ensure_faces(Slot& s);
  // Nodes of `other` (handle other_handle) at rest: their signed distances to container's rest surface.
  const std::vector<double>& rest_depths(Slot& container, const Slot& other, int other_handle);
  std::vector<std::unique_ptr<Slot>> slots_;
  std::vector<std::shared_ptr<RigidCollider>> colliders_;
  std::unique_ptr<ThreadPool> pool_;
};

// The message for a muscle reset as unstable on `frames` frames in a row: what it runs and what to change.
std::string instability_message(const Muscle& m, int frames);

}  // namespace musclerig::muscle
