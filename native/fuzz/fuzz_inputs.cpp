// libFuzzer target over everything MuscleRig reads from users: the text formats (.tpl, .jts, .mms,
// .M, Open Inventor meshes) and mesh geometry on its way to a simulated muscle. Any input must
// end in a value or a musclerig::Error, never in a crash, a sanitizer report or a hang.
//
//   make fuzz                      (builds build/fuzz/fuzz_inputs with clang, ASan and UBSan)
//   (it seeds from samples/ and native/fuzz/seeds; FUZZ_SECONDS sets the time)
//
// The first byte picks the reader; the rest is its input.
#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "musclerig/core/errors.h"
#include "musclerig/io/block_format.h"
#include "musclerig/io/mesh_io.h"
#include "musclerig/io/mms_io.h"
#include "musclerig/io/model_file.h"
#include "musclerig/io/template_io.h"
#include "musclerig/mesh/trimesh.h"
#include "musclerig/muscle/muscle.h"
#include "musclerig/muscle/resample.h"
#include "musclerig/skeleton/kinematics.h"
#include "musclerig/skeleton/skeleton.h"

using namespace musclerig;

namespace {

void skeleton_from(const std::string& text) {
  const skeleton::Template tpl = io::parse_template(text, "fuzz.tpl");
  const skeleton::Skeleton sk = skeleton::build_skeleton(tpl, nullptr);
  skeleton::SkeletonState state = skeleton::make_state(sk);
  skeleton::forward_kinematics(sk, state);
}

void inventor_mesh(const std::string& text) {
  char path[] = "/tmp/musclerig-fuzz-XXXXXX.iv";
  const int fd = mkstemps(path, 3);
  if (fd < 0) return;
  const bool written = write(fd, text.data(), text.size()) == static_cast<ssize_t>(text.size());
  close(fd);
  try {
    if (written) io::read_mesh(path);
  } catch (...) {
    unlink(path);
    throw;
  }
  unlink(path);
}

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
  muscle::MuscleParams p = thesis_params();  // the thesis's model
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
  if (size < 1) return 0;
  const std::string text(reinterpret_cast<const char*>(data + 1), size - 1);
  try {
    switch (data[0] % 7) {
      case 0: skeleton_from(text); break;
      case 1: io::parse_joint_limits(text, "fuzz.jts"); break;
      case 2: io::parse_mms(text, "fuzz.mms").validate("fuzz"); break;
      case 3: io::parse_model_file(text, "fuzz.M"); break;
      case 4: io::parse_blocks(text, "fuzz.tpl"); break;
      case 5: inventor_mesh(text); break;
      default: muscle_from(data + 1, size - 1); break;
    }
  } catch (const Error&) {
    // The expected outcome for bad input: a named error.
  }
  return 0;
}
