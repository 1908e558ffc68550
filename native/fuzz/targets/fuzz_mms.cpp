// .mms muscle parameter files: the reader (every row of the parameter table) and the validation
// of what it read; a file that passes is written back and read again.
#include <cstdint>
#include <string>

#include "../fuzz_common.h"
#include "musclerig/io/mms_io.h"

using namespace musclerig;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  return fuzz::run_expecting_errors([&] {
    muscle::MuscleParams p = io::parse_mms(text, "fuzz.mms");
    p.validate("fuzz.mms");
    const std::string again = io::write_mms(p);
    try {
      io::parse_mms(again, "fuzz.mms (rewritten)").validate("fuzz.mms (rewritten)");
    } catch (const Error&) {
      __builtin_trap();  // the writer gave text its own reader refuses
    }
  });
}
