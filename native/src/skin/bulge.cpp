#include "musclerig/skin/bulge.h"

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <array>
#include <limits>
#include <map>
#include <sstream>

#include "musclerig/core/errors.h"
#include "musclerig/muscle/rig.h"

namespace musclerig::skin {

using Eigen::Vector3d;

const std::vector<SkinParamInfo>& bulge_param_table() {
  static const std::vector<SkinParamInfo> table = {
#define MUSCLERIG_BULGE_ROW(field, kind, label, key, lo, hi, soft, def, unit, doc) \
  {#field, SkinParamKind::kind, label, key, lo, hi, soft, def, unit, doc},
      MUSCLERIG_BULGE_PARAMS(MUSCLERIG_BULGE_ROW)
#undef MUSCLERIG_BULGE_ROW
  };
  return table;
}

namespace {
double* field_of(BulgeParams& p, int i) {
  double* fields[] = {
#define MUSCLERIG_BULGE_PTR(field, kind, label, key, lo, hi, soft, def, unit, doc) &p.field,
      MUSCLERIG_BULGE_PARAMS(MUSCLERIG_BULGE_PTR)
#undef MUSCLERIG_BULGE_PTR
  };
  if (i < 0 || i >= static_cast<int>(std::size(fields)))
    throw ValidationError("bulge settings: no setting " + std::to_string(i));
  return fields[i];
}
}  // namespace

double get_bulge_param(const BulgeParams& p, int i) { return *field_of(const_cast<BulgeParams&>(p), i); }
void set_bulge_param(BulgeParams& p, int i, double v) { *field_of(p, i) = v; }

void BulgeParams::validate(const std::string& who) const {
  const auto& t = bulge_param_table();
  for (size_t i = 0; i < t.size(); ++i) {
    const double v = get_bulge_param(*this, static_cast<int>(i));
    if (!std::isfinite(v) || v < t[i].min || v > t[i].max) {
      std::ostringstream s;
      s << who << ": " << t[i].label << " (" << t[i].model_key << ") is " << v << "; it must lie in [" << t[i].min
        << ", " << t[i].max << "]" << (*t[i].unit ? std::string(" ") + t[i].unit : std::string());
      throw ValidationError(s.str());
    }
  }
}

void slice_radii(int slices, int points, const double* x, double* out) {
  const int n = 2 + slices * points;
  out[0] = out[n - 1] = 0.0;
  for (int s = 0; s < slices; ++s) {
    Vector3d c = Vector3d::Zero();
    const int first = 1 + s * points;
    for (int k = 0; k < points; ++k) c += Vector3d(x + 3 * (first + k));
    c /= points;
    for (int k = 0; k < points; ++k) out[first + k] = (Vector3d(x + 3 * (first + k)) - c).norm();
  }
}

namespace {

// The point of triangle abc nearest p, as barycentric weights (Ericson, Real-Time Collision
// Detection 5.1.5).
void closest_on_triangle(const Vector3d& p, const Vector3d& a, const Vector3d& b, const Vector3d& c, double w[3]) {
  const Vector3d ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  auto set = [&](double u, double v, double t) { w[0] = u, w[1] = v, w[2] = t; };
  if (d1 <= 0 && d2 <= 0) return set(1, 0, 0);
  const Vector3d bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) return set(0, 1, 0);
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) {
    const double v = d1 / (d1 - d3);
    return set(1 - v, v, 0);
  }
  const Vector3d cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) return set(0, 0, 1);
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) {
    const double t = d2 / (d2 - d6);
    return set(1 - t, 0, t);
  }
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
    const double t = (d4 - d3) / ((d4 - d3) + (d5 - d6));
    return set(0, 1 - t, t);
  }
  const double den = 1.0 / (va + vb + vc);
  const double v = vb * den, t = vc * den;
  set(1 - v - t, v, t);
}

}  // namespace

// A face of a muscle's surface this frame, ready for projections: a corner, its edges, their dot
// products (the projection's barycentrics come from two more dots), the unit outward normal.
struct FaceFrame {
  Vector3d a, e1, e2, n;
  double d00, d01, d11, inv_den;  // inv_den 0: a degenerate face
};

