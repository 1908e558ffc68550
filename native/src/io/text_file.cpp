#include "musclerig/io/text_file.h"

#include <fstream>
#include <sstream>

#include "musclerig/errors.h"

namespace musclerig::io {

std::string read_text_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw ParseError(path, 0, 0, "cannot open the file");
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

void write_text_file(const std::string& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  if (!out) throw Error(path + ": cannot open the file for writing");
  out << text;
  if (!out) throw Error(path + ": writing failed");
}

}  // namespace musclerig::io
