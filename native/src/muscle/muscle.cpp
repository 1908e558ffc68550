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

void put(double* x, int i, const Eigen::Vector3d& p) {
  x[3 * i] = p[0];
  x[3 * i + 1] = p[1];
  x[3 * i + 2] = p[2];
}

// The rotation vector (axis times angle) of rotation R.
Eigen::Vector3d rotation_vector(const Eigen::Matrix3d& R) {
  const Eigen::AngleAxisd aa(R);
  return aa.axis() * aa.angle();
}

// r turned by the smallest rotation taking unit a to unit b: r + v x r + v x (v x r) / (1 + c),
// v = a x b, c = a . b (b opposite a: r mirrored through the plane normal to a, still continuous
// for the radial offsets it turns).
Eigen::Vector3d swing(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& r) {
  const Eigen::Vector3d v = a.cross(b);
  const double c = a.dot(b);
  if (c < -1.0 + 1e-9) return r - 2.0 * r.dot(a) * a;
  const Eigen::Vector3d vr = v.cross(r);
  return r + vr + v.cross(vr) / (1.0 + c);
}

// Shape stiffness of the quasi-static tolerance: iterations stop when no node moves more than this
// fraction of the muscle's size (1e-5 of a 100 mm muscle is 1 micrometre).
constexpr double kStaticTolerance = 1e-5;
constexpr int kStaticIterations = 200;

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
  check(shape_stiffness >= 0 && shape_stiffness <= 1e9, who, "SHAPE STIFFNESS", shape_stiffness, "0 to 1e9");
  check(jiggle >= 0 && jiggle <= 1, who, "JIGGLE", jiggle, "0 to 1");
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
  if (!(rest_belly_length_ > 0)) throw ValidationError("muscle '" + name_ + "': the rest belly has no length");
  c0_ = 0.5 * (grid_.origin + grid_.insertion);
  u0_ = (grid_.insertion - grid_.origin) / rest_belly_length_;
  fiber_fraction_.resize(n_);
  along_.resize(n_);
  radial_.resize(3 * n_);
  for (int i = 0; i < n_; ++i) {
    const Eigen::Vector3d p = node(rest_x_.data(), i);
    fiber_fraction_[i] = (p - grid_.origin).dot(u0_) / rest_belly_length_;
    along_[i] = i == 0 ? 0.0 : (i == grid_.last() ? 1.0 : std::clamp(fiber_fraction_[i], 0.0, 1.0));
    const Eigen::Vector3d q = p - c0_;
    put(radial_.data(), i, i == 0 || i == grid_.last() ? Eigen::Vector3d::Zero() : Eigen::Vector3d(q - q.dot(u0_) * u0_));
  }
  rest_extent_ = std::max(rest_belly_length_, 2 * rest_max_radius_);
  for (auto* b : {&v_, &goal_from_, &goal_to_, &combined_from_, &combined_to_, &goal_now_, &external_, &scratch_,
                  &before_projection_})
    b->assign(3 * n_, 0.0);
  x_ = rest_x_;
  world_ = rest_x_;
  active_rest_x_ = rest_x_;
  user_k_.assign(n_, 0.0);
  user_goal_.assign(3 * n_, 0.0);
  goal_k_.assign(n_, 0.0);
  frame_.origin = c0_;
  last_frame_ = frame_;
  spine_count_ = 2;
  spine_ = {grid_.origin[0], grid_.origin[1], grid_.origin[2], grid_.insertion[0], grid_.insertion[1], grid_.insertion[2]};
  spine_s_ = {0.0, rest_belly_length_};
  spine_t_ = {u0_[0], u0_[1], u0_[2], u0_[0], u0_[1], u0_[2]};
  build_springs();
  apply_activation();
  grid_rk4_.init(grid_.slices, grid_.points, grid_constants(), active_rest_x_.data());
  rebuild_goal_stiffness();
  map_to_spine(goal_to_.data());
  goal_from_ = goal_to_;
  x_ = goal_to_;
  update_world();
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
  const double radial = 1.0 / std::sqrt(lambda);
  for (int i = 0; i < n_; ++i) {
    const Eigen::Vector3d p = node(rest_x_.data(), i) - c0_;
    const double a = p.dot(u0_);
    put(active_rest_x_.data(), i, c0_ + lambda * a * u0_ + radial * (p - a * u0_));
  }
  set_rest_lengths(elastic_, active_rest_x_.data());
  set_rest_lengths(angular_, active_rest_x_.data());
  if (applied_activation_ >= 0) grid_rk4_.set_rest(active_rest_x_.data());
  applied_activation_ = params_.activation;
}