namespace {

void frame_faces(const std::vector<int>& F, const double* x, std::vector<FaceFrame>& out) {
  out.resize(F.size() / 3);
  for (size_t f = 0; f < out.size(); ++f) {
    FaceFrame& o = out[f];
    o.a = Vector3d(x + 3 * F[3 * f]);
    o.e1 = Vector3d(x + 3 * F[3 * f + 1]) - o.a;
    o.e2 = Vector3d(x + 3 * F[3 * f + 2]) - o.a;
    o.n = o.e1.cross(o.e2);
    const double len = o.n.norm();
    o.n = len > 0 ? Vector3d(o.n / len) : Vector3d::Zero();
    o.d00 = o.e1.dot(o.e1), o.d01 = o.e1.dot(o.e2), o.d11 = o.e2.dot(o.e2);
    const double den = o.d00 * o.d11 - o.d01 * o.d01;
    o.inv_den = den > 0 && len > 0 ? 1.0 / den : 0.0;
  }
}

// The signed distance from y to a muscle's surface (its faces this frame, their neighbours across
// edges Fn) and its outward face normal nf: the face under y (its orthogonal projection inside
// it), walked to across edges from `face`; where the projection falls outside every face on the
// way (over an edge of the surface), the nearest point of the last face.
double surface_under(const std::vector<FaceFrame>& faces, const std::vector<std::array<int, 3>>& Fn,
                     const Vector3d& y, int& face, Vector3d& nf, const Vector3d& fallback) {
  // At most kWalk faces from the start (a belly slides a few faces per frame from where it was
  // bound, not round the muscle); a walk that comes back to a face stops there.
  constexpr int kWalk = 4;
  int seen[kWalk], count = 0;
  for (int step = 0; step < kWalk; ++step) {
    seen[count++] = face;
    const FaceFrame& f = faces[face];
    if (f.inv_den == 0) break;
    const Vector3d ay = y - f.a;
    const double d20 = ay.dot(f.e1), d21 = ay.dot(f.e2);
    const double bv = (f.d11 * d20 - f.d01 * d21) * f.inv_den, bw = (f.d00 * d21 - f.d01 * d20) * f.inv_den;
    const double bary[3] = {1 - bv - bw, bv, bw};
    const int k = bary[0] <= bary[1] ? (bary[0] <= bary[2] ? 0 : 2) : (bary[1] <= bary[2] ? 1 : 2);
    if (bary[k] >= 0) {
      nf = f.n;
      return ay.dot(f.n);
    }
    const int next = Fn[face][k];
    if (next < 0 || std::find(seen, seen + count, next) != seen + count) break;
    face = next;
  }
  const FaceFrame& f = faces[face];
  nf = f.inv_den == 0 ? fallback : f.n;
  double w[3];
  const Vector3d B = f.a + f.e1, C = f.a + f.e2;
  closest_on_triangle(y, f.a, B, C, w);
  const Vector3d yq = y - (w[0] * f.a + w[1] * B + w[2] * C);
  return yq.dot(nf) < 0 ? -yq.norm() : yq.norm();
}

struct Prepared {
  Vector3d lo, hi;
  std::vector<Vector3d> radial;           // [n] outward directions at binding
  std::vector<std::vector<int>> incident; // node -> faces
};

Prepared prepare(const BulgeMuscle& m, double reach) {
  Prepared P;
  const int n = 2 + m.slices * m.points;
  const double* x = m.bound.data();
  P.lo = P.hi = Vector3d(x);
  for (int i = 0; i < n; ++i) {
    P.lo = P.lo.cwiseMin(Vector3d(x + 3 * i));
    P.hi = P.hi.cwiseMax(Vector3d(x + 3 * i));
  }
  P.lo.array() -= reach;
  P.hi.array() += reach;
  P.radial.assign(n, Vector3d::Zero());
  for (int s = 0; s < m.slices; ++s) {
    Vector3d c = Vector3d::Zero();
    const int first = 1 + s * m.points;
    for (int k = 0; k < m.points; ++k) c += Vector3d(x + 3 * (first + k));
    c /= m.points;
    for (int k = 0; k < m.points; ++k) P.radial[first + k] = (Vector3d(x + 3 * (first + k)) - c).normalized();
  }
  // The extremities point out along the belly.
  const Vector3d a(x), b(x + 3 * (n - 1));
  P.radial[0] = (a - b).normalized();
  P.radial[n - 1] = (b - a).normalized();
  P.incident.assign(n, {});
  for (size_t f = 0; f < m.faces.size() / 3; ++f)
    for (int k = 0; k < 3; ++k) P.incident[m.faces[3 * f + k]].push_back(static_cast<int>(f));
  return P;
}

}  // namespace

