// The thesis's muscle model simulator (section 4.7.1) without a window: a muscle on a straight
// action line whose length is driven toward a target, at most LENGTH STEPSIZE per iteration, within
// the simulator's 30% compression/extension.
#pragma once

#include <Eigen/Core>

#include "musclerig/muscle/muscle.h"

namespace musclerig::muscle {

struct SimulatorFrame {
  double length_ratio = 1.0;      // action line length / rest length
  double volume_ratio = 1.0;      // enclosed volume / rest volume
  double mid_area_ratio = 1.0;    // middle slice cross-section area / rest
  double max_radius_ratio = 1.0;  // largest radius / rest
  double kinetic_energy = 0.0;
};

class LengthDrivenSimulator {
 public:
  static constexpr double kMaxStrain = 0.3;

  // The line runs from origin to insertion (mm); the belly spans it less the tendons.
  LengthDrivenSimulator(Muscle& muscle, const Eigen::Vector3d& origin, const Eigen::Vector3d& insertion,
                        double tendon_origin = 0.0, double tendon_insertion = 0.0);

  // Target length = (1 + strain) x rest length; throws ValidationError beyond +-30%.
  void set_target_strain(double strain);
  // Advances dt seconds, iteration by iteration (each at most TIME STEP long), moving the line
  // length toward the target by at most LENGTH STEPSIZE per iteration.
  SimulatorFrame advance(double dt);
  SimulatorFrame measure() const;
  double length() const { return length_; }
  double rest_length() const { return rest_length_; }

 private:
  void apply_length();
  Muscle& muscle_;
  Eigen::Vector3d center_, direction_;
  double rest_length_, length_, target_, tendon_o_, tendon_i_;
};

}  // namespace musclerig::muscle
