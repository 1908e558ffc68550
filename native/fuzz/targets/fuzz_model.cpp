// .M model files (thesis 5.3-5.4): the instance reader; a file that parses is written in canonical
// form and read again (write_model_file must give text its own reader accepts).
#include <cstdint>
#include <string>

#include "../fuzz_common.h"
#include "musclerig/io/model_file.h"

using namespace musclerig;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  return fuzz::run_expecting_errors([&] {
    const io::ModelFile m = io::parse_model_file(text, "fuzz.M");
    const std::string again = io::write_model_file(m);
    io::ModelFile m2;
    try {
      m2 = io::parse_model_file(again, "fuzz.M (rewritten)");
    } catch (const Error&) {
      __builtin_trap();  // the writer gave text its own reader refuses
    }
    if (m2.instances.size() != m.instances.size()) __builtin_trap();  // the writer lost an instance
  });
}
