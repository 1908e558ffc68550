// Contact of a muscle's surface nodes against rigid colliders (issue 19, first native piece).
//
// A collider is a closed triangle mesh (its own rest frame, mm) placed in the world each frame by
// a rigid transform: world = R q + t. Its closest-point tree (mesh/closest_point.h) is built once;
// a new transform costs nothing (queries are mapped into the collider's frame, no refit). A
// muscle's free nodes are kept at least `contact_thickness` mm outside every collider it is given.
//
// Method: constraint projection, not penalty springs.
//   Quasi-static solve (StaticSolver's local/global iterations): after each unconstrained global
//   solve, every free node within reach of a collider is tested (closest point, sign from the
//   feature's pseudonormal). A node closer than the thickness gets a half-space constraint
//   n . x >= n . (c + thickness n) on the collider's tangent plane at its closest point c
//   (frictionless: only the normal is held, the node slides freely along the plane). The global
//   step is then solved *with* these constraints, exactly, by an active-set method on the small
//   capacitance system S lambda = r, S_ab = (Q^-1)_ab n_a . n_b, using columns of the inverse of
//   the prefactored matrix Q (cached per node: Q never changes while the factorization lives).
//   lambda >= 0 is the contact force; nodes whose lambda would pull are released. So the springs
//   distribute the contact over the whole muscle in the same step, and the prefactored matrix is
//   kept: no refactoring when contacts come and go.
//   Why not stiff penalty springs: a penalty k (depth) must be stiff to keep penetration small,
//   which (a) in the quasi-static solve changes the matrix with every contact set (a refactor) or,
//   kept on the right-hand side, makes the local/global fixed point iteration diverge once k is
//   above the springs' stiffness; (b) in the explicit RK4 it bounds the time step by
//   sqrt(m / k), far below a frame, and at a frame-sized step it throws nodes through thin
//   colliders or explodes; and (c) it never reaches zero penetration, only depth ~ force / k.
//   Projection has no stiffness to tune and no step limit: at any step size the nodes end at the
//   gap, and a node can not tunnel because inside/outside comes from the closest point, not from
//   the path it took.
//   Exact volume (VOLUME = exact) still holds: after the solve, the volume projection moves only
//   the nodes not in contact (those on a collider are held), alternating with the contact
//   projection until both hold, so a pressed muscle bulges elsewhere.
//   Dynamic steps: the implicit integrator's local/global iterations take the same constrained
//   global step (its own prefactored matrix, M/h^2 + L). After every substep, RK4's and the
//   implicit one's (and its volume projection), nodes still inside the gap are projected to it and
//   their velocity into the collider removed; friction
//   (contact_friction, 0..1) then takes off tangential speed in proportion to the normal
//   correction (Coulomb-like). The quasi-static solve has no history, so it is frictionless.
//
// The grid's surface, not only its nodes (set_grid): a collider thinner than the node spacing (a
// bone's crest, a capsule 24 mm across on a grid with 13-20 mm between nodes) would poke between
// nodes that are all outside. So points on the grid's quads are candidates too: on each quad
// (binding.h's layout) the bilinear points at u, v in {0, 1/m, .., (m-1)/m} other than its corner,
// y = sum_k w_k x_k over its 4 corners (m = 2: its edges' midpoints and centre; the default 3). A
// sample closer than the gap gets n . (sum_k w_k x_k) >= h; the capacitance matrix is then
// S_ab = (n_a . n_b) sum_k sum_l w_ak w_bl (Q^-1)_{kl} over the corners' cached columns, and the
// correction dx = Q^-1 sum_a lambda_a sum_k w_ak n_a e_k. Samples join the active set only when
// the nodes' solution leaves them inside (a flat wall, where they are implied, adds none). The
// position projections move a sample's free corners by w_k / sum w^2 of its correction (the least
// squares move that puts it on its target), its velocity likewise.
//
// Broad phase: per solve, each collider's box in the muscle's frame; per iteration, the muscle's
// box against it (expanded by the thickness); per node, the node against it. Nothing allocates
// while solving once the first contact has sized the column cache.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

#include "musclerig/mesh/closest_point.h"
#include "musclerig/mesh/trimesh.h"
#include "musclerig/muscle/integrators.h"

