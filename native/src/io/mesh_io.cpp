#include "musclerig/io/mesh_io.h"

#include <cctype>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <sstream>
#include <vector>

#include <OpenMesh/Core/IO/MeshIO.hh>
#include <OpenMesh/Core/Mesh/PolyMesh_ArrayKernelT.hh>
#include <OpenMesh/Core/System/omstream.hh>

#include "musclerig/core/errors.h"
#include "musclerig/core/text_file.h"

namespace musclerig::io {
namespace {

std::string lower_extension(const std::string& path) {
  const size_t dot = path.find_last_of('.');
  if (dot == std::string::npos) return "";
  std::string ext = path.substr(dot + 1);
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return ext;
}

void fan(std::vector<int>& tris, const std::vector<int>& poly) {
  for (size_t k = 1; k + 1 < poly.size(); ++k) {
    tris.push_back(poly[0]);
    tris.push_back(poly[k]);
    tris.push_back(poly[k + 1]);
  }
}

mesh::TriMesh to_mesh(const std::vector<double>& xyz, const std::vector<int>& tris, const std::string& name) {
  mesh::TriMesh m;
  m.name = name;
  m.V = Eigen::Map<const mesh::Vertices>(xyz.data(), static_cast<Eigen::Index>(xyz.size() / 3), 3);
  m.F = Eigen::Map<const mesh::Faces>(tris.data(), static_cast<Eigen::Index>(tris.size() / 3), 3);
  return m;
}

// --- Open Inventor: the Coordinate3 `point [...]` and IndexedFaceSet `coordIndex [...]` fields ----
class IvReader {
 public:
  IvReader(const std::string& text, const std::string& file) : c_(text), file_(file) {}

  mesh::TriMesh read() {
    if (c_.text.rfind("#Inventor", 0) != 0) fail(1, 1, "not an Open Inventor file (expected a '#Inventor' header)");
    std::vector<double> xyz;
    std::vector<int> tris;
    int base = 0;
    while (next_word()) {
      if (word_ == "point") {
        base = static_cast<int>(xyz.size() / 3);
        expect('[');
        read_numbers(xyz, true);
        if (xyz.size() % 3) fail(wl_, wc_, "point list length is not a multiple of 3");
      } else if (word_ == "coordIndex") {
        expect('[');
        std::vector<double> idx;
        read_numbers(idx, false);
        std::vector<int> poly;
        for (double d : idx) {
          int i = static_cast<int>(d);
          if (i < 0) {
            fan(tris, poly);
            poly.clear();
          } else {
            poly.push_back(base + i);
          }
        }
        fan(tris, poly);
      }
    }
    if (xyz.empty() || tris.empty()) fail(1, 1, "no Coordinate3 points or IndexedFaceSet faces found");
    const int nv = static_cast<int>(xyz.size() / 3);
    for (int i : tris)
      if (i >= nv) fail(1, 1, "coordIndex " + std::to_string(i) + " is out of range (" + std::to_string(nv) + " points)");
    return to_mesh(xyz, tris, file_);
  }

 private:
  [[noreturn]] void fail(int line, int col, const std::string& msg) { throw ParseError(file_, line, col, msg); }
  void skip() {
    while (!c_.done()) {
      if (c_.peek() == '#') {
        while (!c_.done() && c_.peek() != '\n') c_.advance();
      } else if (std::isspace(static_cast<unsigned char>(c_.peek())) || c_.peek() == ',') {
        c_.advance();
      } else {
        break;
      }
    }
  }
  bool next_word() {
    for (;;) {
      skip();
      if (c_.done()) return false;
      if (std::isalpha(static_cast<unsigned char>(c_.peek()))) {
        wl_ = c_.line;
        wc_ = c_.column;
        size_t a = c_.i;
        while (!c_.done() && (std::isalnum(static_cast<unsigned char>(c_.peek())) || c_.peek() == '_')) c_.advance();
        word_ = c_.text.substr(a, c_.i - a);
        return true;
      }
      c_.advance();
    }
  }
  void expect(char c) {
    skip();
    if (c_.done() || c_.peek() != c) fail(c_.line, c_.column, std::string("expected '") + c + "' after '" + word_ + "'");
    c_.advance();
  }
  void read_numbers(std::vector<double>& out, bool allow_float) {
    for (;;) {
      skip();
      if (c_.done()) fail(wl_, wc_, "'" + word_ + "' list opened here is not closed with ']'");
      if (c_.peek() == ']') {
        c_.advance();
        return;
      }
      const int l = c_.line, c = c_.column;
      const char* start = c_.text.c_str() + c_.i;
      char* end = nullptr;
      double v = std::strtod(start, &end);
      if (end == start) fail(l, c, "bad number in '" + word_ + "'");
      if (!std::isfinite(v)) fail(l, c, "number is not finite");
      if (!allow_float && (std::abs(v) > 2147483647.0 || v != std::trunc(v)))
        fail(l, c, "coordIndex must be whole numbers (vertex indices, or -1 to end a face)");
      while (c_.text.c_str() + c_.i < end) c_.advance();
      out.push_back(v);
    }
  }

