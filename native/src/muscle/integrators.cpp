#include "musclerig/muscle/integrators.h"

#include <algorithm>
#include <cmath>

#include "musclerig/errors.h"

namespace musclerig::muscle {
namespace {

void set_kinematic(const Dynamics& d, const KinematicPath& p, double frac, double* x) {
  const auto& kin = *d.kinematic;
  for (int i = 0; i < d.n; ++i)
    if (kin[i])
      for (int k = 0; k < 3; ++k) x[3 * i + k] = p.from[3 * i + k] + frac * (p.to[3 * i + k] - p.from[3 * i + k]);
}

}  // namespace

void add_fiber_forces(const Dynamics& d, const double* x, double* f) {
  if (d.fiber_k <= 0) return;
  const double* a = x + 3 * d.axis_from;
  const double* b = x + 3 * d.axis_to;
  const double ux = b[0] - a[0], uy = b[1] - a[1], uz = b[2] - a[2];
  const double len = std::sqrt(ux * ux + uy * uy + uz * uz);
  if (len < 1e-12) return;
  const double u[3] = {ux / len, uy / len, uz / len};
  const auto& kin = *d.kinematic;
  for (int i = 0; i < d.n; ++i) {
    if (kin[i]) continue;
    const double* p = x + 3 * i;
    const double along = (p[0] - a[0]) * u[0] + (p[1] - a[1]) * u[1] + (p[2] - a[2]) * u[2];
    const double c = -d.fiber_k * (along - d.fiber_fraction[i] * len);
    for (int k = 0; k < 3; ++k) f[3 * i + k] += c * u[k];
  }
}

void add_goal_forces(const Dynamics& d, const double* x, double* f) {
  if (!d.goal_k || !d.goal) return;
  const auto& kin = *d.kinematic;
  for (int i = 0; i < d.n; ++i) {
    if (kin[i] || d.goal_k[i] <= 0) continue;
    for (int k = 0; k < 3; ++k) f[3 * i + k] += d.goal_k[i] * (d.goal[3 * i + k] - x[3 * i + k]);
  }
}

void RK4Stepper::init(int n) {
  for (auto* b : {&x0_, &v0_, &xt_, &vt_}) b->assign(3 * n, 0.0);
  for (int s = 0; s < 4; ++s) {
    kx_[s].assign(3 * n, 0.0);
    kv_[s].assign(3 * n, 0.0);
  }
}

void RK4Stepper::acceleration(const Dynamics& d, const double* x, const double* v, double* a) const {
  const int m = 3 * d.n;
  std::fill(a, a + m, 0.0);
  add_forces(*d.elastic, x, a);
  add_forces(*d.angular, x, a);
  add_fiber_forces(d, x, a);
  add_goal_forces(d, x, a);
  const double inv = 1.0 / d.mass;
  for (int i = 0; i < m; ++i) a[i] = (a[i] - d.damping * v[i]) * inv;
  const auto& kin = *d.kinematic;
  for (int i = 0; i < d.n; ++i)
    if (kin[i]) a[3 * i] = a[3 * i + 1] = a[3 * i + 2] = 0.0;
}

void RK4Stepper::step(const Dynamics& d, const KinematicPath& p, double h, double* x, double* v) {
  const int m = 3 * d.n;
  const double fm = 0.5 * (p.f0 + p.f1);
  std::copy(x, x + m, x0_.data());
  std::copy(v, v + m, v0_.data());
  // Stage 1 at the start.
  set_kinematic(d, p, p.f0, x0_.data());
  std::copy(v0_.begin(), v0_.end(), kx_[0].begin());
  acceleration(d, x0_.data(), v0_.data(), kv_[0].data());
  // Stages 2 and 3 at the midpoint, 4 at the end.
  const double c[3] = {0.5 * h, 0.5 * h, h};
  const double frac[3] = {fm, fm, p.f1};
  for (int s = 1; s < 4; ++s) {
    for (int i = 0; i < m; ++i) {
      xt_[i] = x0_[i] + c[s - 1] * kx_[s - 1][i];
      vt_[i] = v0_[i] + c[s - 1] * kv_[s - 1][i];
    }
    set_kinematic(d, p, frac[s - 1], xt_.data());
    std::copy(vt_.begin(), vt_.end(), kx_[s].begin());
    acceleration(d, xt_.data(), vt_.data(), kv_[s].data());
  }
  const double w = h / 6.0;
  for (int i = 0; i < m; ++i) {
    x[i] = x0_[i] + w * (kx_[0][i] + 2 * kx_[1][i] + 2 * kx_[2][i] + kx_[3][i]);
    v[i] = v0_[i] + w * (kv_[0][i] + 2 * kv_[1][i] + 2 * kv_[2][i] + kv_[3][i]);
  }
  // Kinematic nodes end exactly on their path, moving with it.
  set_kinematic(d, p, p.f1, x);
  const auto& kin = *d.kinematic;
  const double span = (p.f1 - p.f0) / h;
  for (int i = 0; i < d.n; ++i)
    if (kin[i])
      for (int k = 0; k < 3; ++k) v[3 * i + k] = (p.to[3 * i + k] - p.from[3 * i + k]) * span;
}

void ImplicitStepper::init(const Dynamics& d, double h, int iterations) {
  const auto& kin = *d.kinematic;
  free_index_.assign(d.n, -1);
  kin_index_.assign(d.n, -1);
  int nf = 0, nk = 0;
  for (int i = 0; i < d.n; ++i) (kin[i] ? kin_index_[i] = nk++ : free_index_[i] = nf++);
  // L = sum k A^T A over all springs (n x n); Q_ff = m/h^2 I + L_ff, coupling = L_fk.
  std::vector<Eigen::Triplet<double>> qf, qk;
  const auto add = [&](int r, int c, double v) {
    if (free_index_[r] < 0) return;
    if (free_index_[c] >= 0) {
      if (free_index_[c] <= free_index_[r]) qf.emplace_back(free_index_[r], free_index_[c], v);
    } else {
      qk.emplace_back(free_index_[r], kin_index_[c], v);
    }
  };
  const SpringSet& e = *d.elastic;
  for (int s = 0; s < e.size(); ++s) {
    const int i = e.i[s], j = e.j[s];
    const double k = e.k[s];
    add(i, i, k), add(j, j, k), add(i, j, -k), add(j, i, -k);
  }
  const AngularSpringSet& a = *d.angular;
  for (int s = 0; s < a.size(); ++s) {
    const int idx[3] = {a.c[s], a.a[s], a.b[s]};
    const double coef[3] = {1.0, -0.5, -0.5};
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) add(idx[r], idx[c], a.k[s] * coef[r] * coef[c]);
  }
  const double mh = d.mass / (h * h);
  for (int i = 0; i < d.n; ++i) {
    const int f = free_index_[i];
    if (f < 0) continue;
    const double goal = d.goal_k ? std::max(d.goal_k[i], 0.0) : 0.0;
    qf.emplace_back(f, f, mh + std::max(d.fiber_k, 0.0) + goal);
  }
  Sparse Q(nf, nf);
  Q.setFromTriplets(qf.begin(), qf.end());
  coupling_.resize(nf, nk);
  coupling_.setFromTriplets(qk.begin(), qk.end());
  solver_.compute(Q);
  if (solver_.info() != Eigen::Success) throw ValidationError("implicit integrator: the system could not be factored");
  rhs_.resize(nf, 3);
  sol_.resize(nf, 3);
  xk_.resize(nk, 3);
  y_.assign(3 * d.n, 0.0);
  xprev_.assign(3 * d.n, 0.0);
  jd_.assign(3 * d.n, 0.0);
  h_ = h;
  iterations_ = iterations;
  ready_ = true;
}

