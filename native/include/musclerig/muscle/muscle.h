// One deformable muscle (thesis sections 4.5-4.7): a resampled grid, one particle per node
// (mass = total mass / nodes), elastic and angular springs to the four neighbours with separate
// horizontal (within a slice) and vertical (along the line) coefficients, damping, and the
// attachment constraints: the two extremity nodes follow the belly's ends on the action line.
//
// The muscle lives in its line's frame. The rest grid's coordinates are the *local* frame (mm, as
// bound). Every frame the action line's belly (its spine: points from the belly start to the belly
// end) places that frame in the world: origin at the spine chord's midpoint, rotation = the rig's
// turn since rest (the reference bone's rotation) followed by the smallest swing that lays the rest
// axis on the chord, and the rig's uniform scale. The rigid motion of the line is thereby carried
// exactly; the springs only see deformation (length, bending through control points and wraps,
// activation). Beyond the thesis, per muscle:
//   - shape keeping: goal-following forces (4.5.3) toward the rest shape mapped onto the current
//     spine, volume-preserving (a belly shortened by l thickens by 1/sqrt(l));
//   - jiggle: the line frame's linear and angular acceleration felt as inertia (0 = none, 1 = all);
//   - quasi-static mode: each step is the equilibrium on the current line, solved from the shape
//     goals, independent of earlier steps (no history);
//   - an implicit integrator, exact volume preservation, and an activation 0..1 (isometric
//     contraction: the belly shortens by up to max_contraction and thickens, volume-preserving,
//     while the action line keeps its length; the tendons take up the difference).
//
// Units: mm, the .mms mass units, seconds. Nothing is allocated while stepping.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "musclerig/mesh/trimesh.h"
#include "musclerig/muscle/contact.h"
#include "musclerig/muscle/grid_rk4.h"
#include "musclerig/muscle/integrators.h"
#include "musclerig/muscle/params.h"
#include "musclerig/muscle/resample.h"
#include "musclerig/muscle/spine.h"
#include "musclerig/muscle/springs.h"

namespace musclerig::muscle {

// Where the local (rest) frame sits in the world: world = origin + scale * rotation * (local - c0),
// c0 being the rest chord's midpoint.
struct LineFrame {
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();    // world mm
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  double scale = 1.0;
};

// The largest frame accelerations jiggle responds to (mm/s^2 in rest units, rad/s^2), and, with
// shape goals, the most a sustained acceleration may hold the muscle off them: kJiggleReach of its
// rest radius. A cut in the animation or a teleport would otherwise throw the muscle off its line.
constexpr double kMaxJiggleAcceleration = 2e5;
constexpr double kMaxJiggleAngularAcceleration = 2e3;
constexpr double kJiggleReach = 0.25;

// What a muscle is: built once from its rest grid and parameters and never changed while it steps
// (changing the parameters builds a new one). Shared, read-only, between a muscle and its copies.
struct MuscleModel {
  std::string name;
  MuscleParams params;     // as built (the activation is an input of each step instead)
  MuscleGrid grid;         // the rest shape; its extremities are the belly's rest ends
  mesh::Faces faces;       // [m, 3] the grid's outward triangulation
  mesh::Faces volume_faces;  // [2m, 3] both triangulations of every quad, the fans twice: encloses
                             // twice the volume, the same whichever way the grid's rays turn
  int n = 0;               // nodes: 2 + slices * points
  double mass = 1.0;       // per node: total mass / n
  SpringSet elastic;       // the four-neighbour springs (rest lengths of the unactivated rest)
  AngularSpringSet angular;
  std::vector<unsigned char> kinematic, free;  // [n] 1 for the two extremities / for the others
  std::vector<double> rest_x;                  // [n*3] the rest shape, mm
  std::vector<double> fiber_fraction;          // [n] each node's rest fraction of the belly length
  // The rest shape relative to its line: c0 the rest chord's midpoint, u0 its direction; the rest
  // spine (the belly's path at rest, through control points and around wraps: straight if none);
  // per node its fraction along the belly (0 at the origin end, clamped) and its offset from the
  // spine there, turned as if the spine ran along u0.
  Eigen::Vector3d c0 = Eigen::Vector3d::Zero(), u0 = Eigen::Vector3d::UnitZ();
  Spine rest_spine;
  std::vector<double> along;                   // [n]
  std::vector<double> radial;                  // [n*3] mm
  double rest_volume = 0, rest_mid_area = 0, rest_max_radius = 0, rest_belly_length = 0, rest_extent = 0;
  // (rest_volume and Muscle::volume() are half the volume volume_faces enclose: the shape's volume.)
};

// Builds a model; throws ValidationError naming the muscle for bad parameters or shapes.
// `rest_spine` [count*3] (mm): the belly's path at rest, from the grid's origin to its insertion
// (null: the straight chord).
std::shared_ptr<const MuscleModel> build_muscle_model(const MuscleGrid& rest, const MuscleParams& params,
                                                      const std::string& name, const double* rest_spine = nullptr,
                                                      int count = 0);

// Where a muscle is: one plain value that carries from one step to the next. Saved, cached and
// restored whole; its flat form (to_flat/from_flat) is 9n + 20 doubles in this order.
struct MuscleState {
  std::vector<double> x;     // [n*3] positions in the rest frame, mm
  std::vector<double> v;     // [n*3] velocities in the rest frame, mm/s
  std::vector<double> goal;  // [n*3] the shape goals the last step ended on (the next starts from them)
  LineFrame frame;           // [3 + 9 + 1] where the rest frame sat at the end of the last step
  Eigen::Vector3d velocity = Eigen::Vector3d::Zero();  // [3] that frame's velocity, mm/s
  Eigen::Vector3d omega = Eigen::Vector3d::Zero();     // [3] and angular velocity, rad/s
  bool velocity_known = false;  // [1] flags: 1 = the velocities are known, 2 = at rest
  bool at_rest = false;

