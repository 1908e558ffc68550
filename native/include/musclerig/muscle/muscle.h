// One deformable muscle (thesis sections 4.5-4.7): a resampled grid, one particle per node
// (mass = total mass / nodes), elastic and angular springs to the four neighbours with separate
// horizontal (within a slice) and vertical (along the line) coefficients, damping, and the
// attachment constraints: the two extremity nodes follow the belly's ends on the action line.
//
// Beyond the thesis, per muscle: an implicit integrator, exact volume preservation, and an
// activation 0..1 (isometric contraction: the belly shortens by up to max_contraction and thickens,
// volume-preserving, while the action line keeps its length; the tendons take up the difference).
//
// Units: mm, the .mms mass units, seconds. Nothing is allocated while stepping.
#pragma once

#include <string>
#include <vector>

#include "musclerig/mesh/trimesh.h"
#include "musclerig/muscle/grid_rk4.h"
#include "musclerig/muscle/integrators.h"
#include "musclerig/muscle/resample.h"
#include "musclerig/muscle/springs.h"

namespace musclerig::muscle {

enum class Integrator { RK4, Implicit };
enum class VolumeMode { Approx, Exact };

// The .mms parameters (Figure 4.19) and MuscleRig's extensions.
struct MuscleParams {
  std::string mesh_file;          // .IV FILE NAME (relative to the .mms)
  double time_step = 0.4;         // TIME STEP FOR THE SIMULATION: the largest integration step, s
  int points = 8;                 // DEGREE OF SUBDIVISION IN X: nodes per slice
  int slices = 7;                 // DEGREE OF SUBDIVISION IN Y: slices along the line
  double elasticity_h = 0.0;      // ELASTICITY CONSTANT (H): springs within a slice
  double elasticity_v = 5.0;      // ELASTICITY CONSTANT (V): springs between slices
  double curvature_h = 0.0;       // CURVATURE CONSTANT (H)
  double curvature_v = 5.0;       // CURVATURE CONSTANT (V)
  double total_mass = 16.0;       // TOTAL MASS
  double damping = 0.5;           // DAMPING (gamma, per particle)
  double length_stepsize = 0.5;   // LENGTH STEPSIZE: largest line-length change per iteration, mm
  // Extensions.
  Integrator integrator = Integrator::RK4;
  VolumeMode volume = VolumeMode::Approx;
  double activation = 0.0;        // 0..1
  double max_contraction = 0.3;   // belly shortening at activation 1
  int substeps = 0;               // per step(dt) call; 0 = ceil(dt / time_step)
  double fiber_stiffness = 0.0;   // fibre force along the line (see integrators.h); 0 = the thesis's model

  // Throws ValidationError naming `who` and the parameter for absurd values.
  void validate(const std::string& who) const;
};

class Muscle {
 public:
  // The grid is the rest shape; its extremities are the belly's rest ends.
  Muscle(const MuscleGrid& rest, const MuscleParams& params, std::string name = "muscle");

  const std::string& name() const { return name_; }
  const MuscleParams& params() const { return params_; }
  int node_count() const { return n_; }
  const MuscleGrid& rest_grid() const { return grid_; }
  const mesh::Faces& faces() const { return faces_; }
  const SpringSet& elastic() const { return elastic_; }
  const AngularSpringSet& angular() const { return angular_; }
  double particle_mass() const { return mass_; }

  // ---- driving ----
  // Where the belly's ends should be at the end of the next step (mm).
  void set_belly(const Eigen::Vector3d& start, const Eigen::Vector3d& end);
  void set_activation(double a);        // clamped to [0, 1]
  // Goal-following forces (thesis section 4.5.3): node i is pulled toward goal i with stiffness
  // k[i] (0: free). Goals hold until changed; stiffness [n], goals [n*3] node-ordered, mm.
  // Changing the stiffness pattern refactors the implicit integrator; moving goals does not.
  void set_goal_stiffness(const std::vector<double>& k);
  void set_goal_positions(const double* goals);
  const std::vector<double>& goal_stiffness() const { return goal_k_; }
  // Changes stiffness, mass, damping, integrator or volume mode (not the grid dimensions).
  void set_params(const MuscleParams& p);
  // Advances by dt seconds, in substeps no longer than time_step; the extremities move linearly
  // from their last goals to the new ones. A muscle at rest with unchanged goals does nothing.
  void step(double dt);
  // Advances dt seconds in exactly `iterations` equal substeps (step() picks the count itself).
  void integrate(double dt, int iterations);
  // Substeps step(dt) takes: `substeps` if set, else ceil(dt / time_step).
  int iterations_for(double dt) const;
  // The rest shape placed on the current belly ends, velocities zero.
  void reset();

  // ---- state ----
  const double* positions() const { return x_.data(); }  // [n*3]
  double* positions() { return x_.data(); }
  const double* velocities() const { return v_.data(); }  // [n*3]
  double* velocities() { return v_.data(); }
  void set_state(const double* x, const double* v);      // e.g. from a cache
  bool at_rest() const { return at_rest_; }
  int instability_count() const { return instabilities_; }  // resets to rest after NaN or runaway
  long long steps_taken() const { return steps_; }        // substeps integrated so far

  // ---- measurements ----
  double volume() const;
  double rest_volume() const { return rest_volume_; }
  double kinetic_energy() const;
  double mid_slice_area() const;          // area of the middle slice's polygon
  double rest_mid_slice_area() const { return rest_mid_area_; }
  double max_radius() const;              // largest slice-node distance from the extremities' axis
  double rest_max_radius() const { return rest_max_radius_; }
  double belly_length() const;            // distance between the extremity nodes
  double rest_belly_length() const { return rest_belly_length_; }
  // Force on each node by kind, out [n*3]: 0 elastic, 1 curvature, 2 resultant (incl. damping).
  void forces(int kind, double* out) const;

 private:
  void build_springs();
  void apply_activation();
  void place_rest_on_belly(const Eigen::Vector3d& a, const Eigen::Vector3d& b, double* x) const;
  void extremity_goals(const Eigen::Vector3d& a, const Eigen::Vector3d& b, double* goals) const;
  bool healthy() const;
  double slice_area(const double* x, int slice) const;
  double radius_max(const double* x) const;
  Dynamics dynamics() const;
  GridSpringConstants grid_constants() const;

  std::string name_;
  MuscleParams params_;
  MuscleGrid grid_;
  mesh::Faces faces_;
  int n_ = 0;
  double mass_ = 1.0;
  SpringSet elastic_;
  AngularSpringSet angular_;
  std::vector<unsigned char> kinematic_, free_;
  std::vector<double> rest_x_, active_rest_x_;  // [n*3]
  std::vector<double> fiber_fraction_;          // [n] rest fraction of the belly length
  std::vector<double> goal_k_, goal_pos_;       // [n], [n*3]
  double rest_volume_ = 0, rest_mid_area_ = 0, rest_max_radius_ = 0, rest_belly_length_ = 0, rest_extent_ = 0;

  std::vector<double> x_, v_, goal_from_, goal_to_, scratch_, before_projection_;
  Eigen::Vector3d belly_a_, belly_b_;
  double applied_activation_ = -1.0;
  bool at_rest_ = false;  // a new muscle takes its first step, then rest is detected from its motion
  bool moved_ = true;
  int instabilities_ = 0;
  long long steps_ = 0;
  GridRK4 grid_rk4_;
  ImplicitStepper implicit_;
};

}  // namespace musclerig::muscle