void Muscle::rebuild_goal_stiffness() {
  for (int i = 0; i < n_; ++i) goal_k_[i] = kinematic_[i] ? 0.0 : params_.shape_stiffness + user_k_[i];
  grid_rk4_.set_goal_stiffness(goal_k_.data());
  implicit_.invalidate();
  static_.invalidate();
}

void Muscle::map_to_spine(double* goals) const {
  if (spine_count_ < 2) {  // restored from a state and no line given since: the goals hold
    std::copy(goal_from_.begin(), goal_from_.end(), goals);
    return;
  }
  const int K = spine_count_;
  const double L = spine_s_[K - 1];
  const double lambda = 1.0 - params_.max_contraction * params_.activation;
  // Volume-preserving: the (activated) belly thickens by 1/sqrt of its length change.
  const double rho = std::min(10.0, std::sqrt(rest_belly_length_ / std::max(lambda * L, 1e-3 * rest_belly_length_)));
  const double* S = spine_s_.data();
  for (int i = 0; i < n_; ++i) {
    const double s = std::clamp(0.5 * L + (along_[i] - 0.5) * lambda * L, 0.0, L);
    int k = static_cast<int>(std::upper_bound(S, S + K, s) - S) - 1;
    k = std::clamp(k, 0, K - 2);
    const double span = S[k + 1] - S[k];
    const double f = span > 0 ? (s - S[k]) / span : 0.0;
    const Eigen::Vector3d p = (1 - f) * node(spine_.data(), k) + f * node(spine_.data(), k + 1);
    Eigen::Vector3d t = (1 - f) * node(spine_t_.data(), k) + f * node(spine_t_.data(), k + 1);
    const double tn = t.norm();
    t = tn > 1e-12 ? Eigen::Vector3d(t / tn) : u0_;
    put(goals, i, p + rho * swing(u0_, t, node(radial_.data(), i)));
  }
}