BulgeBinding::BulgeBinding(const std::string& who, const double* V, const double* N, int nv,
                           std::vector<BulgeMuscle> muscles, const BulgeParams& params, ThreadPool& pool,
                           BulgeSkinning skinning, const std::vector<int>& edges)
    : who_(who), nv_(nv), params_(params), muscles_(std::move(muscles)), skin_(std::move(skinning)) {
  params_.validate(who_);
  if (std::abs(params_.mode - std::round(params_.mode)) > 0 ||
      std::abs(params_.relax_iterations - std::round(params_.relax_iterations)) > 0)
    throw ValidationError(who_ + ": Mode and Relax Iterations are whole numbers");
  if (!skin_.start.empty()) {
    if (static_cast<int>(skin_.start.size()) != nv + 1 || skin_.start[0] != 0 ||
        skin_.bone.size() != skin_.weight.size() || static_cast<int>(skin_.bone.size()) != skin_.start[nv] ||
        static_cast<int>(skin_.bind.size()) != 12 * skin_.bones)
      throw ValidationError(who_ + ": its skinning (weights per vertex, bone matrices) does not match its vertices");
    for (int b : skin_.bone)
      if (b < 0 || b >= skin_.bones) throw ValidationError(who_ + ": a vertex weight names a bone outside the rig");
  }
  for (int e : edges)
    if (e < 0 || e >= nv) throw ValidationError(who_ + ": an edge names a vertex outside the mesh");
  if (edges.size() % 2) throw ValidationError(who_ + ": edges come in pairs of vertices");
  if (nv < 0) throw ValidationError(who_ + ": a negative vertex count");
  std::vector<Prepared> prep;
  for (const BulgeMuscle& m : muscles_) {
    const int n = 2 + m.slices * m.points;
    if (m.slices < 1 || m.points < 3 || static_cast<int>(m.rest_local.size()) != 3 * n ||
        static_cast<int>(m.bound.size()) != 3 * n || m.faces.size() % 3 != 0)
      throw ValidationError(who_ + ": muscle '" + m.name + "' does not describe a grid surface");
    for (int f : m.faces)
      if (f < 0 || f >= n) throw ValidationError(who_ + ": muscle '" + m.name + "' has a face outside its nodes");
    prep.push_back(prepare(m, params_.reach));
    node_faces_.push_back(prep.back().incident);
    std::vector<std::vector<int>> nb(n);
    for (size_t f = 0; f < m.faces.size() / 3; ++f)
      for (int k = 0; k < 3; ++k) {
        const int a = m.faces[3 * f + k], b = m.faces[3 * f + (k + 1) % 3];
        if (std::find(nb[a].begin(), nb[a].end(), b) == nb[a].end()) nb[a].push_back(b);
        if (std::find(nb[b].begin(), nb[b].end(), a) == nb[b].end()) nb[b].push_back(a);
      }
    node_nbrs_.push_back(std::move(nb));
    // Each face's neighbour across the edge opposite each of its corners (-1: none).
    std::vector<std::array<int, 3>> fn(m.faces.size() / 3, {-1, -1, -1});
    std::map<std::pair<int, int>, std::pair<int, int>> edge_face;  // (lo, hi) -> (face, corner opposite)
    for (size_t f = 0; f < m.faces.size() / 3; ++f)
      for (int k = 0; k < 3; ++k) {
        int a = m.faces[3 * f + (k + 1) % 3], b = m.faces[3 * f + (k + 2) % 3];
        if (a > b) std::swap(a, b);
        auto it = edge_face.find({a, b});
        if (it == edge_face.end()) {
          edge_face[{a, b}] = {static_cast<int>(f), k};
        } else {
          fn[f][k] = it->second.first;
          fn[it->second.first][it->second.second] = static_cast<int>(f);
        }
      }
    face_nbrs_.push_back(std::move(fn));
    rest_radius_.emplace_back(n);
    slice_radii(m.slices, m.points, m.rest_local.data(), rest_radius_.back().data());
    bulge_.emplace_back(n, 0.0);
  }
  // Per vertex, its anchors (found in parallel chunks, then laid out in vertex order).
  const int chunks = std::max(1, std::min(nv, 64 * pool.size()));
  std::vector<std::vector<BulgeAnchor>> found(chunks);
  std::vector<std::vector<int>> counts(chunks);
  const double reach = params_.reach, half = 0.5 * reach;
  pool.parallel_for(chunks, [&](int c) {
    const int lo = static_cast<int>(static_cast<long long>(nv) * c / chunks);
    const int hi = static_cast<int>(static_cast<long long>(nv) * (c + 1) / chunks);
    for (int v = lo; v < hi; ++v) {
      const Vector3d p(V + 3 * v), nrm(N + 3 * v);
      int count = 0;
      for (size_t mi = 0; mi < muscles_.size(); ++mi) {
        const Prepared& P = prep[mi];
        if ((p.array() < P.lo.array()).any() || (p.array() > P.hi.array()).any()) continue;
        const BulgeMuscle& m = muscles_[mi];
        const double* x = m.bound.data();
        const int n = 2 + m.slices * m.points;
        int near = 0;
        double best = std::numeric_limits<double>::infinity();
        for (int i = 0; i < n; ++i) {
          const double d = (Vector3d(x + 3 * i) - p).squaredNorm();
          if (d < best) best = d, near = i;
        }
        BulgeAnchor a;
        a.muscle = static_cast<int>(mi);
        double dist = std::numeric_limits<double>::infinity();
        Vector3d at = Vector3d(x + 3 * near);
        a.node[0] = a.node[1] = a.node[2] = near;
        for (int f : P.incident[near]) {
          const int* t = &m.faces[3 * f];
          double w[3];
          closest_on_triangle(p, Vector3d(x + 3 * t[0]), Vector3d(x + 3 * t[1]), Vector3d(x + 3 * t[2]), w);
          const Vector3d q = w[0] * Vector3d(x + 3 * t[0]) + w[1] * Vector3d(x + 3 * t[1]) + w[2] * Vector3d(x + 3 * t[2]);
          const double d = (q - p).norm();
          if (d < dist) {
            dist = d, at = q, a.face = f;
            for (int k = 0; k < 3; ++k) a.node[k] = t[k], a.bary[k] = w[k];
          }
        }
        if (!std::isfinite(dist)) dist = std::sqrt(best);
        if (dist >= reach) continue;
        Vector3d radial = Vector3d::Zero();
        for (int k = 0; k < 3; ++k) radial += a.bary[k] * P.radial[a.node[k]];
        if (radial.norm() < 1e-12) continue;
        radial.normalize();
        {
          const int* t = a.node;
          const Vector3d fn = (Vector3d(x + 3 * t[1]) - Vector3d(x + 3 * t[0]))
                                  .cross(Vector3d(x + 3 * t[2]) - Vector3d(x + 3 * t[0]));
          const double side = t[0] == t[1] ? (p - at).dot(radial) : (p - at).dot(fn);
          a.gap = side < 0 ? -(p - at).norm() : (p - at).norm();
        }
        if ((p - at).dot(radial) < 0) dist = 0;  // inside the muscle: as on its surface
        const double s = dist <= half ? 0.0 : (dist - half) / half;
        const double depth = (1 - s * s) * (1 - s * s);
        a.weight = depth * std::max(0.0, nrm.dot(radial));
        if (a.weight <= 1e-6) continue;
        found[c].push_back(a);
        ++count;
      }
      counts[c].push_back(count);
    }
  });
  start_.assign(nv + 1, 0);
  int v = 0;
  for (int c = 0; c < chunks; ++c)
    for (int k : counts[c]) start_[v + 1] = start_[v] + k, ++v;
  anchors_.reserve(start_[nv]);
  for (auto& f : found) anchors_.insert(anchors_.end(), f.begin(), f.end());
  pool_ = &pool;
  // Ride: each anchor's rest gap measured as the frames measure it (the same walk from its face).
  std::vector<std::vector<FaceFrame>> bound_faces(muscles_.size());
  for (size_t m = 0; m < muscles_.size(); ++m) frame_faces(muscles_[m].faces, muscles_[m].bound.data(), bound_faces[m]);
  for (int v = 0; v < nv; ++v)
    for (int k = start_[v]; k < start_[v + 1]; ++k) {
      BulgeAnchor& a = anchors_[k];
      if (a.face < 0) continue;
      int face = a.face;
      Vector3d nf;
      a.gap = surface_under(bound_faces[a.muscle], face_nbrs_[a.muscle], Vector3d(V + 3 * v), face, nf,
                            Vector3d(N + 3 * v));
    }
  // Ride: each vertex with its skinning at binding undone, and the band's adjacency.
  rest_.assign(V, V + 3 * nv);
  rest_normal_.assign(N, N + 3 * nv);
  if (!skin_.start.empty())
    for (int v = 0; v < nv; ++v) {
      if (start_[v + 1] == start_[v]) continue;
      Eigen::Matrix<double, 3, 4> M = Eigen::Matrix<double, 3, 4>::Zero();
      double ws = 0;
      for (int k = skin_.start[v]; k < skin_.start[v + 1]; ++k) {
        M += skin_.weight[k] * Eigen::Map<const Eigen::Matrix<double, 3, 4, Eigen::RowMajor>>(&skin_.bind[12 * skin_.bone[k]]);
        ws += skin_.weight[k];
      }
      if (ws <= 0) continue;
      const Eigen::Matrix3d L = M.leftCols<3>();
      if (std::abs(L.determinant()) < 1e-12) continue;
      const Vector3d r = L.inverse() * (Vector3d(V + 3 * v) - M.col(3));
      const Vector3d rn = (L.transpose() * Vector3d(N + 3 * v)).normalized();
      for (int k = 0; k < 3; ++k) rest_[3 * v + k] = r[k], rest_normal_[3 * v + k] = rn[k];
    }
  std::vector<std::vector<int>> adj(nv);
  for (size_t e = 0; e + 1 < edges.size(); e += 2) {
    const int a = edges[e], b = edges[e + 1];
    if (a == b) continue;
    if (start_[a + 1] > start_[a]) adj[a].push_back(b);
    if (start_[b + 1] > start_[b]) adj[b].push_back(a);
  }
  adj_start_.push_back(0);
  for (int v = 0; v < nv; ++v) {
    if (start_[v + 1] == start_[v]) continue;
    band_.push_back(v);
    std::sort(adj[v].begin(), adj[v].end());
    adj[v].erase(std::unique(adj[v].begin(), adj[v].end()), adj[v].end());
    adj_.insert(adj_.end(), adj[v].begin(), adj[v].end());
    adj_start_.push_back(static_cast<int>(adj_.size()));
  }
  // The frame's scratch, allocated once.
  skin_now_.assign(12 * band_.size(), 0.0);
  relax_a_.assign(3 * static_cast<size_t>(nv_), 0.0);
  relax_b_.assign(3 * static_cast<size_t>(nv_), 0.0);
  frame_faces_.resize(muscles_.size());
  for (size_t m = 0; m < muscles_.size(); ++m) frame_faces_[m].resize(muscles_[m].faces.size() / 3);
  set_maps(nullptr, nullptr);
}

