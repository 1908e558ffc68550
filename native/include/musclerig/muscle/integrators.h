// Time integration of m x'' + gamma x' = f(x) (thesis section 4.6) for one muscle, with some
// nodes moved kinematically (the attachment constraints). Scratch buffers are sized once in init;
// steps allocate nothing.
//
//   RK4Stepper: the thesis's fourth-order Runge-Kutta on positions and velocities.
//   ImplicitStepper (beyond the thesis): backward Euler solved by local/global iterations
//     (projective dynamics / "fast mass-spring"): springs are projected to their rest lengths
//     (local), then one linear solve with a matrix that depends only on the topology, stiffness,
//     mass and time step, factored once in init (global). Stable at frame-rate time steps with
//     stiff springs, where explicit RK4 blows up. Damping is applied implicitly to velocities.
#pragma once

#include <vector>

#include <Eigen/Core>
#include <Eigen/SparseCholesky>

#include "musclerig/muscle/springs.h"

namespace musclerig::muscle {

struct Dynamics {
  int n = 0;                   // nodes
  double mass = 1.0;           // per node
  double damping = 0.0;        // gamma
  const SpringSet* elastic = nullptr;
  const AngularSpringSet* angular = nullptr;
  const std::vector<unsigned char>* kinematic = nullptr;  // [n] 1: position prescribed
  // Fibre force (beyond the thesis): pulls each node along the belly axis (from node `axis_from`
  // to node `axis_to`) toward its rest fraction of the belly length, as uniformly contracting
  // fibres would: f_i = -fiber_k ((x_i - x_from) . u - s_i L) u. 0 disables it.
  double fiber_k = 0.0;
  const double* fiber_fraction = nullptr;  // [n] s_i
  int axis_from = 0, axis_to = 0;
  // Goal-following forces (thesis section 4.5.3): f_i = goal_k[i] (goal_i - x_i); null = none.
  const double* goal_k = nullptr;     // [n]
  const double* goal = nullptr;       // [n*3]
  // A force held constant over a step (e.g. the inertia of a moving frame), [n*3]; null = none.
  const double* external = nullptr;
};

// f += the fibre forces of d at x.
void add_fiber_forces(const Dynamics& d, const double* x, double* f);
// f += the goal forces of d at x.
void add_goal_forces(const Dynamics& d, const double* x, double* f);
// f += d.external.
void add_external_forces(const Dynamics& d, double* f);

// Prescribed positions of the kinematic nodes: linear from `from` to `to` [n*3] as the step's
// fraction goes from f0 to f1 (only kinematic entries are read).
struct KinematicPath {
  const double* from = nullptr;
  const double* to = nullptr;
  double f0 = 0.0, f1 = 1.0;
};

class RK4Stepper {
 public:
  void init(int n);
  // One step of length h; x, v [n*3] updated in place.
  void step(const Dynamics& d, const KinematicPath& path, double h, double* x, double* v);
  // Accelerations at (x, v): used by tests and diagnostics. a [n*3].
  void acceleration(const Dynamics& d, const double* x, const double* v, double* a) const;

 private:
  std::vector<double> x0_, v0_, xt_, vt_, kx_[4], kv_[4];
};

// What a constraint of the global step may ask of the factored system (StaticSolver,
// ImplicitStepper): node -> row among the free nodes (-1: kinematic); column `row` of the inverse of
// the factored matrix into out [free_count()] (allocates nothing); and a number that identifies the
// factorization, unique across all solvers (cached columns of another one are stale).
class FactoredSystem {
 public:
  virtual ~FactoredSystem() = default;
  virtual const std::vector<int>& free_index() const = 0;
  virtual int free_count() const = 0;
  virtual void inverse_column(int row, double* out) = 0;
  virtual long long generation() const = 0;
};

// A constraint enforced inside the global step (contact.h): after the unconstrained solve, it
// corrects the free nodes' new positions `sol` (rows in the solver's free order) with columns of
// the factored matrix's inverse, so that the global step solves the constrained problem exactly.
// x [n*3] is the iterate the local step used.
class GlobalConstraint {
 public:
  virtual ~GlobalConstraint() = default;
  virtual void global_step(FactoredSystem& solver, const double* x, Eigen::Matrix<double, Eigen::Dynamic, 3>& sol) = 0;
};

class ImplicitStepper : public FactoredSystem {
 public:
  // Factors the system for this time step; call again when h, stiffness, masses or the kinematic
  // set change. Throws ValidationError if the system is not positive definite.
  void init(const Dynamics& d, double h, int iterations = 10);
  bool ready_for(double h) const { return ready_ && h == h_; }
  void invalidate() { ready_ = false; }
  // `constraint` (null: none) corrects every global step.
  void step(const Dynamics& d, const KinematicPath& path, double h, double* x, double* v,
            GlobalConstraint* constraint = nullptr);
  const std::vector<int>& free_index() const override { return free_index_; }
  int free_count() const override { return static_cast<int>(rhs_.rows()); }
  void inverse_column(int row, double* out) override;
  long long generation() const override { return generation_; }

 private:
  using Sparse = Eigen::SparseMatrix<double>;
  Eigen::SimplicialLDLT<Sparse, Eigen::Lower, Eigen::NaturalOrdering<int>> solver_;
  Sparse coupling_;                 // L restricted to [free, kinematic]: moves known positions to the rhs
  std::vector<int> free_index_;     // node -> row among free nodes, or -1
  std::vector<int> kin_index_;      // node -> column among kinematic nodes, or -1
  Eigen::Matrix<double, Eigen::Dynamic, 3> rhs_, sol_, xk_;
  std::vector<double> y_, xprev_, jd_;
  Eigen::VectorXd unit_, column_;
  long long generation_ = 0;
  double h_ = 0.0;
  int iterations_ = 10;
  bool ready_ = false;
};

// The equilibrium f(x) = 0 of the springs, fibres and goals with the kinematic nodes held
// (quasi-static mode), by the local/global iterations of ImplicitStepper without inertia: the matrix
// L_ff + diag(goal + fibre stiffness) is factored once. Iterations start from the x given and stop
// when no node moves more than `tolerance` mm, or after `max_iterations`. The result depends only
// on the start and the inputs, never on an earlier solve.
class StaticSolver : public FactoredSystem {
 public:
  // Throws ValidationError if the system is singular (nothing holds some nodes in place).
  void init(const Dynamics& d);
  bool ready() const { return ready_; }
  void invalidate() { ready_ = false; }
  // Kinematic nodes of x must hold their prescribed positions; returns the iterations taken.
  // `constraint` (null: none) corrects every global step.
  int solve(const Dynamics& d, double* x, double tolerance, int max_iterations,
            GlobalConstraint* constraint = nullptr);
  const std::vector<int>& free_index() const override { return free_index_; }
  int free_count() const override { return static_cast<int>(rhs_.rows()); }
  void inverse_column(int row, double* out) override;
  long long generation() const override { return generation_; }

 private:
  using Sparse = Eigen::SparseMatrix<double>;
  Eigen::SimplicialLDLT<Sparse, Eigen::Lower, Eigen::AMDOrdering<int>> solver_;
  Sparse coupling_;
  std::vector<int> free_index_, kin_index_;
  Eigen::Matrix<double, Eigen::Dynamic, 3> rhs_, sol_, xk_;
  std::vector<double> jd_;
  Eigen::VectorXd unit_, column_;
  long long generation_ = 0;
  bool ready_ = false;
};

}  // namespace musclerig::muscle
