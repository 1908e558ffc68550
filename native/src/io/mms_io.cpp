#include "musclerig/io/mms_io.h"

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <functional>
#include <map>
#include <sstream>
#include <vector>

#include "musclerig/core/errors.h"
#include "musclerig/core/text_file.h"

namespace musclerig::io {
namespace {

std::string trim(const std::string& s) {
  const size_t a = s.find_first_not_of(" \t\r");
  if (a == std::string::npos) return "";
  const size_t b = s.find_last_not_of(" \t\r");
  return s.substr(a, b - a + 1);
}

std::string lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

struct Ctx {
  const std::string& file;
  int line;
  int column;
  [[noreturn]] void fail(const std::string& m) const { throw ParseError(file, line, column, m); }
};

double number(const Ctx& c, const std::string& key, const std::string& v) {
  const char* s = v.c_str();
  char* end = nullptr;
  errno = 0;
  const double d = std::strtod(s, &end);
  if (v.empty() || end == s || *end != '\0') c.fail("'" + key + "' needs a number, found '" + v + "'");
  if (errno == ERANGE || !std::isfinite(d)) c.fail("'" + key + "': '" + v + "' is not a finite number");
  return d;
}

int integer(const Ctx& c, const std::string& key, const std::string& v) {
  const double d = number(c, key, v);
  if (d != std::floor(d) || std::abs(d) > 1e9) c.fail("'" + key + "' needs a whole number, found '" + v + "'");
  return static_cast<int>(d);
}

// Sets parameter `i` from its text, as its kind reads: a number, a whole number, or a choice.
void set_from_text(muscle::MuscleParams& p, int i, const Ctx& c, const std::string& key, const std::string& v) {
  const muscle::ParamInfo& info = muscle::muscle_param_table()[i];
  if (info.kind == muscle::ParamKind::Enum) {
    const auto choices = muscle::param_choices(info);
    const std::string l = lower(v);
    for (size_t k = 0; k < choices.size(); ++k)
      if (l == choices[k]) return muscle::set_param(p, i, static_cast<double>(k));
    c.fail("'" + key + "' must be " + muscle::param_range_text(info) + ", found '" + v + "'");
  }
  muscle::set_param(p, i, info.kind == muscle::ParamKind::Int ? integer(c, key, v) : number(c, key, v));
}

}  // namespace

constexpr const char* kMeshKey = ".IV FILE NAME";

muscle::MuscleParams parse_mms(const std::string& text, const std::string& file) {
  // A key the file does not give takes the thesis's value: a file in Figure 4.19's format, without
  // MuscleRig's extension keys, describes the thesis's own model.
  muscle::MuscleParams p = muscle::thesis_params();
  std::map<std::string, int> seen;
  std::istringstream in(text);
  std::string raw;
  int line = 0;
  while (std::getline(in, raw)) {
    ++line;
    const std::string t = trim(raw);
    if (t.empty() || t[0] == '#') continue;
    const size_t eq = raw.find('=');
    const int col = static_cast<int>(raw.find_first_not_of(" \t")) + 1;
    Ctx c{file, line, col};
    if (eq == std::string::npos) c.fail("expected 'KEY = value', found '" + t + "'");
    std::string key = trim(raw.substr(0, eq));
    // Keys compare with runs of spaces folded, exactly otherwise (as Figure 4.19 prints them).
    std::string folded;
    for (char ch : key)
      if (!(ch == ' ' && !folded.empty() && folded.back() == ' ')) folded += ch;
    const std::string value = trim(raw.substr(eq + 1));
    Ctx vc{file, line, static_cast<int>(eq) + 2};
    bool found = false;
    const int i = folded == kMeshKey ? -1 : muscle::find_param(folded);
    const bool known = folded == kMeshKey || (i >= 0 && folded == muscle::muscle_param_table()[i].mms_key);
    if (known) {
      if (seen.count(folded)) c.fail("'" + folded + "' is given twice (first at line " + std::to_string(seen[folded]) + ")");
      seen[folded] = line;
      if (i < 0) {
        if (value.empty()) vc.fail("'.IV FILE NAME' is empty");
        p.mesh_file = value;
      } else {
        set_from_text(p, i, vc, folded, value);
      }
      found = true;
    }
    if (!found) c.fail("unknown key '" + key + "'");
  }
  if (!seen.count(".IV FILE NAME")) throw ParseError(file, line, 1, "no '.IV FILE NAME = ...' line: the muscle shape is missing");
  try {
    p.validate(file);
  } catch (const ValidationError& e) {
    // Point at the line of the offending key where we can.
    const std::string what = e.what();
    for (const auto& [name, at] : seen)
      if (what.find(": " + name + " =") != std::string::npos) throw ParseError(file, at, 1, what.substr(file.size() + 2));
    throw;
  }
  return p;
}

muscle::MuscleParams read_mms(const std::string& path) {
  return parse_mms(read_text_file(path), path);
}

namespace {

// Numbers as Figure 4.19 prints them: "5.0", "0.4", "16.0".
std::string num(double v) {
  char buf[64];
  if (v == std::floor(v) && std::abs(v) < 1e15) {
    std::snprintf(buf, sizeof buf, "%.1f", v);
  } else {
    std::snprintf(buf, sizeof buf, "%.10g", v);
  }
  return buf;
}

}  // namespace

std::string write_mms(const muscle::MuscleParams& p) {
  // Figure 4.19's keys always, in its order; MuscleRig's extensions where they differ from the
  // thesis's model (what a missing key means to the reader).
  std::ostringstream o;
  o << kMeshKey << " = " << p.mesh_file << "\n";
  const auto& t = muscle::muscle_param_table();
  for (int pass = 0; pass < 2; ++pass)
    for (size_t i = 0; i < t.size(); ++i) {
      const muscle::ParamInfo& info = t[i];
      const bool figure = info.flags & muscle::kFigure;
      const double v = muscle::get_param(p, static_cast<int>(i));
      if (figure != (pass == 0) || (!figure && v == info.thesis_value)) continue;
      o << info.mms_key << " = ";
      if (info.kind == muscle::ParamKind::Enum)
        o << muscle::param_choices(info).at(static_cast<size_t>(v));
      else if (info.kind == muscle::ParamKind::Int)
        o << static_cast<long long>(v);
      else
        o << num(v);
      o << "\n";
    }
  return o.str();
}

std::string mms_mesh_path(const std::string& mms_path, const muscle::MuscleParams& p) {
  if (!p.mesh_file.empty() && p.mesh_file[0] == '/') return p.mesh_file;
  const size_t slash = mms_path.find_last_of('/');
  return slash == std::string::npos ? p.mesh_file : mms_path.substr(0, slash + 1) + p.mesh_file;
}

}  // namespace musclerig::io
