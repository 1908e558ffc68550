// Limits every reader of user files keeps, and the checks they share, so that no file can crash a
// reader, overflow its arithmetic or make it allocate more than the file could describe
// (docs/file-formats.md, "Limits and refused input").
#pragma once

#include <cstdint>
#include <string>

#include "musclerig/core/text_file.h"
#include "musclerig/mesh/trimesh.h"

namespace musclerig::io {

// Nested blocks (.tpl/.jts) deeper than this are refused: the parser recurses once per level.
constexpr int kMaxBlockDepth = 64;
// Corners of one polygon in a mesh file (a fanned polygon of more is no muscle or bone).
constexpr std::int64_t kMaxPolygonCorners = 1 << 16;

// Throws ParseError at `at` unless `count` elements of at least `min_bytes` bytes each fit in the
// `remaining` bytes of the file: a count is checked before anything is allocated for it. `what`
// names the elements ("vertices", "faces", ...).
void check_count_fits(std::int64_t count, std::int64_t min_bytes, std::int64_t remaining, const std::string& file,
                      TextPos at, const std::string& what);

// a * b, or ParseError at `at` when it overflows int64 (or either is negative).
std::int64_t checked_mul(std::int64_t a, std::int64_t b, const std::string& file, TextPos at, const std::string& what);

// Throws ValidationError naming `who` and `what` (the argument), the row and the index unless every
// index of `F` is a vertex of a mesh of `vertex_count` vertices.
void check_face_indices(const int* F, std::int64_t rows, std::int64_t cols, std::int64_t vertex_count,
                        const std::string& who, const std::string& what = "faces");
inline void check_face_indices(const mesh::Faces& F, std::int64_t vertex_count, const std::string& who,
                               const std::string& what = "faces") {
  check_face_indices(F.data(), F.rows(), F.cols(), vertex_count, who, what);
}

}  // namespace musclerig::io
