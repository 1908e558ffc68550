// MuscleRig error types. Every error names where it comes from: a file, line and column for text
// input, or the model item (joint, DOF, muscle) for a model that fails validation.
#pragma once

#include <stdexcept>
#include <string>

namespace musclerig {

// Base of all MuscleRig errors (Python: musclerig_native.MuscleRigError).
class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& what) : std::runtime_error(what) {}
};

// Malformed text input. what() is "FILE:LINE:COLUMN: message" (lines and columns from 1).
// Python: musclerig_native.ParseError with .file, .line, .column, .message.
class ParseError : public Error {
 public:
  ParseError(std::string file, int line, int column, std::string message)
      : Error(file + ":" + std::to_string(line) + ":" + std::to_string(column) + ": " + message),
        file_(std::move(file)), line_(line), column_(column), message_(std::move(message)) {}
  const std::string& file() const { return file_; }
  int line() const { return line_; }
  int column() const { return column_; }
  const std::string& message() const { return message_; }

 private:
  std::string file_;
  int line_;
  int column_;
  std::string message_;
};

// A model that is well-formed text but not a valid model: an unknown name, a bad value, limits out
// of order. The message names the offending item. Python: musclerig_native.ValidationError.
class ValidationError : public Error {
 public:
  explicit ValidationError(const std::string& what) : Error(what) {}
};

}  // namespace musclerig
