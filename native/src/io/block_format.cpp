#include "musclerig/io/block_format.h"

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>

#include "musclerig/core/errors.h"
#include "musclerig/core/text_file.h"
#include "musclerig/io/limits.h"

namespace musclerig::io {
namespace {

enum class Tok { LBrace, RBrace, LBracket, RBracket, Comma, Comment, Word, End };

struct Token {
  Tok type;
  std::string text;
  TextPos pos;
};

const char* describe(Tok t) {
  switch (t) {
    case Tok::LBrace: return "'{'";
    case Tok::RBrace: return "'}'";
    case Tok::LBracket: return "'['";
    case Tok::RBracket: return "']'";
    case Tok::Comma: return "','";
    case Tok::Comment: return "a comment";
    case Tok::Word: return "a word";
    case Tok::End: return "end of file";
  }
  return "?";
}

std::string trim(const std::string& s) {
  size_t a = s.find_first_not_of(" \t\r\n");
  if (a == std::string::npos) return "";
  size_t b = s.find_last_not_of(" \t\r\n");
  return s.substr(a, b - a + 1);
}

class Lexer {
 public:
  Lexer(const std::string& text, const std::string& file) : c_(text), file_(file) {}

  Token next() {
    skip_space();
    TextPos p{c_.line, c_.column};
    if (c_.done()) return {Tok::End, "", p};
    char c = c_.peek();
    switch (c) {
      case '{': c_.advance(); return {Tok::LBrace, "{", p};
      case '}': c_.advance(); return {Tok::RBrace, "}", p};
      case '[': c_.advance(); return {Tok::LBracket, "[", p};
      case ']': c_.advance(); return {Tok::RBracket, "]", p};
      case ',': c_.advance(); return {Tok::Comma, ",", p};
      default: break;
    }
    if (c == '/') {
      if (c_.i + 1 < c_.text.size() && c_.text[c_.i + 1] == '*') {
        c_.advance();
        c_.advance();
        size_t start = c_.i;
        while (c_.i + 1 < c_.text.size() && !(c_.peek() == '*' && c_.text[c_.i + 1] == '/')) {
          if (c_.peek() == '/' && c_.text[c_.i + 1] == '*')
            throw ParseError(file_, p.line, p.column, "comment opened here is never closed: another '/*' follows first");
          c_.advance();
        }
        if (c_.i + 1 >= c_.text.size())
          throw ParseError(file_, p.line, p.column, "comment opened here is never closed with '*/'");
        std::string body = c_.text.substr(start, c_.i - start);
        c_.advance();
        c_.advance();
        return {Tok::Comment, trim(body), p};
      }
      throw ParseError(file_, p.line, p.column, "unexpected '/' (comments are written /* ... */)");
    }
    if (static_cast<unsigned char>(c) < 32 && c != '\t')
      throw ParseError(file_, p.line, p.column, "unexpected control character");
    size_t start = c_.i;
    while (!c_.done() && !is_delim(c_.peek())) c_.advance();
    return {Tok::Word, c_.text.substr(start, c_.i - start), p};
  }

 private:
  static bool is_delim(char c) {
    return c == ' ' || c == '\t' || c == '\r' || c == '\n' || c == '{' || c == '}' || c == '[' ||
           c == ']' || c == ',' || c == '/';
  }
  void skip_space() {
    while (!c_.done() && (c_.peek() == ' ' || c_.peek() == '\t' || c_.peek() == '\r' || c_.peek() == '\n'))
      c_.advance();
  }

  TextCursor c_;
  const std::string& file_;
};

class Parser {
 public:
  Parser(const std::string& text, const std::string& file) : lex_(text, file), file_(file) {
    cur_ = lex_.next();
  }

  Document parse() {
    Document doc;
    doc.file = file_;
    while (cur_.type != Tok::End) {
      if (cur_.type == Tok::RBrace) fail(cur_.pos, "unbalanced '}': no block is open here");
      if (cur_.type != Tok::Word) fail(cur_.pos, std::string("expected a block name, found ") + describe(cur_.type));
      std::vector<Token> words = header_words();
      if (cur_.type != Tok::LBrace)
        fail(words.front().pos, "a value outside any block (expected NAME{ ... })");
      doc.blocks.push_back(block(words, 1));
    }
    if (doc.blocks.empty()) fail(cur_.pos, "the file is empty: expected at least one NAME{ ... } block");
    return doc;
  }

 private:
  [[noreturn]] void fail(TextPos p, const std::string& msg) { throw ParseError(file_, p.line, p.column, msg); }
  void shift() { cur_ = lex_.next(); }

  std::vector<Token> header_words() {
    std::vector<Token> words;
    while (cur_.type == Tok::Word) {
      words.push_back(cur_);
      shift();
    }
    return words;
  }

