#include "musclerig/core/text_file.h"

#include <fstream>
#include <sstream>

#include "musclerig/core/errors.h"

namespace musclerig::io {

std::string read_text_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw ParseError(path, 0, 0, "cannot open the file");
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

}  // namespace musclerig::io
