#include "musclerig/muscle/muscle.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include <Eigen/Geometry>

#include "musclerig/core/errors.h"
#include "musclerig/mesh/volume.h"

namespace musclerig::muscle {

using mesh::project_volume;
using mesh::surface_volume;

namespace {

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

// Area of a slice's polygon, and the largest slice-node distance from the extremities' axis.
double slice_area(const MuscleGrid& g, const double* x, int slice) {
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (int k = 0; k < g.points; ++k) c += node(x, g.node(slice, k));
  c /= g.points;
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  for (int k = 0; k < g.points; ++k) sum += (node(x, g.node(slice, k)) - c).cross(node(x, g.node(slice, k + 1)) - c);
  return 0.5 * sum.norm();
}

double radius_max(const MuscleGrid& g, const double* x) {
  const Eigen::Vector3d a = node(x, 0), b = node(x, g.last());
  const Eigen::Vector3d u = (b - a).norm() > 1e-12 ? Eigen::Vector3d((b - a).normalized()) : Eigen::Vector3d::UnitZ();
  double r = 0.0;
  for (int s = 0; s < g.slices; ++s)
    for (int k = 0; k < g.points; ++k) {
      const Eigen::Vector3d p = node(x, g.node(s, k)) - a;
      r = std::max(r, (p - p.dot(u) * u).norm());
    }
  return r;
}

// Shape stiffness of the quasi-static tolerance: iterations stop when no node moves more than this
// fraction of the muscle's size (1e-5 of a 100 mm muscle is 1 micrometre).
constexpr double kStaticTolerance = 1e-5;
constexpr int kStaticIterations = 200;

}  // namespace

std::shared_ptr<const MuscleModel> build_muscle_model(const MuscleGrid& rest, const MuscleParams& params,
                                                      const std::string& name, const double* rest_spine, int count) {
  auto model = std::make_shared<MuscleModel>();
  MuscleModel& M = *model;
  M.name = name;
  M.params = params;
  M.grid = rest;
  const std::string who = "muscle '" + name + "'";
  params.validate(who);
  if (rest.slices != params.slices || rest.points != params.points)
    throw ValidationError(who + ": the grid has " + std::to_string(rest.slices) + " slices of " +
                          std::to_string(rest.points) + " points, the parameters ask for " +
                          std::to_string(params.slices) + " of " + std::to_string(params.points));
  const int n = M.n = rest.node_count();
  M.faces = grid_faces(rest.slices, rest.points);
  M.volume_faces = grid_faces_both_diagonals(rest.slices, rest.points);
  M.rest_x.resize(3 * n);
  for (int i = 0; i < n; ++i)
    for (int k = 0; k < 3; ++k) M.rest_x[3 * i + k] = rest.nodes(i, k);
  if (!std::all_of(M.rest_x.begin(), M.rest_x.end(), [](double v) { return std::isfinite(v); }))
    throw ValidationError(who + ": the rest shape has non-finite positions");
  M.kinematic.assign(n, 0);
  M.kinematic[0] = M.kinematic[rest.last()] = 1;
  M.free.resize(n);
  for (int i = 0; i < n; ++i) M.free[i] = M.kinematic[i] ? 0 : 1;
  M.rest_volume = 0.5 * surface_volume(M.volume_faces, M.rest_x.data());
  if (!(M.rest_volume > 0)) throw ValidationError(who + ": the resampled shape encloses no volume");
  M.rest_belly_length = (rest.insertion - rest.origin).norm();
  if (!(M.rest_belly_length > 0)) throw ValidationError(who + ": the rest belly has no length");
  M.c0 = 0.5 * (rest.origin + rest.insertion);
  M.u0 = (rest.insertion - rest.origin) / M.rest_belly_length;
  if (rest_spine && count >= 2) {
    for (int i = 0; i < 3 * count; ++i)
      if (!std::isfinite(rest_spine[i])) throw ValidationError(who + ": the rest line has points that are not finite");
    M.rest_spine.set(rest_spine, count, M.u0);
  } else {
    const double chord[6] = {rest.origin[0], rest.origin[1], rest.origin[2],
                             rest.insertion[0], rest.insertion[1], rest.insertion[2]};
    M.rest_spine.set(chord, 2, M.u0);
  }
  if (!(M.rest_spine.length() > 0)) throw ValidationError(who + ": the rest line has no length");
  M.fiber_fraction.resize(n);
  M.along.resize(n);
  M.radial.resize(3 * n);
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d p = node(M.rest_x.data(), i);
    M.fiber_fraction[i] = (p - rest.origin).dot(M.u0) / M.rest_belly_length;
    const bool end = i == 0 || i == rest.last();
    M.along[i] = i == 0 ? 0.0 : (i == rest.last() ? 1.0 : std::clamp(M.fiber_fraction[i], 0.0, 1.0));
    // The node's offset from the rest spine at its place along the belly, turned as if the spine
    // ran along u0 there (on a straight spine: its offset from the axis).
    Eigen::Vector3d at, tangent;
    M.rest_spine.at(M.along[i] * M.rest_spine.length(), at, tangent, M.u0);
    put(M.radial.data(), i, end ? Eigen::Vector3d::Zero() : swing(tangent, M.u0, p - at));
  }
  const MuscleGrid& g = rest;
  for (int s = 0; s < g.slices; ++s)
    for (int k = 0; k < g.points; ++k) {
      if (params.elasticity_h > 0) M.elastic.add(g.node(s, k), g.node(s, k + 1), params.elasticity_h);
      if (params.elasticity_v > 0) M.elastic.add(s == 0 ? 0 : g.node(s - 1, k), g.node(s, k), params.elasticity_v);
      if (params.elasticity_v > 0 && s == g.slices - 1) M.elastic.add(g.node(s, k), g.last(), params.elasticity_v);
      if (params.curvature_h > 0) M.angular.add(g.node(s, k), g.node(s, k - 1), g.node(s, k + 1), params.curvature_h);
      if (params.curvature_v > 0)
        M.angular.add(g.node(s, k), s == 0 ? 0 : g.node(s - 1, k), s == g.slices - 1 ? g.last() : g.node(s + 1, k),
                      params.curvature_v);
    }
  set_rest_lengths(M.elastic, M.rest_x.data());
  set_rest_lengths(M.angular, M.rest_x.data());
  M.mass = params.total_mass / n;
  M.rest_mid_area = slice_area(g, M.rest_x.data(), g.slices / 2);
  M.rest_max_radius = radius_max(g, M.rest_x.data());
  M.rest_extent = std::max(M.rest_belly_length, 2 * M.rest_max_radius);
  return model;
}