namespace musclerig::muscle {

class RigidCollider {
 public:
  // V [nv*3] mm in the collider's rest frame, F [nf*3] (a mesh inside out is turned outward).
  // Throws ValidationError naming the collider for an empty mesh, non-finite vertices, bad indices,
  // fewer than 4 faces or no volume. A mesh that is not closed or not manifold (real bone meshes:
  // a few boundary or non-manifold edges) is taken: oriented across its manifold edges, each piece
  // turned outward, and warning() names the defects (the pseudonormal sign is right wherever the
  // surface is locally fine, approximate near them). Zero-area faces are dropped.
  RigidCollider(const double* V, int nv, const int* F, int nf, std::string name = "collider");
  // An empty collider whose surface its owner rebuilds (muscle against muscle: a neighbour's surface
  // this pass, world mm, identity transform). The owner's topology is trusted: closed, outward.
  explicit RigidCollider(std::string name) : name_(std::move(name)) {}
  // Per node of the muscle kept out of it (muscle against muscle: its overlap at rest, system.h):
  // node i may be offsets[i] world mm nearer than the gap (its constraint plane moved inward by
  // that; a positive offset beyond the gap lets it stay inside). Empty (the default): none.
  void set_node_offsets(const std::vector<double>& offsets) { offsets_ = offsets; }
  double node_offset(int i) const { return i < static_cast<int>(offsets_.size()) ? offsets_[i] : 0.0; }
  // The same faces on new vertices, or a new surface (not validated; allocates like a build).
  void rebuild(const double* V, int nv, const int* F, int nf) { tree_.build(V, nv, F, nf); }
  // The surface built last on new vertices V (as many): its tree refit, not rebuilt (allocates
  // nothing; the tree stays the one built, so answers do not depend on when this is called).
  void refit(const double* V) { tree_.refit(V); }
  // Optional, per node of the muscle kept out of it (muscle against muscle: known this pass):
  // node i at world point at[3i..] is at least lower[i] world mm (signed, the node offset not
  // counted) from the surface, so a solve need not ask the tree for it until it has moved that far
  // (MuscleContact::begin seeds its distance bounds from them). Empty (the default): none.
  void set_node_bounds(const std::vector<double>& at, const std::vector<double>& lower) {
    bound_at_ = at;
    bound_ = lower;
  }
  void clear_node_bounds() { bound_at_.clear(), bound_.clear(); }
  int node_bound_count() const { return static_cast<int>(bound_.size()); }
  const std::vector<double>& node_bound_points() const { return bound_at_; }
  const std::vector<double>& node_bounds() const { return bound_; }
  // Where the collider is this frame: world = R q + t (R a rotation; throws otherwise).
  void set_transform(const Eigen::Matrix3d& R, const Eigen::Vector3d& t);
  const Eigen::Matrix3d& rotation() const { return R_; }
  const Eigen::Vector3d& translation() const { return t_; }
  const std::string& name() const { return name_; }
  // "" for a closed, manifold mesh; else its defects, e.g. "not closed: 3 boundary edges; inside/
  // outside is approximate near them".
  const std::string& warning() const { return warning_; }
  const mesh::ClosestPointTree& tree() const { return tree_; }
  // The closest point of the surface to world point p (world mm, normal in the world).
  bool closest_world(const Eigen::Vector3d& p, mesh::ClosestPoint& out) const;
  // Generalized winding number at world point p (independent inside test, O(triangles)).
  double winding_number_world(const Eigen::Vector3d& p) const;
  // The world box of the collider this frame (its rest box's corners transformed).
  void world_bounds(Eigen::Vector3d& lo, Eigen::Vector3d& hi) const;

 private:
  std::string name_, warning_;
  std::vector<double> offsets_, bound_at_, bound_;
  mesh::ClosestPointTree tree_;
  Eigen::Matrix3d R_ = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t_ = Eigen::Vector3d::Zero();
};

// Figures of the last contact solve.
struct ContactStats {
  int colliders_near = 0;       // colliders whose box met the muscle's
  int in_contact = 0;           // free nodes at the gap (within 1e-3 of it) at the end
  int constraint_passes = 0;    // active-set passes over all iterations
  long long queries = 0;        // closest-point queries (nodes near a collider's box, per pass)
  double max_penetration = 0;   // world mm: deepest free node or surface sample inside the gap at the end
  double max_depth = 0;         // world mm: deepest free node or surface sample inside a collider (0: none)
  int samples_active = 0;       // surface samples held in the last global step's active set
};

// One muscle's contact: its colliders (not owned: they must outlive it), scratch sized once.
class MuscleContact : public GlobalConstraint {
 public:
  void set_colliders(const std::vector<const RigidCollider*>& colliders);
  const std::vector<const RigidCollider*>& colliders() const { return colliders_; }
  // Sizes the scratch for n nodes (free[i] != 0 for the free ones).
  void init(int n, const std::vector<unsigned char>& free);
  // The grid's dimensions (resample.h numbering, n = 2 + slices * points): its quads' surface is
  // kept out too, with `subdivisions` samples per quad edge (see the top of this file; 1: the nodes
  // only, as without a grid). Kept across init() while the node count matches; slices 0: none.
  void set_grid(int slices, int points, int subdivisions = 3);
  int sample_count() const { return static_cast<int>(sample_m_.size()); }
  // Before a solve or step: the muscle's frame (world = origin + scale R (local - c0)), the gap and
  // friction. Computes each collider's map and box in the muscle's frame.
  void begin(const Eigen::Vector3d& origin, const Eigen::Matrix3d& R, double scale, const Eigen::Vector3d& c0,
             double thickness, double friction);
  // True when any collider moved since the last call (or the set changed).
  bool colliders_moved();

