#include "musclerig/io/mesh_io.h"

#include <algorithm>
#include <array>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <map>
#include <vector>

#include "musclerig/core/errors.h"
#include "musclerig/core/text_file.h"
#include "musclerig/io/limits.h"

namespace musclerig::io {
namespace {

std::string lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

std::string lower_extension(const std::string& path) {
  const size_t dot = path.find_last_of('.');
  return dot == std::string::npos ? "" : lower(path.substr(dot + 1));
}

// Coordinates and fanned triangles as a reader finds them. Every index is checked by the reader
// before it gets here; `to_mesh` checks the totals fit the mesh's int indices.
struct MeshParts {
  const std::string& file;
  std::vector<double> xyz;
  std::vector<int> tris;

  std::int64_t vertex_count() const { return static_cast<std::int64_t>(xyz.size() / 3); }
  void vertex(double x, double y, double z) { xyz.insert(xyz.end(), {x, y, z}); }
  void polygon(const std::vector<int>& poly) {
    for (size_t k = 1; k + 1 < poly.size(); ++k) tris.insert(tris.end(), {poly[0], poly[k], poly[k + 1]});
  }
  mesh::TriMesh to_mesh() const {
    if (vertex_count() > std::numeric_limits<int>::max())
      throw ParseError(file, 1, 1, "more vertices than a mesh can index");
    if (tris.empty()) throw ParseError(file, 1, 1, "the mesh has no faces");
    mesh::TriMesh m;
    m.name = file;
    m.V = Eigen::Map<const mesh::Vertices>(xyz.data(), static_cast<Eigen::Index>(xyz.size() / 3), 3);
    m.F = Eigen::Map<const mesh::Faces>(tris.data(), static_cast<Eigen::Index>(tris.size() / 3), 3);
    return m;
  }
};

// A word of a text mesh file and where it stands.
struct Word {
  std::string text;
  TextPos pos;
};

// Words of a text file, separated by white space (and `separators`), `comment` to the end of a line
// skipped; each of `singles` is a word of its own. next_on_line() stops at the end of the line (OBJ,
// OFF and PLY are line-oriented).
class Words {
 public:
  Words(const std::string& text, const std::string& file, char comment, const char* separators = "",
        const char* singles = "")
      : c_(text), file_(file), comment_(comment), separators_(separators), singles_(singles) {}

  TextPos pos() const { return c_.pos(); }
  size_t offset() const { return c_.i; }
  std::int64_t remaining() const { return static_cast<std::int64_t>(c_.text.size() - c_.i); }
  [[noreturn]] void fail(TextPos p, const std::string& msg) const { throw ParseError(file_, p.line, p.column, msg); }

  // The next word on this line; false at its end (the cursor then stands at the newline).
  bool next_on_line(Word& w) {
    skip(false);
    if (c_.done() || c_.peek() == '\n') return false;
    take(w);
    return true;
  }
  // The next word anywhere; false at the end of the file.
  bool next(Word& w) {
    skip(true);
    if (c_.done()) return false;
    take(w);
    return true;
  }
  Word need(const char* what) {
    Word w;
    if (!next(w)) fail(c_.pos(), std::string("unexpected end of file: expected ") + what);
    return w;
  }
  // Where the next word (on any line) starts.
  TextPos next_pos() {
    skip(true);
    return c_.pos();
  }
  // Skips the rest of the line and its newline.
  void end_line() {
    while (!c_.done() && c_.peek() != '\n') c_.advance();
    if (!c_.done()) c_.advance();
  }

