#include "musclerig/muscle/system.h"
#include "musclerig/muscle/collider_points.h"
#include "musclerig/muscle/surface_contact.h"

#include <cmath>
#include <cstring>

#include <algorithm>
#include <limits>
#include <exception>
#include <mutex>
#include <sstream>
#include <string>

#include <Eigen/Geometry>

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
  // This evaluation: the decision, and whether the state was made now (not restored).
  Decision decision = Decision::Rest;
  bool failed = false, stepped = false;
  // Muscle against muscle: the neighbours listed for it, and the symmetric relation (sorted).
  std::vector<int> declared, neighbours;
  int component = -1;   // this evaluation: its contact component's root (index in the call), -1: none
  bool resolve = false;  // solved again in the contact passes
  int passes = 0;
  std::vector<int> faces;                  // [m*3] its grid's triangulation, outward (made once)
  std::vector<double> world, world_next;   // [n*3] world mm, this pass and the next
  Eigen::Vector3d lo = Eigen::Vector3d::Zero(), hi = Eigen::Vector3d::Zero();
  // Its surface this pass: a tree built once on its rest shape (so its layout is a function of the
  // muscle alone, never of the frames before), refit to each pass's surface.
  mesh::ClosestPointTree tree;
  bool solved = false;                     // solved again in the last contact pass
  // The last pass's motion of its nodes (world mm, [n]; 0 where not solved) and the largest.
  std::vector<double> step;
  double moved = 0.0;
  std::vector<const RigidCollider*> rigid, all;  // scratch of a pass's solve
  std::vector<double> seeds;
  // Overlaps at rest (kept as the rest offset): this muscle's rest surface (its rest frame), built
  // on first use, and per neighbour's handle that neighbour's nodes' depth inside it at rest (>= 0).
  mesh::ClosestPointTree rest_tree;
  std::map<int, std::vector<double>> rest_inside;
  // A neighbour measured against this muscle's surface (this one the container): per node of the
  // neighbour its signed distance to this surface, the outward normal there and the last triangle;
  // the deepest node, the nodes within the gap; and the neighbour's yielded surface for this one.
  struct Link {
    int other = -1;  // index in the call
    std::vector<double> sd, nrm;
    std::vector<int> hint;
    // Per node of the neighbour: a lower bound of its signed distance to this surface (world mm,
    // the rest offset not counted) at its place of the last measure. Known at every measure (the
    // value asked, or the distance to this surface's box), so that later passes of this frame ask
    // the tree only for nodes that may have come within reach, and a solve of the neighbour asks
    // only for its nodes that may have come within reach of this surface.
    std::vector<double> lower;
    const std::vector<double>* rest = nullptr;  // the neighbour's nodes' signed distances to this rest surface
    // depth: beyond the rest overlap; violation: the most a node of a moving neighbour is inside its
    // gap; nearest: the least signed distance (the rest offset counted) of the neighbour's nodes.
    double depth = 0.0, violation = 0.0, nearest = 0.0;
    int nodes = 0;
    // How far the pair is from holding (the deeper of its penetration and of its nodes' violation
    // of the gap, world mm) at the last measure; stalled: a pass changed that by less than
    // kContactStall of it (or than half the tolerance), so more passes would not help.
    double excess = 0.0;
    bool stalled = false;
    std::vector<double> yielded, offsets, scratch;  // scratch: the next yielded surface
    int built_for = -1;  // the handle whose yielded surface the obstacle holds
    std::unique_ptr<RigidCollider> obstacle;
  };
  std::vector<Link> links;
  int link_count = 0;  // links in use this evaluation (the others keep their storage)
  std::vector<ContactPair> pairs;
};

