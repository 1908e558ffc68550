#include "musclerig/muscle/system.h"

#include <cmath>

#include <algorithm>
#include <exception>
#include <mutex>
#include <sstream>
#include <string>

#include "musclerig/core/errors.h"

namespace musclerig::muscle {

struct MuscleSystem::Slot {
  std::shared_ptr<Muscle> muscle;
  bool driven = false;
  MuscleDrive drive;
  SurfaceBinding binding;
  FrameCache cache;
  std::map<int, CachedFrame> bake;
  // Scratch, sized once.
  DriveValue value;
  LinePose line;
  std::vector<std::vector<double>> paths;  // each shape line's path this frame (drawing)
  std::vector<double> state, shown, next;  // a flat state; the shown rest-frame nodes [n*3]; the next baked frame's
  double matrix[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
};

namespace {

// The rest-frame nodes and world matrix of a flat state (MuscleState's layout).
void show_flat(const MuscleModel& M, const std::vector<double>& state, std::vector<double>& nodes, double* matrix) {
  const int m = 3 * M.n;
  nodes.assign(state.begin(), state.begin() + m);
  const double* o = state.data() + 3 * m;
  Eigen::Matrix3d R;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) R(r, c) = o[3 + 3 * r + c] * o[12];
  const Eigen::Vector3d t = Eigen::Vector3d(o[0], o[1], o[2]) - R * M.c0;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) matrix[4 * r + c] = R(r, c);
    matrix[4 * r + 3] = t[r];
    matrix[12 + r] = 0.0;
  }
  matrix[15] = 1.0;
}

}  // namespace

std::string instability_message(const Muscle& m, int frames) {
  const MuscleParams& p = m.params();
  const double stiff = std::max({p.elasticity_h, p.elasticity_v, p.curvature_h, p.curvature_v, p.shape_stiffness});
  std::ostringstream o;
  o << "muscle '" << m.name() << "': unstable on " << frames << " frames in a row (reset to its rest shape each time)";
  if (p.mode == SolveMode::QuasiStatic) {
    o << "; lower the stiffness (up to " << stiff << " now) or raise the shape stiffness";
  } else {
    o << ": " << (p.integrator == Integrator::RK4 ? "RK4" : "the implicit integrator") << " at a time step of "
      << p.time_step << " s cannot hold stiffness " << stiff << " with mass " << p.total_mass
      << "; lower the time step or raise the substeps, lower the stiffness, raise the mass, or use the Implicit "
         "integrator or Quasi-Static mode";
  }
  return o.str();
}

MuscleSystem::MuscleSystem(int threads) : pool_(std::make_unique<ThreadPool>(threads)) {}

int MuscleSystem::add_collider(std::shared_ptr<RigidCollider> collider) {
  if (!collider) throw ValidationError("add_collider: no collider");
  colliders_.push_back(std::move(collider));
  return static_cast<int>(colliders_.size()) - 1;
}

const RigidCollider& MuscleSystem::collider(int id) const {
  if (id < 0 || id >= collider_count()) throw ValidationError("no collider " + std::to_string(id));
  return *colliders_[id];
}

void MuscleSystem::set_collider_transform(int id, const Eigen::Matrix3d& R, const Eigen::Vector3d& t) {
  collider(id);
  colliders_[id]->set_transform(R, t);
}

void MuscleSystem::set_muscle_colliders(int handle, const std::vector<int>& ids) {
  std::vector<const RigidCollider*> list;
  for (int id : ids) list.push_back(&collider(id));
  muscle(handle).set_colliders(list);
}
MuscleSystem::~MuscleSystem() = default;

MuscleSystem::Slot& MuscleSystem::slot(int h) {
  if (h < 0 || h >= static_cast<int>(slots_.size()) || !slots_[h])
    throw ValidationError("muscle system: no muscle " + std::to_string(h));
  return *slots_[h];
}

const MuscleSystem::Slot& MuscleSystem::slot(int h) const { return const_cast<MuscleSystem*>(this)->slot(h); }

int MuscleSystem::add(std::shared_ptr<Muscle> m) {
  if (!m) throw ValidationError("muscle system: cannot add an empty muscle");
  auto s = std::make_unique<Slot>();
  s->muscle = std::move(m);
  slots_.push_back(std::move(s));
  return static_cast<int>(slots_.size()) - 1;
}

