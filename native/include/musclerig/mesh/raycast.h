// Ray casting against triangles through a bounding-volume hierarchy: one or many meshes in one
// tree (each triangle remembers the mesh it came from), rebuilt when the triangles change and
// refitted when only their vertices move (a deforming muscle every frame).
//
// Vertices are [nv*3] doubles (mm), faces [nf*3] vertex indices, both row-major (the TriMesh
// layout). Hits are ray parameters t > tmin along origin + t * dir (dir need not be unit length).
#pragma once

#include <vector>

#include <Eigen/Core>

namespace musclerig::mesh {

struct RayHit {
  double t = 0.0;
  int triangle = -1;  // index into the faces the tree was built over
  int owner = 0;      // the mesh it came from (build's `owner`, 0 without)
};

// Möller-Trumbore: the ray parameter of the hit on triangle abc, or -1.
double ray_triangle(const Eigen::Vector3d& o, const Eigen::Vector3d& d, const Eigen::Vector3d& a,
                    const Eigen::Vector3d& b, const Eigen::Vector3d& c);

class TriangleBVH {
 public:
  // owner: [nf] mesh index of each triangle, or null. Allocates; refit and the casts do not.
  void build(const double* V, int nv, const int* F, int nf, const int* owner = nullptr);
  // The same triangles over moved vertices V [nv*3]: the tree is kept, its bounds recomputed.
  void refit(const double* V);
  int triangle_count() const { return static_cast<int>(faces_.size() / 3); }

  // Appends every hit with t > tmin (in no particular order) to `out`.
  void all_hits(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double tmin, std::vector<RayHit>& out) const;
  // The nearest / farthest hit with t > tmin; false when the ray hits nothing.
  bool nearest(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double tmin, RayHit& hit) const;
  bool farthest(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double tmin, RayHit& hit) const;
  // The farthest hit with tmin < t <= tmax and t > best, raising `best` (boxes that end before it are
  // skipped, the child that ends farther is visited first): several meshes share one running best.
  bool farthest(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double tmin, double tmax, double& best,
                RayHit& hit) const;

 private:
  // Depth-first: an inner node's left child is the next node, `a` its right child; a leaf's
  // triangles are soup_[a, a + count) (leaf order).
  struct Node {
    double lo[3], hi[3];
    int a = 0;
    int count = 0;  // leaf: its triangles; inner: 0
  };
  int build_node(std::vector<int>& order, int first, int count, const std::vector<double>& centroids);
  void gather_leaves();

  std::vector<double> verts_;
  std::vector<int> faces_, owner_;
  std::vector<int> tri_;      // leaf order -> face index
  std::vector<double> soup_;  // [9 * faces] the triangles' corners in leaf order
  std::vector<Node> nodes_;
};

}  // namespace musclerig::mesh