namespace {

// A contact pair whose excess (its depth, or how far its nodes are inside the gap) a pass changed
// by less than this fraction of it (or half the tolerance) has stalled: it asks for no more passes.
constexpr double kContactStall = 0.05;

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

// World mm of rest-frame nodes under a 4x4 row-major matrix.
void to_world(const std::vector<double>& x, const double* T, std::vector<double>& w) {
  w.resize(x.size());
  for (size_t i = 0; i + 2 < x.size(); i += 3)
    for (int r = 0; r < 3; ++r)
      w[i + r] = T[4 * r] * x[i] + T[4 * r + 1] * x[i + 1] + T[4 * r + 2] * x[i + 2] + T[4 * r + 3];
}

void bounds(const std::vector<double>& w, Eigen::Vector3d& lo, Eigen::Vector3d& hi) {
  lo.setConstant(std::numeric_limits<double>::infinity());
  hi = -lo;
  for (size_t i = 0; i + 2 < w.size(); i += 3) {
    const Eigen::Vector3d p(w[i], w[i + 1], w[i + 2]);
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
}

bool boxes_meet(const Eigen::Vector3d& alo, const Eigen::Vector3d& ahi, const Eigen::Vector3d& blo,
                const Eigen::Vector3d& bhi, double margin) {
  return (alo.array() - margin <= bhi.array()).all() && (blo.array() - margin <= ahi.array()).all();
}

// FNV-1a over doubles' bits: the digest of a contact component's inputs.
void digest(unsigned long long& h, const double* v, size_t n) {
  for (size_t i = 0; i < n; ++i) {
    unsigned long long b;
    std::memcpy(&b, &v[i], sizeof b);
    for (int k = 0; k < 8; ++k) {
      h ^= (b >> (8 * k)) & 0xffu;
      h *= 1099511628211ull;
    }
  }
}

// The decision a frame would have without its cached copy (the time rules of frame_cache.h).
Decision uncached(const FrameCache& c, int frame) {
  if (c.history_free()) return Decision::Static;
  if (frame == c.start()) return Decision::Seed;
  if (frame > c.start() && c.find(frame - 1)) return Decision::Step;
  return Decision::Rest;
}

int find_root(std::vector<int>& parent, int k) {
  while (parent[k] != k) k = parent[k] = parent[parent[k]];
  return k;
}

void unite(std::vector<int>& parent, int a, int b) {
  a = find_root(parent, a);
  b = find_root(parent, b);
  if (a != b) parent[std::max(a, b)] = std::min(a, b);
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
  symmetrize_neighbours();
}

void MuscleSystem::set_muscle_neighbours(int h, const std::vector<int>& handles) {
  Slot& s = slot(h);
  std::vector<int> list;
  for (int o : handles) {
    if (o == h) continue;
    if (!slot(o).driven || !s.driven)
      throw ValidationError("muscle '" + s.muscle->name() + "': contact neighbours must be driven muscles");
    list.push_back(o);
  }
  std::sort(list.begin(), list.end());
  list.erase(std::unique(list.begin(), list.end()), list.end());
  s.declared = std::move(list);
  symmetrize_neighbours();
}

void MuscleSystem::symmetrize_neighbours() {
  for (auto& s : slots_)
    if (s) s->neighbours.clear();
  for (size_t h = 0; h < slots_.size(); ++h) {
    if (!slots_[h]) continue;
    for (int o : slots_[h]->declared) {
      if (!has(o)) continue;
      slots_[h]->neighbours.push_back(o);
      slots_[o]->neighbours.push_back(static_cast<int>(h));
    }
  }
  for (auto& s : slots_)
    if (s) {
      std::sort(s->neighbours.begin(), s->neighbours.end());
      s->neighbours.erase(std::unique(s->neighbours.begin(), s->neighbours.end()), s->neighbours.end());
    }
}

const std::vector<int>& MuscleSystem::muscle_neighbours(int h) const { return slot(h).neighbours; }
const std::vector<MuscleSystem::ContactPair>& MuscleSystem::contact_pairs(int h) const { return slot(h).pairs; }
int MuscleSystem::contact_passes(int h) const { return slot(h).passes; }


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

void MuscleSystem::prepare_one(Slot& s, const RigPose& pose, const FrameInput& in) {
  Muscle& m = *s.muscle;
  if (in.attachments) s.drive.set_attachments(in.attachments);
  s.drive.validate(pose);
  evaluate_drive(s.drive, pose, in.activation, s.value, s.line, &s.paths);
  if (m.contact_enabled())  // the colliders' places are inputs of the frame too
    for (const RigidCollider* c : m.contact().colliders()) {
      s.value.key.insert(s.value.key.end(), c->rotation().data(), c->rotation().data() + 9);
      s.value.key.insert(s.value.key.end(), c->translation().data(), c->translation().data() + 3);
    }
}

void MuscleSystem::run_one(Slot& s, int frame, double frac, double dt, const FrameInput& in, FrameOutcome& out) {
  Muscle& m = *s.muscle;
  const MuscleModel& M = m.model();
  out.decision = s.decision;
  const auto place = [&] {
    m.set_line(s.value.spine.data(), s.drive.spine_points, s.value.turn, s.value.scale);
    m.set_activation(in.activation);
  };
  switch (s.decision) {
    case Decision::Baked: {
      const auto baked = s.bake.find(frame);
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
      // A contact pass changed the state after the last solve: solve from the goals again.
      if (s.component >= 0) m.mark_moved();
      m.step(dt);
      break;
  }
  s.stepped = s.decision == Decision::Step || s.decision == Decision::Seed || s.decision == Decision::Rest ||
              s.decision == Decision::Static;
  if (s.stepped) {
    if (m.consecutive_instabilities() >= unstable_frames) {
      out.error = instability_message(m, m.consecutive_instabilities());
      return;
    }
    m.get_state(s.state.data());
    show_flat(M, s.state, s.shown, s.matrix);
  }
}

void MuscleSystem::finish_one(Slot& s, int frame, const FrameInput& in, FrameOutcome& out) {
  if (!out.error.empty()) return;
  if (s.stepped && s.decision != Decision::Rest) s.cache.store(frame, s.state, s.value.key);
  if (in.out) {
    double affine[12];
    const double* T = in.to_object;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 4; ++c) {
        double v = 0.0;
        for (int k = 0; k < 4; ++k) v += (T ? T[4 * r + k] : (r == k ? 1.0 : 0.0)) * s.matrix[4 * k + c];
        affine[4 * r + c] = v;
      }
    const Muscle& m = *s.muscle;
    if (m.contact_enabled())  // the mesh's own vertices between the nodes kept out too (surface_contact.h), and
                              // the colliders' vertices out of the mesh (collider_points.h)
      deform_surface_clear(s.binding, s.shown.data(), in.out, affine, s.matrix, m.contact().colliders(),
                           m.params().contact_thickness);
    else
      deform_surface(s.binding, s.shown.data(), in.out, affine);
  }
}

void MuscleSystem::ensure_faces(Slot& s) {
  if (!s.faces.empty()) return;
  const MuscleModel& M = s.muscle->model();
  const mesh::Faces& F = M.faces;
  double vol = 0.0;
  const double* x = M.rest_x.data();
  for (Eigen::Index f = 0; f < F.rows(); ++f) {
    const Eigen::Vector3d a(x + 3 * F(f, 0)), b(x + 3 * F(f, 1)), c(x + 3 * F(f, 2));
    vol += a.dot(b.cross(c));
  }
  s.faces.resize(3 * F.rows());
  for (Eigen::Index f = 0; f < F.rows(); ++f) {
    s.faces[3 * f] = F(f, 0);
    s.faces[3 * f + 1] = vol < 0 ? F(f, 2) : F(f, 1);
    s.faces[3 * f + 2] = vol < 0 ? F(f, 1) : F(f, 2);
  }
}

const std::vector<double>& MuscleSystem::rest_depths(Slot& c, const Slot& o, int other) {
  const int n = o.muscle->node_count();
  const auto it = c.rest_inside.find(other);
  if (it != c.rest_inside.end() && static_cast<int>(it->second.size()) == n) return it->second;
  ensure_faces(c);
  if (c.rest_tree.empty())
    c.rest_tree.build(c.muscle->model().rest_x.data(), c.muscle->node_count(), c.faces.data(),
                      static_cast<int>(c.faces.size() / 3));
  std::vector<double>& d = c.rest_inside[other];
  d.assign(n, std::numeric_limits<double>::infinity());
  const std::vector<double>& x = o.muscle->model().rest_x;
  mesh::ClosestPoint cp;
  for (int j = 0; j < n; ++j)
    if (c.rest_tree.closest(Eigen::Vector3d(&x[3 * j]), cp)) d[j] = cp.distance;
  return d;
}

std::vector<MuscleSystem::ContactPair> MuscleSystem::rest_overlaps(int h) {
  Slot& s = slot(h);
  std::vector<ContactPair> out;
  for (int o : s.neighbours) {
    if (!has(o)) continue;
    const std::vector<double>& d = rest_depths(*slots_[o], s, h);
    ContactPair p;
    p.other = o;
    for (double v : d)
      if (v < 0) p.max_depth = std::max(p.max_depth, -v), ++p.nodes;
    if (p.nodes) out.push_back(p);
  }
  return out;
}

void MuscleSystem::plan_contact(int frame, const std::vector<int>& handles, const std::vector<FrameOutcome>& out) {
  const int K = static_cast<int>(handles.size());
  std::vector<int> index(slots_.size(), -1);
  for (int k = 0; k < K; ++k) index[handles[k]] = k;
  std::vector<int> parent(K);
  std::vector<unsigned char> linked(K, 0);
  for (int k = 0; k < K; ++k) {
    parent[k] = k;
    Slot& s = *slots_[handles[k]];
    s.failed = !out[k].error.empty();
    s.component = -1;
    s.resolve = false;
    s.stepped = false;
  }
  for (int k = 0; k < K; ++k) {
    const Slot& s = *slots_[handles[k]];
    if (s.failed) continue;
    for (int o : s.neighbours) {
      const int j = o < static_cast<int>(index.size()) ? index[o] : -1;
      if (j < 0 || slots_[o]->failed) continue;
      if (!(s.muscle->params().contact_thickness > 0) && !(slots_[o]->muscle->params().contact_thickness > 0)) continue;
      unite(parent, k, j);
      linked[k] = linked[j] = 1;
    }
  }
  // Each component's digest: every member's drive key, in handle order.
  std::vector<int> order;
  for (int k = 0; k < K; ++k)
    if (linked[k]) order.push_back(k);
  // By name, not handle: a bake made before the runtimes were built again must still match.
  std::sort(order.begin(), order.end(), [&](int a, int b) {
    const std::string &na = slots_[handles[a]]->muscle->name(), &nb = slots_[handles[b]]->muscle->name();
    return na != nb ? na < nb : handles[a] < handles[b];
  });
  std::vector<unsigned long long> hash(K, 1469598103934665603ull);
  for (int k : order) {
    Slot& s = *slots_[handles[k]];
    const int r = find_root(parent, k);
    s.component = r;
    const std::string& name = s.muscle->name();
    for (char c : name) {  // who, by name (handles change when runtimes are built again)
      hash[r] ^= static_cast<unsigned char>(c);
      hash[r] *= 1099511628211ull;
    }
    const double thickness = s.muscle->params().contact_thickness;
    digest(hash[r], &thickness, 1);
    digest(hash[r], s.value.key.data(), s.value.key.size());
    // Not the baked states: the key a bake is made with must be the key it is shown with (a bake
    // of the group is checked against its own keys; see bake_stale).
  }
  for (int k : order) {
    Slot& s = *slots_[handles[k]];
    const unsigned long long h = hash[s.component];
    s.value.key.push_back(static_cast<double>(h >> 32));
    s.value.key.push_back(static_cast<double>(h & 0xffffffffull));
  }
  std::vector<unsigned char> solve(K, 0);
  for (int k = 0; k < K; ++k) {
    Slot& s = *slots_[handles[k]];
    if (s.failed) continue;
    s.decision = s.cache.decide(frame, s.value.key, s.bake.count(frame) > 0);
    if (s.component >= 0 && s.decision != Decision::Cached && s.decision != Decision::Baked) solve[s.component] = 1;
  }
  // A component is decided as a unit: one member solved, every member with a thickness solved.
  for (int k : order) {
    Slot& s = *slots_[handles[k]];
    if (solve[s.component] && s.decision == Decision::Cached && s.muscle->params().contact_thickness > 0)
      s.decision = uncached(s.cache, frame);
  }
}

void MuscleSystem::run_contact_passes(double dt, const std::vector<int>& handles, std::vector<FrameOutcome>& out) {
  const int K = static_cast<int>(handles.size());
  std::vector<int> index(slots_.size(), -1);
  for (int k = 0; k < K; ++k) index[handles[k]] = k;
  std::vector<int> members;
  for (int k = 0; k < K; ++k) {
    Slot& s = *slots_[handles[k]];
    s.pairs.clear();
    s.passes = 0;
    s.link_count = 0;
    if (s.component < 0 || s.failed || !out[k].error.empty()) continue;
    members.push_back(k);
  }
  if (members.empty()) return;
  const auto thickness = [&](int k) { return slots_[handles[k]]->muscle->params().contact_thickness; };
  const auto margin = [&](int a, int b) { return std::max(thickness(a), thickness(b)); };
  // Surfaces as shown after each muscle's own step; boxes; the outward triangulation, once.
  const std::function<void(int)> surfaces = [&](int i) {
    const int k = members[i];
    Slot& s = *slots_[handles[k]];
    ensure_faces(s);
    to_world(s.shown, s.matrix, s.world);
    bounds(s.world, s.lo, s.hi);
    s.resolve = s.stepped && s.muscle->params().contact_thickness > 0;
  };
  pool_->parallel_for(static_cast<int>(members.size()), surfaces);
  // Links: neighbours whose boxes meet (grown by the gap and a twentieth of the larger box, for the
  // bulge of the passes), each muscle's in the order of its neighbours' handles.
  std::vector<int> parent(K);
  for (int k = 0; k < K; ++k) parent[k] = k;
  for (int a : members) {
    Slot& s = *slots_[handles[a]];
    for (int o : s.neighbours) {
      const int b = o < static_cast<int>(index.size()) ? index[o] : -1;
      if (b < 0) continue;
      const Slot& t = *slots_[o];
      if (t.component != s.component || t.failed || !out[b].error.empty()) continue;
      if (!(thickness(a) > 0) && !(thickness(b) > 0)) continue;
      const double grow = margin(a, b) + 0.05 * std::max((s.hi - s.lo).norm(), (t.hi - t.lo).norm());
      if (!boxes_meet(s.lo, s.hi, t.lo, t.hi, grow)) continue;
      if (static_cast<int>(s.links.size()) <= s.link_count) s.links.emplace_back();
      Slot::Link& l = s.links[s.link_count++];
      l.other = b;
      const int n = t.muscle->node_count();
      l.sd.assign(n, std::numeric_limits<double>::infinity());
      l.nrm.assign(3 * n, 0.0);
      l.hint.assign(n, -1);
      l.lower.assign(n, -std::numeric_limits<double>::infinity());
      l.excess = 0.0;
      l.stalled = false;
      unite(parent, a, b);
    }
  }
  // Overlaps at rest, measured once per pair (each muscle writes only its own).
  const std::function<void(int)> rest = [&](int i) {
    Slot& s = *slots_[handles[members[i]]];
    for (int li = 0; li < s.link_count; ++li) {
      Slot::Link& l = s.links[li];
      l.rest = &rest_depths(s, *slots_[handles[l.other]], handles[l.other]);
    }
  };
  pool_->parallel_for(static_cast<int>(members.size()), rest);
  // Groups: the members linked together; a group with no member to solve is only measured.
  std::vector<int> group_of(K, -1);
  std::vector<unsigned char> live(K, 0);
  std::vector<int> in_groups;
  for (int k : members) {
    if (slots_[handles[k]]->link_count == 0) continue;
    group_of[k] = find_root(parent, k);
    in_groups.push_back(k);
  }
  for (int k : in_groups)
    if (slots_[handles[k]]->resolve) live[group_of[k]] = 1;
  std::vector<int> current = in_groups;
  for (int k : in_groups) slots_[handles[k]]->solved = false;
  for (int pass = 0;; ++pass) {
    // Trees of this pass's surfaces (an unmoved surface keeps its tree).
    const std::function<void(int)> trees = [&](int i) {
      Slot& s = *slots_[handles[current[i]]];
      const int n = s.muscle->node_count();
      if (s.tree.empty() || s.tree.vertex_count() != n)
        s.tree.build(s.muscle->model().rest_x.data(), n, s.faces.data(), static_cast<int>(s.faces.size() / 3));
      if (pass == 0 || s.solved) s.tree.refit(s.world.data());
      if (pass == 0) {
        s.step.assign(n, 0.0);
        s.moved = 0.0;
      }
    };
    pool_->parallel_for(static_cast<int>(current.size()), trees);
    // Measure: each neighbour's nodes against this surface.
    const std::function<void(int)> measure = [&](int i) {
      const int a = current[i];
      Slot& s = *slots_[handles[a]];
      for (int li = 0; li < s.link_count; ++li) {
        Slot::Link& l = s.links[li];
        const Slot& t = *slots_[handles[l.other]];
        // Neither surface moved in the last pass: its figures stand, and no pass changes them.
        if (pass > 0 && !s.solved && !t.solved) {
          l.stalled = true;
          continue;
        }
        const double gap = margin(a, l.other);
        const double reach = gap * 1.01 + kContactTolerance;
        const int n = t.muscle->node_count();
        l.depth = 0.0;
        l.violation = 0.0;
        l.nearest = std::numeric_limits<double>::infinity();
        l.nodes = 0;
        const double keep = t.resolve ? t.muscle->params().contact_thickness : 0.0;
        // Since the last measure each node moved by its step, this surface by at most s.moved: a
        // signed distance then at least `lower` is now at least lower - step - 3 moved (a surface
        // moved by at most D changes the signed distance of a point more than D from it by at
        // most D, of a point nearer by at most 3 D).
        const bool bounded = pass > 0;
        const double surface = s.solved ? 3.0 * s.moved : 0.0;
        mesh::ClosestPoint cp;
        for (int j = 0; j < n; ++j) {
          const Eigen::Vector3d p(&t.world[3 * j]);
          l.sd[j] = std::numeric_limits<double>::infinity();
          if ((p.array() < s.lo.array() - reach).any() || (p.array() > s.hi.array() + reach).any()) {
            // Outside the surface's box: at least as far from the surface as from the box.
            double d2 = 0.0;
            for (int r = 0; r < 3; ++r) {
              const double e = std::max({s.lo[r] - p[r], p[r] - s.hi[r], 0.0});
              d2 += e * e;
            }
            l.lower[j] = std::sqrt(d2);
            continue;
          }
          if (bounded) {
            // sd below is the distance plus a non-negative allowance: a distance bound beyond the
            // reach leaves the node out of reach without asking the tree.
            const double lb = l.lower[j] - (t.solved ? t.step[j] : 0.0) - surface;
            if (lb > reach) {
              l.lower[j] = lb;
              continue;
            }
          }
          // Unbounded: a node deep inside is far from the surface too.
          // A node closer than the gap at rest (rd) is at the gap there: the surface counts gap - rd
          // farther out for it.
          const double rd = l.rest ? std::min((*l.rest)[j], gap) : gap;
          if (!s.tree.closest_within(p, std::numeric_limits<double>::infinity(), cp, l.hint[j])) continue;
          l.lower[j] = cp.distance;
          const double sd = cp.distance + (gap - rd);
          if (sd > reach) continue;
          l.hint[j] = cp.triangle;
          l.sd[j] = sd;
          for (int r = 0; r < 3; ++r) l.nrm[3 * j + r] = cp.normal[r];
          l.depth = std::max(l.depth, std::min(rd, 0.0) - cp.distance);
          l.nearest = std::min(l.nearest, sd);
          if (t.resolve) l.violation = std::max(l.violation, keep - sd);
          if (sd <= gap * 1.001 + 1e-9 && !(rd < gap && sd >= gap * 0.999)) ++l.nodes;
        }
        const double excess = std::max({t.muscle->params().mode == SolveMode::Dynamic ? l.violation : l.depth,
                                        gap - kContactBand - l.nearest, 0.0});
        l.stalled = pass > 0 && std::abs(excess - l.excess) < std::max(kContactStall * l.excess, 0.5 * kContactTolerance);
        l.excess = excess;
      }
    };
    pool_->parallel_for(static_cast<int>(current.size()), measure);
    // Each group: done when no node is deeper than the tolerance inside another member.
    // Dynamic members are held to their gap (a pass only now and then would leave them to cycle).
    std::vector<double> worst(K, 0.0);
    for (int k : current) {
      Slot& s = *slots_[handles[k]];
      s.passes = pass;
      for (int li = 0; li < s.link_count; ++li) {
        const Slot::Link& l = s.links[li];
        if (l.stalled) continue;
        const bool dynamic = slots_[handles[l.other]]->muscle->params().mode == SolveMode::Dynamic;
        worst[group_of[k]] = std::max(worst[group_of[k]], dynamic ? l.violation : l.depth);
      }
    }
    // Members to solve again: the two of every pair where a node is more than the tolerance inside
    // the gap (the rest offset counted). The others keep their state: a member solved in an earlier
    // pass keeps that pass's answer (this frame's own), one never solved its own step's.
    std::vector<unsigned char> near(K, 0);
    for (int k : current) {
      const Slot& s = *slots_[handles[k]];
      for (int li = 0; li < s.link_count; ++li) {
        const Slot::Link& l = s.links[li];
        if (!l.stalled && l.nearest < margin(k, l.other) - kContactBand) near[k] = near[l.other] = 1;
      }
    }
    std::vector<int> next;
    for (int k : current)
      if (live[group_of[k]] && worst[group_of[k]] > kContactTolerance && pass < kContactPasses) next.push_back(k);
    if (next.empty()) break;
    current.swap(next);
    for (int k : current) slots_[handles[k]]->solved = false;
    // Solve: each member against its neighbours' surfaces of this pass, yielded.
    const std::function<void(int)> solve = [&](int i) {
      const int a = current[i];
      Slot& s = *slots_[handles[a]];
      if (!s.resolve || !near[a]) return;
      s.solved = true;
      Muscle& m = *s.muscle;
      const double gap = thickness(a);
      s.rigid = m.contact().colliders();
      s.all = s.rigid;
      for (int li = 0; li < s.link_count; ++li) {
        Slot::Link& l = s.links[li];
        const Slot& t = *slots_[handles[l.other]];
        // A neighbour with no node within twice the gap of this one, and this one none within twice
        // the gap of it (the rest offsets counted), can not constrain it: not made a collider.
        const Slot::Link* back_link = nullptr;
        for (int ti = 0; ti < t.link_count; ++ti)
          if (t.links[ti].other == a) back_link = &t.links[ti];
        const double back = back_link ? back_link->nearest : std::numeric_limits<double>::infinity();
        const double within = 2.0 * margin(a, l.other) + kContactTolerance;
        if (l.nearest > within && back > within) continue;
        const double f = t.resolve ? 0.5 : 0.0;  // an obstacle does not move: this muscle takes it all
        l.scratch = t.world;
        double yield = 0.0;  // the most a node of the neighbour's surface is moved
        for (size_t j = 0; j < l.sd.size(); ++j)
          if (l.sd[j] < gap) {
            for (int r = 0; r < 3; ++r) l.scratch[3 * j + r] += f * (gap - l.sd[j]) * l.nrm[3 * j + r];
            yield = std::max(yield, f * (gap - l.sd[j]));
          }
        // The tree is built once on the neighbour's rest shape and refit to its yielded surface
        // (kept when that did not change).
        const int tn = t.muscle->node_count();
        if (!l.obstacle || l.built_for != handles[l.other]) {
          l.obstacle = std::make_unique<RigidCollider>("muscle '" + t.muscle->name() + "'");
          l.obstacle->rebuild(t.muscle->model().rest_x.data(), tn, t.faces.data(), static_cast<int>(t.faces.size() / 3));
          l.built_for = handles[l.other];
          l.yielded.clear();
        }
        if (l.scratch != l.yielded) {
          l.yielded.swap(l.scratch);
          l.obstacle->refit(l.yielded.data());
        }
        // This muscle's nodes' distances to the neighbour's surface, measured this pass, bound their
        // distances to its yielded surface (moved by at most `yield`; see the measure): a solve
        // asks the tree only for the nodes that may come within reach.
        if (back_link && static_cast<int>(back_link->lower.size()) == m.node_count()) {
          s.seeds.resize(back_link->lower.size());
          for (size_t j = 0; j < s.seeds.size(); ++j) {
            const double lb = back_link->lower[j];
            s.seeds[j] = (lb > yield ? lb - yield : std::min(lb - yield, -2.0 * yield)) - 1e-6;
          }
          l.obstacle->set_node_bounds(s.world, s.seeds);
        } else {
          l.obstacle->clear_node_bounds();
        }
        // This muscle's nodes closer than the gap to the neighbour at rest may stay as close.
        l.offsets.clear();
        const auto rest_in = t.rest_inside.find(handles[a]);
        if (rest_in != t.rest_inside.end() && static_cast<int>(rest_in->second.size()) == m.node_count()) {
          l.offsets.assign(rest_in->second.size(), 0.0);
          for (size_t i = 0; i < l.offsets.size(); ++i) l.offsets[i] = std::max(0.0, gap - rest_in->second[i]);
        }
        l.obstacle->set_node_offsets(l.offsets);
        s.all.push_back(l.obstacle.get());
      }
      try {
        m.set_colliders(s.all);
        m.contact_pass(dt);
        m.set_colliders(s.rigid);
      } catch (const std::exception& e) {
        m.set_colliders(s.rigid);
        out[a].error = e.what();
      }
      m.get_state(s.state.data());
      show_flat(m.model(), s.state, s.shown, s.matrix);
      to_world(s.shown, s.matrix, s.world_next);
    };
    pool_->parallel_for(static_cast<int>(current.size()), solve);
    for (int k : current) {
      Slot& s = *slots_[handles[k]];
      if (!s.solved) continue;
      s.moved = 0.0;
      for (size_t j = 0; j < s.step.size(); ++j) {
        s.step[j] = (Eigen::Vector3d(&s.world_next[3 * j]) - Eigen::Vector3d(&s.world[3 * j])).norm();
        s.moved = std::max(s.moved, s.step[j]);
      }
      s.world.swap(s.world_next);
      bounds(s.world, s.lo, s.hi);
    }
  }
  // Figures: per muscle, per neighbour touched, its own nodes' depth in that neighbour.
  for (int k : in_groups) {
    const Slot& s = *slots_[handles[k]];
    for (int li = 0; li < s.link_count; ++li) {
      const Slot::Link& l = s.links[li];
      if (l.nodes == 0 && l.depth <= 0) continue;
      slots_[handles[l.other]]->pairs.push_back({handles[k], l.depth, l.nodes});
    }
  }
  for (int k : in_groups) {
    Slot& s = *slots_[handles[k]];
    std::sort(s.pairs.begin(), s.pairs.end(), [](const ContactPair& p, const ContactPair& q) { return p.other < q.other; });
  }
}

std::vector<FrameOutcome> MuscleSystem::evaluate(int frame, double frac, double dt, const RigPose& pose,
                                                 const std::vector<int>& handles,
                                                 const std::vector<FrameInput>& inputs) {
  if (handles.size() != inputs.size())
    throw ValidationError("muscle system: " + std::to_string(handles.size()) + " muscles but " +
                          std::to_string(inputs.size()) + " inputs");
  {
    std::vector<unsigned char> seen(slots_.size(), 0);
    for (int h : handles) {
      if (!slot(h).driven) throw ValidationError("muscle '" + slot(h).muscle->name() + "' is not driven by a rig");
      if (seen[h]) throw ValidationError("muscle system: muscle '" + slot(h).muscle->name() + "' is given twice");
      seen[h] = 1;
    }
  }
  const int K = static_cast<int>(handles.size());
  std::vector<FrameOutcome> out(K);
  const auto guarded = [&](int k, const auto& fn) {
    Slot& s = *slots_[handles[k]];
    try {
      fn(s);
    } catch (const std::exception& e) {
      out[k].error = e.what();
    } catch (...) {
      out[k].error = "muscle '" + s.muscle->name() + "': unknown error";
    }
  };
  // 1. Drives and keys, in parallel.
  const std::function<void(int)> prepare = [&](int k) { guarded(k, [&](Slot& s) { prepare_one(s, pose, inputs[k]); }); };
  pool_->parallel_for(K, prepare);
  // 2. Decisions (contact components as units).
  plan_contact(frame, handles, out);
  // 3. States, in parallel.
  const std::function<void(int)> run = [&](int k) {
    if (!out[k].error.empty()) return;
    guarded(k, [&](Slot& s) { run_one(s, frame, frac, dt, inputs[k], out[k]); });
  };
  pool_->parallel_for(K, run);
  // 4. Muscle against muscle.
  run_contact_passes(dt, handles, out);
  // 5. Kept, shown, deformed, in parallel.
  const std::function<void(int)> finish = [&](int k) {
    guarded(k, [&](Slot& s) { finish_one(s, frame, inputs[k], out[k]); });
  };
  pool_->parallel_for(K, finish);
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
