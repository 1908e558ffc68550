// The thesis's RK4 on a muscle grid, in float32 structure-of-arrays form so every spring family is a
// contiguous SIMD loop (grid_kernels.h describes the layout and the kernels). The same model as
// RK4Stepper + springs.h, to float precision.
//
// Node order at the interface (load, store, set_rest, set_goals): MuscleGrid's, [n*3] doubles:
// node 0 the first extremity, 1 + slice * points + k the ring nodes, n - 1 the last extremity.
// The two extremities' motion is prescribed; every other node is simulated.
#pragma once

#include <vector>

#include "musclerig/muscle/grid_kernels.h"
#include "musclerig/muscle/resample.h"

namespace musclerig::muscle {

struct GridSpringConstants {
  double elastic_h = 0, elastic_v = 0, curvature_h = 0, curvature_v = 0;
  double fiber = 0;    // see integrators.h (fibre force)
  double mass = 1;     // per node
  double damping = 0;  // gamma
};

class GridRK4 {
 public:
  // rest: the (activated) rest shape, node-ordered [n*3].
  void init(int slices, int points, const GridSpringConstants& k, const double* rest);
  void set_rest(const double* rest);            // new rest lengths (activation), same topology
  void set_constants(const GridSpringConstants& k);
  // Goal-following forces: per-node stiffness [n] (0 = none), node-ordered.
  void set_goal_stiffness(const double* stiffness);
  // Goal positions [n*3], node-ordered, moving linearly from `from` to `to` as step()'s fraction
  // goes 0 -> 1 (as the extremities do).
  void set_goal_path(const double* from, const double* to);
  // Inertia of a moving frame on every simulated node: f = mass (acc + alpha x (x - centre)).
  void set_inertia(const double* acc, const double* alpha, const double* centre);
  void clear_inertia();
  // The kernel build to run (default: best_grid_kernels()); tests compare builds.
  void use_kernels(const GridKernels& k) { kern_ = &k; }
  const GridKernels& kernels() const { return *kern_; }

  // Node-ordered [n*3] <-> the padded layout.
  void load(const double* x, const double* v);
  void store(double* x, double* v) const;

  // One RK4 step of length h; the extremities move linearly from (a0, b0) to (a1, b1) as the
  // step's fraction goes f0 -> f1.
  void step(double h, const double* a0, const double* b0, const double* a1, const double* b1, double f0, double f1);
  // Accelerations of the loaded state, node-ordered [n*3] (tests compare them with springs.h).
  void acceleration_nodes(double* out);
  // False if any coordinate or velocity is not finite, or a node is farther than `radius` from `c`.
  bool healthy(const double* c, double radius) const;

 private:
  int entry(int k, int c) const { return (k + 1) * R_ + c; }  // ring node k (any integer), column c
  int node_at(int k, int c) const;                            // node index of ring k, column c
  float* slot(int s) { return buf_.data() + static_cast<size_t>(s) * stride_; }
  void update_views();      // kernel views and the external-force block (cheap)
  void update_stiffness();  // per-entry stiffness from the constants and masks (when those change)
  void build_index();       // index_ from the grid's dimensions
  void copy_ghost_rows(float* a3) const;
  void compute_forces(const float* x);

  int X_ = 0, Y_ = 0, R_ = 0, T_ = 0, stride_ = 0, n_ = 0;
  GridSpringConstants k_;
  const GridKernels* kern_ = nullptr;
  bool has_goals_ = false, inertial_ = false;
  // One allocation of `stride_`-float slots (see the .cpp for the slot map); views point into it.
  std::vector<float> buf_;
  GridView view_;
  ExternalView ext_;
  float *p_ = nullptr, *v_ = nullptr, *pt_ = nullptr, *vt_ = nullptr, *accp_ = nullptr, *accv_ = nullptr;
  float *goal_ = nullptr, *goal_d_ = nullptr, *goal_k_ = nullptr, *frac_ = nullptr, *mask_[kGridFamilies] = {};
  float *stiff_[kGridFamilies] = {}, *rest_[kGridFamilies] = {}, *free_ = nullptr;
  std::vector<double> zero_nodes_;  // [n*3] zero velocities for set_rest
  std::vector<int> index_;          // [(X+2)*R]: the node each entry holds, ghost rows included
};

}  // namespace musclerig::muscle