  static int flat_size(int n) { return 9 * n + 20; }
  void to_flat(double* out) const;
  // Throws ValidationError (naming `who`) for non-finite values.
  void from_flat(const double* in, int n, const std::string& who);
};

class Muscle {
 public:
  // The grid is the rest shape; its extremities are the belly's rest ends (and rest_spine, if
  // given, its path at rest: see build_muscle_model).
  Muscle(const MuscleGrid& rest, const MuscleParams& params, std::string name = "muscle",
         const std::vector<double>& rest_spine = {});

  // A muscle on a model built elsewhere (shared with other muscles), at rest.
  explicit Muscle(std::shared_ptr<const MuscleModel> model);

  const MuscleModel& model() const { return *model_; }
  std::shared_ptr<const MuscleModel> model_ptr() const { return model_; }
  const std::string& name() const { return model_->name; }
  const MuscleParams& params() const { return params_; }
  int node_count() const { return n_; }
  const MuscleGrid& rest_grid() const { return model_->grid; }
  const mesh::Faces& faces() const { return model_->faces; }
  const SpringSet& elastic() const { return elastic_; }        // rest lengths at the current activation
  const AngularSpringSet& angular() const { return angular_; }
  double particle_mass() const { return model_->mass; }

  // ---- driving ----
  // The belly's spine this frame: `count` >= 2 points (world mm, [count*3]) from the belly start to
  // the belly end along the action line; `turn` the rig's rotation since rest at the line's origin
  // (identity for a line fixed in the world) and `scale` the rig's uniform scale since rest.
  void set_line(const double* points, int count, const Eigen::Matrix3d& turn = Eigen::Matrix3d::Identity(),
                double scale = 1.0);
  // A straight belly between two world points (set_line with two points, no turn, scale 1).
  void set_belly(const Eigen::Vector3d& start, const Eigen::Vector3d& end);
  void set_activation(double a);        // clamped to [0, 1]
  // Goal-following forces (thesis section 4.5.3) beyond the shape goals: node i is pulled toward
  // world goal i with stiffness k[i] (0: free). Goals hold until changed; stiffness [n], goals
  // [n*3] node-ordered, mm. Changing the stiffness pattern refactors the implicit solvers.
  void set_goal_stiffness(const std::vector<double>& k);
  void set_goal_positions(const double* goals);
  const std::vector<double>& goal_stiffness() const { return user_k_; }
  // Rigid colliders (contact.h; not owned, they must outlive the muscle) its free nodes are kept
  // CONTACT THICKNESS mm outside of; contact is on when that is above 0 and colliders are given.
  // A collider's new transform is an input of the next step like a new line.
  void set_colliders(const std::vector<const RigidCollider*>& colliders);
  bool contact_enabled() const { return params_.contact_thickness > 0 && !contact_.colliders().empty(); }
  const MuscleContact& contact() const { return contact_; }  // its figures of the last step
  // One pass of muscle-against-muscle contact (system.h) against the colliders set now (its rigid
  // ones and its neighbours' surfaces): quasi-static, the equilibrium solved again on the current
  // line, starting from the current state (this frame's own solve or earlier pass: call it after
  // the frame's step, so the frame stays history-free) for at most kPassIterations local/global
  // iterations, since it starts close; dynamic, the penetrating nodes projected to the gap,
  // their velocity into the colliders removed and friction applied as in a substep of step(dt).
  void contact_pass(double dt);
  static constexpr int kPassIterations = 5;
  // The next step solves even if the muscle is at rest on an unchanged line (its state was
  // changed by a contact pass after its last step).
  void mark_moved() { moved_ = true; }
  // Changes stiffness, mass, damping, integrator, mode or volume mode (not the grid dimensions).
  void set_params(const MuscleParams& p);
  // Dynamic mode: advances by dt seconds, in substeps no longer than time_step; the extremities
  // and goals move linearly from their last values to the new ones. Quasi-static mode: solves the
  // equilibrium on the current line (dt only feeds nothing; no history is used). A muscle at rest
  // whose line has not changed does nothing.
  void step(double dt);
  // Advances dt seconds in exactly `iterations` equal substeps (step() picks the count itself).
  void integrate(double dt, int iterations);
  // Substeps step(dt) takes: `substeps` if set, else ceil(dt / time_step).
  int iterations_for(double dt) const;
  // The rest shape placed on the current line (the shape goals), velocities zero; the frame's
  // motion history starts again here.
  void reset();

