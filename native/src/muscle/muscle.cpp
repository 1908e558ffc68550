#include "musclerig/muscle/muscle.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include <Eigen/Geometry>

#include "musclerig/errors.h"
#include "musclerig/muscle/volume.h"

namespace musclerig::muscle {
namespace {

void check(bool ok, const std::string& who, const char* name, double value, const char* range) {
  if (ok && std::isfinite(value)) return;
  std::ostringstream m;
  m << who << ": " << name << " = " << value << " is out of range (" << range << ")";
  throw ValidationError(m.str());
}

Eigen::Vector3d node(const double* x, int i) { return {x[3 * i], x[3 * i + 1], x[3 * i + 2]}; }

}  // namespace

void MuscleParams::validate(const std::string& who) const {
  check(time_step > 0 && time_step <= 10, who, "TIME STEP FOR THE SIMULATION", time_step, "0 to 10 s");
  check(points >= 3 && points <= 1000, who, "DEGREE OF SUBDIVISION IN X", points, "3 to 1000");
  check(slices >= 1 && slices <= 1000, who, "DEGREE OF SUBDIVISION IN Y", slices, "1 to 1000");
  check(elasticity_h >= 0 && elasticity_h <= 1e9, who, "ELASTICITY CONSTANT (H)", elasticity_h, "0 to 1e9");
  check(elasticity_v >= 0 && elasticity_v <= 1e9, who, "ELASTICITY CONSTANT (V)", elasticity_v, "0 to 1e9");
  check(curvature_h >= 0 && curvature_h <= 1e9, who, "CURVATURE CONSTANT (H)", curvature_h, "0 to 1e9");
  check(curvature_v >= 0 && curvature_v <= 1e9, who, "CURVATURE CONSTANT (V)", curvature_v, "0 to 1e9");
  check(total_mass > 0 && total_mass <= 1e9, who, "TOTAL MASS", total_mass, "above 0, up to 1e9");
  check(damping >= 0 && damping <= 1e9, who, "DAMPING", damping, "0 to 1e9");
  check(length_stepsize > 0 && length_stepsize <= 1e6, who, "LENGTH STEPSIZE", length_stepsize, "above 0, up to 1e6 mm");
  check(activation >= 0 && activation <= 1, who, "ACTIVATION", activation, "0 to 1");
  check(max_contraction >= 0 && max_contraction <= 0.9, who, "MAX CONTRACTION", max_contraction, "0 to 0.9");
  check(substeps >= 0 && substeps <= 100000, who, "SUBSTEPS", substeps, "0 to 100000");
  check(fiber_stiffness >= 0 && fiber_stiffness <= 1e9, who, "FIBER STIFFNESS", fiber_stiffness, "0 to 1e9");
}

Muscle::Muscle(const MuscleGrid& rest, const MuscleParams& params, std::string name)
    : name_(std::move(name)), params_(params), grid_(rest) {
  params_.validate("muscle '" + name_ + "'");
  if (rest.slices != params.slices || rest.points != params.points)
    throw ValidationError("muscle '" + name_ + "': the grid has " + std::to_string(rest.slices) + " slices of " +
                          std::to_string(rest.points) + " points, the parameters ask for " +
                          std::to_string(params.slices) + " of " + std::to_string(params.points));
  n_ = grid_.node_count();
  faces_ = grid_faces(grid_.slices, grid_.points);
  rest_x_.resize(3 * n_);
  for (int i = 0; i < n_; ++i)
    for (int k = 0; k < 3; ++k) rest_x_[3 * i + k] = grid_.nodes(i, k);
  if (!std::all_of(rest_x_.begin(), rest_x_.end(), [](double v) { return std::isfinite(v); }))
    throw ValidationError("muscle '" + name_ + "': the rest shape has non-finite positions");
  kinematic_.assign(n_, 0);
  kinematic_[0] = kinematic_[grid_.last()] = 1;
  free_.resize(n_);
  for (int i = 0; i < n_; ++i) free_[i] = kinematic_[i] ? 0 : 1;
  rest_volume_ = surface_volume(faces_, rest_x_.data());
  if (!(rest_volume_ > 0)) throw ValidationError("muscle '" + name_ + "': the resampled shape encloses no volume");
  rest_mid_area_ = slice_area(rest_x_.data(), grid_.slices / 2);
  rest_max_radius_ = radius_max(rest_x_.data());
  rest_belly_length_ = (grid_.insertion - grid_.origin).norm();
  fiber_fraction_.resize(n_);
  {
    const Eigen::Vector3d u = (grid_.insertion - grid_.origin) / rest_belly_length_;
    for (int i = 0; i < n_; ++i) fiber_fraction_[i] = (node(rest_x_.data(), i) - grid_.origin).dot(u) / rest_belly_length_;
  }
  rest_extent_ = std::max(rest_belly_length_, 2 * rest_max_radius_);
  x_ = rest_x_;
  active_rest_x_ = rest_x_;
  v_.assign(3 * n_, 0.0);
  goal_from_.assign(3 * n_, 0.0);
  goal_to_.assign(3 * n_, 0.0);
  scratch_.assign(3 * n_, 0.0);
  before_projection_.assign(3 * n_, 0.0);
  belly_a_ = grid_.origin;
  belly_b_ = grid_.insertion;
  build_springs();
  apply_activation();
  extremity_goals(belly_a_, belly_b_, goal_from_.data());
  grid_rk4_.init(grid_.slices, grid_.points, grid_constants(), active_rest_x_.data());
}

void Muscle::build_springs() {
  elastic_ = SpringSet();
  angular_ = AngularSpringSet();
  const MuscleParams& p = params_;
  const MuscleGrid& g = grid_;
  for (int s = 0; s < g.slices; ++s)
    for (int k = 0; k < g.points; ++k) {
      if (p.elasticity_h > 0) elastic_.add(g.node(s, k), g.node(s, k + 1), p.elasticity_h);
      if (p.elasticity_v > 0) elastic_.add(s == 0 ? 0 : g.node(s - 1, k), g.node(s, k), p.elasticity_v);
      if (p.elasticity_v > 0 && s == g.slices - 1) elastic_.add(g.node(s, k), g.last(), p.elasticity_v);
      if (p.curvature_h > 0) angular_.add(g.node(s, k), g.node(s, k - 1), g.node(s, k + 1), p.curvature_h);
      if (p.curvature_v > 0)
        angular_.add(g.node(s, k), s == 0 ? 0 : g.node(s - 1, k), s == g.slices - 1 ? g.last() : g.node(s + 1, k),
                     p.curvature_v);
    }
  mass_ = p.total_mass / n_;
}

void Muscle::apply_activation() {
  const double lambda = 1.0 - params_.max_contraction * params_.activation;
  const Eigen::Vector3d u = (grid_.insertion - grid_.origin).normalized();
  const Eigen::Vector3d c = 0.5 * (grid_.origin + grid_.insertion);
  const double radial = 1.0 / std::sqrt(lambda);
  for (int i = 0; i < n_; ++i) {
    const Eigen::Vector3d p = node(rest_x_.data(), i) - c;
    const double a = p.dot(u);
    const Eigen::Vector3d q = c + lambda * a * u + radial * (p - a * u);
    for (int k = 0; k < 3; ++k) active_rest_x_[3 * i + k] = q[k];
  }
  set_rest_lengths(elastic_, active_rest_x_.data());
  set_rest_lengths(angular_, active_rest_x_.data());
  if (applied_activation_ >= 0) grid_rk4_.set_rest(active_rest_x_.data());
  applied_activation_ = params_.activation;
}

void Muscle::extremity_goals(const Eigen::Vector3d& a, const Eigen::Vector3d& b, double* goals) const {
  const double lambda = 1.0 - params_.max_contraction * params_.activation;
  const Eigen::Vector3d c = 0.5 * (a + b);
  const Eigen::Vector3d ga = c + lambda * (a - c), gb = c + lambda * (b - c);
  for (int k = 0; k < 3; ++k) {
    goals[k] = ga[k];
    goals[3 * grid_.last() + k] = gb[k];
  }
}

void Muscle::place_rest_on_belly(const Eigen::Vector3d& a, const Eigen::Vector3d& b, double* x) const {
  const Eigen::Vector3d o = grid_.origin, d0 = grid_.insertion - grid_.origin;
  const double lambda = 1.0 - params_.max_contraction * params_.activation;
  const Eigen::Vector3d mid = 0.5 * (a + b);
  const Eigen::Vector3d ga = mid + lambda * (a - mid), gb = mid + lambda * (b - mid);
  const Eigen::Vector3d d1 = gb - ga;
  const Eigen::Quaterniond r = Eigen::Quaterniond::FromTwoVectors(d0, d1.norm() > 1e-12 ? d1 : d0);
  const double axial = d1.norm() / std::max(lambda * d0.norm(), 1e-12);
  const Eigen::Vector3d u = d0.normalized();
  const Eigen::Vector3d c0 = o + 0.5 * d0, c1 = 0.5 * (ga + gb);
  for (int i = 0; i < n_; ++i) {
    const Eigen::Vector3d p = node(active_rest_x_.data(), i) - c0;
    const double t = p.dot(u);
    const Eigen::Vector3d q = c1 + r * (axial * t * u + (p - t * u));
    for (int k = 0; k < 3; ++k) x[3 * i + k] = q[k];
  }
}

void Muscle::set_belly(const Eigen::Vector3d& start, const Eigen::Vector3d& end) {
  if (!start.allFinite() || !end.allFinite())
    throw ValidationError("muscle '" + name_ + "': belly end points are not finite");
  if ((start - belly_a_).norm() > 1e-9 || (end - belly_b_).norm() > 1e-9) {
    belly_a_ = start;
    belly_b_ = end;
    moved_ = true;
    at_rest_ = false;
  }
}

void Muscle::set_activation(double a) {
  a = std::clamp(std::isfinite(a) ? a : 0.0, 0.0, 1.0);
  if (a != params_.activation) {
    params_.activation = a;
    moved_ = true;
    at_rest_ = false;
  }
}

void Muscle::set_goal_stiffness(const std::vector<double>& k) {
  if (static_cast<int>(k.size()) != n_)
    throw ValidationError("muscle '" + name_ + "': goal stiffness needs " + std::to_string(n_) + " values");
  for (double v : k)
    if (!(v >= 0) || !std::isfinite(v) || v > 1e9)
      throw ValidationError("muscle '" + name_ + "': goal stiffness must be finite and non-negative");
  goal_k_ = k;
  if (goal_pos_.size() != 3 * static_cast<size_t>(n_)) goal_pos_ = x_;
  grid_rk4_.set_goals(goal_k_.data(), goal_pos_.data());
  implicit_.invalidate();
  moved_ = true;
  at_rest_ = false;
}

void Muscle::set_goal_positions(const double* goals) {
  if (goal_k_.empty()) throw ValidationError("muscle '" + name_ + "': set the goal stiffness before the goals");
  for (int i = 0; i < 3 * n_; ++i)
    if (!std::isfinite(goals[i])) throw ValidationError("muscle '" + name_ + "': goal positions are not finite");
  bool changed = false;
  for (int i = 0; i < 3 * n_; ++i) changed = changed || goal_pos_[i] != goals[i];
  if (!changed) return;
  std::copy(goals, goals + 3 * n_, goal_pos_.begin());
  grid_rk4_.set_goals(goal_k_.data(), goal_pos_.data());
  moved_ = true;
  at_rest_ = false;
}

void Muscle::set_params(const MuscleParams& p) {
  p.validate("muscle '" + name_ + "'");
  if (p.slices != params_.slices || p.points != params_.points)
    throw ValidationError("muscle '" + name_ + "': changing the subdivision needs a new resampling");
  params_ = p;
  build_springs();
  apply_activation();
  grid_rk4_.set_constants(grid_constants());
  implicit_.invalidate();
  moved_ = true;
  at_rest_ = false;
}

GridSpringConstants Muscle::grid_constants() const {
  GridSpringConstants k;
  k.elastic_h = params_.elasticity_h;
  k.elastic_v = params_.elasticity_v;
  k.curvature_h = params_.curvature_h;
  k.curvature_v = params_.curvature_v;
  k.fiber = params_.fiber_stiffness;
  k.mass = mass_;
  k.damping = params_.damping;
  return k;
}

Dynamics Muscle::dynamics() const {
  Dynamics d;
  d.n = n_;
  d.mass = mass_;
  d.damping = params_.damping;
  d.elastic = &elastic_;
  d.angular = &angular_;
  d.kinematic = &kinematic_;
  d.fiber_k = params_.fiber_stiffness;
  d.fiber_fraction = fiber_fraction_.data();
  d.axis_from = 0;
  d.axis_to = grid_.last();
  if (!goal_k_.empty()) {
    d.goal_k = goal_k_.data();
    d.goal = goal_pos_.data();
  }
  return d;
}

bool Muscle::healthy() const {
  const Eigen::Vector3d c = 0.5 * (belly_a_ + belly_b_);
  const double limit2 = std::pow(20.0 * rest_extent_ + (belly_b_ - belly_a_).norm(), 2);
  for (int i = 0; i < n_; ++i) {
    const Eigen::Vector3d p = node(x_.data(), i), v = node(v_.data(), i);
    if (!p.allFinite() || !v.allFinite()) return false;
    if ((p - c).squaredNorm() > limit2) return false;
  }
  return true;
}

void Muscle::reset() {
  place_rest_on_belly(belly_a_, belly_b_, x_.data());
  std::fill(v_.begin(), v_.end(), 0.0);
  extremity_goals(belly_a_, belly_b_, goal_from_.data());
}

void Muscle::set_state(const double* x, const double* v) {
  std::copy(x, x + 3 * n_, x_.begin());
  std::copy(v, v + 3 * n_, v_.begin());
  const Eigen::Vector3d a = node(x, 0), b = node(x, grid_.last());
  const double lambda = 1.0 - params_.max_contraction * params_.activation;
  const Eigen::Vector3d c = 0.5 * (a + b);
  belly_a_ = c + (a - c) / lambda;
  belly_b_ = c + (b - c) / lambda;
  extremity_goals(belly_a_, belly_b_, goal_from_.data());
  moved_ = true;
  at_rest_ = false;
}

int Muscle::iterations_for(double dt) const {
  if (params_.substeps > 0) return params_.substeps;
  return std::max(1, static_cast<int>(std::ceil(dt / params_.time_step - 1e-9)));
}

void Muscle::step(double dt) { integrate(dt, iterations_for(dt)); }

void Muscle::integrate(double dt, int nsub) {
  if (!(dt > 0) || !std::isfinite(dt) || nsub < 1) return;
  if (params_.activation != applied_activation_) apply_activation();
  if (at_rest_ && !moved_) return;
  extremity_goals(belly_a_, belly_b_, goal_to_.data());
  const double h = dt / nsub;
  const Dynamics d = dynamics();
  const bool rk4 = params_.integrator == Integrator::RK4;
  const bool exact = params_.volume == VolumeMode::Exact;
  if (!rk4 && !implicit_.ready_for(h)) implicit_.init(d, h);
  if (rk4) grid_rk4_.load(x_.data(), v_.data());
  const Eigen::Vector3d centre = 0.5 * (belly_a_ + belly_b_);
  const double reach = 20.0 * rest_extent_ + (belly_b_ - belly_a_).norm();
  const double* a0 = goal_from_.data();
  const double* b0 = goal_from_.data() + 3 * grid_.last();
  const double* a1 = goal_to_.data();
  const double* b1 = goal_to_.data() + 3 * grid_.last();
  bool ok = true;
  for (int s = 0; s < nsub && ok; ++s) {
    const double f0 = static_cast<double>(s) / nsub, f1 = static_cast<double>(s + 1) / nsub;
    if (rk4) {
      grid_rk4_.step(h, a0, b0, a1, b1, f0, f1);
      if (exact) grid_rk4_.store(x_.data(), v_.data());
    } else {
      implicit_.step(d, KinematicPath{goal_from_.data(), goal_to_.data(), f0, f1}, h, x_.data(), v_.data());
    }
    if (exact) {
      // Position-based: the correction also enters the velocity, so the dynamics do not fight it.
      std::copy(x_.begin(), x_.end(), before_projection_.begin());
      project_volume(faces_, free_, rest_volume_, 1e-5, 6, x_.data(), scratch_);
      for (int i = 0; i < 3 * n_; ++i) v_[i] += (x_[i] - before_projection_[i]) / h;
      if (rk4) grid_rk4_.load(x_.data(), v_.data());
    }
    ++steps_;
    ok = rk4 ? grid_rk4_.healthy(centre.data(), reach) : healthy();
  }
  if (rk4) grid_rk4_.store(x_.data(), v_.data());
  if (!ok || !healthy()) {
    ++instabilities_;
    place_rest_on_belly(belly_a_, belly_b_, x_.data());
    std::fill(v_.begin(), v_.end(), 0.0);
  }
  std::copy(goal_to_.begin(), goal_to_.end(), goal_from_.begin());
  moved_ = false;
  double vmax2 = 0.0;
  for (int i = 0; i < n_; ++i) vmax2 = std::max(vmax2, node(v_.data(), i).squaredNorm());
  const double rest_speed = 1e-4 * rest_extent_;
  at_rest_ = vmax2 < rest_speed * rest_speed;
}

double Muscle::volume() const { return surface_volume(faces_, x_.data()); }

double Muscle::kinetic_energy() const {
  double e = 0.0;
  for (double v : v_) e += v * v;
  return 0.5 * mass_ * e;
}

double Muscle::slice_area(const double* x, int slice) const {
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (int k = 0; k < grid_.points; ++k) c += node(x, grid_.node(slice, k));
  c /= grid_.points;
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  for (int k = 0; k < grid_.points; ++k)
    sum += (node(x, grid_.node(slice, k)) - c).cross(node(x, grid_.node(slice, k + 1)) - c);
  return 0.5 * sum.norm();
}

double Muscle::radius_max(const double* x) const {
  const Eigen::Vector3d a = node(x, 0), b = node(x, grid_.last());
  const Eigen::Vector3d u = (b - a).norm() > 1e-12 ? Eigen::Vector3d((b - a).normalized()) : Eigen::Vector3d::UnitZ();
  double r = 0.0;
  for (int s = 0; s < grid_.slices; ++s)
    for (int k = 0; k < grid_.points; ++k) {
      const Eigen::Vector3d p = node(x, grid_.node(s, k)) - a;
      r = std::max(r, (p - p.dot(u) * u).norm());
    }
  return r;
}

double Muscle::mid_slice_area() const { return slice_area(x_.data(), grid_.slices / 2); }
double Muscle::max_radius() const { return radius_max(x_.data()); }
double Muscle::belly_length() const { return (node(x_.data(), grid_.last()) - node(x_.data(), 0)).norm(); }

void Muscle::forces(int kind, double* out) const {
  std::fill(out, out + 3 * n_, 0.0);
  if (kind == 0 || kind == 2) add_forces(elastic_, x_.data(), out);
  if (kind == 1 || kind == 2) add_forces(angular_, x_.data(), out);
  if (kind == 2) add_fiber_forces(dynamics(), x_.data(), out);
  if (kind == 2)
    for (int i = 0; i < 3 * n_; ++i) out[i] -= params_.damping * v_[i];
}

}  // namespace musclerig::muscle