int MuscleSystem::add_driven(std::shared_ptr<Muscle> m, MuscleDrive drive, SurfaceBinding binding, int start_frame) {
  if (!m) throw ValidationError("muscle system: cannot add an empty muscle");
  if (binding.grid_nodes != m->node_count())
    throw ValidationError("muscle '" + m->name() + "': its binding was made on a grid of " +
                          std::to_string(binding.grid_nodes) + " nodes, the muscle has " +
                          std::to_string(m->node_count()));
  const int h = add(std::move(m));
  Slot& s = *slots_[h];
  s.driven = true;
  s.drive = std::move(drive);
  s.binding = std::move(binding);
  s.cache = FrameCache(start_frame, s.muscle->params().mode == SolveMode::QuasiStatic);
  s.state.assign(s.muscle->state_size(), 0.0);
  s.shown.assign(3 * s.muscle->node_count(), 0.0);
  s.next = s.shown;
  return h;
}

void MuscleSystem::remove(int h) {
  slot(h);
  slots_[h].reset();
}

bool MuscleSystem::has(int h) const { return h >= 0 && h < static_cast<int>(slots_.size()) && slots_[h]; }

int MuscleSystem::size() const {
  return static_cast<int>(std::count_if(slots_.begin(), slots_.end(), [](const auto& s) { return bool(s); }));
}

Muscle& MuscleSystem::muscle(int h) { return *slot(h).muscle; }
const Muscle& MuscleSystem::muscle(int h) const { return *slot(h).muscle; }

void MuscleSystem::set_threads(int threads) { pool_ = std::make_unique<ThreadPool>(threads); }

const FrameCache& MuscleSystem::cache(int h) const { return slot(h).cache; }

void MuscleSystem::set_bake(int h, std::map<int, CachedFrame> frames) {
  Slot& s = slot(h);
  for (const auto& [f, c] : frames)
    if (static_cast<int>(c.state.size()) != s.muscle->state_size())
      throw ValidationError("muscle '" + s.muscle->name() + "': baked frame " + std::to_string(f) +
                            " holds a state of another muscle (" + std::to_string(c.state.size()) + " values, " +
                            std::to_string(s.muscle->state_size()) + " expected)");
  s.bake = std::move(frames);
}

void MuscleSystem::clear_bake(int h) { slot(h).bake.clear(); }

void MuscleSystem::seed_frame(int h, int frame, const std::vector<double>& state, const std::vector<double>& key) {
  Slot& s = slot(h);
  if (static_cast<int>(state.size()) != s.muscle->state_size())
    throw ValidationError("muscle '" + s.muscle->name() + "': the state to continue from at frame " +
                          std::to_string(frame) + " holds " + std::to_string(state.size()) + " values, " +
                          std::to_string(s.muscle->state_size()) + " expected");
  for (double v : state)
    if (!std::isfinite(v))
      throw ValidationError("muscle '" + s.muscle->name() + "': the state to continue from at frame " +
                            std::to_string(frame) + " holds NaN or infinity");
  s.cache.store(frame, state, key);
}
bool MuscleSystem::has_bake(int h) const { return !slot(h).bake.empty(); }
const std::vector<double>& MuscleSystem::shown_nodes(int h) const { return slot(h).shown; }
const double* MuscleSystem::shown_matrix(int h) const { return slot(h).matrix; }
void MuscleSystem::replace_drive(int h, MuscleDrive drive) { slot(h).drive = std::move(drive); }
int MuscleSystem::vertex_count(int h) const { return slot(h).binding.vertex_count; }
const std::vector<std::vector<double>>& MuscleSystem::shown_paths(int h) const { return slot(h).paths; }
int MuscleSystem::attachment_size(int h) const { return slot(h).drive.attachment_size(); }

