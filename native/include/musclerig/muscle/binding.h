// The artist's high-resolution mesh follows the simulated grid quad by quad: each vertex is bound
// to its closest grid quad, as the bilinear coordinates (u, v) of its closest point on the quad's
// bilinear surface plus an offset in a frame of the surface at (u, v). At rest the binding
// reproduces every vertex (to double rounding, then float32 on output).
//
// The grid's quads (resample.h numbering; slices S, points P): band j = 0..S, ray k = 0..P-1, with
// corners (a, b) on row j-1 (rays k, k+1) and (c, d) on row j (rays k, k+1), where row -1 is the
// origin extremity and row S the insertion extremity: the two cap bands repeat their extremity
// node (a == b, or c == d; a cap is a flat triangle). The surface is
//   P(u, v) = (1-u)(1-v) a + u(1-v) b + (1-u)v c + uv d,
// u around the axis (from ray k to ray k+1), v along it (from row j-1 to row j).
//
// The frame (T, B, N) at (u, v) is smooth across the grid: each node has a unit normal n (along
// (next ray - previous ray) x (next row - previous row); at an extremity, along the sum of its
// fan's normals) and a unit tangent t along the axis (next row - previous row); N and T are their
// bilinear interpolation at (u, v) (a cap's apex corners take its ring corners' tangents),
// B = N x T normalized and T = B x N. Quads sharing an edge or a node agree there, so it does not
// matter which of two equally close quads a vertex beyond a ridge is bound to. No diagonal is
// involved and nothing depends on which way the rays turn: reflecting the grid and reversing its
// rays reflects every frame (B's sign aside), so a mirrored grid deforms the reflected mesh into the
// reflection of the deformed mesh. A vertex equally close to several quads of a cap, at its
// extremity node (where their frames share N but not T), is bound to the quad whose own normal
// (P_u x P_v) points most nearly at it, at u = 1/2 (every u is the extremity node there); that
// choice is geometric too. Where the interpolated N and T degenerate (a folded grid), the quad's own
// frame (N along P_u x P_v, T along P_v) stands in.
#pragma once

#include <memory>
#include <vector>

#include "musclerig/mesh/trimesh.h"
#include "musclerig/muscle/resample.h"

namespace musclerig::muscle {

struct SurfaceTopology;  // collider_points.h

struct SurfaceBinding {
  int vertex_count = 0;        // nv, the bound mesh's vertices
  int grid_nodes = 0;          // nodes of the grid it was bound to (2 + slices*points)
  int slices = 0, points = 0;  // that grid's dimensions
  std::vector<int> corners;    // [nv*4] grid nodes (a, b, c, d) of the vertex's quad (see above)
  std::vector<double> uv;      // [nv*2] bilinear coordinates (u, v) in [0, 1] of the closest point
  std::vector<double> offset;  // [nv*3] mm, the vertex minus its closest point along (T, B, N) at (u, v)
  // The bound mesh's triangles (collider_points.h), when given: the colliders' own vertices are
  // then kept out of it too. Null: its vertices only are kept out (surface_contact.h).
  std::shared_ptr<const SurfaceTopology> surface;
};

// Binds vertices hires [nv, 3] (mm) to the grid (its rest nodes and dimensions). Throws
// ValidationError when the grid's nodes do not match its dimensions (or it has fewer than 1 slice
// or 3 points) or a vertex is not finite (naming it).
SurfaceBinding bind_surface(const MuscleGrid& grid, const mesh::Vertices& hires);

// Writes the deformed vertices, out [nv*3] float32, from grid node positions nodes [grid_nodes*3]
// (mm). With `affine` (3x4 row-major [R | t]), each vertex p is written as R p + t: e.g. world mm to
// an object's local metres in the same pass. Reads only the binding and nodes; the node frames go in
// a buffer each thread keeps, so there is no allocation once a thread has deformed a grid this large.
void deform_surface(const SurfaceBinding& b, const double* nodes, float* out, const double* affine = nullptr);

}  // namespace musclerig::muscle
