// Closest points and signed distances to a closed triangle mesh, through a bounding-volume
// hierarchy over its triangles (built once; queries allocate nothing and are safe from many
// threads at once). Inside/outside is the sign of (p - c) . N where c is the closest point and N
// the angle-weighted pseudonormal of the feature c lies on (face, edge or vertex; Baerentzen and
// Aanaes 2005): exact for any closed, consistently oriented (outward) mesh, and cheap, unlike a
// ray parity test. The generalized winding number is also here, brute force, as an independent
// check (tests, diagnostics).
//
// Vertices are [nv*3] doubles (mm), faces [nf*3] vertex indices, counter-clockwise from outside.
#pragma once

#include <vector>

#include <Eigen/Core>

namespace musclerig::mesh {

struct ClosestPoint {
  Eigen::Vector3d point = Eigen::Vector3d::Zero();   // closest point on the surface
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();  // unit, outward: from the surface toward
                                                      // the query if outside, away from it if inside
  double distance = 0.0;                              // signed: negative inside
  int triangle = -1;
};

class ClosestPointTree {
 public:
  // Throws ValidationError for empty meshes, bad indices or non-finite vertices. Allocates.
  void build(const double* V, int nv, const int* F, int nf);
  // The same faces on new vertices V [nv*3] (nv as built): normals and boxes recomputed over the
  // tree built, which is kept (so the answers do not depend on when it was built, only on the
  // shape it was built from and V's). Allocates nothing; throws ValidationError for non-finite V.
  // The queries' answers are those of any tree over that surface (ties aside).
  void refit(const double* V);
  int vertex_count() const { return static_cast<int>(verts_.size() / 3); }
  bool empty() const { return nodes_.empty(); }
  int triangle_count() const { return static_cast<int>(faces_.size() / 3); }
  // The mesh's vertices [vertex_count*3] as built or last refit (its own frame, mm).
  const double* vertices() const { return verts_.data(); }
  // The closest point of the surface to p, with its sign; false only for an empty tree.
  bool closest(const Eigen::Vector3d& p, ClosestPoint& out) const;
  // As closest, but only if the surface is within max_distance of p (boxes farther are skipped).
  // `hint`: a triangle likely to be near (e.g. the last answer for a point that moved a little),
  // tried first so that farther boxes are skipped sooner; ties between equally close triangles may
  // then resolve differently, so callers that need bit-reproducible answers reset their hints.
  bool closest_within(const Eigen::Vector3d& p, double max_distance, ClosestPoint& out, int hint = -1) const;
  // Bounds of all triangles.
  const Eigen::Vector3d& lo() const { return lo_; }
  const Eigen::Vector3d& hi() const { return hi_; }
  // Generalized winding number at p (1 inside a closed outward mesh, 0 outside), O(triangles).
  double winding_number(const Eigen::Vector3d& p) const;

 private:
  struct Node {
    double lo[3], hi[3];
    int a = 0;      // inner: right child (left is the next node); leaf: first triangle in leaf order
    int count = 0;  // leaf: its triangles; inner: 0
  };
  int build_node(std::vector<int>& order, int first, int count, const std::vector<double>& centroids);
  void compute_normals();

  std::vector<double> verts_;       // [nv*3]
  std::vector<int> faces_;          // [nf*3]
  std::vector<int> tri_;            // leaf order -> face
  std::vector<double> face_normal_;  // [nf*3] unit
  std::vector<double> edge_normal_;  // [nf*9] pseudonormals of edges ab, bc, ca (unnormalized sums)
  std::vector<double> vert_normal_;  // [nv*3] angle-weighted
  std::vector<int> edge_slots_, edge_start_;  // half-edge slots (3 f + j) sorted by edge; each edge's first
  std::vector<Node> nodes_;
  Eigen::Vector3d lo_ = Eigen::Vector3d::Zero(), hi_ = Eigen::Vector3d::Zero();
  int depth_ = 0;
};

}  // namespace musclerig::mesh