void MuscleSystem::evaluate_one(Slot& s, int frame, double frac, double dt, const RigPose& pose, const FrameInput& in,
                                FrameOutcome& out) {
  Muscle& m = *s.muscle;
  const MuscleModel& M = m.model();
  if (in.attachments) s.drive.set_attachments(in.attachments);
  s.drive.validate(pose);
  evaluate_drive(s.drive, pose, in.activation, s.value, s.line, &s.paths);
  if (m.contact_enabled())  // the colliders' places are inputs of the frame too
    for (const RigidCollider* c : m.contact().colliders()) {
      s.value.key.insert(s.value.key.end(), c->rotation().data(), c->rotation().data() + 9);
      s.value.key.insert(s.value.key.end(), c->translation().data(), c->translation().data() + 3);
    }
  const auto baked = s.bake.find(frame);
  out.decision = s.cache.decide(frame, s.value.key, baked != s.bake.end());
  const auto place = [&] {
    m.set_line(s.value.spine.data(), s.drive.spine_points, s.value.turn, s.value.scale);
    m.set_activation(in.activation);
  };
  switch (out.decision) {
    case Decision::Baked: {
      show_flat(M, baked->second.state, s.shown, s.matrix);
      out.bake_stale = !same_key(baked->second.key, s.value.key);
      const auto next = s.bake.find(frame + 1);
      if (frac > 0 && next != s.bake.end()) {  // a motion-blur subframe: between the two baked frames
        double matrix[16];
        show_flat(M, next->second.state, s.next, matrix);
        for (size_t i = 0; i < s.shown.size(); ++i) s.shown[i] += frac * (s.next[i] - s.shown[i]);
        for (int i = 0; i < 16; ++i) s.matrix[i] += frac * (matrix[i] - s.matrix[i]);
      }
      break;
    }
    case Decision::Cached:
      show_flat(M, s.cache.find(frame)->state, s.shown, s.matrix);
      break;
    case Decision::Step:
      m.set_state(s.cache.find(frame - 1)->state.data());
      place();
      m.step(dt);
      break;
    case Decision::Seed:  // the rest shape on the line, one step long at rest (the rig is taken to be
      place();            // still before its start frame: a rig that starts moving there jolts the muscle)
      m.reset();
      m.step(dt);
      break;
    case Decision::Rest:
      place();
      m.reset();
      break;
    case Decision::Static:
      place();
      m.step(dt);
      break;
  }
  if (out.decision == Decision::Step || out.decision == Decision::Seed || out.decision == Decision::Rest ||
      out.decision == Decision::Static) {
    if (m.consecutive_instabilities() >= unstable_frames) {
      out.error = instability_message(m, m.consecutive_instabilities());
      return;
    }
    m.get_state(s.state.data());
    if (out.decision != Decision::Rest) s.cache.store(frame, s.state, s.value.key);
    show_flat(M, s.state, s.shown, s.matrix);
  }
  if (in.out) {
    double affine[12];
    const double* T = in.to_object;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 4; ++c) {
        double v = 0.0;
        for (int k = 0; k < 4; ++k) v += (T ? T[4 * r + k] : (r == k ? 1.0 : 0.0)) * s.matrix[4 * k + c];
        affine[4 * r + c] = v;
      }
    deform_surface(s.binding, s.shown.data(), in.out, affine);
  }
}

std::vector<FrameOutcome> MuscleSystem::evaluate(int frame, double frac, double dt, const RigPose& pose,
                                                 const std::vector<int>& handles,
                                                 const std::vector<FrameInput>& inputs) {
  if (handles.size() != inputs.size())
    throw ValidationError("muscle system: " + std::to_string(handles.size()) + " muscles but " +
                          std::to_string(inputs.size()) + " inputs");
  for (int h : handles)
    if (!slot(h).driven) throw ValidationError("muscle '" + slot(h).muscle->name() + "' is not driven by a rig");
  std::vector<FrameOutcome> out(handles.size());
  const std::function<void(int)> fn = [&](int k) {
    Slot& s = *slots_[handles[k]];
    try {
      evaluate_one(s, frame, frac, dt, pose, inputs[k], out[k]);
    } catch (const std::exception& e) {
      out[k].error = e.what();
    } catch (...) {
      out[k].error = "muscle '" + s.muscle->name() + "': unknown error";
    }
  };
  pool_->parallel_for(static_cast<int>(handles.size()), fn);
  return out;
}

void MuscleSystem::step(double dt) {
  std::vector<int> all;
  for (size_t h = 0; h < slots_.size(); ++h)
    if (slots_[h]) all.push_back(static_cast<int>(h));
  for (const std::string& e : step_some(dt, all))
    if (!e.empty()) throw ValidationError(e);
}

std::vector<std::string> MuscleSystem::step_some(double dt, const std::vector<int>& which) {
  for (int i : which) slot(i);
  std::vector<std::string> errors(which.size());
  const std::function<void(int)> fn = [&](int k) {
    try {
      slots_[which[k]]->muscle->step(dt);
    } catch (const std::exception& e) {
      errors[k] = e.what();
    } catch (...) {
      errors[k] = "muscle '" + slots_[which[k]]->muscle->name() + "': unknown error while stepping";
    }
  };
  pool_->parallel_for(static_cast<int>(which.size()), fn);
  return errors;
}

void MuscleSystem::deform(const std::vector<DeformJob>& jobs) {
  for (size_t k = 0; k < jobs.size(); ++k)
    if (!jobs[k].binding || !jobs[k].nodes || !jobs[k].out)
      throw ValidationError("muscle system: deform job " + std::to_string(k) + " is incomplete");
  const std::function<void(int)> fn = [&](int k) {
    const DeformJob& j = jobs[k];
    deform_surface(*j.binding, j.nodes, j.out, j.affine);
  };
  pool_->parallel_for(static_cast<int>(jobs.size()), fn);
}

int MuscleSystem::total_particles() const {
  int n = 0;
  for (const auto& s : slots_)
    if (s) n += s->muscle->node_count();
  return n;
}

}  // namespace musclerig::muscle
