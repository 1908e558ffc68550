#include "musclerig/muscle/grid_rk4.h"

#include <algorithm>
#include <cmath>
#include <cstring>

namespace musclerig::muscle {
namespace {

// Slots of GridRK4::buf_, each `stride_` floats; a 3-vector array takes three consecutive slots.
enum Slot {
  kRest = 0,        // [4] rest length per family
  kStiff = 4,       // [4] stiffness per family
  kMask = 8,        // [4] 1 where the family has a spring
  kFree = 12,       // 1 for simulated entries
  kGoalK = 13,      // goal stiffness
  kFrac = 14,       // rest fraction of the belly length (fibres)
  kPos = 15,        // 3-vectors from here on
  kVel = 18,
  kStagePos = 21,
  kStageVel = 24,
  kAccPos = 27,
  kAccVel = 30,
  kForce = 33,      // [4] 3-vectors: 33, 36, 39, 42
  kExt = 45,
  kGoal = 48,
  kGoalDelta = 51,
  kSlots = 54
};

constexpr int kSlack = 64;  // >= 2 * the widest kernel (grid_kernels.h)

double dist(const double* x, int a, int b) {
  return std::sqrt(std::pow(x[3 * a] - x[3 * b], 2) + std::pow(x[3 * a + 1] - x[3 * b + 1], 2) +
                   std::pow(x[3 * a + 2] - x[3 * b + 2], 2));
}

double mid_dist(const double* x, int c, int a, int b) {
  double s = 0.0;
  for (int d = 0; d < 3; ++d) s += std::pow(x[3 * c + d] - 0.5 * (x[3 * a + d] + x[3 * b + d]), 2);
  return std::sqrt(s);
}

}  // namespace

int GridRK4::node_at(int k, int c) const {
  if (c == 0) return 0;
  if (c == Y_ + 1) return n_ - 1;
  return 1 + (c - 1) * X_ + ((k % X_) + X_) % X_;
}

void GridRK4::build_index() {
  // Rows -1..X_ (ghost rows included), each R_ entries: the node each entry holds.
  index_.assign(static_cast<size_t>(X_ + 2) * R_, 0);
  for (int kk = -1; kk <= X_; ++kk)
    for (int c = 0; c <= Y_ + 1; ++c) index_[static_cast<size_t>(kk + 1) * R_ + c] = node_at(kk, c);
}

void GridRK4::init(int slices, int points, const GridSpringConstants& k, const double* rest) {
  X_ = points;
  Y_ = slices;
  R_ = slices + 2;
  T_ = (points + 2) * R_;
  n_ = slices * points + 2;
  stride_ = (T_ + kSlack + 15) / 16 * 16;
  buf_.assign(static_cast<size_t>(kSlots) * stride_, 0.0f);
  zero_nodes_.assign(3 * n_, 0.0);
  build_index();
  if (!kern_) kern_ = &best_grid_kernels();
  p_ = slot(kPos);
  v_ = slot(kVel);
  pt_ = slot(kStagePos);
  vt_ = slot(kStageVel);
  accp_ = slot(kAccPos);
  accv_ = slot(kAccVel);
  goal_ = slot(kGoal);
  goal_d_ = slot(kGoalDelta);
  goal_k_ = slot(kGoalK);
  frac_ = slot(kFrac);
  free_ = slot(kFree);
  for (int f = 0; f < kGridFamilies; ++f) {
    rest_[f] = slot(kRest + f);
    stiff_[f] = slot(kStiff + f);
    mask_[f] = slot(kMask + f);
  }
  // Which entries carry which springs: see grid_kernels.h.
  for (int kk = 0; kk < X_; ++kk)
    for (int c = 0; c <= Y_ + 1; ++c) {
      const int e = entry(kk, c);
      const bool ring = c >= 1 && c <= Y_;
      free_[e] = ring ? 1.0f : 0.0f;
      mask_[kElasticH][e] = mask_[kAngularH][e] = mask_[kAngularV][e] = ring ? 1.0f : 0.0f;
      mask_[kElasticV][e] = c <= Y_ ? 1.0f : 0.0f;
    }
  has_goals_ = inertial_ = false;
  k_ = k;
  update_stiffness();
  update_views();
  set_rest(rest);
}

void GridRK4::update_views() {
  view_.row = R_;
  view_.stride = stride_;
  for (int f = 0; f < kGridFamilies; ++f) {
    view_.rest[f] = rest_[f];
    view_.stiff[f] = stiff_[f];
    view_.force[f] = slot(kForce + 3 * f);
  }
  view_.free = free_;
  const double kf[kGridFamilies] = {k_.elastic_h, k_.elastic_v, k_.curvature_h, k_.curvature_v};
  for (int f = 0; f < kGridFamilies; ++f) view_.on[f] = kf[f] > 0;
  ext_.fiber_k = static_cast<float>(k_.fiber);
  ext_.frac = frac_;
  ext_.goal_k = has_goals_ ? goal_k_ : nullptr;
  ext_.goal = goal_;
  ext_.goal_d = goal_d_;
  ext_.inertial = inertial_;
  ext_.mass = static_cast<float>(k_.mass);
  view_.ext = (k_.fiber > 0 || has_goals_ || inertial_) ? slot(kExt) : nullptr;
}

void GridRK4::set_constants(const GridSpringConstants& k) {
  k_ = k;
  update_stiffness();
  update_views();
}

void GridRK4::update_stiffness() {
  const double kf[kGridFamilies] = {k_.elastic_h, k_.elastic_v, k_.curvature_h, k_.curvature_v};
  for (int f = 0; f < kGridFamilies; ++f) {
    const float kv = static_cast<float>(kf[f]);
    for (int e = 0; e < stride_; ++e) stiff_[f][e] = kv * mask_[f][e];
  }
}

void GridRK4::set_goal_stiffness(const double* stiffness) {
  bool any = false;
  for (int kk = 0; kk < X_; ++kk)
    for (int c = 0; c <= Y_ + 1; ++c) {
      const int e = entry(kk, c), node = node_at(kk, c);
      goal_k_[e] = static_cast<float>(stiffness[node]);
      any = any || stiffness[node] > 0;
    }
  has_goals_ = any;
  update_views();
}

void GridRK4::set_goal_path(const double* from, const double* to) {
  const int e0 = entry(0, 0), count = X_ * R_;
  const int* idx = index_.data() + R_;  // row 0
  for (int d = 0; d < 3; ++d) {
    float* g = goal_ + d * stride_ + e0;
    float* gd = goal_d_ + d * stride_ + e0;
    for (int j = 0; j < count; ++j) {
      const int node = idx[j];
      g[j] = static_cast<float>(from[3 * node + d]);
      gd[j] = static_cast<float>(to[3 * node + d] - from[3 * node + d]);
    }
  }
}

void GridRK4::set_inertia(const double* acc, const double* alpha, const double* centre) {
  inertial_ = true;
  for (int d = 0; d < 3; ++d) {
    ext_.acc[d] = static_cast<float>(acc[d]);
    ext_.alpha[d] = static_cast<float>(alpha[d]);
    ext_.centre[d] = static_cast<float>(centre[d]);
  }
  update_views();
}

void GridRK4::clear_inertia() {
  if (!inertial_) return;
  inertial_ = false;
  update_views();
}

void GridRK4::copy_ghost_rows(float* a3) const {
  const size_t bytes = sizeof(float) * R_;
  for (int d = 0; d < 3; ++d) {
    float* a = a3 + d * stride_;
    std::memcpy(a + entry(-1, 0), a + entry(X_ - 1, 0), bytes);
    std::memcpy(a + entry(X_, 0), a + entry(0, 0), bytes);
  }
}

void GridRK4::load(const double* x, const double* v) {
  const int e0 = entry(-1, 0), count = (X_ + 2) * R_;
  const int* idx = index_.data();
  for (int d = 0; d < 3; ++d) {
    float* p = p_ + d * stride_ + e0;
    float* q = v_ + d * stride_ + e0;
    for (int j = 0; j < count; ++j) {
      const int node = idx[j];
      p[j] = static_cast<float>(x[3 * node + d]);
      q[j] = static_cast<float>(v[3 * node + d]);
    }
  }
}

void GridRK4::store(double* x, double* v) const {
  for (int kk = 0; kk < X_; ++kk)
    for (int c = 0; c <= Y_ + 1; ++c) {
      if ((c == 0 || c == Y_ + 1) && kk > 0) continue;  // one copy of each extremity
      const int e = entry(kk, c), node = node_at(kk, c);
      for (int d = 0; d < 3; ++d) {
        x[3 * node + d] = p_[d * stride_ + e];
        v[3 * node + d] = v_[d * stride_ + e];
      }
    }
}

void GridRK4::set_rest(const double* rest) {
  load(rest, zero_nodes_.data());  // no allocation: activation may change every frame
  const int last = n_ - 1;
  double u[3], len2 = 0.0;
  for (int d = 0; d < 3; ++d) {
    u[d] = rest[3 * last + d] - rest[d];
    len2 += u[d] * u[d];
  }
  len2 = std::max(len2, 1e-24);
  for (int kk = 0; kk < X_; ++kk)
    for (int c = 0; c <= Y_ + 1; ++c) {
      const int e = entry(kk, c), i = node_at(kk, c);
      for (int f = 0; f < kGridFamilies; ++f) rest_[f][e] = 0.0f;
      frac_[e] = 0.0f;
      if (c <= Y_) rest_[kElasticV][e] = static_cast<float>(dist(rest, i, node_at(kk, c + 1)));
      if (c < 1 || c > Y_) continue;
      rest_[kElasticH][e] = static_cast<float>(dist(rest, i, node_at(kk + 1, c)));
      rest_[kAngularH][e] = static_cast<float>(mid_dist(rest, i, node_at(kk - 1, c), node_at(kk + 1, c)));
      rest_[kAngularV][e] = static_cast<float>(mid_dist(rest, i, node_at(kk, c - 1), node_at(kk, c + 1)));
      double along = 0.0;
      for (int d = 0; d < 3; ++d) along += (rest[3 * i + d] - rest[d]) * u[d];
      frac_[e] = static_cast<float>(along / len2);
    }
}

void GridRK4::compute_forces(const float* x) {
  const int lo = entry(0, 0), hi = entry(X_, 0);
  if (view_.ext) kern_->external(view_, ext_, x, entry(0, 0), entry(0, Y_ + 1), lo, hi);
  kern_->forces(view_, x, lo, hi);
  // The ring's wrap-around: ghost rows carry the forces of the rows they copy.
  const size_t bytes = sizeof(float) * R_;
  for (int d = 0; d < 3; ++d) {
    if (view_.on[kElasticH]) {
      float* f = view_.force[kElasticH] + d * stride_;
      std::memcpy(f + entry(-1, 0), f + entry(X_ - 1, 0), bytes);
    }
    if (view_.on[kAngularH]) {
      float* f = view_.force[kAngularH] + d * stride_;
      std::memcpy(f + entry(-1, 0), f + entry(X_ - 1, 0), bytes);
      std::memcpy(f + entry(X_, 0), f + entry(0, 0), bytes);
    }
  }
}

void GridRK4::step(double h, const double* a0, const double* b0, const double* a1, const double* b1, double f0,
                   double f1) {
  // The extremity copies move with their prescribed, constant velocity (their acceleration is 0).
  const double span = (f1 - f0) / h;
  const auto pads = [&](double f, bool velocity) {
    for (int kk = -1; kk <= X_; ++kk)
      for (int d = 0; d < 3; ++d) {
        p_[d * stride_ + entry(kk, 0)] = static_cast<float>(a0[d] + f * (a1[d] - a0[d]));
        p_[d * stride_ + entry(kk, Y_ + 1)] = static_cast<float>(b0[d] + f * (b1[d] - b0[d]));
        if (!velocity) continue;
        v_[d * stride_ + entry(kk, 0)] = static_cast<float>((a1[d] - a0[d]) * span);
        v_[d * stride_ + entry(kk, Y_ + 1)] = static_cast<float>((b1[d] - b0[d]) * span);
      }
  };
  pads(f0, true);
  const int lo = entry(0, 0), hi = entry(X_, 0);
  const float hf = static_cast<float>(h);
  const float c[4] = {0.5f * hf, 0.5f * hf, hf, hf / 6.0f};
  StageView s;
  s.x0 = p_;
  s.v0 = v_;
  s.acc_x = accp_;
  s.acc_v = accv_;
  s.inv_mass = static_cast<float>(1.0 / k_.mass);
  s.gamma = static_cast<float>(k_.damping);
  const float stage_fraction[4] = {static_cast<float>(f0), static_cast<float>(0.5 * (f0 + f1)),
                                   static_cast<float>(0.5 * (f0 + f1)), static_cast<float>(f1)};
  for (int st = 0; st < 4; ++st) {
    ext_.goal_t = stage_fraction[st];
    compute_forces(st == 0 ? p_ : pt_);
    s.v_in = st == 0 ? v_ : vt_;
    s.x_out = st < 3 ? pt_ : p_;
    s.v_out = st < 3 ? vt_ : v_;
    s.c = c[st];
    kern_->stage(view_, s, st, lo, hi);
    copy_ghost_rows(st < 3 ? pt_ : p_);
  }
  pads(f1, false);
}

void GridRK4::acceleration_nodes(double* out) {
  const int lo = entry(0, 0), hi = entry(X_, 0);
  compute_forces(p_);
  kern_->acceleration(view_, v_, static_cast<float>(1.0 / k_.mass), static_cast<float>(k_.damping), accv_, lo, hi);
  for (int kk = 0; kk < X_; ++kk)
    for (int c = 0; c <= Y_ + 1; ++c) {
      const int e = entry(kk, c), node = node_at(kk, c);
      for (int d = 0; d < 3; ++d) out[3 * node + d] = (c == 0 || c == Y_ + 1) ? 0.0 : accv_[d * stride_ + e];
    }
}

bool GridRK4::healthy(const double* c, double radius) const {
  const float cf[3] = {static_cast<float>(c[0]), static_cast<float>(c[1]), static_cast<float>(c[2])};
  const float r = static_cast<float>(radius);
  return kern_->healthy(p_, v_, stride_, entry(0, 0), entry(X_, 0), cf, r * r);
}

}  // namespace musclerig::muscle
