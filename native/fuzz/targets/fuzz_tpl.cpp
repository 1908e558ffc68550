// .tpl skeleton templates (Appendix A): the block format, the template, the skeleton built from
// it (with the default limits) and forward kinematics at the zero pose and at clamped DOFs.
#include <cstdint>
#include <string>

#include "../fuzz_common.h"
#include "musclerig/io/block_format.h"
#include "musclerig/io/template_io.h"
#include "musclerig/skeleton/kinematics.h"
#include "musclerig/skeleton/skeleton.h"

using namespace musclerig;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  return fuzz::run_expecting_errors([&] {
    io::parse_blocks(text, "fuzz.tpl");
    const skeleton::Template tpl = io::parse_template(text, "fuzz.tpl");
    const skeleton::Skeleton sk = skeleton::build_skeleton(tpl, nullptr);
    skeleton::SkeletonState st = skeleton::make_state(sk);
    for (size_t i = 0; i < st.q.size(); ++i) st.q[i] = (i % 3 == 0) ? 2.5 : -0.75;
    skeleton::clamp_to_limits(sk, st.q.data());
    skeleton::forward_kinematics(sk, st);
  });
}