Muscle::Muscle(const MuscleGrid& rest, const MuscleParams& params, std::string name,
               const std::vector<double>& rest_spine)
    : Muscle(build_muscle_model(rest, params, name, rest_spine.empty() ? nullptr : rest_spine.data(),
                                static_cast<int>(rest_spine.size() / 3))) {}

Muscle::Muscle(std::shared_ptr<const MuscleModel> model) : model_(std::move(model)), params_(model_->params) {
  const MuscleModel& M = *model_;
  n_ = M.n;
  init_workspace();
}

void Muscle::init_workspace() {
  const MuscleModel& M = *model_;
  for (auto* b : {&goal_to_, &combined_from_, &combined_to_, &goal_now_, &external_, &scratch_, &before_projection_})
    b->assign(3 * n_, 0.0);
  state_.x = M.rest_x;
  state_.v.assign(3 * n_, 0.0);
  state_.goal.assign(3 * n_, 0.0);
  world_ = M.rest_x;
  active_rest_x_ = M.rest_x;
  user_k_.assign(n_, 0.0);
  user_goal_.assign(3 * n_, 0.0);
  goal_k_.assign(n_, 0.0);
  frame_ = LineFrame();
  frame_.origin = M.c0;
  state_.frame = frame_;
  spine_ = M.rest_spine;  // at rest the line is the rest line
  elastic_ = M.elastic;
  angular_ = M.angular;
  applied_activation_ = -1.0;
  apply_activation();
  grid_rk4_ = GridRK4();
  grid_rk4_.init(M.grid.slices, M.grid.points, grid_constants(), active_rest_x_.data());
  rebuild_goal_stiffness();
  map_to_spine(goal_to_.data());
  state_.goal = goal_to_;
  state_.x = goal_to_;
  moved_ = true;
  state_.at_rest = false;
  contact_.init(n_, M.free);
  // Contact holds the grid's nodes. MuscleContact::set_grid (the grid's quads sampled too) is not
  // turned on: with it a held dynamic muscle chatters by a millimetre a frame, and a quasi-static
  // belly pressed near its tip by a bone's end folds at the tip (docs/muscles.md, contact).
  update_world();
}

