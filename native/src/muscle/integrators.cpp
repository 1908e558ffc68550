#include "musclerig/muscle/integrators.h"

#include <algorithm>
#include <atomic>
#include <cmath>

#include "musclerig/core/errors.h"

namespace musclerig::muscle {
namespace {

// Factorizations are numbered across all solvers (FactoredSystem::generation).
long long next_generation() {
  static std::atomic<long long> counter{0};
  return ++counter;
}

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

void add_external_forces(const Dynamics& d, double* f) {
  if (!d.external) return;
  for (int i = 0; i < 3 * d.n; ++i) f[i] += d.external[i];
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
  add_external_forces(d, a);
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

namespace {

// The projective-dynamics system of d: L = sum k A^T A over all springs (n x n), split into the
// free rows: Q = L_ff + diag(diagonal + goal + fibre stiffness), coupling = L_fk.
void build_system(const Dynamics& d, double diagonal, std::vector<int>& free_index, std::vector<int>& kin_index,
                  Eigen::SparseMatrix<double>& Q, Eigen::SparseMatrix<double>& coupling) {
  const auto& kin = *d.kinematic;
  free_index.assign(d.n, -1);
  kin_index.assign(d.n, -1);
  int nf = 0, nk = 0;
  for (int i = 0; i < d.n; ++i) (kin[i] ? kin_index[i] = nk++ : free_index[i] = nf++);
  std::vector<Eigen::Triplet<double>> qf, qk;
  const auto add = [&](int r, int c, double v) {
    if (free_index[r] < 0) return;
    if (free_index[c] >= 0) {
      if (free_index[c] <= free_index[r]) qf.emplace_back(free_index[r], free_index[c], v);
    } else {
      qk.emplace_back(free_index[r], kin_index[c], v);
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
  for (int i = 0; i < d.n; ++i) {
    const int f = free_index[i];
    if (f < 0) continue;
    const double goal = d.goal_k ? std::max(d.goal_k[i], 0.0) : 0.0;
    qf.emplace_back(f, f, diagonal + std::max(d.fiber_k, 0.0) + goal);
  }
  Q.resize(nf, nf);
  Q.setFromTriplets(qf.begin(), qf.end());
  coupling.resize(nf, nk);
  coupling.setFromTriplets(qk.begin(), qk.end());
}

// The local step: each spring's projection onto its rest length, the fibres' onto their target
// planes across the (known) belly axis and the goals, accumulated as J d [n*3].
void project_springs(const Dynamics& d, const std::vector<int>& free_index, const double* x, std::vector<double>& jd) {
  std::fill(jd.begin(), jd.end(), 0.0);
  const SpringSet& e = *d.elastic;
  for (int s = 0; s < e.size(); ++s) {
    const int i = e.i[s], j = e.j[s];
    const double dv[3] = {x[3 * i] - x[3 * j], x[3 * i + 1] - x[3 * j + 1], x[3 * i + 2] - x[3 * j + 2]};
    const double len = std::sqrt(dv[0] * dv[0] + dv[1] * dv[1] + dv[2] * dv[2]);
    const double sc = len > 1e-12 ? e.k[s] * e.rest[s] / len : 0.0;
    for (int k = 0; k < 3; ++k) {
      jd[3 * i + k] += sc * dv[k];
      jd[3 * j + k] -= sc * dv[k];
    }
  }
  const AngularSpringSet& a = *d.angular;
  for (int s = 0; s < a.size(); ++s) {
    const int c = a.c[s], l = a.a[s], r = a.b[s];
    double dv[3];
    for (int k = 0; k < 3; ++k) dv[k] = x[3 * c + k] - 0.5 * (x[3 * l + k] + x[3 * r + k]);
    const double len = std::sqrt(dv[0] * dv[0] + dv[1] * dv[1] + dv[2] * dv[2]);
    const double sc = len > 1e-12 ? a.k[s] * a.rest[s] / len : 0.0;
    for (int k = 0; k < 3; ++k) {
      jd[3 * c + k] += sc * dv[k];
      jd[3 * l + k] -= 0.5 * sc * dv[k];
      jd[3 * r + k] -= 0.5 * sc * dv[k];
    }
  }
  if (d.fiber_k > 0) {
    const double* pa = x + 3 * d.axis_from;
    const double* pb = x + 3 * d.axis_to;
    double u[3] = {pb[0] - pa[0], pb[1] - pa[1], pb[2] - pa[2]};
    const double len = std::sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]);
    if (len > 1e-12)
      for (double& c : u) c /= len;
    for (int i = 0; i < d.n; ++i) {
      if (free_index[i] < 0) continue;
      const double* p = x + 3 * i;
      const double along = (p[0] - pa[0]) * u[0] + (p[1] - pa[1]) * u[1] + (p[2] - pa[2]) * u[2];
      const double off = len > 1e-12 ? along - d.fiber_fraction[i] * len : 0.0;
      for (int k = 0; k < 3; ++k) jd[3 * i + k] += d.fiber_k * (p[k] - off * u[k]);
    }
  }
  if (d.goal_k && d.goal)
    for (int i = 0; i < d.n; ++i)
      if (free_index[i] >= 0 && d.goal_k[i] > 0)
        for (int k = 0; k < 3; ++k) jd[3 * i + k] += d.goal_k[i] * d.goal[3 * i + k];
}

// The global step: Q x_f = rhs (rhs already holds the inertial and projection terms).
template <typename Solver, typename M>
void solve_global(const Solver& solver, const Eigen::SparseMatrix<double>& coupling, const M& xk, M& rhs, M& sol) {
  rhs.noalias() -= coupling * xk;
  sol = solver.solve(rhs);
}

}  // namespace

void ImplicitStepper::init(const Dynamics& d, double h, int iterations) {
  Sparse Q;
  build_system(d, d.mass / (h * h), free_index_, kin_index_, Q, coupling_);
  solver_.compute(Q);
  if (solver_.info() != Eigen::Success) throw ValidationError("implicit integrator: the system could not be factored");
  rhs_.resize(Q.rows(), 3);
  sol_.resize(Q.rows(), 3);
  xk_.resize(coupling_.cols(), 3);
  y_.assign(3 * d.n, 0.0);
  xprev_.assign(3 * d.n, 0.0);
  jd_.assign(3 * d.n, 0.0);
  unit_ = Eigen::VectorXd::Zero(Q.rows());
  column_ = Eigen::VectorXd::Zero(Q.rows());
  generation_ = next_generation();
  h_ = h;
  iterations_ = iterations;
  ready_ = true;
}

void ImplicitStepper::inverse_column(int row, double* out) {
  unit_[row] = 1.0;
  column_ = solver_.solve(unit_);
  unit_[row] = 0.0;
  std::copy(column_.data(), column_.data() + column_.size(), out);
}

void ImplicitStepper::step(const Dynamics& d, const KinematicPath& p, double h, double* x, double* v,
                           GlobalConstraint* constraint) {
  const int m = 3 * d.n;
  const double mh = d.mass / (h * h);
  const double damp = 1.0 / (1.0 + h * d.damping / d.mass);
  std::copy(x, x + m, xprev_.data());
  for (int i = 0; i < m; ++i) {
    v[i] *= damp;
    y_[i] = x[i] + h * v[i] + (d.external ? h * h * d.external[i] / d.mass : 0.0);
  }
  set_kinematic(d, p, p.f1, x);
  for (int i = 0; i < d.n; ++i)
    if (kin_index_[i] >= 0)
      for (int k = 0; k < 3; ++k) xk_(kin_index_[i], k) = x[3 * i + k];
  // Initial guess: the inertial prediction for free nodes.
  for (int i = 0; i < d.n; ++i)
    if (free_index_[i] >= 0)
      for (int k = 0; k < 3; ++k) x[3 * i + k] = y_[3 * i + k];
  for (int it = 0; it < iterations_; ++it) {
    project_springs(d, free_index_, x, jd_);
    for (int i = 0; i < d.n; ++i) {
      const int f = free_index_[i];
      if (f < 0) continue;
      for (int k = 0; k < 3; ++k) rhs_(f, k) = mh * y_[3 * i + k] + jd_[3 * i + k];
    }
    solve_global(solver_, coupling_, xk_, rhs_, sol_);
    if (constraint) constraint->global_step(*this, x, sol_);
    for (int i = 0; i < d.n; ++i) {
      const int f = free_index_[i];
      if (f >= 0)
        for (int k = 0; k < 3; ++k) x[3 * i + k] = sol_(f, k);
    }
  }
  const double inv_h = 1.0 / h;
  for (int i = 0; i < m; ++i) v[i] = (x[i] - xprev_[i]) * inv_h;
}

void StaticSolver::init(const Dynamics& d) {
  Sparse Q;
  build_system(d, 0.0, free_index_, kin_index_, Q, coupling_);
  solver_.compute(Q);
  bool ok = solver_.info() == Eigen::Success;
  // A singular system factors with zero pivots: reject it (some node is held by nothing).
  if (ok) {
    const auto D = solver_.vectorD();
    const double scale = D.cwiseAbs().maxCoeff();
    ok = D.minCoeff() > 1e-10 * std::max(scale, 1e-300);
  }
  if (!ok)
    throw ValidationError("quasi-static solver: nothing holds the muscle's nodes in place; give it a shape "
                          "stiffness or vertical elasticity above 0");
  rhs_.resize(Q.rows(), 3);
  sol_.resize(Q.rows(), 3);
  xk_.resize(coupling_.cols(), 3);
  jd_.assign(3 * d.n, 0.0);
  unit_ = Eigen::VectorXd::Zero(Q.rows());
  column_ = Eigen::VectorXd::Zero(Q.rows());
  generation_ = next_generation();
  ready_ = true;
}

void StaticSolver::inverse_column(int row, double* out) {
  unit_[row] = 1.0;
  column_ = solver_.solve(unit_);
  unit_[row] = 0.0;
  std::copy(column_.data(), column_.data() + column_.size(), out);
}

int StaticSolver::solve(const Dynamics& d, double* x, double tolerance, int max_iterations,
                        GlobalConstraint* constraint) {
  for (int i = 0; i < d.n; ++i)
    if (kin_index_[i] >= 0)
      for (int k = 0; k < 3; ++k) xk_(kin_index_[i], k) = x[3 * i + k];
  const double tol2 = tolerance * tolerance;
  int it = 0;
  while (it < max_iterations) {
    ++it;
    project_springs(d, free_index_, x, jd_);
    for (int i = 0; i < d.n; ++i) {
      const int f = free_index_[i];
      if (f < 0) continue;
      for (int k = 0; k < 3; ++k) rhs_(f, k) = jd_[3 * i + k] + (d.external ? d.external[3 * i + k] : 0.0);
    }
    solve_global(solver_, coupling_, xk_, rhs_, sol_);
    if (constraint) constraint->global_step(*this, x, sol_);
    double moved2 = 0.0;
    for (int i = 0; i < d.n; ++i) {
      const int f = free_index_[i];
      if (f < 0) continue;
      double m2 = 0.0;
      for (int k = 0; k < 3; ++k) {
        const double dk = sol_(f, k) - x[3 * i + k];
        m2 += dk * dk;
        x[3 * i + k] = sol_(f, k);
      }
      moved2 = std::max(moved2, m2);
    }
    if (moved2 <= tol2) break;
  }
  return it;
}

}  // namespace musclerig::muscle