void Muscle::set_line(const double* points, int count, const Eigen::Matrix3d& turn, double scale) {
  const std::string who = "muscle '" + name_ + "'";
  if (count < 2) throw ValidationError(who + ": the belly's line needs at least two points");
  for (int i = 0; i < 3 * count; ++i)
    if (!std::isfinite(points[i])) throw ValidationError(who + ": the belly's line has points that are not finite");
  if (!(scale > 0) || !std::isfinite(scale)) throw ValidationError(who + ": the rig's scale must be positive");
  if (!turn.allFinite() || (turn * turn.transpose() - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() > 1e-4 ||
      turn.determinant() < 0)
    throw ValidationError(who + ": the rig's turn is not a rotation");
  const Eigen::Vector3d a = node(points, 0), b = node(points, count - 1);
  const Eigen::Vector3d chord = b - a;
  const Eigen::Vector3d v = turn * u0_;
  const double cl = chord.norm();
  const Eigen::Vector3d u = cl > 1e-9 * rest_belly_length_ ? Eigen::Vector3d(chord / cl) : v;
  frame_.rotation = Eigen::Quaterniond::FromTwoVectors(v, u).toRotationMatrix() * turn;
  frame_.origin = 0.5 * (a + b);
  frame_.scale = scale;
  if (spine_count_ != count) {  // allocates only when the number of points changes
    spine_.resize(3 * count);
    spine_s_.resize(count);
    spine_t_.resize(3 * count);
    spine_count_ = count;
  }
  const Eigen::Matrix3d Rt = frame_.rotation.transpose();
  for (int k = 0; k < count; ++k) put(spine_.data(), k, c0_ + Rt * (node(points, k) - frame_.origin) / scale);
  spine_s_[0] = 0.0;
  for (int k = 1; k < count; ++k)
    spine_s_[k] = spine_s_[k - 1] + (node(spine_.data(), k) - node(spine_.data(), k - 1)).norm();
  for (int k = 0; k < count; ++k) {
    const Eigen::Vector3d d = node(spine_.data(), std::min(k + 1, count - 1)) - node(spine_.data(), std::max(k - 1, 0));
    put(spine_t_.data(), k, d.norm() > 1e-12 ? Eigen::Vector3d(d.normalized()) : u0_);
  }
  update_world();
}

void Muscle::set_belly(const Eigen::Vector3d& start, const Eigen::Vector3d& end) {
  const double p[6] = {start[0], start[1], start[2], end[0], end[1], end[2]};
  if (!start.allFinite() || !end.allFinite())
    throw ValidationError("muscle '" + name_ + "': belly end points are not finite");
  set_line(p, 2);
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
  user_k_ = k;
  std::copy(world_.begin(), world_.end(), user_goal_.begin());
  rebuild_goal_stiffness();
  moved_ = true;
  at_rest_ = false;
}

void Muscle::set_goal_positions(const double* goals) {
  if (std::all_of(user_k_.begin(), user_k_.end(), [](double k) { return k == 0; }))
    throw ValidationError("muscle '" + name_ + "': set the goal stiffness before the goals");
  for (int i = 0; i < 3 * n_; ++i)
    if (!std::isfinite(goals[i])) throw ValidationError("muscle '" + name_ + "': goal positions are not finite");
  if (std::equal(goals, goals + 3 * n_, user_goal_.begin())) return;
  std::copy(goals, goals + 3 * n_, user_goal_.begin());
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
  rebuild_goal_stiffness();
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
  if (std::any_of(goal_k_.begin(), goal_k_.end(), [](double k) { return k > 0; })) {
    d.goal_k = goal_k_.data();
    d.goal = goal_now_.data();
  }
  return d;
}

void Muscle::combined_goals(const double* shape, double* out) const {
  // Two zero-length springs on a node act as one of their summed stiffness to the weighted mean.
  const Eigen::Matrix3d Rt = frame_.rotation.transpose();
  for (int i = 0; i < n_; ++i) {
    Eigen::Vector3d g = node(shape, i);
    if (user_k_[i] > 0 && goal_k_[i] > 0) {
      const Eigen::Vector3d u = c0_ + Rt * (node(user_goal_.data(), i) - frame_.origin) / frame_.scale;
      g = (params_.shape_stiffness * g + user_k_[i] * u) / goal_k_[i];
    }
    put(out, i, g);
  }
}

void Muscle::world_from_local(double* out) const {
  const Eigen::Matrix3d R = frame_.scale * frame_.rotation;
  const Eigen::Vector3d t = frame_.origin - R * c0_;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) out[4 * r + c] = R(r, c);
    out[4 * r + 3] = t[r];
  }
}

void Muscle::update_world() {
  const Eigen::Matrix3d R = frame_.scale * frame_.rotation;
  for (int i = 0; i < n_; ++i) put(world_.data(), i, frame_.origin + R * (node(x_.data(), i) - c0_));
}

bool Muscle::healthy() const {
  const Eigen::Vector3d c = 0.5 * (node(goal_to_.data(), 0) + node(goal_to_.data(), grid_.last()));
  const double limit2 = std::pow(20.0 * rest_extent_ + (node(goal_to_.data(), grid_.last()) - c).norm() * 2, 2);
  for (int i = 0; i < n_; ++i) {
    const Eigen::Vector3d p = node(x_.data(), i), v = node(v_.data(), i);
    if (!p.allFinite() || !v.allFinite()) return false;
    if ((p - c).squaredNorm() > limit2) return false;
  }
  return true;
}

void Muscle::reset() {
  if (params_.activation != applied_activation_) apply_activation();
  map_to_spine(goal_to_.data());
  x_ = goal_to_;
  goal_from_ = goal_to_;
  std::fill(v_.begin(), v_.end(), 0.0);
  last_frame_ = frame_;
  last_velocity_.setZero();
  last_omega_.setZero();
  velocity_known_ = false;
  moved_ = true;  // a quasi-static muscle solves on its next step
  at_rest_ = false;
  update_world();
}

