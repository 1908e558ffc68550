// .jts joint limits (Appendix A): the limits, then the sample newton skeleton built with them and
// posed at every DOF's minimum and maximum (clamped), so limits that parse are also used.
#include <cstdint>
#include <string>

#include "../fuzz_common.h"
#include "musclerig/io/template_io.h"
#include "musclerig/skeleton/kinematics.h"
#include "musclerig/skeleton/skeleton.h"

#ifndef MUSCLERIG_SAMPLES_DIR
#error "define MUSCLERIG_SAMPLES_DIR"
#endif

using namespace musclerig;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const skeleton::Template newton = io::read_template(MUSCLERIG_SAMPLES_DIR "/newton.tpl");
  const std::string text(reinterpret_cast<const char*>(data), size);
  return fuzz::run_expecting_errors([&] {
    const skeleton::JointLimits limits = io::parse_joint_limits(text, "fuzz.jts");
    const skeleton::Skeleton sk = skeleton::build_skeleton(newton, &limits);
    skeleton::SkeletonState st = skeleton::make_state(sk);
    for (size_t i = 0; i < st.q.size(); ++i) st.q[i] = i % 2 ? sk.dof_min[i] - 1.0 : sk.dof_max[i] + 1.0;
    skeleton::clamp_to_limits(sk, st.q.data());
    skeleton::forward_kinematics(sk, st);
  });
}