  // ---- state ----
  const double* positions() const;                                   // [n*3] world mm (made when asked)
  const double* local_positions() const { return state_.x.data(); }  // [n*3] in the rest frame
  const double* velocities() const { return state_.v.data(); }       // [n*3] in the rest frame, mm/s
  const MuscleState& state() const { return state_; }
  void set_state(const MuscleState& s);
  const LineFrame& frame() const { return frame_; }
  // The affine map of local (rest-frame) positions to the world this frame, 3x4 row-major
  // [scale R | origin - scale R c0]: what positions() applies to local_positions().
  void world_from_local(double* out12) const;
  // The whole dynamic state as one plain value (see state_size for the layout), to save, cache and
  // restore: stepping from a restored state gives bit for bit what stepping on would have.
  int state_size() const { return MuscleState::flat_size(n_); }
  void get_state(double* out) const;   // [state_size()]
  void set_state(const double* state); // [state_size()]
  bool at_rest() const { return state_.at_rest; }
  int instability_count() const { return instabilities_; }  // resets to rest after NaN or runaway
  int consecutive_instabilities() const { return unstable_run_; }  // steps in a row that needed a reset
  long long steps_taken() const { return steps_; }        // substeps (dynamic) or solver iterations so far
  int last_iterations() const { return last_iterations_; }  // quasi-static: iterations of the last solve

  // ---- measurements (rest-frame units: a scaled rig does not change them) ----
  double volume() const;
  double rest_volume() const { return model_->rest_volume; }
  double kinetic_energy() const;
  double mid_slice_area() const;          // area of the middle slice's polygon
  double rest_mid_slice_area() const { return model_->rest_mid_area; }
  double max_radius() const;              // largest slice-node distance from the extremities' axis
  double rest_max_radius() const { return model_->rest_max_radius; }
  double belly_length() const;            // distance between the extremity nodes
  double rest_belly_length() const { return model_->rest_belly_length; }
  // The shape goals on the current line, [n*3] local (the quasi-static start, the dynamic target).
  const double* shape_goals() const { return goal_to_.data(); }
  // Force on each node by kind, out [n*3] world directions: 0 elastic, 1 curvature, 2 resultant
  // (incl. damping, fibres and goals).
  void forces(int kind, double* out) const;

 private:
  void init_workspace();
  void apply_activation();
  void map_to_spine(double* goals) const;     // shape goals on the current spine, [n*3] local
  void combined_goals(const double* shape, double* out) const;
  bool has_user_goals() const;
  void restored();  // after the state was replaced: the frame and goals follow it
  void rebuild_goal_stiffness();
  void update_world() { world_stale_ = true; }  // positions() maps the state to the world when asked
  void jiggle_forces(double dt);
  // From the goals (warm: from the current state, its kinematic nodes put on their goals); at most
  // max_iterations (0: kStaticIterations).
  void solve_static(bool warm = false, int max_iterations = 0);
  bool healthy() const;
  Dynamics dynamics() const;
  GridSpringConstants grid_constants() const;

  std::shared_ptr<const MuscleModel> model_;
  MuscleParams params_;  // the model's, with the current activation
  int n_ = 0;
  MuscleState state_;

  // This step's input: the line's frame and its spine in the rest frame, user goals.
  LineFrame frame_;
  Spine spine_;                 // in the rest frame; count 0: restored from a state, no line given since
  std::vector<double> user_k_, user_goal_;        // [n], [n*3] world

  // Workspace: derived from the model and the input, sized once, never saved.
  SpringSet elastic_;                             // the model's springs, rest lengths at this activation
  AngularSpringSet angular_;
  std::vector<double> active_rest_x_;             // [n*3]
  std::vector<double> goal_k_;                    // [n] shape + user goal stiffness
  mutable std::vector<double> world_;             // [n*3], valid unless world_stale_
  mutable bool world_stale_ = true;
  std::vector<double> goal_to_;                   // [n*3] this step's shape goals
  std::vector<double> combined_from_, combined_to_, goal_now_, external_;  // [n*3] scratch
  std::vector<double> scratch_, before_projection_;
  double applied_activation_ = -1.0;
  bool moved_ = true;
  int instabilities_ = 0, unstable_run_ = 0, last_iterations_ = 0;
  long long steps_ = 0;
  GridRK4 grid_rk4_;
  ImplicitStepper implicit_;
  StaticSolver static_;
  MuscleContact contact_;
};

}  // namespace musclerig::muscle