void Muscle::get_state(double* out) const {
  double* o = out;
  o = std::copy(x_.begin(), x_.end(), o);
  o = std::copy(v_.begin(), v_.end(), o);
  o = std::copy(goal_from_.begin(), goal_from_.end(), o);
  for (int k = 0; k < 3; ++k) *o++ = last_frame_.origin[k];
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) *o++ = last_frame_.rotation(r, c);
  *o++ = last_frame_.scale;
  for (int k = 0; k < 3; ++k) *o++ = last_velocity_[k];
  for (int k = 0; k < 3; ++k) *o++ = last_omega_[k];
  *o++ = (velocity_known_ ? 1.0 : 0.0) + (at_rest_ ? 2.0 : 0.0);
}

void Muscle::set_state(const double* state) {
  const int m = 3 * n_;
  for (int i = 0; i < state_size(); ++i)
    if (!std::isfinite(state[i])) throw ValidationError("muscle '" + name_ + "': the state has values that are not finite");
  std::copy(state, state + m, x_.begin());
  std::copy(state + m, state + 2 * m, v_.begin());
  std::copy(state + 2 * m, state + 3 * m, goal_from_.begin());
  const double* o = state + 3 * m;
  last_frame_.origin = Eigen::Vector3d(o[0], o[1], o[2]);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) last_frame_.rotation(r, c) = o[3 + 3 * r + c];
  last_frame_.scale = o[12];
  last_velocity_ = Eigen::Vector3d(o[13], o[14], o[15]);
  last_omega_ = Eigen::Vector3d(o[16], o[17], o[18]);
  const int flags = static_cast<int>(o[19]);
  velocity_known_ = flags & 1;
  at_rest_ = flags & 2;
  moved_ = false;
  frame_ = last_frame_;
  goal_to_ = goal_from_;
  spine_count_ = 0;  // until set_line: the goals hold where the state left them
  update_world();
}

int Muscle::iterations_for(double dt) const {
  if (params_.substeps > 0) return params_.substeps;
  return std::max(1, static_cast<int>(std::ceil(dt / params_.time_step - 1e-9)));
}

void Muscle::step(double dt) { integrate(dt, iterations_for(dt)); }

void Muscle::jiggle_forces(double dt) {
  // The frame's motion since the last step; its acceleration, felt as inertia in the frame.
  const Eigen::Vector3d velocity = (frame_.origin - last_frame_.origin) / dt;
  const Eigen::Vector3d omega = rotation_vector(frame_.rotation * last_frame_.rotation.transpose()) / dt;
  Eigen::Vector3d acc = Eigen::Vector3d::Zero(), alpha = Eigen::Vector3d::Zero();
  if (velocity_known_) {
    const Eigen::Matrix3d Rt = frame_.rotation.transpose();
    acc = Rt * (velocity - last_velocity_) / (dt * frame_.scale);
    alpha = Rt * (omega - last_omega_) / dt;
    if (acc.norm() > kMaxJiggleAcceleration) acc *= kMaxJiggleAcceleration / acc.norm();
    if (alpha.norm() > kMaxJiggleAngularAcceleration) alpha *= kMaxJiggleAngularAcceleration / alpha.norm();
  }
  last_velocity_ = velocity;
  last_omega_ = omega;
  velocity_known_ = true;
  last_frame_ = frame_;
  const bool on = params_.mode == SolveMode::Dynamic && params_.jiggle > 0 && (acc.norm() > 0 || alpha.norm() > 0);
  if (!on) {
    grid_rk4_.clear_inertia();
    std::fill(external_.begin(), external_.end(), 0.0);
    return;
  }
  const Eigen::Vector3d a = -params_.jiggle * acc, w = -params_.jiggle * alpha;
  grid_rk4_.set_inertia(a.data(), w.data(), c0_.data());
  for (int i = 0; i < n_; ++i)
    put(external_.data(), i, kinematic_[i] ? Eigen::Vector3d::Zero()
                                           : Eigen::Vector3d(mass_ * (a + w.cross(node(x_.data(), i) - c0_))));
  moved_ = true;
  at_rest_ = false;
}

