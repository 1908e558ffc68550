// Facts about a triangle mesh that tests and diagnostics ask for: whether it is closed and
// consistently oriented, and where it cuts through itself. V [nv*3] mm, F [nf*3], row-major.
#pragma once

#include <utility>
#include <vector>

namespace musclerig::mesh {

struct EdgeReport {
  int edges = 0;              // undirected edges
  int boundary = 0;           // used by one face
  int non_manifold = 0;       // used by more than two faces
  int inconsistent = 0;       // used twice in the same direction (faces oriented against each other)
  int degenerate_faces = 0;   // a face repeating a vertex
  bool closed() const { return boundary == 0 && non_manifold == 0 && inconsistent == 0 && degenerate_faces == 0; }
};

EdgeReport edge_report(const int* F, int nf);

// Pairs of faces (a < b) that share no vertex and intersect, at most `limit` of them (sweep and
// prune over the faces' bounds, then edge-triangle tests both ways).
std::vector<std::pair<int, int>> self_intersections(const double* V, int nv, const int* F, int nf, int limit = 100);

// Whether segment pq crosses triangle abc (touching counts).
bool segment_crosses_triangle(const double* p, const double* q, const double* a, const double* b, const double* c);

}  // namespace musclerig::mesh
