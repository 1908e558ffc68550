// Reading and writing whole text files, positions in them, and the cursor the text-format lexers
// share (the .tpl/.jts block format, .M model files, .mms and Open Inventor readers).
#pragma once

#include <cstring>
#include <string>

namespace musclerig::io {

// A place in a text file, for error messages.
struct TextPos {
  int line = 0;    // from 1
  int column = 0;  // from 1
};

// The file's contents; throws ParseError (line 0) naming the path when it cannot be read.
std::string read_text_file(const std::string& path);

// A position in a text, counting lines and columns from 1 as it advances.
struct TextCursor {
  const std::string& text;
  size_t i = 0;
  int line = 1;
  int column = 1;

  explicit TextCursor(const std::string& t) : text(t) {}
  bool done() const { return i >= text.size(); }
  char peek() const { return text[i]; }
  TextPos pos() const { return {line, column}; }
  bool starts_with(const char* s) const { return text.compare(i, std::strlen(s), s) == 0; }
  void advance() {
    if (text[i] == '\n') {
      ++line;
      column = 1;
    } else {
      ++column;
    }
    ++i;
  }
};

}  // namespace musclerig::io
