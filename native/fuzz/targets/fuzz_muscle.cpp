// Mesh geometry on its way to a simulated muscle: a closed but possibly degenerate shape from the
// bytes, resampled into a grid, made a muscle (any grid size, line ends, stiffness, integrator,
// volume mode) and stepped; positions must stay finite (instability recovered, never shown).
#include <cmath>
#include <cstdint>

#include "../fuzz_common.h"
#include "musclerig/mesh/trimesh.h"
#include "musclerig/muscle/muscle.h"
#include "musclerig/muscle/params.h"
#include "musclerig/muscle/resample.h"

using namespace musclerig;

namespace {

// Bytes -> a closed but possibly degenerate shape (an ellipsoid with any axes, some vertices
// displaced), any grid size, line ends and stiffness -> resampling -> a muscle -> a few steps.
void muscle_from(const uint8_t* data, size_t size) {
  size_t at = 0;
  const auto next = [&]() -> int { return size ? data[at++ % size] : 0; };
  const double ax = next() * 0.5, ay = next() * 0.5, az = next() * 0.5;
  mesh::TriMesh m = mesh::ellipsoid(ax, ay, az, 2 + next() % 8, 3 + next() % 10);
  for (int k = next() % 16; k > 0; --k) {
    const int v = next() % static_cast<int>(m.V.rows());
    for (int d = 0; d < 3; ++d) m.V(v, d) += (next() - 128) * 0.25;
  }
  mesh::validate_closed(m);
  Eigen::Vector3d a, b;
  muscle::principal_axis(m, a, b);
  if (next() % 2)
    for (int d = 0; d < 3; ++d) {
      a[d] += (next() - 128) * 0.25;
      b[d] += (next() - 128) * 0.25;
    }
  muscle::MuscleParams p = muscle::thesis_params();  // the thesis's model
  p.slices = 1 + next() % 8;
  p.points = 3 + next() % 8;
  p.elasticity_h = next() * next() * 0.1;
  p.elasticity_v = next() * next() * 0.1;
  p.curvature_h = next() * next() * 0.1;
  p.curvature_v = next() * next() * 0.1;
  p.damping = next() * 0.05;
  p.time_step = 0.001 + next() * 0.001;
  p.integrator = next() % 2 ? muscle::Integrator::RK4 : muscle::Integrator::Implicit;
  p.volume = next() % 2 ? muscle::VolumeMode::Approx : muscle::VolumeMode::Exact;
  p.activation = next() / 255.0;
  p.fiber_stiffness = next() * 0.1;
  p.validate("fuzz");
  muscle::MuscleGrid g = muscle::resample(m, p.slices, p.points, a, b);
  muscle::Muscle mu(g, p, "fuzz");
  for (int f = 0; f < 3; ++f) {
    const Eigen::Vector3d d((next() - 128) * 0.1, (next() - 128) * 0.1, (next() - 128) * 0.1);
    mu.set_belly(a + d, b - d);
    mu.step(1.0 / 24);
    for (int i = 0; i < 3 * mu.node_count(); ++i)
      if (!std::isfinite(mu.positions()[i])) __builtin_trap();  // instability must be recovered, never shown
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  return fuzz::run_expecting_errors([&] { muscle_from(data, size); });
}