void Muscle::solve_static() {
  combined_goals(goal_to_.data(), goal_now_.data());
  x_ = goal_to_;
  std::fill(v_.begin(), v_.end(), 0.0);
  Dynamics d = dynamics();
  bool ok = true;
  try {
    if (!static_.ready()) static_.init(d);
  } catch (const ValidationError& e) {
    throw ValidationError("muscle '" + name_ + "': " + e.what());
  }
  last_iterations_ = static_.solve(d, x_.data(), kStaticTolerance * rest_extent_, kStaticIterations);
  steps_ += last_iterations_;
  if (params_.volume == VolumeMode::Exact) project_volume(faces_, free_, rest_volume_, 1e-5, 6, x_.data(), scratch_);
  ok = healthy();
  if (!ok) {
    ++instabilities_;
    x_ = goal_to_;
  }
  unstable_run_ = ok ? 0 : unstable_run_ + 1;
}

void Muscle::integrate(double dt, int nsub) {
  if (!(dt > 0) || !std::isfinite(dt) || nsub < 1) return;
  if (params_.activation != applied_activation_) apply_activation();
  jiggle_forces(dt);
  map_to_spine(goal_to_.data());
  const bool goals_moved = !std::equal(goal_to_.begin(), goal_to_.end(), goal_from_.begin());
  if (at_rest_ && !moved_ && !goals_moved) {
    update_world();
    return;
  }
  if (params_.mode == SolveMode::QuasiStatic) {
    solve_static();
    goal_from_ = goal_to_;
    moved_ = false;
    at_rest_ = true;
    update_world();
    return;
  }
  combined_goals(goal_from_.data(), combined_from_.data());
  combined_goals(goal_to_.data(), combined_to_.data());
  const double h = dt / nsub;
  const bool rk4 = params_.integrator == Integrator::RK4;
  const bool exact = params_.volume == VolumeMode::Exact;
  Dynamics d = dynamics();
  d.external = params_.jiggle > 0 ? external_.data() : nullptr;
  if (!rk4 && !implicit_.ready_for(h)) implicit_.init(d, h);
  if (rk4) {
    grid_rk4_.set_goal_path(combined_from_.data(), combined_to_.data());
    grid_rk4_.load(x_.data(), v_.data());
  }
  const double reach = 20.0 * rest_extent_ + 2.0 * (node(goal_to_.data(), grid_.last()) - node(goal_to_.data(), 0)).norm();
  const Eigen::Vector3d centre = 0.5 * (node(goal_to_.data(), 0) + node(goal_to_.data(), grid_.last()));
  const double* a0 = combined_from_.data();
  const double* b0 = combined_from_.data() + 3 * grid_.last();
  const double* a1 = combined_to_.data();
  const double* b1 = combined_to_.data() + 3 * grid_.last();
  bool ok = true;
  for (int s = 0; s < nsub && ok; ++s) {
    const double f0 = static_cast<double>(s) / nsub, f1 = static_cast<double>(s + 1) / nsub;
    if (rk4) {
      grid_rk4_.step(h, a0, b0, a1, b1, f0, f1);
      if (exact) grid_rk4_.store(x_.data(), v_.data());
    } else {
      for (int i = 0; i < 3 * n_; ++i) goal_now_[i] = combined_from_[i] + f1 * (combined_to_[i] - combined_from_[i]);
      implicit_.step(d, KinematicPath{combined_from_.data(), combined_to_.data(), f0, f1}, h, x_.data(), v_.data());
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
    ++unstable_run_;
    x_ = goal_to_;
    std::fill(v_.begin(), v_.end(), 0.0);
  } else {
    unstable_run_ = 0;
  }
  goal_from_ = goal_to_;
  moved_ = false;
  double vmax2 = 0.0;
  for (int i = 0; i < n_; ++i) vmax2 = std::max(vmax2, node(v_.data(), i).squaredNorm());
  const double rest_speed = 1e-4 * rest_extent_;
  at_rest_ = vmax2 < rest_speed * rest_speed;
  update_world();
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
  if (kind == 2) {
    Dynamics d = dynamics();
    std::vector<double> goals(3 * n_);
    combined_goals(goal_to_.data(), goals.data());
    d.goal = goals.data();
    add_fiber_forces(d, x_.data(), out);
    add_goal_forces(d, x_.data(), out);
    for (int i = 0; i < 3 * n_; ++i) out[i] -= params_.damping * v_[i];
  }
  for (int i = 0; i < n_; ++i) put(out, i, frame_.rotation * node(out, i));
}

}  // namespace musclerig::muscle
