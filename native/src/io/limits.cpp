#include "musclerig/io/limits.h"

#include <limits>

#include "musclerig/core/errors.h"

namespace musclerig::io {

void check_count_fits(std::int64_t count, std::int64_t min_bytes, std::int64_t remaining, const std::string& file,
                      TextPos at, const std::string& what) {
  if (count < 0) throw ParseError(file, at.line, at.column, "negative number of " + what + " (" + std::to_string(count) + ")");
  if (remaining < 0) remaining = 0;
  // count * min_bytes > remaining, without the product.
  if (min_bytes > 0 && count > remaining / min_bytes)
    throw ParseError(file, at.line, at.column,
                     std::to_string(count) + " " + what + " cannot fit in the file: " + std::to_string(remaining) +
                         " bytes remain and each takes at least " + std::to_string(min_bytes));
}

std::int64_t checked_mul(std::int64_t a, std::int64_t b, const std::string& file, TextPos at, const std::string& what) {
  if (a < 0 || b < 0 || (a != 0 && b > std::numeric_limits<std::int64_t>::max() / a))
    throw ParseError(file, at.line, at.column, what + ": " + std::to_string(a) + " x " + std::to_string(b) +
                                                   " is out of range");
  return a * b;
}

void check_face_indices(const int* F, std::int64_t rows, std::int64_t cols, std::int64_t vertex_count,
                        const std::string& who, const std::string& what) {
  for (std::int64_t r = 0; r < rows; ++r)
    for (std::int64_t k = 0; k < cols; ++k) {
      const int i = F[r * cols + k];
      if (i < 0 || i >= vertex_count)
        throw ValidationError(who + ": " + what + ": row " + std::to_string(r) + " names vertex " + std::to_string(i) +
                              (i < 0 ? std::string(", a negative index")
                                     : ", out of range for " + std::to_string(vertex_count) + " vertices"));
    }
}

}  // namespace musclerig::io