BulgeBinding::~BulgeBinding() = default;

int BulgeBinding::anchored_count() const {
  int n = 0;
  for (int v = 0; v < nv_; ++v) n += start_[v + 1] > start_[v];
  return n;
}

void BulgeBinding::evaluate(const std::vector<const double*>& local, double* out) const {
  if (local.size() != muscles_.size())
    throw ValidationError(who_ + ": " + std::to_string(muscles_.size()) + " muscles bound but " +
                          std::to_string(local.size()) + " given");
  for (size_t m = 0; m < muscles_.size(); ++m) {
    std::vector<double>& b = bulge_[m];
    slice_radii(muscles_[m].slices, muscles_[m].points, local[m], b.data());
    for (size_t i = 0; i < b.size(); ++i) b[i] -= rest_radius_[m][i];
  }
  const int chunks = std::max(1, std::min(nv_, 8 * pool_->size()));
  pool_->parallel_for(chunks, [&](int c) {
    const int lo = static_cast<int>(static_cast<long long>(nv_) * c / chunks);
    const int hi = static_cast<int>(static_cast<long long>(nv_) * (c + 1) / chunks);
    for (int v = lo; v < hi; ++v) {
      double sum = 0, wsum = 0;
      for (int k = start_[v]; k < start_[v + 1]; ++k) {
        const BulgeAnchor& a = anchors_[k];
        const std::vector<double>& b = bulge_[a.muscle];
        sum += a.weight * (a.bary[0] * b[a.node[0]] + a.bary[1] * b[a.node[1]] + a.bary[2] * b[a.node[2]]);
        wsum += a.weight;
      }
      out[v] = wsum > 1 ? params_.strength * sum / wsum : params_.strength * sum;
    }
  });
  apply_strength(out, 1);
}

