#include "musclerig/muscle/contact.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <utility>

#include <Eigen/Cholesky>
#include <Eigen/Geometry>
#include <Eigen/LU>

#include "musclerig/core/errors.h"
#include "musclerig/mesh/volume.h"

namespace musclerig::muscle {

using Eigen::Matrix3d;
using Eigen::Vector3d;

namespace {

// At most this many nodes are constrained in one global step (their Q^-1 columns are cached).
constexpr int kMaxColumns = 256;
// Active-set passes per global step.
constexpr int kMaxPasses = 16;

Vector3d node(const double* x, int i) { return {x[3 * i], x[3 * i + 1], x[3 * i + 2]}; }

void put(double* x, int i, const Vector3d& p) {
  x[3 * i] = p[0];
  x[3 * i + 1] = p[1];
  x[3 * i + 2] = p[2];
}

}  // namespace

RigidCollider::RigidCollider(const double* V, int nv, const int* F, int nf, std::string name) : name_(std::move(name)) {
  // Inside/outside is the sign of the closest feature's pseudonormal: exact for a closed,
  // consistently oriented surface. A mesh with defects (boundary or non-manifold edges, faces that
  // disagree) is still taken, oriented as far as its manifold edges allow and each piece turned
  // outward, with warning() naming the defects: the sign stays right wherever the surface is locally
  // fine. Empty or non-finite meshes, bad indices and meshes with no volume are refused.
  const std::string who = "collider '" + name_ + "'";
  if (nv < 3 || nf < 1) throw ValidationError(who + ": no triangles");
  for (int i = 0; i < 3 * nv; ++i)
    if (!std::isfinite(V[i])) throw ValidationError(who + ": has non-finite vertex coordinates");
  for (int f = 0; f < nf; ++f)
    for (int k = 0; k < 3; ++k)
      if (F[3 * f + k] < 0 || F[3 * f + k] >= nv)
        throw ValidationError(who + ": face " + std::to_string(f) + " uses vertex " + std::to_string(F[3 * f + k]) +
                              " of " + std::to_string(nv));
  Vector3d lo = Vector3d::Constant(std::numeric_limits<double>::infinity()), hi = -lo;
  for (int i = 0; i < nv; ++i) lo = lo.cwiseMin(node(V, i)), hi = hi.cwiseMax(node(V, i));
  const double scale = (hi - lo).norm();
  // Faces of zero area carry no surface: dropped (counted).
  std::vector<int> faces;
  faces.reserve(3 * static_cast<size_t>(nf));
  int degenerate = 0;
  for (int f = 0; f < nf; ++f) {
    const int* t = F + 3 * f;
    const Vector3d a = node(V, t[0]), b = node(V, t[1]), c = node(V, t[2]);
    if (t[0] == t[1] || t[1] == t[2] || t[2] == t[0] || (b - a).cross(c - a).norm() <= 1e-12 * scale * scale) {
      ++degenerate;
      continue;
    }
    faces.insert(faces.end(), t, t + 3);
  }
  const int m = static_cast<int>(faces.size() / 3);
  if (nv < 4 || m < 4)
    throw ValidationError(who + ": too small to enclose a volume (" + std::to_string(nv) + " vertices, " +
                          std::to_string(m) + " faces)");
  // Half-edges sorted by their undirected edge: boundary (1 face), non-manifold (> 2), and the
  // orientation links across manifold edges (2 faces: consistent when they run it opposite ways).
  struct Half {
    long long key;
    int face;
    bool forward;  // runs the edge from its lower vertex to the higher
  };
  std::vector<Half> half(3 * static_cast<size_t>(m));
  for (int f = 0; f < m; ++f)
    for (int j = 0; j < 3; ++j) {
      const long long u = faces[3 * f + j], w = faces[3 * f + (j + 1) % 3];
      half[3 * f + j] = {std::min(u, w) * nv + std::max(u, w), f, u < w};
    }
  std::sort(half.begin(), half.end(), [](const Half& p, const Half& q) {
    return p.key < q.key || (p.key == q.key && p.face < q.face);
  });
  int boundary = 0, nonmanifold = 0;
  bool consistent = true;
  std::vector<std::vector<std::pair<int, bool>>> adj(m);  // neighbour face, same direction on the edge
  for (size_t a = 0; a < half.size();) {
    size_t b = a;
    while (b < half.size() && half[b].key == half[a].key) ++b;
    const size_t count = b - a;
    if (count == 1) ++boundary;
    if (count > 2) ++nonmanifold;
    if (count == 2) {
      const bool same = half[a].forward == half[a + 1].forward;
      if (same) consistent = false;
      adj[half[a].face].push_back({half[a + 1].face, same});
      adj[half[a + 1].face].push_back({half[a].face, same});
    } else {
      for (size_t e = a; e + 1 < b; ++e)
        if (half[e].forward == half[e + 1].forward) consistent = false;
    }
    a = b;
  }
  const auto signed_volume = [&](const std::vector<int>& fs, const Vector3d& o) {
    double v = 0.0;
    for (size_t f = 0; f + 2 < fs.size(); f += 3)
      v += (node(V, fs[f]) - o).dot((node(V, fs[f + 1]) - o).cross(node(V, fs[f + 2]) - o));
    return v / 6.0;
  };
  const double tiny = 1e-9 * scale * scale * scale;
  if (boundary == 0 && nonmanifold == 0 && consistent) {
    // Closed and manifold: turned outward as a whole (a shell inside a shell stays a cavity).
    double vol = signed_volume(faces, Vector3d::Zero());
    if (vol < 0) {
      for (int f = 0; f < m; ++f) std::swap(faces[3 * f + 1], faces[3 * f + 2]);
      vol = -vol;
    }
    if (!(vol > tiny)) throw ValidationError(who + ": encloses no volume");
  } else {
    // Orient across manifold edges, piece by piece (breadth first); each piece then outward by its
    // signed volume about its own centroid (an open piece's volume depends on that point; the
    // centroid is the fair choice for a bone with a small hole).
    std::vector<int> piece(m, -1);
    std::vector<unsigned char> flip(m, 0);
    int conflicts = 0, pieces = 0;
    double total = 0.0;
    std::vector<int> queue, members, fs;
    for (int seed = 0; seed < m; ++seed) {
      if (piece[seed] >= 0) continue;
      queue.assign(1, seed);
      members.clear();
      piece[seed] = pieces;
      for (size_t q = 0; q < queue.size(); ++q) {
        const int f = queue[q];
        members.push_back(f);
        for (const auto& [g, same] : adj[f]) {
          const unsigned char want = flip[f] ^ static_cast<unsigned char>(same);
          if (piece[g] < 0) {
            piece[g] = pieces;
            flip[g] = want;
            queue.push_back(g);
          } else if (flip[g] != want) {
            ++conflicts;
          }
        }
      }
      fs.clear();
      Vector3d o = Vector3d::Zero();
      for (int f : members) {
        const int* t = &faces[3 * f];
        if (flip[f]) fs.insert(fs.end(), {t[0], t[2], t[1]});
        else fs.insert(fs.end(), {t[0], t[1], t[2]});
        o += (node(V, t[0]) + node(V, t[1]) + node(V, t[2])) / 3.0;
      }
      o /= static_cast<double>(members.size());
      const double vol = signed_volume(fs, o);
      if (vol < 0)
        for (int f : members) flip[f] ^= 1;
      total += std::abs(vol);
      ++pieces;
    }
    for (int f = 0; f < m; ++f)
      if (flip[f]) std::swap(faces[3 * f + 1], faces[3 * f + 2]);
    if (!(total > tiny)) throw ValidationError(who + ": encloses no volume");
    std::string w;
    const auto add = [&](const std::string& part) { w += (w.empty() ? "" : "; ") + part; };
    if (boundary) add("not closed: " + std::to_string(boundary) + " boundary edges");
    if (nonmanifold) add("not manifold: " + std::to_string(nonmanifold) + " edges shared by more than two faces");
    if (conflicts) add("not orientable: " + std::to_string(conflicts / 2) + " edges join faces that disagree");
    else if (!consistent) add("faces were inconsistently oriented (turned to agree)");
    add("inside/outside is approximate near them");
    warning_ = w;
  }
  if (degenerate) warning_ += (warning_.empty() ? "" : "; ") + std::to_string(degenerate) + " zero-area faces dropped";
  try {
    tree_.build(V, nv, faces.data(), m);
  } catch (const ValidationError& e) {
    throw ValidationError(who + ": " + e.what());
  }
}

void RigidCollider::set_transform(const Matrix3d& R, const Vector3d& t) {
  if (!R.allFinite() || !t.allFinite() || (R * R.transpose() - Matrix3d::Identity()).cwiseAbs().maxCoeff() > 1e-6 ||
      R.determinant() < 0)
    throw ValidationError("collider '" + name_ + "': the transform is not a rigid motion");
  R_ = R;
  t_ = t;
}

bool RigidCollider::closest_world(const Vector3d& p, mesh::ClosestPoint& out) const {
  if (!tree_.closest(R_.transpose() * (p - t_), out)) return false;
  out.point = R_ * out.point + t_;
  out.normal = R_ * out.normal;
  return true;
}

double RigidCollider::winding_number_world(const Vector3d& p) const {
  return tree_.winding_number(R_.transpose() * (p - t_));
}

void RigidCollider::world_bounds(Vector3d& lo, Vector3d& hi) const {
  lo.setConstant(std::numeric_limits<double>::infinity());
  hi = -lo;
  for (int c = 0; c < 8; ++c) {
    const Vector3d q((c & 1) ? tree_.hi()[0] : tree_.lo()[0], (c & 2) ? tree_.hi()[1] : tree_.lo()[1],
                     (c & 4) ? tree_.hi()[2] : tree_.lo()[2]);
    const Vector3d w = R_ * q + t_;
    lo = lo.cwiseMin(w);
    hi = hi.cwiseMax(w);
  }
}

void MuscleContact::set_colliders(const std::vector<const RigidCollider*>& colliders) {
  colliders_.clear();
  for (const RigidCollider* c : colliders)
    if (c) colliders_.push_back(c);
  maps_.assign(colliders_.size(), Map());
  seen_R_.assign(colliders_.size(), Matrix3d::Identity());
  seen_t_.assign(colliders_.size(), Vector3d::Zero());
  set_changed_ = true;
}

void MuscleContact::init(int n, const std::vector<unsigned char>& free) {
  n_ = n;
  free_ = free;
  mask_ = free;
  build_samples();
  generation_ = -1;
}

void MuscleContact::set_grid(int slices, int points, int subdivisions) {
  slices_ = slices;
  points_ = points;
  subdivisions_ = std::max(1, subdivisions);
  build_samples();
}

void MuscleContact::build_samples() {
  sample_k_.clear();
  sample_w_.clear();
  sample_m_.clear();
  sample_q_.clear();
  const int S = slices_, P = points_, m = subdivisions_;
  if (S >= 1 && P >= 3 && m >= 2 && n_ == 2 + S * P && static_cast<int>(free_.size()) == n_) {
    const int last = 1 + S * P;
    const auto at = [&](int row, int k) { return row < 0 ? 0 : row >= S ? last : 1 + row * P + (k % P); };
    // Band j: rows j-1 (a, b) and j (c, d), rays k and k+1 (binding.h). Points (u, v) = (i/m, l/m),
    // i, l < m, but (0, 0): the others are the next quads' (or the extremity node).
    for (int j = 0; j <= S; ++j)
      for (int k = 0; k < P; ++k) {
        const int q[4] = {at(j - 1, k), at(j - 1, k + 1), at(j, k), at(j, k + 1)};
        for (int l = 0; l < m; ++l)
          for (int i = 0; i < m; ++i) {
            if (i == 0 && l == 0) continue;
            if (j == 0 && l == 0) continue;  // the origin extremity itself
            const double u = static_cast<double>(i) / m, v = static_cast<double>(l) / m;
            const double w[4] = {(1 - u) * (1 - v), u * (1 - v), (1 - u) * v, u * v};
            int kk[4], cnt = 0;
            double ww[4];
            for (int c = 0; c < 4; ++c) {
              if (w[c] <= 0) continue;
              int f = 0;
              while (f < cnt && kk[f] != q[c]) ++f;
              if (f == cnt) kk[cnt] = q[c], ww[cnt++] = 0.0;
              ww[f] += w[c];
            }
            if (cnt < 2) continue;  // a node
            for (int c = 0; c < 4; ++c) {
              sample_k_.push_back(c < cnt ? kk[c] : kk[0]);
              sample_w_.push_back(c < cnt ? ww[c] : 0.0);
            }
            sample_m_.push_back(cnt);
            sample_q_.push_back(j * P + k);
          }
      }
  }
  const int np = n_ + sample_count();
  cand_node_.assign(np, 0);
  cand_row_.assign(4 * static_cast<size_t>(np), 0);
  cand_w_.assign(4 * static_cast<size_t>(np), 0.0);
  cand_m_.assign(np, 0);
  active_.assign(np, 0);
  act_.assign(np, 0);
  cand_n_.assign(np, Vector3d::Zero());
  cand_h_.assign(np, 0.0);
  cand_y_.assign(3 * static_cast<size_t>(np), 0.0);
  hint_.clear();
  const int quads = (slices_ + 1) * std::max(points_, 0);
  quad_mark_.assign(sample_count() ? quads : 0, -1);
  quad_depth_.assign(quad_mark_.size(), 0.0);
  quad_cand_.assign(quad_mark_.size(), 0);
}

Vector3d MuscleContact::sample_at(const double* x, int s) const {
  Vector3d y = Vector3d::Zero();
  for (int c = 0; c < sample_m_[s]; ++c) y += sample_w_[4 * s + c] * node(x, sample_k_[4 * s + c]);
  return y;
}

double MuscleContact::offset_of(int c, int i) const {
  const RigidCollider& col = *colliders_[c];
  if (i < n_) return col.node_offset(i);
  const int s = i - n_;
  double o = 0.0;
  for (int k = 0; k < sample_m_[s]; ++k) o += sample_w_[4 * s + k] * col.node_offset(sample_k_[4 * s + k]);
  return o;
}

bool MuscleContact::colliders_moved() {
  bool moved = set_changed_;
  set_changed_ = false;
  for (size_t c = 0; c < colliders_.size(); ++c) {
    if (colliders_[c]->rotation() != seen_R_[c] || colliders_[c]->translation() != seen_t_[c]) moved = true;
    seen_R_[c] = colliders_[c]->rotation();
    seen_t_[c] = colliders_[c]->translation();
  }
  return moved;
}

void MuscleContact::begin(const Vector3d& origin, const Matrix3d& R, double scale, const Vector3d& c0,
                          double thickness, double friction) {
  thickness_ = thickness;
  friction_ = friction;
  scale_ = scale;
  stats_ = ContactStats();
  // Hints start again with every solve: its answers depend on this frame's input only.
  const size_t np = static_cast<size_t>(n_ + sample_count());
  hint_.assign(colliders_.size() * np, -1);
  held_.assign(sample_count(), 0);
  last_q_.assign(colliders_.size() * np, Vector3d::Zero());
  last_d_.assign(colliders_.size() * np, -std::numeric_limits<double>::infinity());
  // Nodes are candidates within twice the gap of a collider: its box grows by that (local mm).
  const double reach = 2.0 * thickness / scale;
  for (size_t c = 0; c < colliders_.size(); ++c) {
    const RigidCollider& col = *colliders_[c];
    Map& m = maps_[c];
    const Matrix3d& Rc = col.rotation();
    m.A = scale * Rc.transpose() * R;
    m.b = Rc.transpose() * (origin - scale * R * c0 - col.translation());
    m.N = R.transpose() * Rc;
    m.Ainv = m.N / scale;
    // Distances known for this solve (RigidCollider::set_node_bounds): each node's bound where it
    // was, in the collider's frame, its allowance counted as detect counts it.
    if (col.node_bound_count() == n_) {
      const std::vector<double>& at = col.node_bound_points();
      const std::vector<double>& lower = col.node_bounds();
      for (int i = 0; i < n_; ++i) {
        const size_t k = c * np + i;
        last_q_[k] = Rc.transpose() * (Vector3d(at[3 * i], at[3 * i + 1], at[3 * i + 2]) - col.translation());
        last_d_[k] = lower[i] + col.node_offset(i);
      }
    }
    m.lo.setConstant(std::numeric_limits<double>::infinity());
    m.hi = -m.lo;
    const mesh::ClosestPointTree& t = col.tree();
    for (int k = 0; k < 8; ++k) {
      const Vector3d q((k & 1) ? t.hi()[0] : t.lo()[0], (k & 2) ? t.hi()[1] : t.lo()[1], (k & 4) ? t.hi()[2] : t.lo()[2]);
      const Vector3d l = m.Ainv * (q - m.b);
      m.lo = m.lo.cwiseMin(l);
      m.hi = m.hi.cwiseMax(l);
    }
    m.lo.array() -= reach;
    m.hi.array() += reach;
    m.near = true;
  }
}

bool MuscleContact::detect(int i, const Vector3d& y, double reach, bool only_near, Vector3d& n, double& h,
                           Vector3d& target, double& depth, double& distance) {
  bool found = false;
  depth = -std::numeric_limits<double>::infinity();
  const size_t np = static_cast<size_t>(n_ + sample_count());
  for (size_t c = 0; c < maps_.size(); ++c) {
    const Map& m = maps_[c];
    if (only_near && !m.near) continue;
    if ((y.array() < m.lo.array()).any() || (y.array() > m.hi.array()).any()) continue;
    const Vector3d q = m.A * y + m.b;
    mesh::ClosestPoint cp;
    const size_t k = c * np + i;
    if (last_d_[k] - (q - last_q_[k]).norm() >= thickness_ + reach) continue;  // still out of reach
    if (i >= n_) {
      // A sample is no nearer than its corners' last distances less how far it is from where they
      // were asked (their allowances aside): far corners spare its query.
      const int s = i - n_;
      const double off = offset_of(static_cast<int>(c), i);
      double bound = std::numeric_limits<double>::infinity();
      for (int a = 0; a < sample_m_[s]; ++a) {
        const int node_i = sample_k_[4 * s + a];
        const size_t kn = c * np + node_i;
        bound = std::min(bound, last_d_[kn] - colliders_[c]->node_offset(node_i) - (q - last_q_[kn]).norm());
      }
      if (bound + off >= thickness_ + reach) continue;
      // Its first query starts from a corner's closest triangle (a near bound prunes the tree).
      for (int a = 0; hint_[k] < 0 && a < sample_m_[s]; ++a) hint_[k] = hint_[c * np + sample_k_[4 * s + a]];
    }
    ++stats_.queries;
    if (!colliders_[c]->tree().closest_within(q, std::numeric_limits<double>::infinity(), cp, hint_[k])) continue;
    // The point's allowance (its rest overlap, RigidCollider::set_node_offsets): the plane moved inward.
    const double off = offset_of(static_cast<int>(c), i);
    const double de = cp.distance + off;
    hint_[k] = cp.triangle;
    last_q_[k] = q;
    last_d_[k] = de;
    if (de >= thickness_ + reach) continue;
    const double d = thickness_ - de;
    if (found && d <= depth) continue;
    found = true;
    depth = d;
    distance = de;
    n = m.N * cp.normal;
    target = m.Ainv * (cp.point + (thickness_ - off) * cp.normal - m.b);
    h = n.dot(target);
  }
  return found;
}

void MuscleContact::broad_phase(const Eigen::Matrix<double, Eigen::Dynamic, 3>& sol) {
  if (sol.rows() == 0) return;
  const Vector3d lo = sol.colwise().minCoeff().transpose(), hi = sol.colwise().maxCoeff().transpose();
  int near = 0;
  for (Map& m : maps_) {
    m.near = (lo.array() <= m.hi.array()).all() && (hi.array() >= m.lo.array()).all();
    near += m.near;
  }
  stats_.colliders_near = std::max(stats_.colliders_near, near);
}

int MuscleContact::slot_for(FactoredSystem& solver, int row) {
  if (slot_of_[row] >= 0) return slot_of_[row];
  const int s = used_slots_++;
  solver.inverse_column(row, columns_.col(s).data());
  slot_of_[row] = s;
  slot_row_[s] = row;
  return s;
}

void MuscleContact::global_step(FactoredSystem& solver, const double* x, Eigen::Matrix<double, Eigen::Dynamic, 3>& sol) {
  if (maps_.empty() || !(thickness_ > 0)) return;
  const int nf = solver.free_count();
  const int cap = std::min(nf, kMaxColumns);
  if (solver.generation() != generation_ || columns_.rows() != nf) {
    // A new factorization: the cached columns are stale (sized once per factorization).
    if (columns_.rows() != nf || columns_.cols() != cap) columns_.resize(nf, cap);
    if (S_.rows() != cap) {
      S_.resize(cap, cap);
      lambda_.resize(cap);
      r_.resize(cap);
    }
    force_.resize(3, cap);
    dx_.resize(nf, 3);
    slot_of_.assign(nf, -1);
    slot_row_.assign(cap, -1);
    row_mark_.assign(nf, -1);
    touched_.assign(cap, 0);
    used_slots_ = 0;
    generation_ = solver.generation();
  }
  if (mark_ > (1 << 30)) {
    std::fill(row_mark_.begin(), row_mark_.end(), -1);
    std::fill(quad_mark_.begin(), quad_mark_.end(), -1);
    mark_ = 0;
  }
  broad_phase(sol);
  const std::vector<int>& free_index = solver.free_index();
  // Candidates: free nodes and surface samples within twice the gap of a collider, at the
  // unconstrained solution (a sample's kinematic corners where the iterate has them).
  int nc = 0;
  const int ns = sample_count();
  for (int i = 0; i < n_ + ns; ++i) {
    Vector3d y;
    int* rows = &cand_row_[4 * static_cast<size_t>(nc)];
    double* ws = &cand_w_[4 * static_cast<size_t>(nc)];
    int m = 0;
    if (i < n_) {
      const int row = free_index[i];
      if (row < 0) continue;
      y = sol.row(row).transpose();
      rows[0] = row, ws[0] = 1.0, m = 1;
    } else {
      const int s = i - n_;
      y.setZero();
      for (int c = 0; c < sample_m_[s]; ++c) {
        const int k = sample_k_[4 * s + c], row = free_index[k];
        const double w = sample_w_[4 * s + c];
        if (row >= 0) {
          y += w * sol.row(row).transpose();
          rows[m] = row, ws[m++] = w;
        } else {
          y += w * node(x, k);
        }
      }
      if (m == 0) continue;
    }
    Vector3d nrm, target;
    double h, depth, dist;
    // Samples join only once inside the collider itself (below): no reach beyond the gap for them.
    if (!detect(i, y, i < n_ ? thickness_ : 0.0, true, nrm, h, target, depth, dist)) continue;
    cand_node_[nc] = i;
    cand_m_[nc] = m;
    cand_n_[nc] = nrm;
    cand_h_[nc] = h;
    put(cand_y_.data(), nc, y);
    // Samples join once the nodes' solution leaves them inside (below), or at once when they held
    // in the last global step of this solve (the active set then settles across its iterations).
    active_[nc] = nrm.dot(y) < h && (i < n_ || held_[i - n_]) ? 1 : 0;
    ++nc;
  }
  if (nc == 0) return;
  const double eps = 1e-9 * std::max(1.0, thickness_ / scale_);
  const double sample_tol = std::max(eps, thickness_ / scale_);
  // The point's correction for the forces of this pass (force_ per touched slot).
  int ntouched = 0;
  const auto moved = [&](int c) {
    Vector3d d = Vector3d::Zero();
    for (int a = 0; a < cand_m_[c]; ++a) d += cand_w_[4 * c + a] * dx_.row(cand_row_[4 * c + a]).transpose();
    return d;
  };
  int k = 0;
  for (int pass = 0;; ++pass) {
    const int pick = ++mark_;
    ++stats_.constraint_passes;
    // The active candidates whose corners' columns fit in the cache together.
    k = 0;
    int rows_needed = 0, missing = 0;
    for (int c = 0; c < nc && k < cap; ++c) {
      if (!active_[c]) continue;
      int extra = 0, extra_missing = 0;
      for (int a = 0; a < cand_m_[c]; ++a) {
        const int row = cand_row_[4 * c + a];
        if (row_mark_[row] == pick) continue;
        ++extra;
        extra_missing += slot_of_[row] < 0;
      }
      if (rows_needed + extra > cap) continue;
      for (int a = 0; a < cand_m_[c]; ++a) row_mark_[cand_row_[4 * c + a]] = pick;
      rows_needed += extra;
      missing += extra_missing;
      act_[k++] = c;
    }
    if (k == 0) break;
    // Columns of the active points' corners; when the cache cannot hold them too, it starts again.
    if (used_slots_ + missing > cap) {  // keep the columns this pass needs, drop the others
      int kept = 0;
      for (int s = 0; s < used_slots_; ++s) {
        const int row = slot_row_[s];
        if (row_mark_[row] != pick) {
          slot_of_[row] = -1;
          continue;
        }
        if (kept != s) columns_.col(kept) = columns_.col(s);
        slot_of_[row] = kept;
        slot_row_[kept++] = row;
      }
      used_slots_ = kept;
    }
    for (int a = 0; a < k; ++a)
      for (int b = 0; b < cand_m_[act_[a]]; ++b) slot_for(solver, cand_row_[4 * act_[a] + b]);
    // S lambda = r, S_ab = (n_a . n_b) sum_kl w_ak w_bl (Q^-1)_kl, r_a = h_a - n_a . y_a; Cholesky.
    for (int tries = 0; tries < 2; ++tries) {
      for (int a = 0; a < k; ++a) {
        const int ca = act_[a];
        r_[a] = cand_h_[ca] - cand_n_[ca].dot(node(cand_y_.data(), ca));
        for (int b = 0; b <= a; ++b) {
          const int cb = act_[b];
          double q = 0.0;
          for (int p = 0; p < cand_m_[ca]; ++p)
            for (int l = 0; l < cand_m_[cb]; ++l)
              q += cand_w_[4 * ca + p] * cand_w_[4 * cb + l] *
                   columns_(cand_row_[4 * ca + p], slot_of_[cand_row_[4 * cb + l]]);
          S_(a, b) = q * cand_n_[ca].dot(cand_n_[cb]);
        }
      }
      // In place on S's corner (Eigen's blocked Cholesky; no allocation at these sizes).
      Eigen::Ref<Eigen::MatrixXd> block = S_.topLeftCorner(k, k);
      const double tiny = (tries ? 1e-8 : 1e-14) * block.diagonal().cwiseAbs().maxCoeff() + 1e-300;
      block.diagonal().array() += tiny;
      Eigen::LLT<Eigen::Ref<Eigen::MatrixXd>> llt(block);
      lambda_.head(k) = r_.head(k);
      if (llt.info() == Eigen::Success) {
        llt.solveInPlace(lambda_.head(k));
        break;
      }
      // Not positive definite to rounding (nearly dependent planes: a sample and its corners on one
      // plane): regularized once more, else no push this pass.
      lambda_.head(k).setZero();
    }
    // This pass's forces per slot.
    for (int t = 0; t < ntouched; ++t) force_.col(touched_[t]).setZero();
    ntouched = 0;
    const int touch = ++mark_;
    for (int a = 0; a < k; ++a) {
      const int ca = act_[a];
      for (int b = 0; b < cand_m_[ca]; ++b) {
        const int s = slot_of_[cand_row_[4 * ca + b]];
        if (row_mark_[cand_row_[4 * ca + b]] != touch) {
          row_mark_[cand_row_[4 * ca + b]] = touch;
          force_.col(s).setZero();
          touched_[ntouched++] = s;
        }
        force_.col(s) += cand_w_[4 * ca + b] * lambda_[a] * cand_n_[ca];
      }
    }
    if (pass + 1 >= kMaxPasses) break;
    // Release the points the solution would pull onto the collider; then hold the ones it pushes in.
    bool changed = false;
    for (int a = 0; a < k; ++a)
      if (lambda_[a] < 0) active_[act_[a]] = 0, changed = true;
    if (changed) continue;
    // Every free node's correction for this pass's forces, then each inactive point's.
    dx_.setZero();
    for (int t = 0; t < ntouched; ++t) dx_.noalias() += columns_.col(touched_[t]) * force_.col(touched_[t]).transpose();
    const int best = ++mark_;
    for (int c = 0; c < nc; ++c) {
      if (active_[c]) continue;
      const Vector3d y = node(cand_y_.data(), c) + moved(c);
      const double v = cand_h_[c] - cand_n_[c].dot(y);
      const int i = cand_node_[c];
      if (i < n_) {
        if (v > eps) active_[c] = 1, changed = true;
        continue;
      }
      // A quad's samples are nearly dependent: only its deepest joins in a pass, and only when it is
      // inside the collider itself, beyond the gap (the sagitta of a smooth collider between held
      // nodes, a fraction of a millimetre, is left to the gap and the mesh's own projection: holding
      // it too makes nearly dependent constraints over a broad contact, whose active set cycles).
      if (!(v > sample_tol)) continue;
      const int q = sample_q_[i - n_];
      if (quad_mark_[q] != best || v > quad_depth_[q]) {
        if (quad_mark_[q] == best) active_[quad_cand_[q]] = 0;
        quad_mark_[q] = best, quad_depth_[q] = v, quad_cand_[q] = c;
        active_[c] = 1, changed = true;
      }
    }
    if (!changed) break;
  }
  // The correction: every free node moves by sum_s (Q^-1)_{., s} f_s (the forces clamped at 0).
  int samples = 0;
  for (int c = 0; c < nc; ++c)
    if (cand_node_[c] >= n_) held_[cand_node_[c] - n_] = 0;
  for (int t = 0; t < ntouched; ++t) force_.col(touched_[t]).setZero();
  ntouched = 0;
  const int touch = ++mark_;
  for (int a = 0; a < k; ++a) {
    const double l = std::max(lambda_[a], 0.0);
    if (l == 0) continue;
    const int ca = act_[a];
    if (cand_node_[ca] >= n_) ++samples, held_[cand_node_[ca] - n_] = 1;
    for (int b = 0; b < cand_m_[ca]; ++b) {
      const int row = cand_row_[4 * ca + b], s = slot_of_[row];
      if (row_mark_[row] != touch) row_mark_[row] = touch, force_.col(s).setZero(), touched_[ntouched++] = s;
      force_.col(s) += cand_w_[4 * ca + b] * l * cand_n_[ca];
    }
  }
  for (int t = 0; t < ntouched; ++t) {
    const int s = touched_[t];
    const Vector3d f = force_.col(s);
    for (int r = 0; r < nf; ++r) {
      const double g = columns_(r, s);
      sol(r, 0) += g * f[0];
      sol(r, 1) += g * f[1];
      sol(r, 2) += g * f[2];
    }
  }
  stats_.samples_active = samples;
}

bool MuscleContact::project_sample(int s, const Vector3d& target, const Vector3d& nrm, double* x, double* v,
                                   double h) {
  double w2 = 0.0;
  for (int c = 0; c < sample_m_[s]; ++c)
    if (free_[sample_k_[4 * s + c]]) w2 += sample_w_[4 * s + c] * sample_w_[4 * s + c];
  if (!(w2 > 0)) return false;
  const Vector3d y = sample_at(x, s), dy = target - y;
  for (int c = 0; c < sample_m_[s]; ++c) {
    const int k = sample_k_[4 * s + c];
    if (free_[k]) put(x, k, node(x, k) + (sample_w_[4 * s + c] / w2) * dy);
  }
  if (!v) return true;
  Vector3d vy = sample_at(v, s), dv = Vector3d::Zero();
  const double vn = nrm.dot(vy);
  if (vn < 0) dv -= vn * nrm, vy -= vn * nrm;
  if (friction_ > 0 && h > 0) {
    const Vector3d vt = vy - nrm.dot(vy) * nrm;
    const double st = vt.norm(), dvt = friction_ * dy.norm() / h;
    dv -= st <= dvt ? vt : Vector3d(vt * (dvt / st));
  }
  for (int c = 0; c < sample_m_[s]; ++c) {
    const int k = sample_k_[4 * s + c];
    if (free_[k]) put(v, k, node(v, k) + (sample_w_[4 * s + c] / w2) * dv);
  }
  return true;
}

int MuscleContact::project_positions(double* x, double* v, double h) {
  if (maps_.empty() || !(thickness_ > 0)) return 0;
  int moved = 0;
  const int ns = sample_count();
  // Nodes, then the surface samples (by their corners); a few sweeps, as a sample's corners can
  // push a neighbouring point in.
  for (int sweep = 0; sweep < (ns ? 3 : 1); ++sweep) {
    int now = 0;
    for (int i = 0; i < n_ + ns; ++i) {
      if (i < n_ && !free_[i]) continue;
      const Vector3d y = i < n_ ? node(x, i) : sample_at(x, i - n_);
      Vector3d nrm, target;
      double hp, depth, dist;
      if (!detect(i, y, 0.0, false, nrm, hp, target, depth, dist) || !(depth > (sweep ? 1e-6 * thickness_ : 0.0)))
        continue;
      if (i >= n_) {
        now += project_sample(i - n_, target, nrm, x, v, h);
        continue;
      }
      put(x, i, target);
      ++now;
      if (!v) continue;
      Vector3d vi = node(v, i);
      const double vn = nrm.dot(vi);
      if (vn < 0) vi -= vn * nrm;
      if (friction_ > 0 && h > 0) {
        // Coulomb-like: the tangential speed loses friction times the normal correction's speed.
        const Vector3d vt = vi - nrm.dot(vi) * nrm;
        const double st = vt.norm(), dv = friction_ * (target - y).norm() / h;
        vi -= st <= dv ? vt : Vector3d(vt * (dv / st));
      }
      put(v, i, vi);
    }
    moved += now;
    if (!now) break;
  }
  return moved;
}

void MuscleContact::project_volume_and_contact(const mesh::Faces& F, double target, double tolerance, double* x,
                                               std::vector<double>& grad) {
  const double tol = 1e-3 * thickness_;
  const int ns = sample_count();
  double worst = 0.0;
  for (int round = 0; round < 8; ++round) {
    // Hold the points at (or inside) the gap where the contact puts them (a sample: its corners);
    // the others keep the volume.
    mask_ = free_;
    for (int i = 0; i < n_ + ns; ++i) {
      if (i < n_ && !free_[i]) continue;
      Vector3d nrm, tgt;
      double hp, depth, dist;
      if (!detect(i, i < n_ ? node(x, i) : sample_at(x, i - n_), tol, false, nrm, hp, tgt, depth, dist)) continue;
      if (i < n_) {
        mask_[i] = 0;
        if (depth > 0) put(x, i, tgt);
      } else {
        const int s = i - n_;
        for (int c = 0; c < sample_m_[s]; ++c) mask_[sample_k_[4 * s + c]] = 0;
        if (depth > 0) project_sample(s, tgt, nrm, x, nullptr, 0.0);
      }
    }
    mesh::project_volume(F, mask_, target, tolerance, 6, x, grad);
    worst = 0.0;
    for (int i = 0; i < n_ + ns; ++i) {
      if (i < n_ && !free_[i]) continue;
      Vector3d nrm, tgt;
      double hp, depth, dist;
      if (detect(i, i < n_ ? node(x, i) : sample_at(x, i - n_), 0.0, false, nrm, hp, tgt, depth, dist))
        worst = std::max(worst, depth);
    }
    if (worst <= tol) break;
  }
  if (worst > tol) project_positions(x);
}

void MuscleContact::measure(const double* x) {
  const double tol = 1e-3 * thickness_;
  stats_.in_contact = 0;
  stats_.max_penetration = stats_.max_depth = 0.0;
  if (maps_.empty() || !(thickness_ > 0)) return;
  for (int i = 0; i < n_ + sample_count(); ++i) {
    if (i < n_ && !free_[i]) continue;
    Vector3d nrm, tgt;
    double hp, depth, dist;
    if (!detect(i, i < n_ ? node(x, i) : sample_at(x, i - n_), tol, false, nrm, hp, tgt, depth, dist)) continue;
    stats_.in_contact += i < n_;
    stats_.max_penetration = std::max(stats_.max_penetration, depth);
    stats_.max_depth = std::max(stats_.max_depth, -dist);
  }
}

}  // namespace musclerig::muscle