 private:
  bool is_space(char ch) const {
    return ch == ' ' || ch == '\t' || ch == '\r' || ch == '\f' || ch == '\v' || (ch && std::strchr(separators_, ch));
  }
  bool is_single(char ch) const { return ch && std::strchr(singles_, ch); }
  void skip(bool newlines) {
    while (!c_.done()) {
      const char ch = c_.peek();
      if (comment_ && ch == comment_) {
        while (!c_.done() && c_.peek() != '\n') c_.advance();
      } else if (is_space(ch) || (newlines && ch == '\n')) {
        c_.advance();
      } else {
        break;
      }
    }
  }
  void take(Word& w) {
    w.pos = c_.pos();
    const size_t a = c_.i;
    if (is_single(c_.peek())) {
      c_.advance();
    } else {
      while (!c_.done() && !is_space(c_.peek()) && c_.peek() != '\n' && !(comment_ && c_.peek() == comment_) &&
             !is_single(c_.peek()))
        c_.advance();
    }
    w.text = c_.text.substr(a, c_.i - a);
  }

  TextCursor c_;
  const std::string& file_;
  char comment_;
  const char* separators_;
  const char* singles_;
};

// A finite number, or ParseError at the word.
double real(const Words& in, const Word& w, const char* what) {
  char* end = nullptr;
  const double v = std::strtod(w.text.c_str(), &end);
  if (w.text.empty() || end != w.text.c_str() + w.text.size())
    in.fail(w.pos, std::string("expected a number for ") + what + ", found '" + w.text + "'");
  if (!std::isfinite(v)) in.fail(w.pos, std::string(what) + ": '" + w.text + "' is not a finite number");
  return v;
}

// A whole number, or ParseError at the word (no silent wrap: out of int64 is an error too).
std::int64_t whole(const Words& in, const Word& w, const char* what) {
  char* end = nullptr;
  errno = 0;
  const long long v = std::strtoll(w.text.c_str(), &end, 10);
  if (w.text.empty() || end != w.text.c_str() + w.text.size())
    in.fail(w.pos, std::string("expected a whole number for ") + what + ", found '" + w.text + "'");
  if (errno == ERANGE) in.fail(w.pos, std::string(what) + " " + w.text + " is out of range");
  return v;
}

// A vertex index checked against the vertices there are (0-based).
int vertex_index(const Words& in, const Word& w, std::int64_t i, std::int64_t count, const std::string& written) {
  if (i < 0 || i >= count)
    in.fail(w.pos, "vertex index " + written + " is out of range (" + std::to_string(count) + " vertices)");
  return static_cast<int>(i);
}

// --- OBJ: `v x y z` and `f i[/t[/n]] ...` (1-based, negative counting back from the last vertex
// read; a corner names a vertex read before it); other records are ignored ---------------------------
mesh::TriMesh read_obj(const std::string& text, const std::string& file) {
  Words in(text, file, '#');
  MeshParts out{file, {}, {}};
  std::vector<int> poly;
  Word w, c;
  while (in.next(w)) {
    if (w.text == "v") {
      double p[3];
      for (double& x : p) {
        if (!in.next_on_line(c)) in.fail(in.pos(), "a vertex needs 3 coordinates");
        x = real(in, c, "a vertex coordinate");
      }
      out.vertex(p[0], p[1], p[2]);
    } else if (w.text == "f") {
      poly.clear();
      while (in.next_on_line(c)) {
        c.text.resize(std::min(c.text.size(), c.text.find('/')));
        const std::int64_t i = whole(in, c, "a face corner"), n = out.vertex_count();
        poly.push_back(vertex_index(in, c, i < 0 ? n + i : i - 1, n, c.text));
      }
      if (poly.size() < 3) in.fail(w.pos, "a face needs at least 3 corners, has " + std::to_string(poly.size()));
      out.polygon(poly);
    }
    in.end_line();
  }
  return out.to_mesh();
}

// --- OFF: [ST][C][N][4]OFF, counts, vertices (x y z, the rest of the line ignored), faces (n i...) --
mesh::TriMesh read_off(const std::string& text, const std::string& file) {
  Words in(text, file, '#');
  MeshParts out{file, {}, {}};
  const Word head = in.need("the OFF header");
  const std::string h = head.text;
  if (h.size() < 3 || h.compare(h.size() - 3, 3, "OFF") != 0) in.fail(head.pos, "not an OFF file (expected an 'OFF' header)");
  if (h.find('4') != std::string::npos || h.find('n') != std::string::npos)
    in.fail(head.pos, "'" + h + "': only 3D OFF files are supported");
  Word nv_w;  // the counts may follow the header on its line
  if (!in.next_on_line(nv_w)) nv_w = in.need("the vertex count");
  if (nv_w.text == "BINARY") in.fail(nv_w.pos, "binary OFF is not supported (write it as text)");
  const Word nf_w = in.need("the face count");
  const std::int64_t nv = whole(in, nv_w, "the vertex count"), nf = whole(in, nf_w, "the face count");
  Word ne_w;
  if (in.next_on_line(ne_w)) whole(in, ne_w, "the edge count");
  in.end_line();
  // The shortest vertex is "0 0 0\n" (6 bytes), the shortest face "3 0 1 2\n" (8).
  check_count_fits(nv, 6, in.remaining() + 1, file, nv_w.pos, "vertices");
  check_count_fits(nf, 8, in.remaining() + 1 - checked_mul(nv, 6, file, nv_w.pos, "vertex bytes"), file, nf_w.pos,
                   "faces");
  out.xyz.reserve(static_cast<size_t>(3 * nv));
  Word c;
  for (std::int64_t k = 0; k < nv; ++k) {
    double p[3];
    for (double& x : p) x = real(in, in.need("a vertex coordinate"), "a vertex coordinate");
    out.vertex(p[0], p[1], p[2]);
    in.end_line();
  }
  std::vector<int> poly;
  for (std::int64_t k = 0; k < nf; ++k) {
    const Word n_w = in.need("a face");
    const std::int64_t n = whole(in, n_w, "a face's corner count");
    if (n < 3) in.fail(n_w.pos, "a face needs at least 3 corners, has " + std::to_string(n));
    check_count_fits(n, 2, in.remaining(), file, n_w.pos, "face corners");  // " 0" each
    poly.clear();
    for (std::int64_t j = 0; j < n; ++j) {
      if (!in.next_on_line(c)) in.fail(in.pos(), "the face has " + std::to_string(j) + " of its " + std::to_string(n) + " corners on its line");
      poly.push_back(vertex_index(in, c, whole(in, c, "a face corner"), nv, c.text));
    }
    out.polygon(poly);
    in.end_line();
  }
  return out.to_mesh();
}

// --- PLY: ASCII and binary (both byte orders); x, y, z of `vertex`, `vertex_indices` of `face` -------
struct PlyProperty {
  std::string name;
  int type = 0;        // bytes of the scalar (or of the list's items)
  bool real = false;   // float or double
  bool is_signed = false;
  bool list = false;
  int count_type = 0;  // bytes of the list's count
  bool count_signed = false;
};

struct PlyElement {
  std::string name;
  std::int64_t count = 0;
  TextPos pos;
  std::vector<PlyProperty> props;
};

bool ply_type(const std::string& t, int& bytes, bool& real, bool& is_signed) {
  static const struct { const char* a; const char* b; int bytes; bool real, is_signed; } types[] = {
      {"char", "int8", 1, false, true},     {"uchar", "uint8", 1, false, false},  {"short", "int16", 2, false, true},
      {"ushort", "uint16", 2, false, false}, {"int", "int32", 4, false, true},    {"uint", "uint32", 4, false, false},
      {"float", "float32", 4, true, true},  {"double", "float64", 8, true, true}};
  for (const auto& d : types)
    if (t == d.a || t == d.b) {
      bytes = d.bytes;
      real = d.real;
      is_signed = d.is_signed;
      return true;
    }
  return false;
}

class PlyReader {
 public:
  PlyReader(const std::string& data, const std::string& file) : data_(data), file_(file), in_(data, file, 0) {}

