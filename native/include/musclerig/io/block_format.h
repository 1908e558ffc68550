// The nested-block text format of the BODY `.tpl` template and `.jts` joint-limit files
// (thesis Appendix A):
//
//   BODY{
//     DEFAULT version 2{
//       newton /* BODY name */
//       1749.790039 /* total_height */
//     }
//     TEMPLATE{ SKELETON{ DEFAULT version 2{
//       991.672302, /* virtual_floor to average_position */
//       [2.418400, 2.418400, 2.418400], /* spine orientation at SKELETON_t root*/
//     } } }
//   }
//
// A block is a header of one or more words followed by `{ ... }`. Inside, entries and further
// blocks. An entry is a value (a number, a bare word, or a `[n, n, ...]` vector), an optional
// comma, and a required `/* comment */` naming it. Numbers must be finite.
//
// This layer knows nothing of skeletons: it reads and writes the tree, keeping the line and column
// of every item for error messages. template_io.h gives the tree its meaning.
#pragma once

#include <string>
#include <vector>

#include "musclerig/core/text_file.h"

namespace musclerig::io {


struct Entry {
  enum class Kind { Number, Vector, Word };
  Kind kind = Kind::Number;
  std::vector<double> numbers;  // Number: 1 value; Vector: its components; Word: empty
  std::string word;             // Word only
  std::string comment;          // text between /* and */, trimmed
  TextPos pos;                  // where the value starts
};

struct Block {
  std::string header;  // header words joined by one space, e.g. "DEFAULT version 2"
  TextPos pos;
  std::vector<Entry> entries;  // in file order
  std::vector<Block> blocks;   // in file order (written after the entries)

  // The direct child block with this header, or nullptr.
  const Block* find(const std::string& child_header) const;
};

struct Document {
  std::string file;           // the name used in error messages
  std::vector<Block> blocks;  // top-level blocks
};

// Parses `text`; `file` names it in errors. Throws musclerig::ParseError on malformed input.
Document parse_blocks(const std::string& text, const std::string& file);
// Reads and parses a file. Throws ParseError (line 0) when it cannot be read.
Document read_blocks(const std::string& path);

// Writes the canonical form: one item per line, two-space indentation, numbers with six decimals.
// parse_blocks(write_blocks(d)) reproduces d's headers, entries and comments.
std::string write_blocks(const Document& doc);

// Formats a number as the format writes it ("%.6f", with "-0.000000" written as "0.000000").
std::string format_number(double value);

}  // namespace musclerig::io
