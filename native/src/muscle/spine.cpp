#include "musclerig/muscle/spine.h"

#include <algorithm>

namespace musclerig::muscle {
namespace {

Eigen::Vector3d row(const std::vector<double>& x, int i) { return {x[3 * i], x[3 * i + 1], x[3 * i + 2]}; }

}  // namespace

void Spine::set(const double* pts, int K, const Eigen::Vector3d& fallback) {
  if (count != K) {
    points.resize(3 * K);
    arclength.resize(K);
    tangent.resize(3 * K);
    count = K;
  }
  std::copy(pts, pts + 3 * K, points.begin());
  arclength[0] = 0.0;
  for (int k = 1; k < K; ++k) arclength[k] = arclength[k - 1] + (row(points, k) - row(points, k - 1)).norm();
  for (int k = 0; k < K; ++k) {
    const Eigen::Vector3d d = row(points, std::min(k + 1, K - 1)) - row(points, std::max(k - 1, 0));
    const Eigen::Vector3d t = d.norm() > 1e-12 ? Eigen::Vector3d(d.normalized()) : fallback;
    for (int c = 0; c < 3; ++c) tangent[3 * k + c] = t[c];
  }
}

void Spine::at(double s, Eigen::Vector3d& p, Eigen::Vector3d& t, const Eigen::Vector3d& fallback) const {
  const double* S = arclength.data();
  s = std::clamp(s, 0.0, length());
  int k = static_cast<int>(std::upper_bound(S, S + count, s) - S) - 1;
  k = std::clamp(k, 0, count - 2);
  const double span = S[k + 1] - S[k];
  const double f = span > 0 ? (s - S[k]) / span : 0.0;
  p = (1 - f) * row(points, k) + f * row(points, k + 1);
  t = (1 - f) * row(tangent, k) + f * row(tangent, k + 1);
  const double n = t.norm();
  t = n > 1e-12 ? Eigen::Vector3d(t / n) : fallback;
}

}  // namespace musclerig::muscle