namespace {
double smooth01(double x) {
  x = std::clamp(x, 0.0, 1.0);
  return x * x * (3 - 2 * x);
}
}  // namespace

void BulgeBinding::evaluate_ride(const std::vector<const double*>& nodes, const double* bones, double* out) const {
  ride_core(nodes, bones, out);
  apply_strength(out, 3);
}

void BulgeBinding::evaluate_ride(const std::vector<const double*>& nodes, const double* bones, double* out,
                                 const FatTime* time) {
  ride_core(nodes, bones, out);
  if (time && fat_on()) {
    fat_step(*time, out);
  } else {
    fat_decision_ = FatDecision::Off;
    fat_stale_ = false;
  }
  apply_strength(out, 3);
}

void BulgeBinding::ride_core(const std::vector<const double*>& nodes, const double* bones, double* out) const {
  if (nodes.size() != muscles_.size())
    throw ValidationError(who_ + ": " + std::to_string(muscles_.size()) + " muscles bound but " +
                          std::to_string(nodes.size()) + " given");
  const double* B = bones ? bones : skin_.bind.data();
  const bool skinned = !skin_.start.empty();
  std::fill(out, out + 3 * nv_, 0.0);
  frame_faces_.resize(muscles_.size());
  pool_->parallel_for(static_cast<int>(muscles_.size()),
                      [&](int m) { frame_faces(muscles_[m].faces, nodes[m], frame_faces_[m]); });
  const int nb = static_cast<int>(band_.size());
  const int chunks = std::max(1, std::min(nb, 8 * pool_->size()));
  const double reach = params_.reach, half = 0.5 * reach;
  pool_->parallel_for(chunks, [&](int c) {
    const int lo = static_cast<int>(static_cast<long long>(nb) * c / chunks);
    const int hi = static_cast<int>(static_cast<long long>(nb) * (c + 1) / chunks);
    for (int i = lo; i < hi; ++i) {
      const int v = band_[i];
      Eigen::Matrix<double, 3, 4> M = Eigen::Matrix<double, 3, 4>::Identity();
      if (skinned && skin_.start[v + 1] > skin_.start[v]) {
        Eigen::Matrix<double, 3, 4> S = Eigen::Matrix<double, 3, 4>::Zero();
        double ws = 0;
        for (int k = skin_.start[v]; k < skin_.start[v + 1]; ++k) {
          S += skin_.weight[k] * Eigen::Map<const Eigen::Matrix<double, 3, 4, Eigen::RowMajor>>(B + 12 * skin_.bone[k]);
          ws += skin_.weight[k];
        }
        if (ws > 0) M = S;
      }
      double* keep = &skin_now_[12 * i];
      for (int r = 0; r < 3; ++r)
        for (int col = 0; col < 4; ++col) keep[4 * r + col] = M(r, col);
      const Vector3d p = M.leftCols<3>() * Vector3d(&rest_[3 * v]) + M.col(3);
      Vector3d n = (M.leftCols<3>() * Vector3d(&rest_normal_[3 * v]));
      n = n.squaredNorm() > 0 ? Vector3d(n.normalized()) : Vector3d::UnitZ();
      // The signed distance from point y to muscle a's surface now and the outward direction there,
      // its nearest node walked to from `cur` (the anchor's largest-weight node at first).
      auto surface = [&](const BulgeAnchor& a, const Vector3d& y, int& face, Vector3d& nf) {
        return surface_under(frame_faces_[a.muscle], face_nbrs_[a.muscle], y, face, nf, n);
      };
      // Per muscle: how far along the vertex's normal it must go to stand at its rest gap over the
      // surface now (two Newton steps on the distance; the slope u.n kept from flattening out).
      double sum = 0, wsum = 0;
      for (int k = start_[v]; k < start_[v + 1]; ++k) {
        const BulgeAnchor& a = anchors_[k];
        if (a.face < 0) continue;
        int face = a.face;
        double t = 0, g = 0, g0 = 0;
        Vector3d nf;
        for (int it = 0; it < 2; ++it) {
          g = surface(a, p + t * n, face, nf);
          if (it == 0) g0 = g;
          const double dt = (a.gap - g) / std::max(nf.dot(n), 0.5);
          t += dt;
          // Converged: Newton's next correction would be of the order of the surface's curvature
          // times dt^2 (below 1e-9 mm for dt under 0.1 micron), so the second walk is spared.
          if (std::abs(dt) < 1e-4) break;
        }
        // The surface must still lie under the vertex: where it now turns away from the vertex's
        // normal (a belly's end that slid off from under it) or lies beyond the reach from where
        // the armature puts the vertex (the muscle moved away), the skin goes back to the
        // armature's, smoothly. A surface that rose toward the skin is followed in full.
        const double facing = smooth01((nf.dot(n) - 0.2) / 0.6);
        const double far = std::max(0.0, g0);
        const double sd = (far - half) / half;
        const double depth = far <= half ? 1.0 : far >= reach ? 0.0 : (1 - sd * sd) * (1 - sd * sd);
        const double w = a.weight * facing * depth;
        sum += w * std::clamp(t, -reach, reach);
        wsum += a.weight;
      }
      // Back through the skinning: n = L rn / |L rn| (rn the rest normal), so L^-1 n = rn / |L rn|,
      // exactly, with no inverse.
      const double along = (wsum > 1 ? sum / wsum : sum) * params_.strength;
      const Vector3d rn(&rest_normal_[3 * v]);
      const double stretch = (M.leftCols<3>() * rn).norm();
      const Vector3d d = stretch > 1e-12 ? Vector3d(along / stretch * rn) : Vector3d(along * n);
      for (int k = 0; k < 3; ++k) out[3 * v + k] = d[k];
    }
  });
  // Relax: Jacobi Laplacian passes on the band (its neighbours outside it hold 0).
  const int iters = static_cast<int>(params_.relax_iterations);
  if (params_.relax <= 0 || iters <= 0 || nb == 0) return;
  // Only the band's entries are ever written: the others of both buffers hold 0 from the start.
  for (int i = 0; i < nb; ++i)
    for (int k = 0; k < 3; ++k) relax_a_[3 * band_[i] + k] = out[3 * band_[i] + k];
  const double lam = params_.relax;
  for (int it = 0; it < iters; ++it) {
    const double* src = relax_a_.data();
    double* dst = relax_b_.data();
    pool_->parallel_for(chunks, [&](int c) {
      const int lo = static_cast<int>(static_cast<long long>(nb) * c / chunks);
      const int hi = static_cast<int>(static_cast<long long>(nb) * (c + 1) / chunks);
      for (int i = lo; i < hi; ++i) {
        const int v = band_[i];
        const int a0 = adj_start_[i], a1 = adj_start_[i + 1];
        if (a1 == a0) {
          for (int k = 0; k < 3; ++k) dst[3 * v + k] = src[3 * v + k];
          continue;
        }
        double mean[3] = {0, 0, 0};
        for (int j = a0; j < a1; ++j)
          for (int k = 0; k < 3; ++k) mean[k] += src[3 * adj_[j] + k];
        for (int k = 0; k < 3; ++k) dst[3 * v + k] = (1 - lam) * src[3 * v + k] + lam * mean[k] / (a1 - a0);
      }
    });
    std::swap(relax_a_, relax_b_);
  }
  for (int i = 0; i < nb; ++i)
    for (int k = 0; k < 3; ++k) out[3 * band_[i] + k] = relax_a_[3 * band_[i] + k];
}

