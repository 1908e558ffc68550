#include "musclerig/muscle/grid_rk4.h"

#include <algorithm>
#include <cmath>

namespace musclerig::muscle {
namespace {

constexpr double kTiny = 1e-24;

// Spring force on the first end of a spring with vector d = x_i - x_j: k (L0/|d| - 1) d.
inline double spring_scale(double dx, double dy, double dz, double k, double rest) {
  double len2 = dx * dx + dy * dy + dz * dz;
  len2 = len2 > kTiny ? len2 : kTiny;  // by value: std::max returns a reference, which blocks vectorization
  return k * (rest / std::sqrt(len2) - 1.0);
}


// ---- stateless kernels (restrict-qualified parameters so the loops vectorize) ----
// Each is also compiled for AVX2 and picked at load time on CPUs that have it; the results are
// the same model, bit-identical from run to run and across thread counts on one machine.
#if defined(__GNUC__) && defined(__x86_64__) && !defined(__clang__)
#define MUSCLERIG_KERNEL __attribute__((target_clones("avx2", "default")))
#else
#define MUSCLERIG_KERNEL
#endif

// f[i] = force on i of the spring i -> i+off: k (L0/|d| - 1) d, d = x_i - x_{i+off}.
MUSCLERIG_KERNEL void pair_forces(const double* __restrict px, const double* __restrict py, const double* __restrict pz, int off,
                 const double* __restrict rest, double k, int lo, int hi, double* __restrict fx,
                 double* __restrict fy, double* __restrict fz) {
  for (int i = lo; i < hi; ++i) {
    const double dx = px[i] - px[i + off], dy = py[i] - py[i + off], dz = pz[i] - pz[i + off];
    const double c = spring_scale(dx, dy, dz, k, rest[i]);
    fx[i] = c * dx;
    fy[i] = c * dy;
    fz[i] = c * dz;
  }
}

// f[i] = force on i of its angular spring to the midpoint of i-off and i+off.
MUSCLERIG_KERNEL void mid_forces(const double* __restrict px, const double* __restrict py, const double* __restrict pz, int off,
                const double* __restrict rest, double k, int lo, int hi, double* __restrict fx,
                double* __restrict fy, double* __restrict fz) {
  for (int i = lo; i < hi; ++i) {
    const double dx = px[i] - 0.5 * (px[i - off] + px[i + off]);
    const double dy = py[i] - 0.5 * (py[i - off] + py[i + off]);
    const double dz = pz[i] - 0.5 * (pz[i - off] + pz[i + off]);
    const double c = spring_scale(dx, dy, dz, k, rest[i]);
    fx[i] = c * dx;
    fy[i] = c * dy;
    fz[i] = c * dz;
  }
}

// a[i] += f[i] - f[i-off]: each entry's own spring and the reaction of the one arriving at it.
MUSCLERIG_KERNEL void accumulate_pairs(const double* __restrict fx, const double* __restrict fy, const double* __restrict fz, int off,
                      int lo, int hi, double* __restrict ax, double* __restrict ay, double* __restrict az) {
  for (int i = lo; i < hi; ++i) {
    ax[i] += fx[i] - fx[i - off];
    ay[i] += fy[i] - fy[i - off];
    az[i] += fz[i] - fz[i - off];
  }
}

// a[i] += f[i] - (f[i-off] + f[i+off]) / 2: the angular spring's reactions split onto its ends.
MUSCLERIG_KERNEL void accumulate_mids(const double* __restrict fx, const double* __restrict fy, const double* __restrict fz, int off,
                     int lo, int hi, double* __restrict ax, double* __restrict ay, double* __restrict az) {
  for (int i = lo; i < hi; ++i) {
    ax[i] += fx[i] - 0.5 * (fx[i - off] + fx[i + off]);
    ay[i] += fy[i] - 0.5 * (fy[i - off] + fy[i + off]);
    az[i] += fz[i] - 0.5 * (fz[i - off] + fz[i + off]);
  }
}

MUSCLERIG_KERNEL void fiber_forces(const double* __restrict px, const double* __restrict py, const double* __restrict pz, int e0,
                  int e1, const double* __restrict frac, double k, int lo, int hi, double* __restrict ax,
                  double* __restrict ay, double* __restrict az) {
  const double ux = px[e1] - px[e0], uy = py[e1] - py[e0], uz = pz[e1] - pz[e0];
  const double len = std::sqrt(ux * ux + uy * uy + uz * uz);
  if (!(len > 1e-12)) return;
  const double nx = ux / len, ny = uy / len, nz = uz / len;
  const double x0 = px[e0], y0 = py[e0], z0 = pz[e0];
  for (int i = lo; i < hi; ++i) {
    const double along = (px[i] - x0) * nx + (py[i] - y0) * ny + (pz[i] - z0) * nz;
    const double c = -k * (along - frac[i] * len);
    ax[i] += c * nx;
    ay[i] += c * ny;
    az[i] += c * nz;
  }
}

MUSCLERIG_KERNEL void goal_forces(const double* __restrict px, const double* __restrict py, const double* __restrict pz,
                                   const double* __restrict k, const double* __restrict gx, const double* __restrict gy,
                                   const double* __restrict gz, int n, double* __restrict ax, double* __restrict ay,
                                   double* __restrict az) {
  for (int i = 0; i < n; ++i) {
    ax[i] += k[i] * (gx[i] - px[i]);
    ay[i] += k[i] * (gy[i] - py[i]);
    az[i] += k[i] * (gz[i] - pz[i]);
  }
}

MUSCLERIG_KERNEL void damp(double* __restrict a, const double* __restrict v, double inv_mass, double gamma, int n) {
  for (int i = 0; i < n; ++i) a[i] = (a[i] - gamma * v[i]) * inv_mass;
}

MUSCLERIG_KERNEL void rk4_stage(const double* __restrict p0, const double* __restrict v0, const double* __restrict kp,
               const double* __restrict kv, double c, int n, double* __restrict pt, double* __restrict vt) {
  for (int i = 0; i < n; ++i) {
    pt[i] = p0[i] + c * kp[i];
    vt[i] = v0[i] + c * kv[i];
  }
}

MUSCLERIG_KERNEL void rk4_combine(const double* __restrict x0, const double* __restrict k0, const double* __restrict k1,
                 const double* __restrict k2, const double* __restrict k3, double w, int n, double* __restrict out) {
  for (int i = 0; i < n; ++i) out[i] = x0[i] + w * (k0[i] + 2 * k1[i] + 2 * k2[i] + k3[i]);
}

}  // namespace

void GridRK4::init(int slices, int points, const GridSpringConstants& k, const double* rest) {
  X_ = points;
  Y_ = slices;
  S_ = points + 2;
  N_ = slices * S_ + 2;
  E0_ = slices * S_;
  E1_ = E0_ + 1;
  k_ = k;
  for (auto* a : {&rh_, &rv_, &rah_, &rav_, &frac_}) a->assign(N_, 0.0);
  re0_.assign(X_, 0.0);
  re1_.assign(X_, 0.0);
  for (auto* a : {&p_, &v_, &p0_, &v0_, &pt_, &vt_}) a->assign(3 * N_, 0.0);
  for (auto* a : {&fh_, &fv_, &fah_, &fav_}) a->assign(3 * (N_ + 2 * S_), 0.0);
  zero_nodes_.assign(3 * (2 + X_ * Y_), 0.0);
  for (int s = 0; s < 4; ++s) {
    kp_[s].assign(3 * N_, 0.0);
    kv_[s].assign(3 * N_, 0.0);
  }
  set_rest(rest);
}

void GridRK4::set_constants(const GridSpringConstants& k) { k_ = k; }

void GridRK4::set_goals(const double* stiffness, const double* goals) {
  goal_k_.assign(N_, 0.0);
  goal_.assign(3 * N_, 0.0);
  const int last = 1 + X_ * Y_;
  const auto entry = [&](int node) {
    if (node == 0) return E0_;
    if (node == last) return E1_;
    return ent((node - 1) / X_, (node - 1) % X_);
  };
  bool any = false;
  for (int node = 0; node <= last; ++node) {
    const int e = entry(node);
    goal_k_[e] = stiffness[node];
    any = any || stiffness[node] > 0;
    for (int c = 0; c < 3; ++c) goal_[c * N_ + e] = goals[3 * node + c];
  }
  has_goals_ = any;
}

void GridRK4::ghosts(double* p) const {
  for (int c = 0; c < 3; ++c) {
    double* q = p + c * N_;
    for (int s = 0; s < Y_; ++s) {
      q[s * S_] = q[s * S_ + X_];
      q[s * S_ + X_ + 1] = q[s * S_ + 1];
    }
  }
}

void GridRK4::load(const double* x, const double* v) {
  const int last = 1 + X_ * Y_;
  for (int c = 0; c < 3; ++c) {
    p_[c * N_ + E0_] = x[c];
    p_[c * N_ + E1_] = x[3 * last + c];
    v_[c * N_ + E0_] = v[c];
    v_[c * N_ + E1_] = v[3 * last + c];
    for (int s = 0; s < Y_; ++s)
      for (int k = 0; k < X_; ++k) {
        const int node = 1 + s * X_ + k;
        p_[c * N_ + ent(s, k)] = x[3 * node + c];
        v_[c * N_ + ent(s, k)] = v[3 * node + c];
      }
  }
  ghosts(p_.data());
  ghosts(v_.data());
}

void GridRK4::store(double* x, double* v) const {
  const int last = 1 + X_ * Y_;
  for (int c = 0; c < 3; ++c) {
    x[c] = p_[c * N_ + E0_];
    x[3 * last + c] = p_[c * N_ + E1_];
    v[c] = v_[c * N_ + E0_];
    v[3 * last + c] = v_[c * N_ + E1_];
    for (int s = 0; s < Y_; ++s)
      for (int k = 0; k < X_; ++k) {
        const int node = 1 + s * X_ + k;
        x[3 * node + c] = p_[c * N_ + ent(s, k)];
        v[3 * node + c] = v_[c * N_ + ent(s, k)];
      }
  }
}

void GridRK4::set_rest(const double* rest) {
  load(rest, zero_nodes_.data());  // no allocation: activation may change every frame
  const double* x = p_.data();
  const double* y = x + N_;
  const double* z = y + N_;
  const auto dist = [&](int i, int j) { return std::sqrt(std::pow(x[i] - x[j], 2) + std::pow(y[i] - y[j], 2) + std::pow(z[i] - z[j], 2)); };
  const auto mid_dist = [&](int c, int a, int b) {
    return std::sqrt(std::pow(x[c] - 0.5 * (x[a] + x[b]), 2) + std::pow(y[c] - 0.5 * (y[a] + y[b]), 2) +
                     std::pow(z[c] - 0.5 * (z[a] + z[b]), 2));
  };
  std::fill(rh_.begin(), rh_.end(), 0.0);
  std::fill(rv_.begin(), rv_.end(), 0.0);
  std::fill(rah_.begin(), rah_.end(), 0.0);
  std::fill(rav_.begin(), rav_.end(), 0.0);
  const double ux = x[E1_] - x[E0_], uy = y[E1_] - y[E0_], uz = z[E1_] - z[E0_];
  const double len = std::max(std::sqrt(ux * ux + uy * uy + uz * uz), 1e-12);
  for (int s = 0; s < Y_; ++s)
    for (int k = 0; k < X_; ++k) {
      const int i = ent(s, k);
      rh_[i] = dist(i, i + 1);
      if (s + 1 < Y_) rv_[i] = dist(i, i + S_);
      rah_[i] = mid_dist(i, i - 1, i + 1);
      rav_[i] = mid_dist(i, s == 0 ? E0_ : i - S_, s == Y_ - 1 ? E1_ : i + S_);
      frac_[i] = ((x[i] - x[E0_]) * ux + (y[i] - y[E0_]) * uy + (z[i] - z[E0_]) * uz) / (len * len);
    }
  for (int k = 0; k < X_; ++k) {
    re0_[k] = dist(ent(0, k), E0_);
    re1_[k] = dist(ent(Y_ - 1, k), E1_);
  }
}

void GridRK4::accel(const double* p_in, const double* v, double* a) {
  double* p = const_cast<double*>(p_in);  // ghost entries are refreshed in place
  ghosts(p);
  const int N = N_, S = S_, X = X_, Y = Y_, lo = 1, hi = Y * S - 1;
  const double* px = p;
  const double* py = p + N;
  const double* pz = p + 2 * N;
  double* ax = a;
  double* ay = a + N;
  double* az = a + 2 * N;
  std::fill(a, a + 3 * N, 0.0);
  // Family scratch: [3][N + 2S], entry i at offset S, zero one slice beyond each end.
  const int M = N + 2 * S;
  const auto fam = [&](std::vector<double>& f, int c) { return f.data() + c * M + S; };

  if (k_.elastic_h > 0) {
    pair_forces(px, py, pz, 1, rh_.data(), k_.elastic_h, lo, hi, fam(fh_, 0), fam(fh_, 1), fam(fh_, 2));
    for (int c = 0; c < 3; ++c) {
      double* f = fam(fh_, c);
      for (int s2 = 0; s2 < Y; ++s2) f[s2 * S] = f[s2 * S + X];  // the spring into entry 1 leaves entry `points`
    }
    accumulate_pairs(fam(fh_, 0), fam(fh_, 1), fam(fh_, 2), 1, lo, hi, ax, ay, az);
  }
  if (k_.elastic_v > 0) {
    for (double& x : fv_) x = 0.0;
    pair_forces(px, py, pz, S, rv_.data(), k_.elastic_v, lo, (Y - 1) * S, fam(fv_, 0), fam(fv_, 1), fam(fv_, 2));
    accumulate_pairs(fam(fv_, 0), fam(fv_, 1), fam(fv_, 2), S, lo, hi, ax, ay, az);
    for (int k = 0; k < X; ++k) {  // the two extremities' springs
      const int i0 = 1 + k, i1 = (Y - 1) * S + 1 + k;
      const double dx0 = px[i0] - px[E0_], dy0 = py[i0] - py[E0_], dz0 = pz[i0] - pz[E0_];
      const double c0 = spring_scale(dx0, dy0, dz0, k_.elastic_v, re0_[k]);
      ax[i0] += c0 * dx0;
      ay[i0] += c0 * dy0;
      az[i0] += c0 * dz0;
      const double dx1 = px[i1] - px[E1_], dy1 = py[i1] - py[E1_], dz1 = pz[i1] - pz[E1_];
      const double c1 = spring_scale(dx1, dy1, dz1, k_.elastic_v, re1_[k]);
      ax[i1] += c1 * dx1;
      ay[i1] += c1 * dy1;
      az[i1] += c1 * dz1;
    }
  }
  if (k_.curvature_h > 0) {
    mid_forces(px, py, pz, 1, rah_.data(), k_.curvature_h, lo, hi, fam(fah_, 0), fam(fah_, 1), fam(fah_, 2));
    for (int c = 0; c < 3; ++c) {
      double* f = fam(fah_, c);
      for (int s2 = 0; s2 < Y; ++s2) {
        f[s2 * S] = f[s2 * S + X];
        f[s2 * S + X + 1] = f[s2 * S + 1];
      }
    }
    accumulate_mids(fam(fah_, 0), fam(fah_, 1), fam(fah_, 2), 1, lo, hi, ax, ay, az);
  }
  if (k_.curvature_v > 0) {
    for (double& x : fav_) x = 0.0;
    if (Y > 2) mid_forces(px, py, pz, S, rav_.data(), k_.curvature_v, S + 1, (Y - 1) * S, fam(fav_, 0), fam(fav_, 1),
                          fam(fav_, 2));
    double* fx = fam(fav_, 0);
    double* fy = fam(fav_, 1);
    double* fz = fam(fav_, 2);
    for (int s2 : {0, Y - 1}) {  // the end slices lean on the extremities
      for (int k = 0; k < X; ++k) {
        const int i = ent(s2, k);
        const int below = s2 == 0 ? E0_ : i - S, above = s2 == Y - 1 ? E1_ : i + S;
        const double dx = px[i] - 0.5 * (px[below] + px[above]);
        const double dy = py[i] - 0.5 * (py[below] + py[above]);
        const double dz = pz[i] - 0.5 * (pz[below] + pz[above]);
        const double c = spring_scale(dx, dy, dz, k_.curvature_v, rav_[i]);
        fx[i] = c * dx;
        fy[i] = c * dy;
        fz[i] = c * dz;
      }
    }
    for (int c = 0; c < 3; ++c) {  // ghosts carry no vertical springs
      double* f = fam(fav_, c);
      for (int s2 = 0; s2 < Y; ++s2) f[s2 * S] = f[s2 * S + X + 1] = 0.0;
    }
    accumulate_mids(fx, fy, fz, S, lo, hi, ax, ay, az);
  }
  if (k_.fiber > 0) fiber_forces(px, py, pz, E0_, E1_, frac_.data(), k_.fiber, lo, hi, ax, ay, az);
  if (has_goals_)
    goal_forces(px, py, pz, goal_k_.data(), goal_.data(), goal_.data() + N, goal_.data() + 2 * N, N, ax, ay, az);
  damp(a, v, 1.0 / k_.mass, k_.damping, 3 * N);
  for (int c = 0; c < 3; ++c) {
    double* q = a + c * N;
    q[E0_] = q[E1_] = 0.0;
    for (int s2 = 0; s2 < Y; ++s2) q[s2 * S] = q[s2 * S + X + 1] = 0.0;
  }
}

void GridRK4::step(double h, const double* a0, const double* b0, const double* a1, const double* b1, double f0,
                   double f1) {
  const int M = 3 * N_;
  const auto prescribe = [&](double* p, double f) {
    for (int c = 0; c < 3; ++c) {
      p[c * N_ + E0_] = a0[c] + f * (a1[c] - a0[c]);
      p[c * N_ + E1_] = b0[c] + f * (b1[c] - b0[c]);
    }
  };
  std::copy(p_.begin(), p_.end(), p0_.begin());
  std::copy(v_.begin(), v_.end(), v0_.begin());
  prescribe(p0_.data(), f0);
  std::copy(v0_.begin(), v0_.end(), kp_[0].begin());
  accel(p0_.data(), v0_.data(), kv_[0].data());
  const double fm = 0.5 * (f0 + f1);
  const double c[3] = {0.5 * h, 0.5 * h, h};
  const double frac[3] = {fm, fm, f1};
  for (int s = 1; s < 4; ++s) {
    rk4_stage(p0_.data(), v0_.data(), kp_[s - 1].data(), kv_[s - 1].data(), c[s - 1], M, pt_.data(), vt_.data());
    prescribe(pt_.data(), frac[s - 1]);
    std::copy(vt_.begin(), vt_.end(), kp_[s].begin());
    accel(pt_.data(), vt_.data(), kv_[s].data());
  }
  const double w = h / 6.0;
  rk4_combine(p0_.data(), kp_[0].data(), kp_[1].data(), kp_[2].data(), kp_[3].data(), w, M, p_.data());
  rk4_combine(v0_.data(), kv_[0].data(), kv_[1].data(), kv_[2].data(), kv_[3].data(), w, M, v_.data());
  prescribe(p_.data(), f1);
  const double span = (f1 - f0) / h;
  for (int cc = 0; cc < 3; ++cc) {
    v_[cc * N_ + E0_] = (a1[cc] - a0[cc]) * span;
    v_[cc * N_ + E1_] = (b1[cc] - b0[cc]) * span;
  }
  ghosts(p_.data());
  ghosts(v_.data());
}

void GridRK4::acceleration_nodes(double* out) {
  std::vector<double> a(3 * N_);
  accel(p_.data(), v_.data(), a.data());
  const int last = 1 + X_ * Y_;
  for (int c = 0; c < 3; ++c) {
    out[c] = a[c * N_ + E0_];
    out[3 * last + c] = a[c * N_ + E1_];
    for (int s = 0; s < Y_; ++s)
      for (int k = 0; k < X_; ++k) out[3 * (1 + s * X_ + k) + c] = a[c * N_ + ent(s, k)];
  }
}

bool GridRK4::healthy(const double* c, double radius) const {
  const double r2 = radius * radius;
  for (int i = 0; i < N_; ++i) {
    const double x = p_[i], y = p_[N_ + i], z = p_[2 * N_ + i];
    if (!std::isfinite(x) || !std::isfinite(y) || !std::isfinite(z)) return false;
    if (!std::isfinite(v_[i]) || !std::isfinite(v_[N_ + i]) || !std::isfinite(v_[2 * N_ + i])) return false;
    const double dx = x - c[0], dy = y - c[1], dz = z - c[2];
    if (dx * dx + dy * dy + dz * dz > r2) return false;
  }
  return true;
}

}  // namespace musclerig::muscle
