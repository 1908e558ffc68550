#include "musclerig/io/template_io.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <fstream>
#include <sstream>

#include "musclerig/core/errors.h"
#include "musclerig/core/text_file.h"
#include "musclerig/skeleton/topology.h"

namespace musclerig::io {

using skeleton::Field;
using skeleton::FieldKind;
using skeleton::Section;
using skeleton::Value;

namespace {

[[noreturn]] void fail(const std::string& file, TextPos p, const std::string& msg) {
  throw ParseError(file, p.line, p.column, msg);
}

const char* kind_text(FieldKind k) {
  switch (k) {
    case FieldKind::Number: return "a number";
    case FieldKind::Integer: return "a whole number";
    case FieldKind::Vector3: return "a vector [x, y, z]";
    case FieldKind::Word: return "a word";
  }
  return "?";
}

std::string found_text(const Entry& e) {
  switch (e.kind) {
    case Entry::Kind::Number: return "a number";
    case Entry::Kind::Word: return "the word '" + e.word + "'";
    case Entry::Kind::Vector: return "a vector of " + std::to_string(e.numbers.size()) + " numbers";
  }
  return "?";
}

// A block that may hold only sub-blocks.
void expect_no_entries(const std::string& file, const Block& b) {
  if (!b.entries.empty())
    fail(file, b.entries.front().pos, "block '" + b.header + "' holds blocks, not values");
}

const Block& require(const std::string& file, const Block& parent, const std::string& header) {
  const Block* b = parent.find(header);
  if (!b) fail(file, parent.pos, "block '" + parent.header + "' has no '" + header + "{ ... }' block");
  return *b;
}

void check_known_blocks(const std::string& file, const Block& b, std::initializer_list<const char*> allowed) {
  for (const Block& c : b.blocks) {
    bool ok = std::any_of(allowed.begin(), allowed.end(), [&](const char* a) { return c.header == a; });
    if (!ok) {
      std::string list;
      for (const char* a : allowed) list += std::string(list.empty() ? "" : ", ") + "'" + a + "'";
      fail(file, c.pos, "unexpected block '" + c.header + "' in '" + b.header + "' (expected " + list + ")");
    }
  }
  for (size_t i = 0; i < b.blocks.size(); ++i)
    for (size_t k = 0; k < i; ++k)
      if (b.blocks[i].header == b.blocks[k].header)
        fail(file, b.blocks[i].pos, "block '" + b.blocks[i].header + "' appears twice in '" + b.header + "'");
}

// A label compared loosely: letters and digits only, lower case ("/*rightmiddle_fl2 ..." stays itself).
std::string normalized(const std::string& label) {
  std::string out;
  for (char c : label)
    if (std::isalnum(static_cast<unsigned char>(c))) out += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

// Appendix A's own labels carry typos ("mmiddle to ...", "rightmiddle_fl2 to ..."): a label
// matches when one normalized form ends with the other.
bool labels_match(const std::string& a, const std::string& b) {
  const std::string x = normalized(a), y = normalized(b);
  const auto ends_with = [](const std::string& s, const std::string& t) {
    return s.size() >= t.size() && s.compare(s.size() - t.size(), t.size(), t) == 0;
  };
  return ends_with(x, y) || ends_with(y, x);
}

Section read_section(const std::string& file, const Block& b, const std::vector<Field>& schema,
                     const std::string& where) {
  if (!b.blocks.empty()) fail(file, b.blocks.front().pos, "block '" + where + "' holds values, not blocks");
  Section s;
  s.schema = &schema;
  if (b.entries.size() != schema.size()) {
    // Entries carry meaning by position; their labels tell where one went missing or was added.
    for (size_t i = 0; i < std::min(b.entries.size(), schema.size()); ++i)
      if (!labels_match(b.entries[i].comment, schema[i].comment))
        fail(file, b.entries[i].pos,
             "'" + where + "' has " + std::to_string(b.entries.size()) + " values instead of " +
                 std::to_string(schema.size()) + ": value " + std::to_string(i + 1) + " is labelled '" +
                 b.entries[i].comment + "' where '" + schema[i].comment + "' belongs (missing or extra value?)");
  }
  if (b.entries.size() > schema.size())
    fail(file, b.entries[schema.size()].pos,
         "too many values in '" + where + "': it has " + std::to_string(schema.size()) + " fields");
  if (b.entries.size() < schema.size()) {
    const Field& missing = schema[b.entries.size()];
    TextPos p = b.entries.empty() ? b.pos : b.entries.back().pos;
    fail(file, p,
         "'" + where + "' ends after " + std::to_string(b.entries.size()) + " of its " +
             std::to_string(schema.size()) + " values; next expected: " + kind_text(missing.kind) + " /* " +
             missing.comment + " */");
  }
  s.values.resize(schema.size());
  for (size_t i = 0; i < schema.size(); ++i) {
    const Entry& e = b.entries[i];
    const Field& f = schema[i];
    Value& v = s.values[i];
    v.comment = e.comment;
    v.pos = e.pos;
    const std::string label = "value " + std::to_string(i + 1) + " of '" + where + "' (" + f.comment + ")";
    switch (f.kind) {
      case FieldKind::Vector3:
        if (e.kind != Entry::Kind::Vector || e.numbers.size() != 3)
          fail(file, e.pos, label + " must be a vector [x, y, z], found " + found_text(e));
        v.vec = Eigen::Vector3d(e.numbers[0], e.numbers[1], e.numbers[2]);
        break;
      case FieldKind::Number:
        if (e.kind != Entry::Kind::Number) fail(file, e.pos, label + " must be a number, found " + found_text(e));
        v.number = e.numbers[0];
        break;
      case FieldKind::Integer:
        // Whole and exact in a double (and so in a long long when written back).
        if (e.kind != Entry::Kind::Number || e.numbers[0] != std::floor(e.numbers[0]) ||
            std::abs(e.numbers[0]) > 9007199254740992.0)
          fail(file, e.pos, label + " must be a whole number, found " + found_text(e));
        v.number = e.numbers[0];
        break;
      case FieldKind::Word:
        if (e.kind == Entry::Kind::Vector) fail(file, e.pos, label + " must be a word, found " + found_text(e));
        v.word = e.kind == Entry::Kind::Word ? e.word : format_number(e.numbers[0]);
        break;
    }
  }
  return s;
}

Block write_section(const std::string& header, const Section& s) {
  Block b;
  b.header = header;
  for (size_t i = 0; i < s.values.size(); ++i) {
    const Field& f = (*s.schema)[i];
    const Value& v = s.values[i];
    Entry e;
    e.comment = v.comment.empty() ? f.comment : v.comment;
    switch (f.kind) {
      case FieldKind::Vector3:
        e.kind = Entry::Kind::Vector;
        e.numbers = {v.vec.x(), v.vec.y(), v.vec.z()};
        break;
      case FieldKind::Number:
        e.kind = Entry::Kind::Number;
        e.numbers = {v.number};
        break;
      case FieldKind::Integer:
        e.kind = Entry::Kind::Word;  // written bare, as Appendix A prints them
        e.word = std::to_string(static_cast<long long>(v.number));
        break;
      case FieldKind::Word:
        e.kind = Entry::Kind::Word;
        e.word = v.word;
        break;
    }
    b.entries.push_back(std::move(e));
  }
  return b;
}

const Block& single_top(const std::string& file, const Document& doc, const std::string& header) {
  if (doc.blocks.size() != 1 || doc.blocks[0].header != header) {
    const Block& b = doc.blocks[doc.blocks[0].header == header ? 1 : 0];
    fail(file, b.pos, "expected the file to be one '" + header + "{ ... }' block, found '" + b.header + "'");
  }
  return doc.blocks[0];
}

}  // namespace

skeleton::Template parse_template(const std::string& text, const std::string& file) {
  Document doc = parse_blocks(text, file);
  const Block& body = single_top(file, doc, "BODY");
  expect_no_entries(file, body);
  check_known_blocks(file, body, {"DEFAULT version 2", "TEMPLATE"});
  skeleton::Template t;
  t.file = file;
  t.header = read_section(file, require(file, body, "DEFAULT version 2"), skeleton::body_header_schema(),
                          "BODY / DEFAULT version 2");
  const Block& tpl = require(file, body, "TEMPLATE");
  expect_no_entries(file, tpl);
  check_known_blocks(file, tpl, {"SKELETON"});
  const Block& skel = require(file, tpl, "SKELETON");
  expect_no_entries(file, skel);
  check_known_blocks(file, skel, {"DEFAULT version 2", "RIGHT_HAND", "LEFT_HAND", "RIGHT_FOOT", "LEFT_FOOT"});
  t.skeleton = read_section(file, require(file, skel, "DEFAULT version 2"), skeleton::skeleton_schema(),
                            "SKELETON / DEFAULT version 2");
  for (int d = 0; d < skeleton::kDigitBlockCount; ++d) {
    t.digits[d].schema = &skeleton::digits_schema();
    if (const Block* b = skel.find(skeleton::digit_block_name(d)))
      t.digits[d] = read_section(file, *b, skeleton::digits_schema(), std::string("SKELETON / ") + b->header);
  }
  const Value& h = t.header.at("total_height");
  if (!(h.number > 0.0)) fail(file, h.pos, "total_height must be positive");
  return t;
}

skeleton::Template read_template(const std::string& path) { return parse_template(read_text_file(path), path); }

std::string write_template(const skeleton::Template& t) {
  Document doc;
  Block body;
  body.header = "BODY";
  body.blocks.push_back(write_section("DEFAULT version 2", t.header));
  Block tpl;
  tpl.header = "TEMPLATE";
  Block skel;
  skel.header = "SKELETON";
  skel.blocks.push_back(write_section("DEFAULT version 2", t.skeleton));
  for (int d = 0; d < skeleton::kDigitBlockCount; ++d)
    if (t.digits[d].present()) skel.blocks.push_back(write_section(skeleton::digit_block_name(d), t.digits[d]));
  tpl.blocks.push_back(std::move(skel));
  body.blocks.push_back(std::move(tpl));
  doc.blocks.push_back(std::move(body));
  return write_blocks(doc);
}

skeleton::JointLimits parse_joint_limits(const std::string& text, const std::string& file) {
  Document doc = parse_blocks(text, file);
  const Block& top = single_top(file, doc, "JOINT_LIMITS");
  expect_no_entries(file, top);
  check_known_blocks(file, top, {"DEFAULT version 2"});
  const Block& b = require(file, top, "DEFAULT version 2");
  if (!b.blocks.empty()) fail(file, b.blocks.front().pos, "block 'DEFAULT version 2' holds values, not blocks");
  const auto& known = skeleton::body_dof_names();
  skeleton::JointLimits lim;
  lim.file = file;
  for (const Entry& e : b.entries) {
    if (e.kind != Entry::Kind::Vector || e.numbers.size() != 3)
      fail(file, e.pos, "limits of '" + e.comment + "' must be [min, default, max], found " + found_text(e));
    if (std::find(known.begin(), known.end(), e.comment) == known.end())
      fail(file, e.pos, "unknown DOF '" + e.comment + "' (the comment must name a BODY DOF, e.g. r_knee_flexion)");
    if (lim.find(e.comment)) fail(file, e.pos, "DOF '" + e.comment + "' is listed twice");
    skeleton::DofLimit d{e.comment, e.numbers[0], e.numbers[1], e.numbers[2], e.pos};
    if (!(d.min <= d.value && d.value <= d.max))
      fail(file, e.pos,
           "limits of '" + d.name + "' are out of order: need min <= default <= max, found [" + format_number(d.min) +
               ", " + format_number(d.value) + ", " + format_number(d.max) + "]");
    lim.dofs.push_back(d);
  }
  return lim;
}

skeleton::JointLimits read_joint_limits(const std::string& path) {
  return parse_joint_limits(read_text_file(path), path);
}

std::string write_joint_limits(const skeleton::JointLimits& lim) {
  Document doc;
  Block top;
  top.header = "JOINT_LIMITS";
  Block b;
  b.header = "DEFAULT version 2";
  for (const skeleton::DofLimit& d : lim.dofs) {
    Entry e;
    e.kind = Entry::Kind::Vector;
    e.numbers = {d.min, d.value, d.max};
    e.comment = d.name;
    b.entries.push_back(e);
  }
  top.blocks.push_back(std::move(b));
  doc.blocks.push_back(std::move(top));
  return write_blocks(doc);
}

}  // namespace musclerig::io