  mesh::TriMesh read() {
    header();
    for (const PlyElement& e : elements_) {
      const bool is_vertex = e.name == "vertex", is_face = e.name == "face";
      int xi[3] = {-1, -1, -1}, fi = -1;
      for (size_t k = 0; k < e.props.size(); ++k) {
        const PlyProperty& p = e.props[k];
        for (int a = 0; a < 3; ++a)
          if (is_vertex && !p.list && p.name == std::string(1, static_cast<char>('x' + a))) xi[a] = static_cast<int>(k);
        if (is_face && p.list && !p.real && (p.name == "vertex_indices" || p.name == "vertex_index")) fi = static_cast<int>(k);
      }
      if (is_vertex && (xi[0] < 0 || xi[1] < 0 || xi[2] < 0)) fail(e.pos, "element 'vertex' has no x, y and z properties");
      if (is_face && fi < 0) fail(e.pos, "element 'face' has no 'vertex_indices' list");
      if (is_vertex) out_.xyz.reserve(static_cast<size_t>(3 * e.count));
      std::vector<double> values(e.props.size());
      std::vector<int> poly;
      for (std::int64_t r = 0; r < e.count; ++r) {
        for (size_t k = 0; k < e.props.size(); ++k) {
          const PlyProperty& p = e.props[k];
          if (!p.list) {
            values[k] = scalar(e, r, p.type, p.real, p.is_signed, is_vertex);
            continue;
          }
          const TextPos at = here(e);
          const double n = scalar(e, r, p.count_type, false, p.count_signed, false);
          check_count_fits(static_cast<std::int64_t>(n), binary_ ? p.type : 2, remaining(), file_, at,
                           "list items of " + e.name + " " + std::to_string(r));
          if (n > static_cast<double>(kMaxPolygonCorners))
            fail(at, e.name + " " + std::to_string(r) + ": a list of " + std::to_string(static_cast<long long>(n)) +
                         " items (at most " + std::to_string(kMaxPolygonCorners) + ")");
          if (static_cast<int>(k) == fi) {
            if (n < 3) fail(at, "face " + std::to_string(r) + " needs at least 3 corners, has " + std::to_string(static_cast<int>(n)));
            poly.clear();
            for (int j = 0; j < static_cast<int>(n); ++j) {
              const TextPos ip = here(e);
              const double v = scalar(e, r, p.type, false, p.is_signed, false);
              if (v < 0 || v >= static_cast<double>(vertex_count_))
                fail(ip, "face " + std::to_string(r) + ": vertex index " + std::to_string(static_cast<long long>(v)) +
                             " is out of range (" + std::to_string(vertex_count_) + " vertices)");
              poly.push_back(static_cast<int>(v));
            }
            out_.polygon(poly);
          } else {
            for (int j = 0; j < static_cast<int>(n); ++j) scalar(e, r, p.type, p.real, p.is_signed, false);
          }
        }
        if (is_vertex) out_.vertex(values[xi[0]], values[xi[1]], values[xi[2]]);
      }
    }
    return out_.to_mesh();
  }

