#include "musclerig/io/model_file.h"

#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>

#include "musclerig/core/errors.h"
#include "musclerig/core/text_file.h"

namespace musclerig::io {
namespace {

enum class T { Word, String, LBrace, RBrace, Comma, Semicolon, End };

struct Tok {
  T type;
  std::string text;
  TextPos pos;
};

class Lexer {
 public:
  Lexer(const std::string& s, const std::string& file) : c_(s), file_(file) {}

  Tok next() {
    skip();
    TextPos p{c_.line, c_.column};
    if (c_.done()) return {T::End, "", p};
    const char c = c_.peek();
    if (c == '{') return c_.advance(), Tok{T::LBrace, "{", p};
    if (c == '}') return c_.advance(), Tok{T::RBrace, "}", p};
    if (c == ',') return c_.advance(), Tok{T::Comma, ",", p};
    if (c == ';') return c_.advance(), Tok{T::Semicolon, ";", p};
    if (c == '"' || c_.starts_with("\xE2\x80\x9C") || c_.starts_with("\xE2\x80\x9D")) {  // " or curly quotes
      skip_quote();
      const size_t a = c_.i;
      while (!c_.done() && c_.peek() != '"' && !c_.starts_with("\xE2\x80\x9C") && !c_.starts_with("\xE2\x80\x9D")) {
        if (c_.peek() == '\n') throw ParseError(file_, p.line, p.column, "string opened here is not closed on its line");
        c_.advance();
      }
      if (c_.done()) throw ParseError(file_, p.line, p.column, "string opened here is never closed");
      std::string text = c_.text.substr(a, c_.i - a);
      skip_quote();
      return {T::String, text, p};
    }
    const size_t a = c_.i;
    while (!c_.done() && !std::isspace(static_cast<unsigned char>(c_.peek())) && c_.peek() != '{' && c_.peek() != '}' &&
           c_.peek() != ',' && c_.peek() != ';' && c_.peek() != '"')
      c_.advance();
    if (a == c_.i) throw ParseError(file_, p.line, p.column, std::string("unexpected character '") + c + "'");
    return {T::Word, c_.text.substr(a, c_.i - a), p};
  }

 private:
  void skip_quote() {
    if (c_.peek() == '"') {
      c_.advance();
    } else {
      c_.i += 3;
      ++c_.column;
    }
  }
  void skip() {
    for (;;) {
      while (!c_.done() && std::isspace(static_cast<unsigned char>(c_.peek()))) c_.advance();
      if (!c_.done() && c_.peek() == '#') {
        while (!c_.done() && c_.peek() != '\n') c_.advance();
        continue;
      }
      break;
    }
  }
  TextCursor c_;
  const std::string& file_;
};

bool as_number(const std::string& w, double& v) {
  const char c = w[0];
  if (!((c >= '0' && c <= '9') || c == '-' || c == '+' || c == '.')) return false;
  char* end = nullptr;
  errno = 0;
  v = std::strtod(w.c_str(), &end);
  return end && *end == '\0';
}

// nan, inf, infinity in any case: a number that is not finite, never a word.
bool names_non_finite(std::string w) {
  for (char& c : w) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return w == "nan" || w == "inf" || w == "infinity";
}

}  // namespace

ModelFile parse_model_file(const std::string& text, const std::string& file) {
  Lexer lex(text, file);
  ModelFile out;
  out.file = file;
  Tok t = lex.next();
  const auto fail = [&](const Tok& at, const std::string& msg) -> void {
    throw ParseError(file, at.pos.line, at.pos.column, msg);
  };
  while (t.type != T::End) {
    if (t.type != T::Word || t.text != "inst") fail(t, "expected 'inst TYPE ID { ... } ;', found '" + t.text + "'");
    ModelInstance inst;
    inst.pos = t.pos;
    Tok type = lex.next();
    if (type.type != T::Word) fail(type, "expected the instance type after 'inst'");
    inst.type = type.text;
    Tok id = lex.next();
    double idv = 0;
    if (id.type != T::Word || !as_number(id.text, idv) || idv != std::floor(idv) || std::abs(idv) > 1e15)
      fail(id, "expected a whole-number id after 'inst " + inst.type + "'");
    inst.id = static_cast<long long>(idv);
    Tok brace = lex.next();
    if (brace.type != T::LBrace) fail(brace, "expected '{' after 'inst " + inst.type + " " + id.text + "'");
    t = lex.next();
    while (t.type != T::RBrace) {
      if (t.type == T::End) fail(t, "unexpected end of file: 'inst " + inst.type + "' opened at line " +
                                        std::to_string(inst.pos.line) + " is not closed");
      if (t.type == T::Comma) {  // an empty field (",,")
        t = lex.next();
        continue;
      }
      if (t.type != T::Word) fail(t, "expected a field name, found '" + t.text + "'");
      ModelField f;
      f.key = t.text;
      f.pos = t.pos;
      t = lex.next();
      while (t.type == T::Word || t.type == T::String) {
        ModelValue v;
        v.text = t.text;
        if (t.type == T::String) {
          v.kind = ModelValue::Kind::String;
        } else if (names_non_finite(t.text)) {
          fail(t, "'" + t.text + "' is not a finite number");
        } else if (as_number(t.text, v.number)) {
          if (!std::isfinite(v.number) || errno == ERANGE) fail(t, "number '" + t.text + "' is not finite");
          v.kind = ModelValue::Kind::Number;
        } else {
          v.kind = ModelValue::Kind::Word;
        }
        f.values.push_back(v);
        t = lex.next();
      }
      inst.fields.push_back(std::move(f));
      if (t.type == T::Comma) {
        t = lex.next();
      } else if (t.type != T::RBrace) {
        fail(t, "expected ',' or '}' after field '" + inst.fields.back().key + "'");
      }
    }
    t = lex.next();
    if (t.type == T::Semicolon) t = lex.next();
    out.instances.push_back(std::move(inst));
  }
  return out;
}

ModelFile read_model_file(const std::string& path) {
  return parse_model_file(read_text_file(path), path);
}

std::string write_model_file(const ModelFile& m) {
  std::ostringstream o;
  for (const ModelInstance& inst : m.instances) {
    o << "inst " << inst.type << " " << inst.id << " {\n";
    for (const ModelField& f : inst.fields) {
      o << "  " << f.key;
      for (const ModelValue& v : f.values) {
        o << " ";
        if (v.kind == ModelValue::Kind::String) {
          o << '"' << v.text << '"';
        } else if (v.kind == ModelValue::Kind::Number) {
          char buf[64];
          std::snprintf(buf, sizeof buf, "%.10g", v.number);
          o << buf;
        } else {
          o << v.text;
        }
      }
      o << " ,\n";
    }
    o << "} ;\n";
  }
  return o.str();
}

}  // namespace musclerig::io