void Muscle::set_colliders(const std::vector<const RigidCollider*>& colliders) {
  contact_.set_colliders(colliders);
  moved_ = true;
  state_.at_rest = false;
}

void Muscle::apply_activation() {
  const double lambda = 1.0 - params_.max_contraction * params_.activation;
  const double radial = 1.0 / std::sqrt(lambda);
  for (int i = 0; i < n_; ++i) {
    const Eigen::Vector3d p = node(model_->rest_x.data(), i) - model_->c0;
    const double a = p.dot(model_->u0);
    put(active_rest_x_.data(), i, model_->c0 + lambda * a * model_->u0 + radial * (p - a * model_->u0));
  }
  set_rest_lengths(elastic_, active_rest_x_.data());
  set_rest_lengths(angular_, active_rest_x_.data());
  if (applied_activation_ >= 0) grid_rk4_.set_rest(active_rest_x_.data());
  applied_activation_ = params_.activation;
}

void Muscle::rebuild_goal_stiffness() {
  for (int i = 0; i < n_; ++i) goal_k_[i] = model_->kinematic[i] ? 0.0 : params_.shape_stiffness + user_k_[i];
  grid_rk4_.set_goal_stiffness(goal_k_.data());
  implicit_.invalidate();
  static_.invalidate();
}

void Muscle::map_to_spine(double* goals) const {
  if (spine_.count < 2) {  // restored from a state and no line given since: the goals hold
    std::copy(state_.goal.begin(), state_.goal.end(), goals);
    return;
  }
  const MuscleModel& M = *model_;
  const double L = spine_.length(), L0 = M.rest_spine.length();
  const double lambda = 1.0 - params_.max_contraction * params_.activation;
  // Volume-preserving: the (activated) belly thickens by 1/sqrt of its length change.
  const double rho = std::min(10.0, std::sqrt(L0 / std::max(lambda * L, 1e-3 * L0)));
  Eigen::Vector3d p, t;
  for (int i = 0; i < n_; ++i) {
    spine_.at(0.5 * L + (M.along[i] - 0.5) * lambda * L, p, t, M.u0);
    put(goals, i, p + rho * swing(M.u0, t, node(M.radial.data(), i)));
  }
}

