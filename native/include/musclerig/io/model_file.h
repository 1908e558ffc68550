// The `.M` model file of Body Builder Plus (thesis sections 5.3-5.4, Figures 5.8-5.10):
//
//   inst skeleton 1 { high 1749.790039 , spine_ratio 1.000 , ... , template "newton.tpl" , } ;
//   inst model 297 { name "right_triceps" , type muscle , group r_arm_upper r_shoulder ,
//     origin joint r_clav_abduct position -52.0 117.0 -34.0 keyblob 10 , ... , mms 1 , rotation 36.0 , } ;
//   inst mms 1 { file "triceps_Lportion.iv" , degree_of_subdivision_on_x 10 , ... , } ;
//
// An instance is `inst TYPE ID { fields } ;`; a field is a key followed by values up to a comma:
// numbers, bare words, or quoted strings (straight or typographic quotes). This layer keeps the
// instances as read; what they mean (a skeleton, bones, muscles, mms) is the reader's business.
#pragma once

#include <string>
#include <vector>

#include "musclerig/io/block_format.h"

namespace musclerig::io {

struct ModelValue {
  enum class Kind { Number, Word, String };
  Kind kind = Kind::Word;
  std::string text;     // as written (for strings: without the quotes)
  double number = 0.0;  // Number only
};

struct ModelField {
  std::string key;
  std::vector<ModelValue> values;
  TextPos pos;
};

struct ModelInstance {
  std::string type;  // skeleton, bone, model, mms, ...
  long long id = 0;
  std::vector<ModelField> fields;  // in file order; keys may repeat (one group per action line)
  TextPos pos;
};

struct ModelFile {
  std::string file;
  std::vector<ModelInstance> instances;
};

// Throws ParseError with the file, line and column of the offending token.
ModelFile parse_model_file(const std::string& text, const std::string& file);
ModelFile read_model_file(const std::string& path);
// One instance per block, one field per line; strings in straight quotes; numbers as %.10g.
std::string write_model_file(const ModelFile& m);

}  // namespace musclerig::io