  TextCursor c_;
  const std::string& file_;
  int wl_ = 1, wc_ = 1;
  std::string word_;
};

using PolyMesh = OpenMesh::PolyMesh_ArrayKernelT<>;

// OpenMesh reports problems (e.g. complex, non-manifold faces it drops) on its error stream.
struct CapturedOmErr {
  std::ostringstream text;
  CapturedOmErr() {
    omerr().disconnect(std::cerr);
    omerr().connect(text);
  }
  ~CapturedOmErr() {
    omerr().disconnect(text);
    omerr().connect(std::cerr);
  }
};

}  // namespace

mesh::TriMesh read_mesh(const std::string& path) {
  const std::string ext = lower_extension(path);
  {
    std::ifstream probe(path, std::ios::binary);
    if (!probe) throw ParseError(path, 0, 0, "cannot open the file");
  }
  if (ext == "iv") {
    return IvReader(read_text_file(path), path).read();
  }
  if (ext != "obj" && ext != "ply" && ext != "off" && ext != "stl")
    throw ParseError(path, 0, 0, "unsupported mesh format '." + ext + "' (use .obj, .ply, .off, .stl or .iv)");
  PolyMesh pm;
  OpenMesh::IO::Options opt;
  CapturedOmErr err;
  if (!OpenMesh::IO::read_mesh(pm, path, opt)) {
    std::string why = err.text.str();
    if (!why.empty() && why.back() == '\n') why.pop_back();
    throw ParseError(path, 0, 0, "cannot read the mesh" + (why.empty() ? std::string() : ": " + why));
  }
  if (err.text.str().find("complex") != std::string::npos)
    throw ValidationError("mesh '" + path + "': not manifold: faces were dropped as complex (" +
                          std::to_string(pm.n_faces()) + " faces kept)");
  std::vector<double> xyz;
  xyz.reserve(3 * pm.n_vertices());
  for (auto v : pm.vertices()) {
    const auto& p = pm.point(v);
    xyz.insert(xyz.end(), {p[0], p[1], p[2]});
  }
  std::vector<int> tris;
  for (auto f : pm.faces()) {
    std::vector<int> poly;
    for (auto v : pm.fv_range(f)) poly.push_back(v.idx());
    fan(tris, poly);
  }
  if (tris.empty()) throw ParseError(path, 0, 0, "the mesh has no faces");
  return to_mesh(xyz, tris, path);
}

void write_obj(const std::string& path, const mesh::Vertices& V, const mesh::Faces& F) {
  std::FILE* f = std::fopen(path.c_str(), "w");
  if (!f) throw Error(path + ": cannot open the file for writing");
  for (Eigen::Index i = 0; i < V.rows(); ++i) std::fprintf(f, "v %.6f %.6f %.6f\n", V(i, 0), V(i, 1), V(i, 2));
  for (Eigen::Index i = 0; i < F.rows(); ++i) std::fprintf(f, "f %d %d %d\n", F(i, 0) + 1, F(i, 1) + 1, F(i, 2) + 1);
  if (std::fclose(f) != 0) throw Error(path + ": writing failed");
}

}  // namespace musclerig::io