void Muscle::set_line(const double* points, int count, const Eigen::Matrix3d& turn, double scale) {
  const std::string who = "muscle '" + model_->name + "'";
  if (count < 2) throw ValidationError(who + ": the belly's line needs at least two points");
  for (int i = 0; i < 3 * count; ++i)
    if (!std::isfinite(points[i])) throw ValidationError(who + ": the belly's line has points that are not finite");
  if (!(scale > 0) || !std::isfinite(scale)) throw ValidationError(who + ": the rig's scale must be positive");
  if (!turn.allFinite() || (turn * turn.transpose() - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() > 1e-4 ||
      turn.determinant() < 0)
    throw ValidationError(who + ": the rig's turn is not a rotation");
  const Eigen::Vector3d a = node(points, 0), b = node(points, count - 1);
  const Eigen::Vector3d chord = b - a;
  const Eigen::Vector3d v = turn * model_->u0;
  const double cl = chord.norm();
  const Eigen::Vector3d u = cl > 1e-9 * model_->rest_belly_length ? Eigen::Vector3d(chord / cl) : v;
  frame_.rotation = Eigen::Quaterniond::FromTwoVectors(v, u).toRotationMatrix() * turn;
  frame_.origin = 0.5 * (a + b);
  frame_.scale = scale;
  thread_local std::vector<double> local;  // the spine in the rest frame; sized once per thread
  local.resize(3 * count);
  const Eigen::Matrix3d Rt = frame_.rotation.transpose();
  for (int k = 0; k < count; ++k) put(local.data(), k, model_->c0 + Rt * (node(points, k) - frame_.origin) / scale);
  spine_.set(local.data(), count, model_->u0);
  update_world();
}

void Muscle::set_belly(const Eigen::Vector3d& start, const Eigen::Vector3d& end) {
  const double p[6] = {start[0], start[1], start[2], end[0], end[1], end[2]};
  if (!start.allFinite() || !end.allFinite())
    throw ValidationError("muscle '" + model_->name + "': belly end points are not finite");
  set_line(p, 2);
}

void Muscle::set_activation(double a) {
  a = std::clamp(std::isfinite(a) ? a : 0.0, 0.0, 1.0);
  if (a != params_.activation) {
    params_.activation = a;
    moved_ = true;
    state_.at_rest = false;
  }
}

void Muscle::set_goal_stiffness(const std::vector<double>& k) {
  if (static_cast<int>(k.size()) != n_)
    throw ValidationError("muscle '" + model_->name + "': goal stiffness needs " + std::to_string(n_) + " values");
  for (double v : k)
    if (!(v >= 0) || !std::isfinite(v) || v > 1e9)
      throw ValidationError("muscle '" + model_->name + "': goal stiffness must be finite and non-negative");
  user_k_ = k;
  std::copy(positions(), positions() + 3 * n_, user_goal_.begin());
  rebuild_goal_stiffness();
  moved_ = true;
  state_.at_rest = false;
}

void Muscle::set_goal_positions(const double* goals) {
  if (std::all_of(user_k_.begin(), user_k_.end(), [](double k) { return k == 0; }))
    throw ValidationError("muscle '" + model_->name + "': set the goal stiffness before the goals");
  for (int i = 0; i < 3 * n_; ++i)
    if (!std::isfinite(goals[i])) throw ValidationError("muscle '" + model_->name + "': goal positions are not finite");
  if (std::equal(goals, goals + 3 * n_, user_goal_.begin())) return;
  std::copy(goals, goals + 3 * n_, user_goal_.begin());
  moved_ = true;
  state_.at_rest = false;
}

void Muscle::set_params(const MuscleParams& p) {
  p.validate("muscle '" + model_->name + "'");
  if (p.slices != params_.slices || p.points != params_.points)
    throw ValidationError("muscle '" + model_->name + "': changing the subdivision needs a new resampling");
  const double activation = params_.activation;
  model_ = build_muscle_model(model_->grid, p, model_->name);  // the state carries over
  params_ = p;
  params_.activation = activation;
  set_activation(p.activation);
  elastic_ = model_->elastic;
  angular_ = model_->angular;
  applied_activation_ = -1.0;
  apply_activation();
  grid_rk4_.set_rest(active_rest_x_.data());
  grid_rk4_.set_constants(grid_constants());
  rebuild_goal_stiffness();
  moved_ = true;
  state_.at_rest = false;
}

GridSpringConstants Muscle::grid_constants() const {
  GridSpringConstants k;
  k.elastic_h = params_.elasticity_h;
  k.elastic_v = params_.elasticity_v;
  k.curvature_h = params_.curvature_h;
  k.curvature_v = params_.curvature_v;
  k.fiber = params_.fiber_stiffness;
  k.mass = model_->mass;
  k.damping = params_.damping;
  return k;
}

Dynamics Muscle::dynamics() const {
  Dynamics d;
  d.n = n_;
  d.mass = model_->mass;
  d.damping = params_.damping;
  d.elastic = &elastic_;
  d.angular = &angular_;
  d.kinematic = &model_->kinematic;
  d.fiber_k = params_.fiber_stiffness;
  d.fiber_fraction = model_->fiber_fraction.data();
  d.axis_from = 0;
  d.axis_to = model_->grid.last();
  if (std::any_of(goal_k_.begin(), goal_k_.end(), [](double k) { return k > 0; })) {
    d.goal_k = goal_k_.data();
    d.goal = goal_now_.data();
  }
  return d;
}

bool Muscle::has_user_goals() const {
  return std::any_of(user_k_.begin(), user_k_.end(), [](double k) { return k > 0; });
}

void Muscle::combined_goals(const double* shape, double* out) const {
  // Two zero-length springs on a node act as one of their summed stiffness to the weighted mean.
  const Eigen::Matrix3d Rt = frame_.rotation.transpose();
  for (int i = 0; i < n_; ++i) {
    Eigen::Vector3d g = node(shape, i);
    if (user_k_[i] > 0 && goal_k_[i] > 0) {
      const Eigen::Vector3d u = model_->c0 + Rt * (node(user_goal_.data(), i) - frame_.origin) / frame_.scale;
      g = (params_.shape_stiffness * g + user_k_[i] * u) / goal_k_[i];
    }
    put(out, i, g);
  }
}

void Muscle::world_from_local(double* out) const {
  const Eigen::Matrix3d R = frame_.scale * frame_.rotation;
  const Eigen::Vector3d t = frame_.origin - R * model_->c0;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) out[4 * r + c] = R(r, c);
    out[4 * r + 3] = t[r];
  }
}