  // GlobalConstraint: the constrained global step (see the top of this file).
  void global_step(FactoredSystem& solver, const double* x, Eigen::Matrix<double, Eigen::Dynamic, 3>& sol) override;
  // After the solve, exact volume with contact: the volume projection on the nodes not in contact,
  // alternated with the contact projection. F, target, tolerance as mesh::project_volume.
  void project_volume_and_contact(const mesh::Faces& F, double target, double tolerance, double* x,
                                  std::vector<double>& grad);
  // Penetrating free nodes to the gap; with v (dynamic, step h), their velocity into the collider
  // removed and friction applied. Returns the nodes moved.
  int project_positions(double* x, double* v = nullptr, double h = 0.0);
  // Measures x (local [n*3]) into stats().max_penetration / max_depth (nodes and surface samples)
  // and in_contact (nodes).
  void measure(const double* x);
  const ContactStats& stats() const { return stats_; }
  void reset_stats() { stats_ = ContactStats(); }

 private:
  struct Map {
    Eigen::Matrix3d A, Ainv, N;  // local -> collider frame: q = A l + b; back: l = Ainv (q - b); normals N
    Eigen::Vector3d b, lo, hi;   // the collider's box in the local frame, expanded by the reach
    bool near = false;
  };
  // The most violated collider at local y within `reach` world mm beyond the gap: normal (local,
  // unit), plane offset h (n . x >= h), the target point (local) and depth = thickness - distance
  // (world mm). False when no collider is within reach.
  // `i`: the point (node i < n, else sample i - n; its closest triangles of this solve are tried first).
  bool detect(int i, const Eigen::Vector3d& y, double reach, bool only_near, Eigen::Vector3d& n, double& h,
              Eigen::Vector3d& target, double& depth, double& distance);
  void broad_phase(const Eigen::Matrix<double, Eigen::Dynamic, 3>& sol);
  void build_samples();
  Eigen::Vector3d sample_at(const double* x, int s) const;
  double offset_of(int c, int i) const;
  // Moves sample s's free corners so that it lands on `target`; with v, its velocity into the
  // collider (normal nrm) removed and friction applied. False when it has no free corner.
  bool project_sample(int s, const Eigen::Vector3d& target, const Eigen::Vector3d& nrm, double* x, double* v,
                      double h);
  int slot_for(FactoredSystem& solver, int row);

  std::vector<const RigidCollider*> colliders_;
  std::vector<Eigen::Matrix3d> seen_R_;
  std::vector<Eigen::Vector3d> seen_t_;
  bool set_changed_ = true;
  std::vector<Map> maps_;
  // [colliders * n] per node, this solve: its last closest triangle (-1: none), where it was asked
  // (collider frame) and its signed distance then. A node that was d from the surface and moved
  // less than d - (gap + reach) since can not be within reach: it is not asked again.
  std::vector<int> hint_;
  std::vector<Eigen::Vector3d> last_q_;
  std::vector<double> last_d_;
  int n_ = 0;
  int slices_ = 0, points_ = 0, subdivisions_ = 3;
  // Surface samples: up to 4 corners (nodes) and weights each, their count.
  std::vector<int> sample_k_, sample_m_, sample_q_;  // sample_q_: its quad (band * points + ray)
  std::vector<int> quad_mark_, quad_cand_;          // per quad, this pass: its deepest joining sample
  std::vector<double> quad_depth_;
  std::vector<unsigned char> held_;  // per sample: held in the last global step of this solve
  std::vector<double> sample_w_;
  std::vector<unsigned char> free_, mask_;
  double thickness_ = 0.0, friction_ = 0.0, scale_ = 1.0;
  // Candidates of one global step: point, its free rows and weights (up to 4), normal, plane offset,
  // active flag.
  std::vector<int> cand_node_, cand_row_, cand_m_, active_;
  std::vector<double> cand_w_;
  std::vector<int> row_mark_, touched_;  // per free row: the mark of its last use; slots touched
  int mark_ = 0;
  Eigen::Matrix<double, 3, Eigen::Dynamic> force_;  // per slot, this pass: sum of w lambda n
  Eigen::Matrix<double, Eigen::Dynamic, 3> dx_;     // per free row, this pass: the correction
  std::vector<Eigen::Vector3d> cand_n_;
  std::vector<double> cand_h_, cand_y_;  // cand_y_: [3 * candidates] their unconstrained positions
  // Cached columns of Q^-1 (one per node in contact), their slot per free row.
  Eigen::MatrixXd columns_;
  std::vector<int> slot_of_, slot_row_;
  int used_slots_ = 0;
  long long generation_ = -1;
  Eigen::MatrixXd S_;
  Eigen::VectorXd lambda_, r_;
  std::vector<int> act_;  // active candidates of the current pass
  ContactStats stats_;
};

}  // namespace musclerig::muscle