// ---- Painted maps and the fat layer ----

const char* fat_decision_name(FatDecision d) {
  switch (d) {
    case FatDecision::Off: return "off";
    case FatDecision::Baked: return "baked";
    case FatDecision::Cached: return "cached";
    case FatDecision::Seed: return "seed";
    case FatDecision::Step: return "step";
    case FatDecision::Rest: return "rest";
  }
  return "?";
}

void BulgeBinding::set_maps(const double* strength, const double* thickness) {
  auto take = [&](const double* m, std::vector<double>& into, const char* what) {
    into.clear();
    if (!m) return;
    into.assign(m, m + nv_);
    for (double& x : into) {
      if (!std::isfinite(x)) throw ValidationError(who_ + ": its " + what + " map holds a value that is not a number");
      x = std::clamp(x, 0.0, 1.0);
    }
  };
  take(strength, strength_, "strength");
  take(thickness, thickness_, "fat thickness");
  fat_.clear();
  for (int i = 0; i < static_cast<int>(band_.size()); ++i) {
    const int v = band_[i];
    const double s = strength_.empty() ? 1.0 : strength_[v], t = thickness_.empty() ? 1.0 : thickness_[v];
    if (s > 0 && t > 0) fat_.push_back(i);
  }
  fat_target_.assign(3 * fat_.size(), 0.0);
  fat_live_.clear();
  fat_baked_.clear();
}