 private:
  [[noreturn]] void fail(TextPos p, const std::string& msg) const { throw ParseError(file_, p.line, p.column, msg); }
  std::int64_t remaining() const {
    return static_cast<std::int64_t>(data_.size()) - static_cast<std::int64_t>(binary_ ? at_ : in_.offset());
  }
  // Where a value stands: its line and column in ASCII; in binary, the element's header line.
  TextPos here(const PlyElement& e) { return binary_ ? e.pos : in_.next_pos(); }

  void header() {
    Word w;
    if (data_.compare(0, 4, "ply\n") != 0 && data_.compare(0, 5, "ply\r\n") != 0)
      fail({1, 1}, "not a PLY file (expected 'ply' on the first line)");
    in_.end_line();
    bool format = false;
    for (;;) {
      if (!in_.next(w)) fail(in_.pos(), "the header has no 'end_header' line");
      const TextPos at = w.pos;
      if (w.text == "end_header") {
        in_.end_line();
        break;
      }
      if (w.text == "comment" || w.text == "obj_info") {
        in_.end_line();
        continue;
      }
      if (w.text == "format") {
        const Word f = in_.need("the format");
        if (f.text == "binary_little_endian" || f.text == "binary_big_endian") {
          binary_ = true;
          big_ = f.text == "binary_big_endian";
        } else if (f.text != "ascii") {
          fail(f.pos, "unknown PLY format '" + f.text + "'");
        }
        format = true;
      } else if (w.text == "element") {
        PlyElement e;
        e.pos = at;
        e.name = in_.need("the element's name").text;
        const Word n = in_.need("the element's count");
        e.count = whole(in_, n, "the element's count");
        if (e.count < 0) fail(n.pos, "negative count " + n.text);
        if (e.name == "vertex") {
          if (e.count > std::numeric_limits<int>::max()) fail(n.pos, "more vertices than a mesh can index");
          vertex_count_ = e.count;
        }
        elements_.push_back(e);
      } else if (w.text == "property") {
        if (elements_.empty()) fail(at, "a property before any element");
        PlyProperty p;
        Word t = in_.need("the property's type");
        if (t.text == "list") {
          p.list = true;
          const Word ct = in_.need("the list's count type");
          bool real = false;
          if (!ply_type(ct.text, p.count_type, real, p.count_signed) || real)
            fail(ct.pos, "the list's count type '" + ct.text + "' is not an integer type");
          t = in_.need("the list's item type");
        }
        if (!ply_type(t.text, p.type, p.real, p.is_signed)) fail(t.pos, "unknown property type '" + t.text + "'");
        p.name = in_.need("the property's name").text;
        elements_.back().props.push_back(p);
      } else {
        fail(at, "unexpected '" + w.text + "' in the PLY header");
      }
      in_.end_line();
    }
    if (!format) fail({1, 1}, "the header has no 'format' line");
    at_ = in_.offset();
    // Every element's count against the bytes left: each instance takes at least its scalars' bytes
    // (binary) or two characters a property (ASCII).
    std::int64_t left = remaining() + 1;
    for (const PlyElement& e : elements_) {
      std::int64_t min = 0;
      if (e.props.empty() && e.count > 0) fail(e.pos, "element '" + e.name + "' has no properties");
      for (const PlyProperty& p : e.props) min += binary_ ? (p.list ? p.count_type : p.type) : 2;
      check_count_fits(e.count, min, left, file_, e.pos, "'" + e.name + "' elements");
      left -= checked_mul(e.count, min, file_, e.pos, "'" + e.name + "' bytes");
    }
  }

