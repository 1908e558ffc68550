#include <gtest/gtest.h>

#include "musclerig/core/errors.h"
#include "musclerig/io/block_format.h"

using namespace musclerig;
using namespace musclerig::io;

TEST(BlockFormat, ParsesNestedBlocksEntriesAndComments) {
  const std::string text =
      "BODY{DEFAULT version 2{newton /* BODY name */\n"
      "  12.5, /* height */ [1, -2.5, 3e1], /* v */}\n"
      "}";
  Document d = parse_blocks(text, "t.tpl");
  ASSERT_EQ(d.blocks.size(), 1u);
  const Block& def = d.blocks[0].blocks.at(0);
  EXPECT_EQ(def.header, "DEFAULT version 2");
  ASSERT_EQ(def.entries.size(), 3u);
  EXPECT_EQ(def.entries[0].kind, Entry::Kind::Word);
  EXPECT_EQ(def.entries[0].word, "newton");
  EXPECT_EQ(def.entries[0].comment, "BODY name");
  EXPECT_EQ(def.entries[1].numbers.at(0), 12.5);
  EXPECT_EQ(def.entries[1].pos.line, 2);
  EXPECT_EQ(def.entries[1].pos.column, 3);
  EXPECT_EQ(def.entries[2].numbers, (std::vector<double>{1, -2.5, 30}));
}

TEST(BlockFormat, WriteThenParseReproducesTheTree) {
  Document d = parse_blocks("A{x /* w */ [1.25, 2, 3], /* v */ B{ 7, /* n */ }}", "a");
  Document e = parse_blocks(write_blocks(d), "b");
  const Block& a = e.blocks.at(0);
  EXPECT_EQ(a.entries.at(0).word, "x");
  EXPECT_EQ(a.entries.at(1).numbers, (std::vector<double>{1.25, 2, 3}));
  EXPECT_EQ(a.blocks.at(0).entries.at(0).numbers.at(0), 7.0);
  EXPECT_EQ(a.blocks.at(0).entries.at(0).comment, "n");
}

struct BadCase {
  const char* text;
  int line;
  int column;
  const char* fragment;
};

TEST(BlockFormat, MalformedInputNamesFileLineAndColumn) {
  const BadCase cases[] = {
      {"A{ 1, /* x */", 1, 14, "not closed"},
      {"A{ 1, /* x */ }}", 1, 16, "unbalanced"},
      {"A{ [1, 2 /* x */ }", 1, 10, "expected ',' or ']'"},
      {"A{\n  1.2.3, /* x */ }", 2, 3, "bad number"},
      {"A{ 1, /* x  }", 1, 7, "never closed"},
      {"A{ 1, }", 1, 7, "comment"},
      {"", 1, 1, "empty"},
      {"A{ [1, nan, 2], /* x */ }", 1, 8, "not finite"},
      {"A{ 1e999, /* x */ }", 1, 4, "not finite"},
      {"A{ 1 / 2 }", 1, 6, "'/'"},
  };
  for (const BadCase& c : cases) {
    try {
      parse_blocks(c.text, "bad.tpl");
      ADD_FAILURE() << "no error for: " << c.text;
    } catch (const ParseError& e) {
      EXPECT_EQ(e.file(), "bad.tpl");
      EXPECT_EQ(e.line(), c.line) << c.text << " -> " << e.what();
      EXPECT_EQ(e.column(), c.column) << c.text << " -> " << e.what();
      EXPECT_NE(e.message().find(c.fragment), std::string::npos) << c.text << " -> " << e.what();
    }
  }
}
