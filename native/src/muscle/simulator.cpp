#include "musclerig/muscle/simulator.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "musclerig/core/errors.h"

namespace musclerig::muscle {

LengthDrivenSimulator::LengthDrivenSimulator(Muscle& m, const Eigen::Vector3d& origin, const Eigen::Vector3d& insertion,
                                             double tendon_origin, double tendon_insertion)
    : muscle_(m), tendon_o_(tendon_origin), tendon_i_(tendon_insertion) {
  const Eigen::Vector3d d = insertion - origin;
  rest_length_ = d.norm();
  if (!(rest_length_ > 1e-9)) throw ValidationError("simulator: the action line has no length");
  if (tendon_o_ < 0 || tendon_i_ < 0 || tendon_o_ + tendon_i_ >= rest_length_)
    throw ValidationError("simulator: tendons must be non-negative and shorter than the action line together");
  center_ = 0.5 * (origin + insertion);
  direction_ = d / rest_length_;
  length_ = target_ = rest_length_;
}

void LengthDrivenSimulator::set_target_strain(double strain) {
  if (!std::isfinite(strain) || std::abs(strain) > kMaxStrain + 1e-12) {
    std::ostringstream m;
    m << "strain " << strain << " is beyond the simulator's limit of +-" << kMaxStrain
      << " (30% compression or extension)";
    throw ValidationError(m.str());
  }
  target_ = (1.0 + strain) * rest_length_;
}

void LengthDrivenSimulator::apply_length() {
  const Eigen::Vector3d o = center_ - 0.5 * length_ * direction_;
  // The tendons keep their lengths; the belly takes the rest of the line.
  const Eigen::Vector3d a = o + tendon_o_ * direction_;
  const Eigen::Vector3d b = o + (length_ - tendon_i_) * direction_;
  muscle_.set_belly(a, b);
}

SimulatorFrame LengthDrivenSimulator::advance(double dt) {
  const MuscleParams& p = muscle_.params();
  const int iterations = muscle_.iterations_for(dt);
  const double h = dt / iterations;
  for (int i = 0; i < iterations; ++i) {
    const double delta = std::clamp(target_ - length_, -p.length_stepsize, p.length_stepsize);
    length_ += delta;
    apply_length();
    muscle_.integrate(h, 1);
  }
  return measure();
}

SimulatorFrame LengthDrivenSimulator::measure() const {
  SimulatorFrame f;
  f.length_ratio = length_ / rest_length_;
  f.volume_ratio = muscle_.volume() / muscle_.rest_volume();
  f.mid_area_ratio = muscle_.mid_slice_area() / muscle_.rest_mid_slice_area();
  f.max_radius_ratio = muscle_.max_radius() / muscle_.rest_max_radius();
  f.kinetic_energy = muscle_.kinetic_energy();
  return f;
}

}  // namespace musclerig::muscle
