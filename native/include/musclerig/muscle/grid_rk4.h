// The thesis's RK4 on a muscle grid, in a padded structure-of-arrays layout so every spring family
// is a contiguous, vectorizable loop. Numerically the same model as RK4Stepper + springs.h.
//
// Layout: x, y, z (and velocities) in separate arrays of N = slices*S + 2 entries, S = points + 2.
// Slice s holds [s*S, (s+1)*S): entry 0 and S-1 are ghosts (copies of the ring's last and first
// node), entries 1..points are the ring. Entries slices*S and slices*S+1 are the two extremities,
// whose motion is prescribed.
#pragma once

#include <vector>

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
  // rest: the (activated) rest shape, node-ordered [n*3] as MuscleGrid numbers nodes.
  void init(int slices, int points, const GridSpringConstants& k, const double* rest);
  void set_rest(const double* rest);            // new rest lengths (activation), same topology
  void set_constants(const GridSpringConstants& k);
  // Goal-following forces: per-node stiffness [n] (0 = none) and goal positions [n*3], node-ordered.
  void set_goals(const double* stiffness, const double* goals);
  void clear_goals() { has_goals_ = false; }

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
  void ghosts(double* p) const;
  void accel(const double* p, const double* v, double* a);
  int ent(int s, int k) const { return s * S_ + 1 + k; }

  int X_ = 0, Y_ = 0, S_ = 0, N_ = 0, E0_ = 0, E1_ = 0;
  GridSpringConstants k_;
  // Rest lengths, per entry (the spring leaving that entry, or the angular spring centred on it).
  std::vector<double> rh_, rv_, rah_, rav_, re0_, re1_, frac_;
  std::vector<double> goal_k_, goal_;  // [N], [3*N] padded
  bool has_goals_ = false;
  // State [3*N] (x block, y block, z block) and RK4 scratch.
  std::vector<double> p_, v_, p0_, v0_, pt_, vt_, kp_[4], kv_[4];
  std::vector<double> zero_nodes_;  // [n*3] zero velocities for set_rest
  // Per-spring force scratch for each family: [3][N + 2S], entries offset by S, zero-padded.
  std::vector<double> fh_, fv_, fah_, fav_;
};

}  // namespace musclerig::muscle