const double* Muscle::positions() const {
  if (world_stale_) {
    const Eigen::Matrix3d R = frame_.scale * frame_.rotation;
    for (int i = 0; i < n_; ++i) put(world_.data(), i, frame_.origin + R * (node(state_.x.data(), i) - model_->c0));
    world_stale_ = false;
  }
  return world_.data();
}

bool Muscle::healthy() const {
  const Eigen::Vector3d c = 0.5 * (node(goal_to_.data(), 0) + node(goal_to_.data(), model_->grid.last()));
  const double limit2 = std::pow(20.0 * model_->rest_extent + (node(goal_to_.data(), model_->grid.last()) - c).norm() * 2, 2);
  for (int i = 0; i < n_; ++i) {
    const Eigen::Vector3d p = node(state_.x.data(), i), v = node(state_.v.data(), i);
    if (!p.allFinite() || !v.allFinite()) return false;
    if ((p - c).squaredNorm() > limit2) return false;
  }
  return true;
}

void Muscle::reset() {
  if (params_.activation != applied_activation_) apply_activation();
  map_to_spine(goal_to_.data());
  state_.x = goal_to_;
  state_.goal = goal_to_;
  std::fill(state_.v.begin(), state_.v.end(), 0.0);
  state_.frame = frame_;
  state_.velocity.setZero();
  state_.omega.setZero();
  state_.velocity_known = false;
  moved_ = true;  // a quasi-static muscle solves on its next step
  state_.at_rest = false;
  update_world();
}

void MuscleState::to_flat(double* out) const {
  double* o = out;
  o = std::copy(x.begin(), x.end(), o);
  o = std::copy(v.begin(), v.end(), o);
  o = std::copy(goal.begin(), goal.end(), o);
  for (int k = 0; k < 3; ++k) *o++ = frame.origin[k];
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) *o++ = frame.rotation(r, c);
  *o++ = frame.scale;
  for (int k = 0; k < 3; ++k) *o++ = velocity[k];
  for (int k = 0; k < 3; ++k) *o++ = omega[k];
  *o++ = (velocity_known ? 1.0 : 0.0) + (at_rest ? 2.0 : 0.0);
}

void MuscleState::from_flat(const double* in, int n, const std::string& who) {
  const int m = 3 * n;
  for (int i = 0; i < flat_size(n); ++i)
    if (!std::isfinite(in[i])) throw ValidationError(who + ": the state has values that are not finite");
  x.assign(in, in + m);
  v.assign(in + m, in + 2 * m);
  goal.assign(in + 2 * m, in + 3 * m);
  const double* o = in + 3 * m;
  frame.origin = Eigen::Vector3d(o[0], o[1], o[2]);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) frame.rotation(r, c) = o[3 + 3 * r + c];
  frame.scale = o[12];
  velocity = Eigen::Vector3d(o[13], o[14], o[15]);
  omega = Eigen::Vector3d(o[16], o[17], o[18]);
  const int flags = static_cast<int>(o[19]);
  velocity_known = flags & 1;
  at_rest = flags & 2;
}

void Muscle::get_state(double* out) const { state_.to_flat(out); }

void Muscle::set_state(const double* flat) {
  // Straight into the state's own vectors: restoring a cached state every frame allocates nothing.
  const int m = 3 * n_;
  for (int i = 0; i < MuscleState::flat_size(n_); ++i)
    if (!std::isfinite(flat[i])) throw ValidationError("muscle '" + model_->name + "': the state has values that are not finite");
  std::copy(flat, flat + m, state_.x.begin());
  std::copy(flat + m, flat + 2 * m, state_.v.begin());
  std::copy(flat + 2 * m, flat + 3 * m, state_.goal.begin());
  const double* o = flat + 3 * m;
  state_.frame.origin = Eigen::Vector3d(o[0], o[1], o[2]);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) state_.frame.rotation(r, c) = o[3 + 3 * r + c];
  state_.frame.scale = o[12];
  state_.velocity = Eigen::Vector3d(o[13], o[14], o[15]);
  state_.omega = Eigen::Vector3d(o[16], o[17], o[18]);
  const int flags = static_cast<int>(o[19]);
  state_.velocity_known = flags & 1;
  state_.at_rest = flags & 2;
  restored();
}