void ImplicitStepper::step(const Dynamics& d, const KinematicPath& p, double h, double* x, double* v) {
  const int m = 3 * d.n;
  const double mh = d.mass / (h * h);
  const double damp = 1.0 / (1.0 + h * d.damping / d.mass);
  std::copy(x, x + m, xprev_.data());
  for (int i = 0; i < m; ++i) {
    v[i] *= damp;
    y_[i] = x[i] + h * v[i];
  }
  set_kinematic(d, p, p.f1, x);
  for (int i = 0; i < d.n; ++i)
    if (kin_index_[i] >= 0)
      for (int k = 0; k < 3; ++k) xk_(kin_index_[i], k) = x[3 * i + k];
  // Initial guess: the inertial prediction for free nodes.
  for (int i = 0; i < d.n; ++i)
    if (free_index_[i] >= 0)
      for (int k = 0; k < 3; ++k) x[3 * i + k] = y_[3 * i + k];
  const SpringSet& e = *d.elastic;
  const AngularSpringSet& a = *d.angular;
  for (int it = 0; it < iterations_; ++it) {
    // Local: each spring's projection onto its rest length, accumulated as J d.
    std::fill(jd_.begin(), jd_.end(), 0.0);
    for (int s = 0; s < e.size(); ++s) {
      const int i = e.i[s], j = e.j[s];
      double dv[3] = {x[3 * i] - x[3 * j], x[3 * i + 1] - x[3 * j + 1], x[3 * i + 2] - x[3 * j + 2]};
      const double len = std::sqrt(dv[0] * dv[0] + dv[1] * dv[1] + dv[2] * dv[2]);
      const double sc = len > 1e-12 ? e.k[s] * e.rest[s] / len : 0.0;
      for (int k = 0; k < 3; ++k) {
        jd_[3 * i + k] += sc * dv[k];
        jd_[3 * j + k] -= sc * dv[k];
      }
    }
    for (int s = 0; s < a.size(); ++s) {
      const int c = a.c[s], l = a.a[s], r = a.b[s];
      double dv[3];
      for (int k = 0; k < 3; ++k) dv[k] = x[3 * c + k] - 0.5 * (x[3 * l + k] + x[3 * r + k]);
      const double len = std::sqrt(dv[0] * dv[0] + dv[1] * dv[1] + dv[2] * dv[2]);
      const double sc = len > 1e-12 ? a.k[s] * a.rest[s] / len : 0.0;
      for (int k = 0; k < 3; ++k) {
        jd_[3 * c + k] += sc * dv[k];
        jd_[3 * l + k] -= 0.5 * sc * dv[k];
        jd_[3 * r + k] -= 0.5 * sc * dv[k];
      }
    }
    // Fibres: each free node's projection onto its target plane across the (known) belly axis.
    if (d.fiber_k > 0) {
      const double* pa = x + 3 * d.axis_from;
      const double* pb = x + 3 * d.axis_to;
      double u[3] = {pb[0] - pa[0], pb[1] - pa[1], pb[2] - pa[2]};
      const double len = std::sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]);
      if (len > 1e-12)
        for (double& c : u) c /= len;
      for (int i = 0; i < d.n; ++i) {
        if (free_index_[i] < 0) continue;
        const double* p = x + 3 * i;
        const double along = (p[0] - pa[0]) * u[0] + (p[1] - pa[1]) * u[1] + (p[2] - pa[2]) * u[2];
        const double off = len > 1e-12 ? along - d.fiber_fraction[i] * len : 0.0;
        for (int k = 0; k < 3; ++k) jd_[3 * i + k] += d.fiber_k * (p[k] - off * u[k]);
      }
    }
    // Goals: zero-length springs to the goal positions.
    if (d.goal_k && d.goal)
      for (int i = 0; i < d.n; ++i)
        if (free_index_[i] >= 0 && d.goal_k[i] > 0)
          for (int k = 0; k < 3; ++k) jd_[3 * i + k] += d.goal_k[i] * d.goal[3 * i + k];
    // Global: Q_ff x_f = m/h^2 y_f + (J d)_f - L_fk x_k.
    for (int i = 0; i < d.n; ++i) {
      const int f = free_index_[i];
      if (f < 0) continue;
      for (int k = 0; k < 3; ++k) rhs_(f, k) = mh * y_[3 * i + k] + jd_[3 * i + k];
    }
    rhs_.noalias() -= coupling_ * xk_;
    sol_ = rhs_;
    solver_.matrixL().solveInPlace(sol_);
    sol_.array().colwise() /= solver_.vectorD().array();
    solver_.matrixU().solveInPlace(sol_);
    for (int i = 0; i < d.n; ++i) {
      const int f = free_index_[i];
      if (f >= 0)
        for (int k = 0; k < 3; ++k) x[3 * i + k] = sol_(f, k);
    }
  }
  const double inv_h = 1.0 / h;
  for (int i = 0; i < m; ++i) v[i] = (x[i] - xprev_[i]) * inv_h;
}

}  // namespace musclerig::muscle
