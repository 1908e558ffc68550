#include "musclerig/muscle/constraints.h"

#include <cmath>
#include <string>

#include "musclerig/core/errors.h"
#include "musclerig/skeleton/rotation.h"

namespace musclerig::muscle {

ZonalConstraint bind_zonal(const Muscle& m, const Frames& frames, int frame, const std::vector<int>& nodes,
                           double stiffness) {
  const std::string who = "muscle '" + m.name() + "': zonal constraint";
  if (frame < 0 || frame >= frames.n) throw ValidationError(who + ": frame " + std::to_string(frame) + " does not exist");
  if (!(stiffness > 0) || !std::isfinite(stiffness)) throw ValidationError(who + ": stiffness must be positive");
  ZonalConstraint z;
  z.frame = frame;
  z.stiffness = stiffness;
  const Eigen::Matrix3d R = skeleton::load(frames.rot + 9 * frame);
  const Eigen::Vector3d o(frames.origin + 3 * frame);
  for (int i : nodes) {
    if (i < 0 || i >= m.node_count()) throw ValidationError(who + ": node " + std::to_string(i) + " is out of range");
    const Eigen::Vector3d p(m.positions() + 3 * i);
    z.nodes.push_back(i);
    z.local.push_back(R.transpose() * (p - o));
  }
  return z;
}

void apply_zonal(Muscle& m, const std::vector<ZonalConstraint>& constraints, const Frames& frames) {
  std::vector<double> k(m.node_count(), 0.0);
  std::vector<double> goals(m.positions(), m.positions() + 3 * m.node_count());
  for (const ZonalConstraint& z : constraints) {
    if (z.frame < 0 || z.frame >= frames.n) throw ValidationError("zonal constraint: frame does not exist");
    for (size_t j = 0; j < z.nodes.size(); ++j) {
      const Eigen::Vector3d g = frames.to_world(z.frame, z.local[j]);
      k[z.nodes[j]] = z.stiffness;
      for (int c = 0; c < 3; ++c) goals[3 * z.nodes[j] + c] = g[c];
    }
  }
  if (k != m.goal_stiffness()) m.set_goal_stiffness(k);
  m.set_goal_positions(goals.data());
}

}  // namespace musclerig::muscle