void Muscle::set_state(const MuscleState& s) {
  if (static_cast<int>(s.x.size()) != 3 * n_ || s.v.size() != s.x.size() || s.goal.size() != s.x.size())
    throw ValidationError("muscle '" + model_->name + "': a state of another muscle (" +
                          std::to_string(s.x.size() / 3) + " nodes, this one has " + std::to_string(n_) + ")");
  // The vectors keep their capacity: no allocation when a cached state is restored every frame.
  std::copy(s.x.begin(), s.x.end(), state_.x.begin());
  std::copy(s.v.begin(), s.v.end(), state_.v.begin());
  std::copy(s.goal.begin(), s.goal.end(), state_.goal.begin());
  state_.frame = s.frame;
  state_.velocity = s.velocity;
  state_.omega = s.omega;
  state_.velocity_known = s.velocity_known;
  state_.at_rest = s.at_rest;
  restored();
}

void Muscle::restored() {
  moved_ = false;
  frame_ = state_.frame;
  std::copy(state_.goal.begin(), state_.goal.end(), goal_to_.begin());
  spine_.count = 0;  // until set_line: the goals hold where the state left them
  update_world();
}

int Muscle::iterations_for(double dt) const {
  if (params_.substeps > 0) return params_.substeps;
  return std::max(1, static_cast<int>(std::ceil(dt / params_.time_step - 1e-9)));
}

void Muscle::step(double dt) { integrate(dt, iterations_for(dt)); }

void Muscle::jiggle_forces(double dt) {
  // The frame's motion since the last step; its acceleration, felt as inertia in the frame.
  const Eigen::Vector3d velocity = (frame_.origin - state_.frame.origin) / dt;
  const Eigen::Vector3d omega = rotation_vector(frame_.rotation * state_.frame.rotation.transpose()) / dt;
  Eigen::Vector3d acc = Eigen::Vector3d::Zero(), alpha = Eigen::Vector3d::Zero();
  if (state_.velocity_known) {
    const Eigen::Matrix3d Rt = frame_.rotation.transpose();
    acc = Rt * (velocity - state_.velocity) / (dt * frame_.scale);
    alpha = Rt * (omega - state_.omega) / dt;
    // Bounded: a sustained acceleration holds the muscle at most kJiggleReach of its rest radius off
    // its shape goals (their stiffness over the mass is omega^2), so a cut in the animation or a
    // teleport swings it by about twice that at most, and damping brings it back.
    double a_max = kMaxJiggleAcceleration, alpha_max = kMaxJiggleAngularAcceleration;
    if (params_.shape_stiffness > 0) {
      const double reach = kJiggleReach * model_->rest_max_radius, omega2 = params_.shape_stiffness / model_->mass;
      a_max = std::min(a_max, reach * omega2);
      alpha_max = std::min(alpha_max, reach * omega2 / std::max(0.5 * model_->rest_extent, 1e-9));
    }
    if (acc.norm() > a_max) acc *= a_max / acc.norm();
    if (alpha.norm() > alpha_max) alpha *= alpha_max / alpha.norm();
  }
  state_.velocity = velocity;
  state_.omega = omega;
  state_.velocity_known = true;
  state_.frame = frame_;
  const bool on = params_.mode == SolveMode::Dynamic && params_.jiggle > 0 && (acc.norm() > 0 || alpha.norm() > 0);
  if (!on) {
    grid_rk4_.clear_inertia();
    std::fill(external_.begin(), external_.end(), 0.0);
    return;
  }
  const Eigen::Vector3d a = -params_.jiggle * acc, w = -params_.jiggle * alpha;
  grid_rk4_.set_inertia(a.data(), w.data(), model_->c0.data());
  for (int i = 0; i < n_; ++i)
    put(external_.data(), i, model_->kinematic[i] ? Eigen::Vector3d::Zero()
                                           : Eigen::Vector3d(model_->mass * (a + w.cross(node(state_.x.data(), i) - model_->c0))));
  moved_ = true;
  state_.at_rest = false;
}