void BulgeBinding::apply_strength(double* out, int per_vertex) const {
  if (strength_.empty()) return;
  for (int v = 0; v < nv_; ++v)
    if (strength_[v] != 1.0)
      for (int k = 0; k < per_vertex; ++k) out[per_vertex * v + k] *= strength_[v];
}

const FatFrame* BulgeBinding::fat_frame(int frame) const {
  auto it = fat_baked_.find(frame);
  if (it != fat_baked_.end()) return &it->second;
  it = fat_live_.find(frame);
  return it == fat_live_.end() ? nullptr : &it->second;
}

void BulgeBinding::set_fat_bake(std::map<int, FatFrame> frames) {
  for (const auto& [f, fr] : frames)
    if (static_cast<int>(fr.state.size()) != fat_state_size())
      throw ValidationError(who_ + ": its fat bake's frame " + std::to_string(f) + " holds " +
                            std::to_string(fr.state.size() / 9) + " fat vertices, the binding " +
                            std::to_string(fat_.size()) + "; bake the fat again");
  fat_baked_ = std::move(frames);
}

void BulgeBinding::seed_fat(int frame, const FatFrame& f) {
  if (static_cast<int>(f.state.size()) != fat_state_size())
    throw ValidationError(who_ + ": a fat state of " + std::to_string(f.state.size() / 9) + " vertices, the binding has " +
                          std::to_string(fat_.size()));
  fat_live_[frame] = f;
}