  // Called with cur_ at '{' after the header words; `depth` counts this block (1 at the top level).
  Block block(const std::vector<Token>& words, int depth) {
    Block b;
    b.pos = words.front().pos;
    if (depth > kMaxBlockDepth)
      fail(b.pos, "blocks nested deeper than " + std::to_string(kMaxBlockDepth) + " levels");
    for (size_t k = 0; k < words.size(); ++k) b.header += (k ? " " : "") + words[k].text;
    shift();  // '{'
    for (;;) {
      if (cur_.type == Tok::End)
        fail(cur_.pos, "unexpected end of file: block '" + b.header + "' opened at line " +
                           std::to_string(b.pos.line) + " is not closed");
      if (cur_.type == Tok::RBrace) {
        shift();
        return b;
      }
      if (cur_.type == Tok::LBracket) {
        b.entries.push_back(vector_entry());
        continue;
      }
      if (cur_.type == Tok::Word) {
        std::vector<Token> ws = header_words();
        if (cur_.type == Tok::LBrace) {
          b.blocks.push_back(block(ws, depth + 1));
          continue;
        }
        if (ws.size() > 1)
          fail(ws[1].pos, "unexpected '" + ws[1].text + "' after the value '" + ws[0].text +
                              "' (expected a /* name */ comment, or '{' to open a block)");
        b.entries.push_back(word_entry(ws[0]));
        continue;
      }
      fail(cur_.pos, std::string("expected a value or a block in '") + b.header + "', found " + describe(cur_.type));
    }
  }

  double number(const Token& t) {
    const char* s = t.text.c_str();
    char* end = nullptr;
    errno = 0;
    double v = std::strtod(s, &end);
    if (end == s || *end != '\0') fail(t.pos, "bad number '" + t.text + "'");
    if (errno == ERANGE || !std::isfinite(v)) fail(t.pos, "number '" + t.text + "' is not finite");
    return v;
  }

  static bool looks_numeric(const std::string& w) {
    char c = w[0];
    return (c >= '0' && c <= '9') || c == '-' || c == '+' || c == '.';
  }

  void finish_entry(Entry& e) {
    if (cur_.type == Tok::Comma) shift();
    if (cur_.type == Tok::End) fail(cur_.pos, "unexpected end of file: expected a /* name */ comment");
    if (cur_.type != Tok::Comment)
      fail(cur_.pos, std::string("expected a /* name */ comment after the value, found ") + describe(cur_.type));
    e.comment = cur_.text;
    shift();
  }

  Entry word_entry(const Token& w) {
    Entry e;
    e.pos = w.pos;
    if (looks_numeric(w.text)) {
      e.kind = Entry::Kind::Number;
      e.numbers.push_back(number(w));
    } else {
      e.kind = Entry::Kind::Word;
      e.word = w.text;
    }
    finish_entry(e);
    return e;
  }

  Entry vector_entry() {
    Entry e;
    e.kind = Entry::Kind::Vector;
    e.pos = cur_.pos;
    shift();  // '['
    for (;;) {
      if (cur_.type == Tok::End)
        fail(cur_.pos, "unexpected end of file: the vector opened at line " + std::to_string(e.pos.line) +
                           " is not closed");
      if (cur_.type != Tok::Word)
        fail(cur_.pos, std::string("expected a number in the vector opened at line ") +
                           std::to_string(e.pos.line) + ", found " + describe(cur_.type));
      e.numbers.push_back(number(cur_));
      shift();
      if (cur_.type == Tok::Comma) {
        shift();
        continue;
      }
      if (cur_.type == Tok::RBracket) {
        shift();
        break;
      }
      fail(cur_.pos, std::string("expected ',' or ']' in the vector opened at line ") +
                         std::to_string(e.pos.line) + ", found " + describe(cur_.type));
    }
    finish_entry(e);
    return e;
  }

  Lexer lex_;
  const std::string& file_;
  Token cur_;
};

void write_block(std::ostringstream& out, const Block& b, int depth) {
  std::string ind(2 * depth, ' ');
  out << ind << b.header << "{\n";
  std::string ind2(2 * (depth + 1), ' ');
  for (const Entry& e : b.entries) {
    out << ind2;
    switch (e.kind) {
      case Entry::Kind::Word: out << e.word << " "; break;
      case Entry::Kind::Number: out << format_number(e.numbers.at(0)) << ", "; break;
      case Entry::Kind::Vector:
        out << "[";
        for (size_t k = 0; k < e.numbers.size(); ++k) out << (k ? ", " : "") << format_number(e.numbers[k]);
        out << "], ";
        break;
    }
    out << "/* " << e.comment << " */\n";
  }
  for (const Block& c : b.blocks) write_block(out, c, depth + 1);
  out << ind << "}\n";
}

}  // namespace

const Block* Block::find(const std::string& child_header) const {
  for (const Block& b : blocks)
    if (b.header == child_header) return &b;
  return nullptr;
}

Document parse_blocks(const std::string& text, const std::string& file) {
  return Parser(text, file).parse();
}

Document read_blocks(const std::string& path) {
  return parse_blocks(read_text_file(path), path);
}

std::string format_number(double value) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.6f", value);
  std::string s(buf);
  if (s == "-0.000000") s = "0.000000";
  return s;
}

std::string write_blocks(const Document& doc) {
  std::ostringstream out;
  for (const Block& b : doc.blocks) write_block(out, b, 0);
  return out.str();
}

}  // namespace musclerig::io