  // The next value as a double (integers of up to 32 bits are exact), checked finite.
  double scalar(const PlyElement& e, std::int64_t r, int bytes, bool real, bool is_signed, bool coordinate) {
    if (!binary_) {
      Word w;
      if (!in_.next(w)) fail(in_.pos(), "unexpected end of file in " + e.name + " " + std::to_string(r));
      if (real || coordinate) return ply_real(w, e, r);
      const std::int64_t v = whole(in_, w, "an integer property");
      return static_cast<double>(v);
    }
    if (at_ + static_cast<size_t>(bytes) > data_.size())
      fail(e.pos, "the file ends inside " + e.name + " " + std::to_string(r) + " (byte " + std::to_string(at_) + ")");
    unsigned char b[8];
    std::memcpy(b, data_.data() + at_, static_cast<size_t>(bytes));
    if (big_) std::reverse(b, b + bytes);
    at_ += static_cast<size_t>(bytes);
    double v = 0;
    if (real) {
      if (bytes == 4) {
        float f;
        std::memcpy(&f, b, 4);
        v = f;
      } else {
        std::memcpy(&v, b, 8);
      }
      if (!std::isfinite(v))
        fail(e.pos, e.name + " " + std::to_string(r) + " (byte " + std::to_string(at_ - bytes) + "): a value is not a finite number");
      return v;
    }
    std::uint32_t u = 0;
    for (int k = bytes - 1; k >= 0; --k) u = (u << 8) | b[k];
    if (!is_signed) return static_cast<double>(u);
    const int shift = 32 - 8 * bytes;
    return static_cast<double>(static_cast<std::int32_t>(u << shift) >> shift);
  }
  double ply_real(const Word& w, const PlyElement& e, std::int64_t r) {
    return real(in_, w, (e.name + " " + std::to_string(r)).c_str());
  }