void Muscle::solve_static(bool warm, int max_iterations) {
  combined_goals(goal_to_.data(), goal_now_.data());
  if (!warm) {
    state_.x = goal_to_;
  } else {  // from the state of this frame's earlier solve: the kinematic nodes on their goals
    for (int i = 0; i < n_; ++i)
      if (model_->kinematic[i]) put(state_.x.data(), i, node(goal_to_.data(), i));
  }
  std::fill(state_.v.begin(), state_.v.end(), 0.0);
  Dynamics d = dynamics();
  bool ok = true;
  try {
    if (!static_.ready()) static_.init(d);
  } catch (const ValidationError& e) {
    throw ValidationError("muscle '" + model_->name + "': " + e.what());
  }
  const bool contact = contact_enabled();
  if (contact)
    contact_.begin(frame_.origin, frame_.rotation, frame_.scale, model_->c0, params_.contact_thickness,
                   params_.contact_friction);
  last_iterations_ = static_.solve(d, state_.x.data(), kStaticTolerance * model_->rest_extent,
                                   max_iterations > 0 ? max_iterations : kStaticIterations,
                                   contact ? &contact_ : nullptr);
  steps_ += last_iterations_;
  if (params_.volume == VolumeMode::Exact) {
    if (contact)
      contact_.project_volume_and_contact(model_->volume_faces, 2.0 * model_->rest_volume, 1e-5, state_.x.data(), scratch_);
    else
      project_volume(model_->volume_faces, model_->free, 2.0 * model_->rest_volume, 1e-5, 6, state_.x.data(), scratch_);
  } else if (contact) {
    contact_.project_positions(state_.x.data());
  }
  if (contact) contact_.measure(state_.x.data());
  ok = healthy();
  if (!ok) {
    ++instabilities_;
    state_.x = goal_to_;
  }
  unstable_run_ = ok ? 0 : unstable_run_ + 1;
}

void Muscle::integrate(double dt, int nsub) {
  if (!(dt > 0) || !std::isfinite(dt) || nsub < 1) return;
  if (params_.activation != applied_activation_) apply_activation();
  jiggle_forces(dt);
  map_to_spine(goal_to_.data());
  const bool goals_moved = !std::equal(goal_to_.begin(), goal_to_.end(), state_.goal.begin());
  if (contact_enabled() && contact_.colliders_moved()) moved_ = true;
  if (state_.at_rest && !moved_ && !goals_moved) {
    update_world();
    return;
  }
  if (params_.mode == SolveMode::QuasiStatic) {
    solve_static();
    state_.goal = goal_to_;
    moved_ = false;
    state_.at_rest = true;
    update_world();
    return;
  }
  // The goals' path over the step: the shape goals, blended with user goals where there are any.
  const bool user = has_user_goals();
  if (user) {
    combined_goals(state_.goal.data(), combined_from_.data());
    combined_goals(goal_to_.data(), combined_to_.data());
  }
  const double* goal_from = user ? combined_from_.data() : state_.goal.data();
  const double* goal_to = user ? combined_to_.data() : goal_to_.data();
  const double h = dt / nsub;
  const bool rk4 = params_.integrator == Integrator::RK4;
  const bool exact = params_.volume == VolumeMode::Exact;
  const bool contact = contact_enabled();
  if (contact)
    contact_.begin(frame_.origin, frame_.rotation, frame_.scale, model_->c0, params_.contact_thickness,
                   params_.contact_friction);
  Dynamics d = dynamics();
  d.external = params_.jiggle > 0 ? external_.data() : nullptr;
  if (!rk4 && !implicit_.ready_for(h)) implicit_.init(d, h);
  if (rk4) {
    grid_rk4_.set_goal_path(goal_from, goal_to);
    grid_rk4_.load(state_.x.data(), state_.v.data());
  }
  const double reach = 20.0 * model_->rest_extent + 2.0 * (node(goal_to_.data(), model_->grid.last()) - node(goal_to_.data(), 0)).norm();
  const Eigen::Vector3d centre = 0.5 * (node(goal_to_.data(), 0) + node(goal_to_.data(), model_->grid.last()));
  const double* a0 = goal_from;
  const double* b0 = goal_from + 3 * model_->grid.last();
  const double* a1 = goal_to;
  const double* b1 = goal_to + 3 * model_->grid.last();
  bool ok = true;
  for (int s = 0; s < nsub && ok; ++s) {
    const double f0 = static_cast<double>(s) / nsub, f1 = static_cast<double>(s + 1) / nsub;
    if (rk4) {
      grid_rk4_.step(h, a0, b0, a1, b1, f0, f1);
      if (exact || contact) grid_rk4_.store(state_.x.data(), state_.v.data());
    } else {
      for (int i = 0; i < 3 * n_; ++i) goal_now_[i] = goal_from[i] + f1 * (goal_to[i] - goal_from[i]);
      implicit_.step(d, KinematicPath{goal_from, goal_to, f0, f1}, h, state_.x.data(), state_.v.data(),
                     contact ? &contact_ : nullptr);
    }
    if (exact) {
      // Position-based: the correction also enters the velocity, so the dynamics do not fight it.
      std::copy(state_.x.begin(), state_.x.end(), before_projection_.begin());
      project_volume(model_->volume_faces, model_->free, 2.0 * model_->rest_volume, 1e-5, 6, state_.x.data(), scratch_);
      for (int i = 0; i < 3 * n_; ++i) state_.v[i] += (state_.x[i] - before_projection_[i]) / h;
      if (rk4 && !contact) grid_rk4_.load(state_.x.data(), state_.v.data());
    }
    if (contact) {
      // Position-based, like the volume: penetrating nodes to the gap, their velocity inward removed.
      contact_.project_positions(state_.x.data(), state_.v.data(), h);
      if (rk4) grid_rk4_.load(state_.x.data(), state_.v.data());
    }
    ++steps_;
    ok = rk4 ? grid_rk4_.healthy(centre.data(), reach) : healthy();
  }
  if (rk4) grid_rk4_.store(state_.x.data(), state_.v.data());
  if (contact) contact_.measure(state_.x.data());
  if (!ok || !healthy()) {
    ++instabilities_;
    ++unstable_run_;
    state_.x = goal_to_;
    std::fill(state_.v.begin(), state_.v.end(), 0.0);
  } else {
    unstable_run_ = 0;
  }
  state_.goal = goal_to_;
  moved_ = false;
  double vmax2 = 0.0;
  for (int i = 0; i < n_; ++i) vmax2 = std::max(vmax2, node(state_.v.data(), i).squaredNorm());
  const double rest_speed = 1e-4 * model_->rest_extent;
  state_.at_rest = vmax2 < rest_speed * rest_speed;
  update_world();
}

