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

#include "musclerig/errors.h"
#include "musclerig/io/text_file.h"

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

using Setter = std::function<void(muscle::MuscleParams&, const Ctx&, const std::string& key, const std::string& v)>;

const std::vector<std::pair<std::string, Setter>>& keys() {
  using P = muscle::MuscleParams;
  static const std::vector<std::pair<std::string, Setter>> k = {
      {".IV FILE NAME", [](P& p, const Ctx& c, const std::string&, const std::string& v) {
         if (v.empty()) c.fail("'.IV FILE NAME' is empty");
         p.mesh_file = v;
       }},
      {"TIME STEP FOR THE SIMULATION", [](P& p, const Ctx& c, const std::string& k, const std::string& v) { p.time_step = number(c, k, v); }},
      {"DEGREE OF SUBDIVISION IN X", [](P& p, const Ctx& c, const std::string& k, const std::string& v) { p.points = integer(c, k, v); }},
      {"DEGREE OF SUBDIVISION IN Y", [](P& p, const Ctx& c, const std::string& k, const std::string& v) { p.slices = integer(c, k, v); }},
      {"ELASTICITY CONSTANT (H)", [](P& p, const Ctx& c, const std::string& k, const std::string& v) { p.elasticity_h = number(c, k, v); }},
      {"ELASTICITY CONSTANT (V)", [](P& p, const Ctx& c, const std::string& k, const std::string& v) { p.elasticity_v = number(c, k, v); }},
      {"CURVATURE CONSTANT (H)", [](P& p, const Ctx& c, const std::string& k, const std::string& v) { p.curvature_h = number(c, k, v); }},
      {"CURVATURE CONSTANT (V)", [](P& p, const Ctx& c, const std::string& k, const std::string& v) { p.curvature_v = number(c, k, v); }},
      {"TOTAL MASS", [](P& p, const Ctx& c, const std::string& k, const std::string& v) { p.total_mass = number(c, k, v); }},
      {"DAMPING", [](P& p, const Ctx& c, const std::string& k, const std::string& v) { p.damping = number(c, k, v); }},
      {"LENGTH STEPSIZE", [](P& p, const Ctx& c, const std::string& k, const std::string& v) { p.length_stepsize = number(c, k, v); }},
      {"INTEGRATOR", [](P& p, const Ctx& c, const std::string&, const std::string& v) {
         const std::string l = lower(v);
         if (l == "rk4") p.integrator = muscle::Integrator::RK4;
         else if (l == "implicit") p.integrator = muscle::Integrator::Implicit;
         else c.fail("'INTEGRATOR' must be rk4 or implicit, found '" + v + "'");
       }},
      {"VOLUME", [](P& p, const Ctx& c, const std::string&, const std::string& v) {
         const std::string l = lower(v);
         if (l == "approx") p.volume = muscle::VolumeMode::Approx;
         else if (l == "exact") p.volume = muscle::VolumeMode::Exact;
         else c.fail("'VOLUME' must be approx or exact, found '" + v + "'");
       }},
      {"ACTIVATION", [](P& p, const Ctx& c, const std::string& k, const std::string& v) { p.activation = number(c, k, v); }},
      {"MAX CONTRACTION", [](P& p, const Ctx& c, const std::string& k, const std::string& v) { p.max_contraction = number(c, k, v); }},
      {"FIBER STIFFNESS", [](P& p, const Ctx& c, const std::string& k, const std::string& v) { p.fiber_stiffness = number(c, k, v); }},
      {"SUBSTEPS", [](P& p, const Ctx& c, const std::string& k, const std::string& v) { p.substeps = integer(c, k, v); }},
      {"MODE", [](P& p, const Ctx& c, const std::string&, const std::string& v) {
         const std::string l = lower(v);
         if (l == "dynamic") p.mode = muscle::SolveMode::Dynamic;
         else if (l == "quasi-static") p.mode = muscle::SolveMode::QuasiStatic;
         else c.fail("'MODE' must be dynamic or quasi-static, found '" + v + "'");
       }},
      {"SHAPE STIFFNESS", [](P& p, const Ctx& c, const std::string& k, const std::string& v) { p.shape_stiffness = number(c, k, v); }},
      {"JIGGLE", [](P& p, const Ctx& c, const std::string& k, const std::string& v) { p.jiggle = number(c, k, v); }},
  };
  return k;
}

}  // namespace

muscle::MuscleParams parse_mms(const std::string& text, const std::string& file) {
  muscle::MuscleParams p;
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
    for (const auto& [name, set] : keys()) {
      if (folded == name) {
        if (seen.count(name)) c.fail("'" + name + "' is given twice (first at line " + std::to_string(seen[name]) + ")");
        seen[name] = line;
        set(p, vc, name, value);
        found = true;
        break;
      }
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
  std::ostringstream o;
  o << ".IV FILE NAME = " << p.mesh_file << "\n"
    << "TIME STEP FOR THE SIMULATION = " << num(p.time_step) << "\n"
    << "DEGREE OF SUBDIVISION IN X = " << p.points << "\n"
    << "DEGREE OF SUBDIVISION IN Y = " << p.slices << "\n"
    << "ELASTICITY CONSTANT (H) = " << num(p.elasticity_h) << "\n"
    << "ELASTICITY CONSTANT (V) = " << num(p.elasticity_v) << "\n"
    << "CURVATURE CONSTANT (H) = " << num(p.curvature_h) << "\n"
    << "CURVATURE CONSTANT (V) = " << num(p.curvature_v) << "\n"
    << "TOTAL MASS = " << num(p.total_mass) << "\n"
    << "DAMPING = " << num(p.damping) << "\n"
    << "LENGTH STEPSIZE = " << num(p.length_stepsize) << "\n";
  const muscle::MuscleParams d;
  if (p.integrator != d.integrator) o << "INTEGRATOR = " << (p.integrator == muscle::Integrator::RK4 ? "rk4" : "implicit") << "\n";
  if (p.volume != d.volume) o << "VOLUME = " << (p.volume == muscle::VolumeMode::Approx ? "approx" : "exact") << "\n";
  if (p.activation != d.activation) o << "ACTIVATION = " << num(p.activation) << "\n";
  if (p.max_contraction != d.max_contraction) o << "MAX CONTRACTION = " << num(p.max_contraction) << "\n";
  if (p.substeps != d.substeps) o << "SUBSTEPS = " << p.substeps << "\n";
  if (p.fiber_stiffness != d.fiber_stiffness) o << "FIBER STIFFNESS = " << num(p.fiber_stiffness) << "\n";
  if (p.mode != d.mode) o << "MODE = " << (p.mode == muscle::SolveMode::Dynamic ? "dynamic" : "quasi-static") << "\n";
  if (p.shape_stiffness != d.shape_stiffness) o << "SHAPE STIFFNESS = " << num(p.shape_stiffness) << "\n";
  if (p.jiggle != d.jiggle) o << "JIGGLE = " << num(p.jiggle) << "\n";
  return o.str();
}

std::string mms_mesh_path(const std::string& mms_path, const muscle::MuscleParams& p) {
  if (!p.mesh_file.empty() && p.mesh_file[0] == '/') return p.mesh_file;
  const size_t slash = mms_path.find_last_of('/');
  return slash == std::string::npos ? p.mesh_file : mms_path.substr(0, slash + 1) + p.mesh_file;
}

}  // namespace musclerig::io