  const std::string& data_;
  const std::string& file_;
  Words in_;
  MeshParts out_{file_, {}, {}};
  std::vector<PlyElement> elements_;
  bool binary_ = false, big_ = false;
  size_t at_ = 0;
  std::int64_t vertex_count_ = 0;
};

// --- STL: binary (80-byte header, count, 50 bytes a facet) or ASCII; equal corners are merged ------
class StlParts {
 public:
  explicit StlParts(const std::string& file) : out_{file, {}, {}} {}
  int corner(double x, double y, double z) {
    const auto [it, added] = index_.emplace(std::array<double, 3>{x, y, z}, static_cast<int>(index_.size()));
    if (added) out_.vertex(x, y, z);
    return it->second;
  }
  void facet(const std::vector<int>& poly) { out_.polygon(poly); }
  mesh::TriMesh to_mesh() const { return out_.to_mesh(); }

 private:
  MeshParts out_;
  std::map<std::array<double, 3>, int> index_;
};

mesh::TriMesh read_stl(const std::string& data, const std::string& file) {
  StlParts parts(file);
  size_t first = data.find_first_not_of(" \t\r\n");
  const bool says_solid = first != std::string::npos && data.compare(first, 5, "solid") == 0;
  std::uint32_t n = 0;
  if (data.size() >= 84) std::memcpy(&n, data.data() + 80, 4);  // little-endian, as STL is written
  const bool binary = data.size() >= 84 && (!says_solid || data.size() == 84 + 50 * static_cast<std::uint64_t>(n));
  if (binary) {
    check_count_fits(n, 50, static_cast<std::int64_t>(data.size()) - 84, file, {1, 81}, "facets");
    std::vector<int> tri(3);
    for (std::uint32_t f = 0; f < n; ++f) {
      const size_t at = 84 + 50 * static_cast<size_t>(f);
      float v[12];
      std::memcpy(v, data.data() + at, sizeof v);
      for (int k = 0; k < 3; ++k) {
        for (int a = 0; a < 3; ++a)
          if (!std::isfinite(v[3 + 3 * k + a]))
            throw ParseError(file, 1, static_cast<int>(std::min<size_t>(at + 12 + 12 * k + 4 * a, 1u << 30)) + 1,
                             "facet " + std::to_string(f + 1) + " (byte " + std::to_string(at + 12 + 12 * k + 4 * a) +
                                 "): a corner coordinate is not a finite number");
        tri[k] = parts.corner(v[3 + 3 * k], v[4 + 3 * k], v[5 + 3 * k]);
      }
      parts.facet(tri);
    }
    return parts.to_mesh();
  }
  if (!says_solid) throw ParseError(file, 1, 1, "not an STL file (neither 'solid' text nor a binary facet count)");
  Words in(data, file, 0);
  std::vector<int> poly;
  Word w, c;
  while (in.next(w)) {
    if (w.text == "vertex") {
      double p[3];
      for (double& x : p) x = real(in, in.need("a vertex coordinate"), "a vertex coordinate");
      poly.push_back(parts.corner(p[0], p[1], p[2]));
    } else if (w.text == "endloop" || (w.text == "endfacet" && !poly.empty())) {
      if (poly.size() < 3) in.fail(w.pos, "a facet needs at least 3 vertices, has " + std::to_string(poly.size()));
      parts.facet(poly);
      poly.clear();
    } else if (w.text == "solid" || w.text == "endsolid") {
      in.end_line();  // the solid's name
    }
  }
  return parts.to_mesh();
}

// --- Open Inventor: the Coordinate3 `point [...]` and IndexedFaceSet `coordIndex [...]` fields ----
// A coordIndex names a point of the Coordinate3 block read last before it.
mesh::TriMesh read_iv(const std::string& text, const std::string& file) {
  if (text.rfind("#Inventor", 0) != 0) throw ParseError(file, 1, 1, "not an Open Inventor file (expected a '#Inventor' header)");
  Words in(text, file, '#', ",", "[]{}");
  MeshParts out{file, {}, {}};
  std::int64_t base = 0, points = 0;  // the current Coordinate3 block: its first point, its size
  std::vector<int> poly;
  Word w;
  const auto list = [&](const Word& field, auto&& each) {
    Word v;
    if (!in.next(v) || v.text != "[") in.fail(field.pos, "expected '[' after '" + field.text + "'");
    for (;;) {
      if (!in.next(v)) in.fail(field.pos, "'" + field.text + "' list opened here is not closed with ']'");
      if (v.text == "]") return;
      each(v);
    }
  };
  while (in.next(w)) {
    if (w.text == "point") {
      base = out.vertex_count();
      std::vector<double> xyz;
      list(w, [&](const Word& v) { xyz.push_back(real(in, v, "a point coordinate")); });
      if (xyz.size() % 3) in.fail(w.pos, "point list length is not a multiple of 3");
      for (size_t k = 0; k < xyz.size(); k += 3) out.vertex(xyz[k], xyz[k + 1], xyz[k + 2]);
      points = out.vertex_count() - base;
    } else if (w.text == "coordIndex") {
      poly.clear();
      list(w, [&](const Word& v) {
        const double d = real(in, v, "coordIndex");
        if (d != std::trunc(d) || std::abs(d) > 2147483647.0)
          in.fail(v.pos, "coordIndex must be whole numbers (vertex indices, or -1 to end a face)");
        const std::int64_t i = static_cast<std::int64_t>(d);
        if (i < 0) {
          out.polygon(poly);
          poly.clear();
          return;
        }
        if (i >= points)
          in.fail(v.pos, "coordIndex " + v.text + " is out of range (" + std::to_string(points) +
                             " points in the Coordinate3 block before it)");
        poly.push_back(static_cast<int>(base + i));
      });
      out.polygon(poly);
    }
  }
  if (out.xyz.empty() || out.tris.empty()) throw ParseError(file, 1, 1, "no Coordinate3 points or IndexedFaceSet faces found");
  return out.to_mesh();
}

}  // namespace

mesh::TriMesh read_mesh(const std::string& path) {
  const std::string ext = lower_extension(path);
  if (ext != "obj" && ext != "ply" && ext != "off" && ext != "stl" && ext != "iv")
    throw ParseError(path, 0, 0, "unsupported mesh format '." + ext + "' (use .obj, .ply, .off, .stl or .iv)");
  const std::string data = read_text_file(path);
  if (ext == "iv") return read_iv(data, path);
  if (ext == "obj") return read_obj(data, path);
  if (ext == "off") return read_off(data, path);
  if (ext == "ply") return PlyReader(data, path).read();
  return read_stl(data, path);
}

void write_obj(const std::string& path, const mesh::Vertices& V, const mesh::Faces& F) {
  check_face_indices(F, V.rows(), "write_obj '" + path + "'");
  std::FILE* f = std::fopen(path.c_str(), "w");
  if (!f) throw Error(path + ": cannot open the file for writing");
  for (Eigen::Index i = 0; i < V.rows(); ++i) std::fprintf(f, "v %.6f %.6f %.6f\n", V(i, 0), V(i, 1), V(i, 2));
  for (Eigen::Index i = 0; i < F.rows(); ++i) std::fprintf(f, "f %d %d %d\n", F(i, 0) + 1, F(i, 1) + 1, F(i, 2) + 1);
  if (std::fclose(f) != 0) throw Error(path + ": writing failed");
}

}  // namespace musclerig::io