void Muscle::contact_pass(double dt) {
  if (!contact_enabled()) return;
  if (params_.mode == SolveMode::QuasiStatic) {
    if (params_.activation != applied_activation_) apply_activation();
    solve_static(true, kPassIterations);
    state_.goal = goal_to_;
    moved_ = false;
    state_.at_rest = true;
    update_world();
    return;
  }
  contact_.begin(frame_.origin, frame_.rotation, frame_.scale, model_->c0, params_.contact_thickness,
                 params_.contact_friction);
  const double h = dt > 0 && std::isfinite(dt) ? dt / iterations_for(dt) : 0.0;
  contact_.project_positions(state_.x.data(), state_.v.data(), h);
  contact_.measure(state_.x.data());
  moved_ = true;
  update_world();
}

double Muscle::volume() const { return 0.5 * surface_volume(model_->volume_faces, state_.x.data()); }

double Muscle::kinetic_energy() const {
  double e = 0.0;
  for (double v : state_.v) e += v * v;
  return 0.5 * model_->mass * e;
}

double Muscle::mid_slice_area() const { return slice_area(model_->grid, state_.x.data(), model_->grid.slices / 2); }
double Muscle::max_radius() const { return radius_max(model_->grid, state_.x.data()); }
double Muscle::belly_length() const { return (node(state_.x.data(), model_->grid.last()) - node(state_.x.data(), 0)).norm(); }

void Muscle::forces(int kind, double* out) const {
  std::fill(out, out + 3 * n_, 0.0);
  if (kind == 0 || kind == 2) add_forces(elastic_, state_.x.data(), out);
  if (kind == 1 || kind == 2) add_forces(angular_, state_.x.data(), out);
  if (kind == 2) {
    Dynamics d = dynamics();
    std::vector<double> goals(3 * n_);
    combined_goals(goal_to_.data(), goals.data());
    d.goal = goals.data();
    add_fiber_forces(d, state_.x.data(), out);
    add_goal_forces(d, state_.x.data(), out);
    for (int i = 0; i < 3 * n_; ++i) out[i] -= params_.damping * state_.v[i];
  }
  for (int i = 0; i < n_; ++i) put(out, i, frame_.rotation * node(out, i));
}

}  // namespace musclerig::muscle
