#include "musclerig/skin/bulge.h"

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "musclerig/core/errors.h"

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
                           std::vector<BulgeMuscle> muscles, const BulgeParams& params, ThreadPool& pool)
    : who_(who), nv_(nv), params_(params), muscles_(std::move(muscles)) {
  params_.validate(who_);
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
            dist = d, at = q;
            for (int k = 0; k < 3; ++k) a.node[k] = t[k], a.bary[k] = w[k];
          }
        }
        if (!std::isfinite(dist)) dist = std::sqrt(best);
        if (dist >= reach) continue;
        Vector3d radial = Vector3d::Zero();
        for (int k = 0; k < 3; ++k) radial += a.bary[k] * P.radial[a.node[k]];
        if (radial.norm() < 1e-12) continue;
        radial.normalize();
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
}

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
}

}  // namespace musclerig::skin