// The fat: per fat vertex a point y pulled toward its target T (where Ride puts the vertex, posed)
// by a damped spring whose damping acts on the velocity relative to the target's:
//   e'' + 2 zeta w e' + w^2 e = -T'',  e = y - T.
// Over a frame T moves linearly (T'' = 0 inside it), so the lag evolves exactly by the 2x2
// propagator of the free oscillator over dt (computed once per settings), and at each frame the
// relative velocity jumps by the change of the target's velocity. Exact and unconditionally
// stable: the lag is bounded by the target's accelerations and decays where they stop. What
// shows is fat x thickness x e, softly limited to fat_limit (L tanh(|x| / L)).
void BulgeBinding::fat_step(const FatTime& time, double* out) {
  const int nf = static_cast<int>(fat_.size());
  const double dt = time.dt > 0 ? time.dt : 1.0 / 24.0;
  const double w = 2 * 3.14159265358979323846 * params_.fat_frequency, z = params_.fat_damping;
  if (phi_for_[0] != dt || phi_for_[1] != w || phi_for_[2] != z) {
    // The propagator's columns: the free oscillator from (1, 0) and (0, 1), RK4 in 400 steps.
    for (int c = 0; c < 2; ++c) {
      double x = c == 0 ? 1 : 0, v = c == 0 ? 0 : 1;
      const int steps = 400;
      const double h = dt / steps;
      auto acc = [&](double X, double V) { return -w * w * X - 2 * z * w * V; };
      for (int s = 0; s < steps; ++s) {
        const double k1x = v, k1v = acc(x, v);
        const double k2x = v + 0.5 * h * k1v, k2v = acc(x + 0.5 * h * k1x, v + 0.5 * h * k1v);
        const double k3x = v + 0.5 * h * k2v, k3v = acc(x + 0.5 * h * k2x, v + 0.5 * h * k2v);
        const double k4x = v + h * k3v, k4v = acc(x + h * k3x, v + h * k3v);
        x += h / 6 * (k1x + 2 * k2x + 2 * k3x + k4x);
        v += h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v);
      }
      phi_[c] = x, phi_[2 + c] = v;  // row-major [[xx, xv], [vx, vv]]
    }
    phi_for_[0] = dt, phi_for_[1] = w, phi_for_[2] = z;
  }
  // The targets: each fat vertex where Ride puts it, posed (its skinning now of rest + displacement),
  // in the world.
  const double* W = time.world;
  Eigen::Matrix3d Wl;
  Wl << W[0], W[1], W[2], W[4], W[5], W[6], W[8], W[9], W[10];
  const Eigen::Matrix3d Wi = std::abs(Wl.determinant()) > 1e-12 ? Eigen::Matrix3d(Wl.inverse()) : Eigen::Matrix3d::Identity();
  const int chunks = std::max(1, std::min(nf, 8 * pool_->size()));
  pool_->parallel_for(chunks, [&](int c) {
    const int lo = static_cast<int>(static_cast<long long>(nf) * c / chunks);
    const int hi = static_cast<int>(static_cast<long long>(nf) * (c + 1) / chunks);
    for (int j = lo; j < hi; ++j) {
      const int i = fat_[j], v = band_[i];
      const double* M = &skin_now_[12 * i];
      double b[3];
      for (int r = 0; r < 3; ++r)
        b[r] = M[4 * r] * (rest_[3 * v] + out[3 * v]) + M[4 * r + 1] * (rest_[3 * v + 1] + out[3 * v + 1]) +
               M[4 * r + 2] * (rest_[3 * v + 2] + out[3 * v + 2]) + M[4 * r + 3];
      for (int r = 0; r < 3; ++r)
        fat_target_[3 * j + r] = W[4 * r] * b[0] + W[4 * r + 1] * b[1] + W[4 * r + 2] * b[2] + W[4 * r + 3];
    }
  });
  // The key: the settings, the frame's length and a digest of the targets (in order, one thread).
  double s0 = 0, s1 = 0, s2 = 0;
  for (int j = 0; j < 3 * nf; ++j) {
    const double t = fat_target_[j];
    s0 += t;
    s1 += t * (1 + (j % 97));
    s2 += t * (1 + (j % 89)) * ((j & 1) ? -1 : 1);
  }
  fat_next_.key.assign({dt, params_.fat, params_.fat_frequency, params_.fat_damping, params_.fat_limit,
                        static_cast<double>(nf), s0, s1, s2});
  const FatFrame* use = nullptr;
  fat_stale_ = false;
  const int frame = time.frame;
  if (auto b = fat_baked_.find(frame); b != fat_baked_.end()) {
    use = &b->second;
    fat_decision_ = FatDecision::Baked;
    fat_stale_ = !muscle::same_key(b->second.key, fat_next_.key, 1e-9 * (1 + std::abs(s1)));
  } else if (auto c = fat_live_.find(frame); c != fat_live_.end() && muscle::same_key(c->second.key, fat_next_.key, 0.0)) {
    use = &c->second;
    fat_decision_ = FatDecision::Cached;
  } else {
    if (c != fat_live_.end()) fat_live_.clear();  // the inputs changed: the chain is made again
    const FatFrame* prev = nullptr;
    if (frame > time.start) {
      if (auto p = fat_live_.find(frame - 1); p != fat_live_.end()) prev = &p->second;
      else if (auto q = fat_baked_.find(frame - 1); q != fat_baked_.end()) prev = &q->second;
    }
    if (frame == time.start) fat_decision_ = FatDecision::Seed;
    else if (prev) fat_decision_ = FatDecision::Step;
    else {
      fat_decision_ = FatDecision::Rest;  // a jump ahead: no jiggle invented, nothing kept
      return;
    }
    FatFrame& kept = fat_live_[frame];  // a new frame of the chain: its storage is the one allocation
    kept.state.resize(9 * static_cast<size_t>(nf));
    kept.key.assign(fat_next_.key.begin(), fat_next_.key.end());
    float* S = kept.state.data();
    const float* P = prev ? prev->state.data() : nullptr;
    const double p00 = phi_[0], p01 = phi_[1], p10 = phi_[2], p11 = phi_[3];
    pool_->parallel_for(chunks, [&](int c) {
      const int lo = static_cast<int>(static_cast<long long>(nf) * c / chunks);
      const int hi = static_cast<int>(static_cast<long long>(nf) * (c + 1) / chunks);
      for (int j = lo; j < hi; ++j)
        for (int r = 0; r < 3; ++r) {
          const double T = fat_target_[3 * j + r];
          double e = 0, v = 0;
          if (P) {
            const double u = (T - P[9 * j + 6 + r]) / dt;  // the target's velocity over the frame
            const double ed = P[9 * j + 3 + r] - u, e0 = P[9 * j + r];
            e = p00 * e0 + p01 * ed;
            v = u + p10 * e0 + p11 * ed;
          }
          S[9 * j + r] = static_cast<float>(e);
          S[9 * j + 3 + r] = static_cast<float>(v);
          S[9 * j + 6 + r] = static_cast<float>(T);
        }
    });
    use = &kept;
  }
  // What shows: the lag, softly limited, mapped into the rest space through the skinning.
  const float* S = use->state.data();
  const double L = params_.fat_limit, amount = params_.fat;
  pool_->parallel_for(chunks, [&](int c) {
    const int lo = static_cast<int>(static_cast<long long>(nf) * c / chunks);
    const int hi = static_cast<int>(static_cast<long long>(nf) * (c + 1) / chunks);
    for (int j = lo; j < hi; ++j) {
      const int i = fat_[j], v = band_[i];
      const double t = thickness_.empty() ? 1.0 : thickness_[v];
      Vector3d o(S[9 * j], S[9 * j + 1], S[9 * j + 2]);
      o *= amount * t;
      const double len = o.norm();
      if (len > 0) o *= L * std::tanh(len / L) / len;
      o = Wi * o;  // world -> binding space
      const double* M = &skin_now_[12 * i];
      Eigen::Matrix3d A;
      A << M[0], M[1], M[2], M[4], M[5], M[6], M[8], M[9], M[10];
      if (std::abs(A.determinant()) > 1e-12) o = A.inverse() * o;
      for (int k = 0; k < 3; ++k) out[3 * v + k] += o[k];
    }
  });
}

}  // namespace musclerig::skin
