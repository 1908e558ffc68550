// Shared by the libFuzzer targets (one per reader family, see docs/fuzzing.md): the rule that
// every input ends in a value or a musclerig::Error, and a file on disk for readers that take a path.
//
// Anything else (another exception, a sanitizer report, a trap, a hang past -timeout) is a crash:
// libFuzzer writes the input as crash-<sha1> (or timeout-/oom-) under -artifact_prefix.
#pragma once

#include <fcntl.h>
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "musclerig/core/errors.h"

namespace musclerig::fuzz {

// A path holding `size` bytes, named *.<ext> (readers choose the format by extension); removed
// by the destructor. In /dev/shm when there is one, so the disk is left alone.
class TempFile {
 public:
  TempFile(const uint8_t* data, size_t size, const std::string& ext) {
    const char* dir = access("/dev/shm", W_OK) == 0 ? "/dev/shm" : "/tmp";
    path_ = std::string(dir) + "/musclerig-fuzz-XXXXXX." + ext;
    const int fd = mkstemps(&path_[0], static_cast<int>(ext.size()) + 1);
    if (fd < 0) {
      path_.clear();
      return;
    }
    size_t at = 0;
    while (at < size) {
      const ssize_t w = write(fd, data + at, size - at);
      if (w <= 0) break;
      at += static_cast<size_t>(w);
    }
    close(fd);
    ok_ = at == size;
  }
  ~TempFile() {
    if (!path_.empty()) unlink(path_.c_str());
  }
  TempFile(const TempFile&) = delete;
  TempFile& operator=(const TempFile&) = delete;
  bool ok() const { return ok_; }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
  bool ok_ = false;
};

// Runs `body`; a musclerig::Error (ParseError, ValidationError) is the expected end of bad input.
// MUSCLERIG_FUZZ_VERBOSE=1 prints each such error (to see where seeds end when reproducing).
template <class F>
int run_expecting_errors(F&& body) {
  static const bool verbose = std::getenv("MUSCLERIG_FUZZ_VERBOSE") != nullptr;
  try {
    body();
    if (verbose) std::fprintf(stderr, "fuzz: accepted\n");
  } catch (const Error& e) {
    if (verbose) std::fprintf(stderr, "fuzz: %s\n", e.what());
  }
  return 0;
}

}  // namespace musclerig::fuzz
